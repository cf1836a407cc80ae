# The former PlateRoll headline (issue 13, until the re-base onto gamma 0.995 and GAE lambda
# 0.98): the wide set, sensing and the streaming reconstructor only, the clock features of
# plateroll_wide_clock.yaml and the reconstruction fitted at degree 0 (the body's size, not its
# shape coefficients), with PPO's default credit horizon: gamma 0.98, lambda 0.95 (advantages
# look ahead about 1/(1 - gamma lambda) = 16 steps).  2 M steps.  Kept so that the ablations
# measured against it (the configs that inherit it) still train what their agents were.
# Agents: checkpoints/ablations/plateroll-short-seed0 (trained as plateroll-wide-clock-noshape),
# -seed1, -seed2 (trained as plateroll); identical but for the name.
inherit: plateroll_wide_clock.yaml
name: plateroll-short
env:
  kwargs:
    shape_degree: 0
