# The headline PlateRoll agent (issue 13): unknown convex bodies of the wide set (the mixed
# families plus ellipsoids, superellipsoids and eggs of aspect up to 4, semi-axes 10-55 mm),
# observed through F/T sensing and the streaming reconstructor only, with the clock features
# of plateroll_wide_clock.yaml (a time-varying feedback that can carry the plates round the
# loops a driftless system needs, docs/design.md §3.10), the reconstruction fitted at degree 0
# (the body's size, not its shape coefficients), and a long credit horizon: gamma 0.995 and
# GAE lambda 0.98, so advantages look ahead about 1/(1 - gamma lambda) = 40 steps, the length
# of the manoeuvres that stand a long body up (the former headline, plateroll_short.yaml,
# looked ahead 16 and reached 0.870 +- 0.022 on plateroll-test-hard; docs/results.md).  2 M steps.
# Agents: checkpoints/plateroll-seed0, checkpoints/ablations/plateroll-gamma-lambda-seed1, -seed2
# (trained as plateroll_gamma_lambda.yaml, identical but for the name).
inherit: plateroll_wide_clock.yaml
name: plateroll
env:
  kwargs:
    shape_degree: 0
ppo:
  gamma: 0.995
  gae_lambda: 0.98
