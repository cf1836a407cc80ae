# Issue 13: does the shape help once the policy can place it in the world?  The former headline
# (plateroll_short.yaml: wide set, clock) with the reconstruction fitted at degree 4 but observed
# only through its size (shape_observed_degree 0) and the world-frame fields (world_shape:
# the fit's radius along 14 world directions through the pose estimate, and its shape
# operator at both located contacts in the plates' plane), instead of the 25 coefficients
# in the estimate's frame that cost the degree-4 clock agent 15 points on plateroll-test-hard.
inherit: plateroll_short.yaml
name: plateroll-world
env:
  kwargs:
    shape_degree: 4
    shape_observed_degree: 0
    world_shape: true
