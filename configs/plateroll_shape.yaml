# Issue 13: the headline (plateroll.yaml) observing the shape: the reconstruction fitted and
# observed at degree 4 (25 coefficients in the estimate's frame) instead of degree 0 (the
# size).  The "shape matters" ablation at the headline's credit horizon (gamma 0.995, lambda
# 0.98): at the former headline's horizon the coefficients cost 15 points on
# plateroll-test-hard (plateroll_wide_clock.yaml against plateroll_short.yaml); with the longer
# manoeuvres they may pay.  2 M steps.
inherit: plateroll.yaml
name: plateroll-shape
env:
  kwargs:
    shape_degree: 4
