# Issue 13: the former headline (plateroll_short.yaml: wide set, clock, size only) with hard-body
# oversampling: a hard body (aspect >= 2.5, a radius below 12.5 mm or above 50 mm:
# rollrl.envs.objects.is_hard) starts an episode 4x as often as any other. Targets the
# headline's gap on plateroll-test-hard (0.870 +- 0.022, three seeds), whose failures are
# the wide ellipsoids (0.75-0.81 by family, docs/results.md).
inherit: plateroll_short.yaml
name: plateroll-hard
env:
  kwargs:
    hard_weight: 4.0
