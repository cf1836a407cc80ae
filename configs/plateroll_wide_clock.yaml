# Issue 13: the wide-set baseline plus clock features (sin, cos)(2π t/P), P = 8, 16, 32 steps,
# without spin episodes: separates the clock's effect from the spin episodes' in
# plateroll_wide_spin_clock.yaml.
inherit: plateroll_wide.yaml
name: plateroll-wide-clock
env:
  kwargs:
    clock_periods: [8, 16, 32]
