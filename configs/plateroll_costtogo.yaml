# Ablation (reward shaping): the planner's cost-to-go as the potential instead of the
# orientation error, c for the sphere of the body's mean radius (rollrl.envs.cost_to_go);
# reward w·(c_prev − c)/ℓ with w = 5 (the scale of the default 10 per radian for a 30 mm body).
inherit: plateroll_mixed.yaml
name: plateroll-costtogo
env:
  kwargs:
    reward: {progress: 0.0, cost_to_go: 5.0}
