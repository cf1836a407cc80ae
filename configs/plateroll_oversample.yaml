# Issue 13: the headline (plateroll.yaml) with hard-body oversampling: a hard body (aspect >= 2.5,
# a radius below 12.5 mm or above 50 mm: rollrl.envs.objects.is_hard) starts an episode 4x as
# often as any other.  At the former headline's horizon oversampling did not help
# (plateroll_hard.yaml: 0.880 against 0.895 for its seed 0); with credit that looks ahead 40
# steps the hard bodies' long manoeuvres are learnable, so seeing them more often may pay.
# 2 M steps.
inherit: plateroll.yaml
name: plateroll-oversample
env:
  kwargs:
    hard_weight: 4.0
