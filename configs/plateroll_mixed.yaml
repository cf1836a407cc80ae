# The former headline (until issue 13): unknown convex objects of the mixed set, observed through
# F/T sensing and the streaming reconstructor only, 3 M steps; the base of the mixed-set
# ablations (plateroll_clock.yaml, _noshape, _privileged, ...). Its agent is
# checkpoints/ablations/plateroll-mixed-seed0 (committed as checkpoints/plateroll-seed0 until
# the wide-set clock agent replaced it).
# The task and the mixed object set are the env's defaults (rollrl.envs.plate_roll
# PlateRollConfig: dt 0.15 s, 0.1 m/s, 100 steps, success < 0.1 rad), which the suites pin.
inherit: base.yaml
name: plateroll-mixed
env:
  id: rollrl/PlateRoll-v0
  kwargs:
    split: train  # explicit: the training split (the suites evaluate on test)
eval:
  suite: plateroll-test
  compare: [continuation, continuation-reconstructed, continuation-replan, random]
