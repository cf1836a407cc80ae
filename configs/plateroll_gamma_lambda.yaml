# Issue 13: plateroll_gamma.yaml (gamma 0.995) with GAE's lambda 0.98 instead of 0.95.
# Hypothesis: the advantage that PPO's policy gradient sees looks ahead about 1/(1 - gamma
# lambda) steps: 16 at the former headline's 0.98 x 0.95 and still only 18 at 0.995 x 0.95, far short
# of the manoeuvres plateroll-test-hard needs (standing up a long body: 36-40 steps; the
# true-shape planner's upright spin: a median 70), so gamma alone moves the value targets but
# hardly the credit; 0.995 x 0.98 looks ahead about 40.  2 M steps.  The headline since issue 13's
# re-base: configs/plateroll.yaml is this config under another name; kept for its agents.
inherit: plateroll_gamma.yaml
name: plateroll-gamma-lambda
ppo:
  gae_lambda: 0.98
