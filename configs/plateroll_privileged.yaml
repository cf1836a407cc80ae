# Ablation: the same task with the true orientation and shape observed (no sensing).
inherit: plateroll_mixed.yaml
name: plateroll-privileged
env:
  kwargs:
    privileged: true
