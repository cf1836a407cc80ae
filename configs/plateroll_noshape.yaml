# Ablation (observation design): no shape features beyond the object's size. The streaming
# reconstruction is fitted at degree 0 (one coefficient: the mean radius), so the agent sees
# the sensing pose estimate, the contacts and the coverage, but not the object's shape.
inherit: plateroll_mixed.yaml
name: plateroll-noshape
env:
  kwargs:
    shape_degree: 0
