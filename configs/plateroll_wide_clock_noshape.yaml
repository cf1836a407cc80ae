# Issue 13, "the shape inputs demonstrably matter": the headline plateroll.yaml with the
# reconstruction fitted at degree 0 (size only: one coefficient, the mean radius), as
# plateroll_noshape.yaml is to plateroll_mixed.yaml.  The agent keeps the sensing pose estimate,
# the contacts, the coverage and the clock; only the shape is gone.
inherit: plateroll.yaml
name: plateroll-wide-clock-noshape
env:
  kwargs:
    shape_degree: 0
