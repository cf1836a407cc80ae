"""Shared fixtures: a tiny PlateBall training config (seconds to train)."""

import pathlib

import pytest

CONFIGS = pathlib.Path(__file__).resolve().parents[1] / "configs"

TINY = """
inherit: {base}
name: tiny
policy: {{net_arch: [16, 16]}}
ppo: {{n_steps: 16, batch_size: 128, n_epochs: 2}}
train: {{total_timesteps: 2048, n_envs: 16, eval_every: 1024, eval_episodes: 8,
        checkpoint_every: 1024}}
eval: {{episodes: 3, compare: [random]}}
"""


@pytest.fixture
def tiny_path(tmp_path):
    """A tiny PlateBall config file (16 envs, 2048 steps, evaluations and checkpoints at 1024)."""
    path = tmp_path / "tiny.yaml"
    path.write_text(TINY.format(base=CONFIGS / "plateball.yaml"))
    return path
