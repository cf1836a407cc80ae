# Issue 13 item 4: plateroll_friction.yaml with a ten times stronger friction cost from a higher
# threshold: each step costs 50 max(0, rho - 0.7)^2 of the friction ratio rho = |d_xy|/d_z
# (0.45 at rho = 0.8, 4.5 at 1.0, against a success bonus of 10).  At 5 max(0, rho - 0.6)^2 the
# agent still drove 7 of 50 analytic episodes past 0.9 (docs/results.md, "In MuJoCo physics").
inherit: plateroll_short.yaml
name: plateroll-friction-strong
env:
  kwargs:
    soft_friction_ratio: 0.7
    reward:
      friction: 50.0
