# Unknown convex objects, observed through F/T sensing and the streaming reconstructor only.
inherit: base.yaml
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
eval:
  suite: plateroll-test
  episodes: 200
  compare: [continuation, continuation-reconstructed, continuation-replan, random]
