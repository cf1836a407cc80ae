# The same sphere at a tight tolerance (0.02 rad), longer episodes.
inherit: plateball.yaml
name: plateball-tight
env:
  kwargs:
    success_threshold: 0.02
    max_steps: 120
eval:
  suite: plateball-tight-test
