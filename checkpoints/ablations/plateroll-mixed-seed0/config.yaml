name: plateroll
env:
  id: rollrl/PlateRoll-v0
  kwargs:
    object_set: mixed
    split: train
    privileged: false
    dt: 0.15
    max_speed: 0.1
    max_steps: 100
    success_threshold: 0.1
policy:
  net_arch:
  - 128
  - 128
  activation: tanh
ppo:
  learning_rate: 0.0003
  n_steps: 64
  batch_size: 2048
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
train:
  total_timesteps: 3000000
  n_envs: 128
  seed: 0
  eval_every: 500000
  eval_episodes: 200
  checkpoint_every: 1000000
  normalize_observations: true
  torch_threads: 1
eval:
  suite: plateroll-test
  episodes: 200
  compare:
  - continuation
  - continuation-reconstructed
  - continuation-replan
  - random
