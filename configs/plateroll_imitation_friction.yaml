# Issue 13 item 4: imitation of the true-shape planner that keeps its plans inside the friction
# cone, then PPO.  The headline (plateroll.yaml) with its actor's mean and critic first cloned
# from 40 000 demonstration steps of the continuation planner planning open loop over 40 steps
# from the TRUE state with the TRUE body, each plan kept inside the cone of mu = 0.9 with the
# body's weight (planner friction: the contender continuation-friction, 0.890 in MuJoCo against
# 0.865 without the cone; docs/results.md), while the student observes what the headline
# observes; hard bodies 4x as often in the demonstrations, the exploration noise from
# sigma = e^-1 (as plateroll_imitation.yaml).  Hypothesis: the clone starts PPO on routes inside
# the cone, which the analytic env does not punish it for keeping.  The control without the
# cone is plateroll_imitation_long.yaml.  2 M PPO steps.  The committed agents were trained
# before the planner's friction repair (friction_repair: false keeps that planner).
inherit: plateroll.yaml
name: plateroll-imitation-friction
imitation:
  demo_steps: 40000
  planner: {method: continuation, mode: open_loop, horizon_steps: 40, truth: true, friction: 0.9,
            friction_repair: false}
  env: {hard_weight: 4}
policy:
  log_std_init: -1.0
