# Ablation: the same task with the true orientation and shape observed (no sensing).
inherit: plateroll.yaml
name: plateroll-privileged
env:
  kwargs:
    privileged: true
