# Ablation (object set): four times the training bodies (128 per family, 384 in all; the first
# 32 of each family are plateroll_mixed.yaml's), same budget. Held-out failures of the committed agent
# are all elongated ellipsoids (aspect ratio ≥ 2.4), of which the default set has only two.
inherit: plateroll_mixed.yaml
name: plateroll-moreobjects
env:
  kwargs:
    objects_per_family: 128
