# Ablation (residual PPO, small exploration noise): plateball_tight_residual.yaml with the
# Gaussian action noise started at σ = e⁻² ≈ 0.14 instead of 1, so early residuals stay close to
# the planner's actions.
inherit: plateball_tight_residual.yaml
name: plateball-tight-residual-lowstd
policy:
  log_std_init: -2.0
