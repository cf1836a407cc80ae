# Issue 13 diagnosis: plateroll_wide_world.yaml with the ground truth observed instead of
# sensing (true error, contacts and shape; the world-frame fields from the true body and pose):
# how much does perception limit the agent?
inherit: plateroll_wide_world.yaml
name: plateroll-wide-world-privileged
env:
  kwargs:
    privileged: true
