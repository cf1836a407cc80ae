# Issue 13, item 4: plateroll_mujoco.yaml fine-tuned harder.  That run (200 k MuJoCo steps at a
# learning rate of 1e-4) moved the headline's weights by at most 0.04-0.15 and left its MuJoCo
# success and its lost contacts as they were (0.855 -> 0.845 on plateroll-mujoco-test, 200
# episodes).  Here PPO's own learning rate (3e-4), a lost contact (the singularity rule) costing
# 10 instead of 1 (as much as the success bonus), and 300 k steps.
inherit: plateroll_mujoco.yaml
name: plateroll-mujoco-penalty
env:
  kwargs:
    reward:
      singular: 10.0
ppo:
  learning_rate: 3.0e-4
train:
  total_timesteps: 300000
