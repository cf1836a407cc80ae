# The README's main job: a PlateBall agent in a few minutes on 2 CPU cores.
inherit: plateball.yaml
name: quickstart
train:
  total_timesteps: 2000000
  eval_every: 1000000
  eval_episodes: 100
eval:
  episodes: 100
  compare: [continuation, random]
