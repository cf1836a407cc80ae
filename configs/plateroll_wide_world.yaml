# Issue 13: as plateroll_wide.yaml, plus the reconstruction placed in the world by the pose
# estimate (shape_world: radius along 14 world directions; contact_curvature: the shape
# operator at both located contacts in the plates' plane).  Tests the hypothesis that the
# agent cannot use the shape because it cannot place it in the world.
inherit: plateroll_wide.yaml
name: plateroll-wide-world
env:
  kwargs:
    world_shape: true
