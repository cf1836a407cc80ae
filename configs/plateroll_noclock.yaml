# Issue 13: the headline (plateroll.yaml) without its clock features (clock_periods: []): the
# clock's ablation at the headline's credit horizon (gamma 0.995, lambda 0.98).  At the former
# headline's horizon the clock made the loops of the plates that turn an upright elongated body
# (docs/results.md, "The former headline"); with credit that looks ahead 40 steps a policy may
# learn those loops from its state alone, or may still need the clock (Brockett: no smooth
# time-invariant feedback stabilizes a driftless system).  2 M steps.
inherit: plateroll.yaml
name: plateroll-noclock
env:
  kwargs:
    clock_periods: []
