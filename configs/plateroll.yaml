# Unknown convex objects, observed through F/T sensing and the streaming reconstructor only.
# The task and the mixed object set are the env's defaults (rollrl.envs.plate_roll
# PlateRollConfig: dt 0.15 s, 0.1 m/s, 100 steps, success < 0.1 rad), which the suites pin.
inherit: base.yaml
name: plateroll
env:
  id: rollrl/PlateRoll-v0
  kwargs:
    split: train  # explicit: the training split (the suites evaluate on test)
eval:
  suite: plateroll-test
  compare: [continuation, continuation-reconstructed, continuation-replan, random]
