# Issue 13 item 4: the friction limit of plateroll_ratio.yaml made costly.  A training episode
# whose friction ratio |d_xy|/d_z rises past 0.85 ends as singular, and a singular end costs 10
# (the success bonus) instead of 1: with a cost of 1 the ratio agent accepted the ends (70 of 647
# training episodes) rather than learn paths below the limit (docs/results.md, "In MuJoCo
# physics").  The singularity rule of the physics costs the same 10.
inherit: plateroll_short.yaml
name: plateroll-ratio-costly
env:
  kwargs:
    max_friction_ratio: 0.85
    reward:
      singular: 10.0
