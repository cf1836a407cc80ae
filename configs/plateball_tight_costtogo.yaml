# Ablation (reward shaping): the planner's cost-to-go as the potential instead of the
# orientation error. c = the continuation planner's plate travel to the goal (tabulated for the
# sphere, rollrl.envs.cost_to_go); reward w·(c_prev − c)/ℓ, w = 5 (the same scale per step as
# the default 10 per radian on horizontal rotations: c = 2rθ there, ℓ = r).
inherit: plateball_tight.yaml
name: plateball-tight-costtogo
env:
  kwargs:
    reward: {progress: 0.0, cost_to_go: 5.0}
