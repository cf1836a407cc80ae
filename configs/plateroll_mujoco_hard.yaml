# Issue 13, item 4: plateroll_mujoco_penalty.yaml with the hard bodies (aspect >= 2.5 or the size
# extremes) starting four times as often.  The two MuJoCo fine-tunes before it left the same
# tasks failing: every failure of the headline and of both on plateroll-mujoco-test is on four
# held-out ellipsoids of aspect 2.4-2.7 (success 0.00-0.33; the other 20 bodies 1.00), so the
# fine-tune practises such bodies more (42 % of its episodes instead of 15 %).  200 k steps.
inherit: plateroll_mujoco_penalty.yaml
name: plateroll-mujoco-hard
env:
  kwargs:
    hard_weight: 4.0
train:
  total_timesteps: 200000
