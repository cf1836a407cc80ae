name: plateroll-imitation-long
env:
  id: rollrl/PlateRoll-v0
  kwargs:
    split: train
    object_set: wide
    clock_periods:
    - 8
    - 16
    - 32
    shape_degree: 0
policy:
  net_arch:
  - 128
  - 128
  activation: tanh
  recurrent: false
  lstm_hidden_size: 64
  log_std_init: -1.0
  asymmetric: false
ppo:
  learning_rate: 0.0003
  n_steps: 64
  batch_size: 2048
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.98
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
train:
  total_timesteps: 2000000
  n_envs: 128
  seed: 0
  eval_every: 500000
  eval_episodes: 200
  checkpoint_every: 1000000
  normalize_observations: true
  torch_threads: 1
  init_from: ''
eval:
  suite: plateroll-test
  episodes: 200
  compare:
  - continuation
  - continuation-reconstructed
  - continuation-replan
  - random
curriculum:
  field: ''
  start: 0.0
  end: 0.0
  steps: 0
imitation:
  demo_steps: 40000
  n_envs: 64
  planner:
    method: continuation
    mode: open_loop
    horizon_steps: 40
    truth: true
  env:
    hard_weight: 4
  epochs: 20
  batch_size: 256
  learning_rate: 0.001
