# Issue 13 item 4: the headline (plateroll.yaml, gamma 0.995, GAE lambda 0.98) trained to keep
# its paths inside the friction cone.  MuJoCo's plates lose the body where a path drives the
# friction ratio |d_xy|/d_z to the cone's edge (docs/results.md, "In MuJoCo physics"); the
# analytic contacts hold at any ratio.  A training episode whose ratio rises past 0.85 ends as
# singular and costs 10 (the success bonus) instead of 1.  At the former headline's look-ahead
# (16 steps) this limit taught no low-ratio paths (plateroll_ratio_costly.yaml); hypothesis: at
# the headline's 40 the first moves that lower the ratio pay within the horizon.  2 M steps.
inherit: plateroll.yaml
name: plateroll-cone-limit
env:
  kwargs:
    max_friction_ratio: 0.85
    reward:
      singular: 10.0
