# Shared PPO settings: the measured world-frame baseline of docs/design.md §5.2
# (128 envs, n_steps 64, batch 2048, 10 epochs, lr 3e-4, gamma 0.98, MLP 128x128).
# Pinned here on purpose although most equal the code's defaults (rollrl.training.config):
# they are the experiments' recorded settings, which a change of a default must not move.
name: base
policy:
  net_arch: [128, 128]
  activation: tanh
ppo:
  learning_rate: 3.0e-4
  n_steps: 64
  batch_size: 2048
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
train:
  total_timesteps: 3000000
  n_envs: 128
  seed: 0
  eval_every: 500000
  eval_episodes: 200
  checkpoint_every: 1000000
  normalize_observations: true
  torch_threads: 1
