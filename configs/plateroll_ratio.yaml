# Issue 13 item 4: the former headline (plateroll_short.yaml) trained to keep the contact axis
# away from the tilts at which MuJoCo's plates lose the body.  The analytic contacts hold at any
# friction ratio |d_xy|/d_z; in MuJoCo every agent's largest loss is a plate losing the body
# once the ratio nears 0.9-1 (benchmarks/diagnose_mujoco_gap.py; docs/results.md, "In MuJoCo
# physics").  max_friction_ratio ends a training episode whose ratio rises past 0.8 as the
# singularity rule does (the suites pin it off).
inherit: plateroll_short.yaml
name: plateroll-ratio
env:
  kwargs:
    max_friction_ratio: 0.8
