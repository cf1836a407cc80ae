# Issue 13: the former headline (plateroll_short.yaml) with a larger network: two hidden layers of
# 256 instead of 128, for actor and critic.  Tests whether capacity limits the headline on
# plateroll-test-hard (0.870 +- 0.022), whose failures are the elongated and flat ellipsoids.
inherit: plateroll_short.yaml
name: plateroll-large
policy:
  net_arch: [256, 256]
