# Issue 13: the control of plateroll_imitation.yaml: the former headline (plateroll_short.yaml)
# with the exploration noise started at sigma = e^-1 ~ 0.37 instead of 1, without imitation.  2 M
# steps.
inherit: plateroll_short.yaml
name: plateroll-lowstd
policy:
  log_std_init: -1.0
