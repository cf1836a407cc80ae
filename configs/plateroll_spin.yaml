# Issue 13: the former headline plateroll_short.yaml plus spin episodes (a quarter of the training
# episodes stand the body on its long axis and ask for a turn about the plates' normal, as
# plateroll_wide_spin.yaml does for the wide baseline): does practising the upright spin lift the
# size-only clock agent on plateroll-test-hard, as it lifted the degree-4 clock agent's upright
# spin (plateroll_wide_spin_clock.yaml)?
inherit: plateroll_short.yaml
name: plateroll-spin
env:
  kwargs:
    spin_fraction: 0.25
