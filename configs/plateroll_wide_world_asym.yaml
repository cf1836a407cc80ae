# Issue 13: plateroll_wide_world.yaml with an asymmetric actor-critic: the critic also sees
# the true state and shape (critic_state), the actor only what sensing gives.
inherit: plateroll_wide_world.yaml
name: plateroll-wide-world-asym
env:
  kwargs:
    critic_state: true
policy:
  asymmetric: true
