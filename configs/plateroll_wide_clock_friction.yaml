# Issue 13 item 4: the clock agent (plateroll_wide_clock.yaml) trained to keep its grasp inside
# MuJoCo's friction cone.  The analytic contacts never slip, so the clock agents drive elongated
# bodies to friction ratios |d_xy|/d_z near and above MuJoCo's μ = 1, where the upper contact
# slips off and the episode ends singular (benchmarks/diagnose_mujoco_gap.py; docs/results.md,
# "In MuJoCo physics").  max_friction_ratio ends such training episodes as the singularity rule does
# (the suites pin it off), with a margin below μ for the dynamic losses measured near 0.9.
inherit: plateroll_wide_clock.yaml
name: plateroll-wide-clock-friction
env:
  kwargs:
    max_friction_ratio: 0.8
