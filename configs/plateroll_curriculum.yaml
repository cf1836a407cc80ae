# Ablation (curriculum): goals start within 0.5 rad of the start orientation and widen linearly
# to π over the first 1.5 M steps; from then on they are uniform on SO(3) as in plateroll_mixed.yaml.
# The periodic evaluation always uses the uniform goals.
inherit: plateroll_mixed.yaml
name: plateroll-curriculum
curriculum:
  field: goal_max_angle
  start: 0.5
  end: 3.14159
  steps: 1500000
