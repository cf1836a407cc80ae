# Issue 13: the former headline (plateroll_short.yaml) with a longer discount horizon: gamma 0.995
# (about 200 steps) instead of 0.98 (about 50).  Hypothesis: the manoeuvres the agents lack on
# plateroll-test-hard (standing up and spinning elongated bodies, loops of the plates that first
# move the body away from its goal) take longer than 0.98 looks ahead -- the true-shape planner's
# upright spin takes a median 70 steps -- so their success reward is discounted below the progress
# reward they give up on the way.  2 M steps.
inherit: plateroll_short.yaml
name: plateroll-gamma
ppo:
  gamma: 0.995
