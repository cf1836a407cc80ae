# Issue 13 diagnosis: the former headline (plateroll_short.yaml) observing the TRUE body's shape in
# the world frame (shape_world, contact_curvature from the true body at its full degree, in its
# true pose at the true contacts; world_shape_truth), everything else sensing.  What a perfect
# reconstruction and pose estimate would give the policy: if this does not beat the size-only
# headline on plateroll-test-hard, the shape is not what limits the agents there.  Not deployable
# (the truth is not sensed).  2 M steps.
inherit: plateroll_short.yaml
name: plateroll-world-truth
env:
  kwargs:
    world_shape: true
    world_shape_truth: true
