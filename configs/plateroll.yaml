# The headline PlateRoll agent (issue 13): unknown convex bodies of the wide set (the mixed
# families plus ellipsoids, superellipsoids and eggs of aspect up to 4, semi-axes 10-55 mm),
# observed through F/T sensing and the streaming reconstructor only, with the clock features
# of plateroll_wide_clock.yaml (a time-varying feedback that can carry the plates round the
# loops a driftless system needs, docs/design.md §3.10) and the reconstruction fitted at
# degree 0: the agent observes the body's size, not its shape coefficients, which cost it
# 18 points on plateroll-test-hard at this budget (docs/results.md, issue 13). 2 M steps.
# Agents: checkpoints/plateroll-seed0, checkpoints/ablations/plateroll-seed1, -seed2, trained
# under this config's former name plateroll_wide_clock_noshape.yaml (run name
# plateroll-wide-clock-noshape), identical but for the name.
inherit: plateroll_wide_clock.yaml
name: plateroll
env:
  kwargs:
    shape_degree: 0
