# Ablation (residual PPO on the in-env planner): the env runs the re-planning continuation
# planner in every sub-env and executes clip(planner action + agent action); a zero action
# follows the planner.  The planner is Python work per sub-env and step (~ms), so this trains
# 300 k steps only: its figure is what PPO adds to (or takes from) the planner at that budget.
inherit: plateball_tight.yaml
name: plateball-tight-residual
env:
  kwargs:
    planner: {method: continuation, mode: replan, horizon_steps: 20, replan_every: 5}
    residual: true
ppo:
  batch_size: 1024
train:
  total_timesteps: 300000
  n_envs: 64
  eval_every: 100000
  eval_episodes: 100
  checkpoint_every: 100000
