# Issue 13: imitation of the true-shape planner, then PPO.  The former headline
# (plateroll_short.yaml) with its actor's mean and critic first cloned from 40 000 demonstration
# steps of the continuation planner planning open loop over 40 steps from the TRUE state with the
# TRUE body (a privileged teacher, planner truth: true), while the student observes what the
# headline observes (sensing, size, clock); the demonstrations draw hard bodies 4x as often (the
# manoeuvres the agents lack: standing up and spinning elongated and flat bodies).  The exploration
# noise starts at sigma = e^-1 ~ 0.37 instead of 1 so that PPO's first rollouts stay near the clone
# (the control of that change alone: plateroll_lowstd.yaml).  2 M PPO steps.
inherit: plateroll_short.yaml
name: plateroll-imitation
imitation:
  demo_steps: 40000
  planner: {method: continuation, mode: open_loop, horizon_steps: 40, truth: true}
  env: {hard_weight: 4}
policy:
  log_std_init: -1.0
