# Issue 13 baseline on the wider object distribution: the committed PlateRoll observations
# (shape coefficients in the estimate's frame), trained on the "wide" set (the mixed families
# plus ellipsoids, superellipsoids and eggs of aspect up to 4, semi-axes 10-55 mm).
# 2 M steps: the budget of the issue-13 ablations (one seed ~ 1 h of the 2-core machine).
inherit: plateroll_mixed.yaml
name: plateroll-wide
env:
  kwargs:
    object_set: wide
train:
  total_timesteps: 2000000
