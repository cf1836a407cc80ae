# Issue 13 item 4: the headline (plateroll.yaml, gamma 0.995, GAE lambda 0.98) with the friction
# cost of plateroll_friction.yaml: each step costs 5 max(0, rho - 0.6)^2 of the friction ratio
# rho = |d_xy|/d_z, so that paths along the cone's edge, where MuJoCo's plates lose the body
# (docs/results.md, "In MuJoCo physics"), cost.  At the former headline's look-ahead (16 steps)
# this cost did not change the paths; hypothesis: at the headline's 40 it does.  2 M steps.
inherit: plateroll.yaml
name: plateroll-cone-cost
env:
  kwargs:
    reward:
      friction: 5.0
