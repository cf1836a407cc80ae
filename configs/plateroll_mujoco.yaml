# Issue 13, item 4: the former headline agent (plateroll_short.yaml,
# checkpoints/ablations/plateroll-short-seed0) fine-tuned with PPO in MuJoCo physics
# (rollrl/PlateRollMuJoCo-v0: the same task, spaces and reward on MuJoCo's contacts).  Hypothesis:
# its MuJoCo failures are contacts lost where its paths run along the friction cone's edge
# (docs/results.md, *In MuJoCo physics*), which the analytic model cannot show it; PPO on MuJoCo's
# own episodes sees those losses and can learn paths off the edge. The actor, critic, exploration
# noise and observation statistics start from the headline's (train.init_from); a smaller learning
# rate keeps the update near the analytic policy. MuJoCo simulates one gripper per model: 8 single
# envs in worker processes.
inherit: plateroll_short.yaml
name: plateroll-mujoco
env:
  id: rollrl/PlateRollMuJoCo-v0
ppo:
  learning_rate: 1.0e-4
  n_steps: 256
  batch_size: 512
train:
  init_from: checkpoints/ablations/plateroll-short-seed0
  total_timesteps: 200000
  n_envs: 8
  eval_every: 50000
  eval_episodes: 64
  checkpoint_every: 50000
eval:
  suite: plateroll-mujoco-test
  compare: []
