# Issue 13 (the end-game skill): the wide-set baseline plus spin episodes.  The probe of
# benchmarks/diagnose_hard_failures.py --probe found the wide agents turn an upright elongated
# body's tilt (1.00) but not its spin about the plates' normal (0.10; the true-shape planner
# 2 of 4): the turn no plate velocity gives at first order (only loops of the plates do,
# docs/design.md §3.10), and the residual of the failures on upright goals.  A quarter of the
# training episodes start with the body on its long axis and ask for a turn about e_z of
# 0.1-0.6 rad (TaskConfig.spin_fraction); the suites pin 0, so evaluation is unchanged.
inherit: plateroll_wide.yaml
name: plateroll-wide-spin
env:
  kwargs:
    spin_fraction: 0.25
