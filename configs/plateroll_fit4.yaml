# Issue 13: the control of plateroll_world.yaml.  The former headline (plateroll_short.yaml: wide
# set, clock, the size observed) with the reconstruction fitted at degree 4 instead of 0 and still
# only its size observed (shape_observed_degree 0): what the higher-degree fit alone changes (its
# size estimate and the located contacts), without any shape input.
inherit: plateroll_short.yaml
name: plateroll-fit4
env:
  kwargs:
    shape_degree: 4
    shape_observed_degree: 0
