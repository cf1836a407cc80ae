# The former headline (plateroll_short.yaml) trained with the carriage guard in the loop (issue 13
# item 4): the env executes the action nearest to the agent's that turns the upper plate's vertical
# speed down by at most 0.03 m/s per step at the located contact axis (max_lift_change,
# docs/design.md §3.3), so that the agent learns with the actions a real carriage can follow. The
# headline evaluated with the guard but trained without it loses 4 of 200 plateroll-test episodes
# to time-outs (docs/results.md, *In MuJoCo physics*).  2 M steps.
inherit: plateroll_short.yaml
name: plateroll-lift
env:
  kwargs:
    max_lift_change: 0.03
