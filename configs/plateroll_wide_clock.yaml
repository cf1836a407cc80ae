# Issue 13: the wide-set baseline plus clock features (sin, cos)(2π t/P), P = 8, 16, 32 steps,
# observing the reconstruction's shape at degree 4 (25 coefficients in the estimate's frame): the
# former headline plateroll_short.yaml but for the shape, i.e. its "with shape" ablation (and the
# config of the spin episodes' comparison, plateroll_wide_spin_clock.yaml).
inherit: plateroll_wide.yaml
name: plateroll-wide-clock
env:
  kwargs:
    clock_periods: [8, 16, 32]
