# Tipping polyhedral parts (rollrl/PolyRoll-v0): a discrete action (which edge of the bottom
# face to roll over), goals 2–8 rolls away, success at task distance D ≤ 0.25ℓ (ℓ = 30 mm).
# 32 Python envs (SB3 DummyVecEnv, ~200 µs per env step), γ 0.99 for the multi-roll plans, an
# entropy bonus for the categorical policy; about 7 minutes on a shared 2-core machine.
# The env's defaults (rollrl.envs.poly_roll.PolyRollConfig: the mixed parts' training split,
# ℓ = 30 mm, goals 2-8 rolls away, 30 steps); base.yaml's MLP and PPO but for the lines below.
inherit: base.yaml
name: polyroll
env:
  id: rollrl/PolyRoll-v0
ppo:
  batch_size: 1024
  gamma: 0.99
  ent_coef: 0.01
train:
  total_timesteps: 1200000
  n_envs: 32
  eval_every: 200000
  checkpoint_every: 600000
eval:
  suite: polyroll-test
  compare: [tipping, random]
