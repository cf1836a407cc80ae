# A known sphere (r = 30 mm), goals uniform on SO(3), success at 0.1 rad.
inherit: base.yaml
name: plateball
env:
  id: rollrl/PlateBall-v0
  kwargs:
    radius: 0.03
    dt: 0.15
    max_speed: 0.1
    max_steps: 80
    success_threshold: 0.1
    reward: {progress: 10.0, action: 0.01, success: 10.0}
eval:
  suite: plateball-test
  episodes: 200
  compare: [continuation, continuation-replan, shooting, random]
