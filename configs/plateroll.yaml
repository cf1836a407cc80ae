# The headline PlateRoll agent (issue 13): unknown convex bodies of the wide set (the mixed
# families plus ellipsoids, superellipsoids and eggs of aspect up to 4, semi-axes 10-55 mm),
# observed through F/T sensing and the streaming reconstructor only, with the clock features
# (sin, cos)(2π t/P), P = 8, 16, 32 steps: a time-varying feedback that can carry the plates
# round the loops a driftless system needs (docs/design.md §3.10). 2 M steps (plateroll_wide.yaml).
# Its agent is checkpoints/plateroll-seed0 (seeds 1, 2: checkpoints/ablations/plateroll-seed1, -seed2);
# the agents were trained under this config's former name plateroll_wide_clock.yaml (run name
# plateroll-wide-clock), identical but for the name.
inherit: plateroll_wide.yaml
name: plateroll
env:
  kwargs:
    clock_periods: [8, 16, 32]
