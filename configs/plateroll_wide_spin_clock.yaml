# Issue 13: spin episodes (plateroll_wide_spin.yaml) plus clock features (sin, cos)(2π t/P),
# P = 8, 16, 32 steps (plateroll_clock.yaml: 0.913 ± 0.016 over three seeds on plateroll-test
# against 0.88 without).  The manoeuvre a spin asks for is a loop of the plates; with a clock
# the policy can be a time-varying feedback, which a driftless system needs to be stabilized
# (Brockett), rather than having to make its loops from the state alone.
inherit: plateroll_wide_spin.yaml
name: plateroll-wide-spin-clock
env:
  kwargs:
    clock_periods: [8, 16, 32]
