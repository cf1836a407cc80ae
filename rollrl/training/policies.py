"""Asymmetric actor–critic for SB3's PPO: the critic sees the truth, the actor sensing alone.

In in-hand reorientation work the value function is trained on privileged simulator state that
the deployed policy never sees (the critic exists only in training).  SB3's
``ActorCriticPolicy`` gives actor and critic their own features extractors when
``share_features_extractor=False``; here the actor's extractor passes the first
``actor_size`` observation columns and zeros the rest — the env's trailing ``critic_state``
field (:attr:`rollrl.envs.core.RollingCore.actor_size`) — so the action distribution does not
depend on those columns at all, while the critic's extractor passes everything.  Zeroing
rather than slicing keeps one feature width for SB3's shared ``MlpExtractor`` construction.
"""

from __future__ import annotations

import gymnasium as gym
import torch
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

__all__ = ["ActorView", "AsymmetricActorCriticPolicy"]


class ActorView(BaseFeaturesExtractor):
    """Flat observations with every column from ``actor_size`` on set to zero."""

    def __init__(self, observation_space: gym.spaces.Box, actor_size: int):
        size = int(observation_space.shape[0])
        if not 1 <= actor_size <= size:
            raise ValueError(f"actor_size must be in [1, {size}], got {actor_size}")
        super().__init__(observation_space, size)
        mask = torch.zeros(size)
        mask[:actor_size] = 1.0
        self.register_buffer("mask", mask, persistent=False)  # not in the weights file
        self.actor_size = int(actor_size)

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        """The observations [n, D] with the critic-only columns zeroed."""
        return observations.flatten(1) * self.mask


class AsymmetricActorCriticPolicy(ActorCriticPolicy):
    """``MlpPolicy`` whose actor sees only the first ``actor_size`` observation columns."""

    def __init__(self, observation_space, action_space, lr_schedule, *, actor_size: int,
                 **kwargs):
        kwargs["share_features_extractor"] = False
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)
        view = ActorView(observation_space, actor_size).to(self.device)
        self.features_extractor = self.pi_features_extractor = view

    def _get_constructor_parameters(self) -> dict:
        data = super()._get_constructor_parameters()
        data["actor_size"] = self.pi_features_extractor.actor_size
        return data
