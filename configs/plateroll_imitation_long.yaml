# Issue 13 item 4: the control of plateroll_imitation_friction.yaml: the same imitation of the
# true-shape planner (40 000 demonstration steps, open loop over 40 steps from the true state,
# hard bodies 4x as often, sigma from e^-1) without the friction cone, on the headline
# (plateroll.yaml, gamma 0.995 and GAE lambda 0.98; plateroll_imitation.yaml is the same on the
# former headline).  2 M PPO steps.
inherit: plateroll.yaml
name: plateroll-imitation-long
imitation:
  demo_steps: 40000
  planner: {method: continuation, mode: open_loop, horizon_steps: 40, truth: true}
  env: {hard_weight: 4}
policy:
  log_std_init: -1.0
