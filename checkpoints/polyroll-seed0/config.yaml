name: polyroll
env:
  id: rollrl/PolyRoll-v0
  kwargs:
    object_set: mixed
    split: train
    size: 0.03
    goal_rolls:
    - 2
    - 8
    max_steps: 30
policy:
  net_arch:
  - 128
  - 128
  activation: tanh
  recurrent: false
  lstm_hidden_size: 64
ppo:
  learning_rate: 0.0003
  n_steps: 64
  batch_size: 1024
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 0.5
train:
  total_timesteps: 1200000
  n_envs: 32
  seed: 0
  eval_every: 200000
  eval_episodes: 200
  checkpoint_every: 600000
  normalize_observations: true
  torch_threads: 1
eval:
  suite: polyroll-test
  episodes: 200
  compare:
  - tipping
  - random
curriculum:
  field: ''
  start: 0.0
  end: 0.0
  steps: 0
imitation:
  demo_steps: 0
  n_envs: 64
  planner:
    method: continuation
  epochs: 20
  batch_size: 256
  learning_rate: 0.001
