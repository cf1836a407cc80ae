# Issue 13: hard-body oversampling. As plateroll_wide.yaml (the "wide" set), but a hard body
# (aspect ratio >= 2.5, a radius below 12.5 mm or above 50 mm: rollrl.envs.objects.is_hard)
# starts an episode 4x as often as any other: 42 % of the episodes instead of 15 %.
# Diagnosis behind it (docs/results.md, issue 13): the wide agent's failures on aspect >= 3
# bodies stall 0.12-0.3 rad from the goal with a residual spin about the contact axis on
# goals that stand the body on its ends - a second-order (loop) skill it rarely practises.
inherit: plateroll_wide.yaml
name: plateroll-wide-hard
env:
  kwargs:
    hard_weight: 4.0
