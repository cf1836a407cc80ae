# Tipping polyhedral parts (rollrl/PolyRoll-v0): a discrete action (which edge of the bottom
# face to roll over), goals 2–8 rolls away, success at task distance D ≤ 0.25ℓ (ℓ = 30 mm).
# 32 Python envs (SB3 DummyVecEnv, ~200 µs per env step), γ 0.99 for the multi-roll plans, an
# entropy bonus for the categorical policy; about 7 minutes on a shared 2-core machine.
inherit: base.yaml
name: polyroll
env:
  id: rollrl/PolyRoll-v0
  kwargs:
    object_set: mixed
    split: train
    size: 0.03
    goal_rolls: [2, 8]
    max_steps: 30
policy:
  net_arch: [128, 128]
  activation: tanh
ppo:
  learning_rate: 3.0e-4
  n_steps: 64
  batch_size: 1024
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.01
train:
  total_timesteps: 1200000
  n_envs: 32
  eval_every: 200000
  eval_episodes: 200
  checkpoint_every: 600000
eval:
  suite: polyroll-test
  episodes: 200
  compare: [tipping, random]
