# Ablation (time-varying features): clock features (sin, cos)(2π t/P) for P = 8, 16, 32 steps.
# A driftless system is not asymptotically stabilized by a smooth time-invariant feedback
# (Brockett); with a clock the MLP policy can be a time-varying one (loops in time).
inherit: plateroll_mixed.yaml
name: plateroll-clock
env:
  kwargs:
    clock_periods: [8, 16, 32]
