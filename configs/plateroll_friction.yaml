# Issue 13 item 4: the former headline (plateroll_short.yaml) with a friction cost, so the agent
# learns paths that keep the contacts inside the friction cone.  MuJoCo's plates lose the body once
# the ratio |d_xy|/d_z nears 0.9-1 (the cone with the body's weight), although every task of
# plateroll-mujoco-test has a path below 0.9 (benchmarks/friction_feasibility.py; docs/results.md,
# "In MuJoCo physics"); the analytic contacts hold at any ratio.  Each step costs 5 max(0, rho -
# 0.6)^2 (soft_friction_ratio's default); max_friction_ratio (the hard limit of
# plateroll_ratio.yaml) taught no such paths.
inherit: plateroll_short.yaml
name: plateroll-friction
env:
  kwargs:
    reward:
      friction: 5.0
