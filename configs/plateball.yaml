# A known sphere (r = 30 mm), goals uniform on SO(3), success at 0.1 rad, 80 steps: the env's
# defaults (rollrl.envs.plate_ball.PlateBallConfig), which the suite plateball-test pins.
inherit: base.yaml
name: plateball
env:
  id: rollrl/PlateBall-v0
eval:
  suite: plateball-test
  compare: [continuation, continuation-replan, shooting, random]
