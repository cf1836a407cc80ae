# Ablation (time-varying features) at 0.02 rad: clock features for P = 8, 16, 32 steps.
inherit: plateball_tight.yaml
name: plateball-tight-clock
env:
  kwargs:
    clock_periods: [8, 16, 32]
