# The former headline (plateroll_short.yaml) with an asymmetric actor-critic (issue 13 item 2): the
# actor sees what the headline sees (sensing, the reconstruction's size, the clock), the critic
# also the true state and the true body's world-frame geometry at full degree (critic_state,
# rollrl.training.policies), as in in-hand reorientation work: a value function that knows the
# body's shape may judge the hard bodies' states better than one that must infer it.  2 M steps.
inherit: plateroll_short.yaml
name: plateroll-asym
env:
  kwargs:
    critic_state: true
policy:
  asymmetric: true
