# Issue 13: plateroll_gamma.yaml (gamma 0.995) observing the shape again: the reconstruction fitted
# and observed at degree 4 (25 coefficients), as plateroll_wide_clock.yaml does at gamma 0.98.
# Hypothesis: at gamma 0.98 the shape coefficients cost 15 points on plateroll-test-hard
# (0.720 +- 0.009 against 0.870 +- 0.022) because the agents did not make the long manoeuvres
# in which a body's shape decides the way; with the longer horizon they may.  2 M steps.
inherit: plateroll_gamma.yaml
name: plateroll-gamma-shape
env:
  kwargs:
    shape_degree: 4
