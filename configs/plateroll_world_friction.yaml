# Issue 13 item 4: can an agent that sees the shape in the world find the paths that keep the
# contacts inside the friction cone?  The size-only agents cannot: with a friction cost of
# 5 max(0, rho - 0.6)^2 or 50 max(0, rho - 0.7)^2, or a costly limit at 0.85, they still drive
# 6-8 of 50 analytic episodes past a ratio of 0.9 (docs/results.md, "In MuJoCo physics"),
# while every task of plateroll-mujoco-test but one has a path below 0.9
# (benchmarks/friction_feasibility.py).  Which way the ratio falls depends on where the body's
# long axis points: plateroll_world.yaml's fields (the degree-4 fit's radius along 14 world
# directions, the contact curvature) carry it.  Each step costs 20 max(0, rho - 0.7)^2.
inherit: plateroll_world.yaml
name: plateroll-world-friction
env:
  kwargs:
    soft_friction_ratio: 0.7
    reward:
      friction: 20.0
