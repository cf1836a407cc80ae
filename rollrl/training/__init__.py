"""Training PPO agents from configs (config schema, runner, checkpoints)."""

from rollrl.training.checkpoint import AgentPolicy, load_agent
from rollrl.training.config import ConfigError, ExperimentConfig, config_from_dict, load_config
from rollrl.training.runner import RunError, evaluate_policy_batched, train

__all__ = [
    "AgentPolicy",
    "ConfigError",
    "ExperimentConfig",
    "RunError",
    "config_from_dict",
    "evaluate_policy_batched",
    "load_agent",
    "load_config",
    "train",
]
