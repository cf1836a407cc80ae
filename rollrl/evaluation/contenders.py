"""The contenders of a head-to-head: agents, planners and baselines as one kind of policy.

Every contender is made for one env instance and has ``predict(observation) -> (action,
state)``; :func:`make_contender` builds them by name:

- ``agent``: the trained checkpoint, in the suite's env (sensing observations for PlateRoll);
- ``continuation``: the continuation planner, open loop, on the true model (the oracle), in a
  privileged env (true state and shape);
- ``continuation-friction``: the oracle keeping its plans inside the friction cone of μ =
  :data:`FRICTION_MU` with the body's weight (``PlannerConfig.friction``: what MuJoCo's
  contacts need and the analytic ones do not);
- ``continuation-reconstructed``: open loop on the reconstructed shape and estimated pose;
- ``continuation-replan``: re-plans from the estimated state every 5 steps, on the
  reconstruction as it improves;
- ``continuation-replan-friction``: the same keeping its plans inside the cone of
  ``continuation-friction`` (the sensing env's ``planner_shape`` says which body it plans on);
- ``shooting``: scipy least-squares shooting, open loop, true model, privileged env;
- ``tipping``: the search planner of ``rollrl/PolyRoll-v0`` (shortest roll sequence to the
  goal, :class:`~rollrl.envs.poly_roll.TippingPolicy`);
- ``random``: uniform random actions (seeded).

The plate planners drive the plate envs and ``tipping`` drives PolyRoll; ``agent`` and
``random`` act in any env.

For PlateBall the true state is what the gripper knows, so every env is the same.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from rollrl.errors import InvalidInputError

CONTENDERS = (
    "agent",
    "continuation",
    "continuation-friction",
    "continuation-reconstructed",
    "continuation-replan",
    "continuation-replan-friction",
    "shooting",
    "tipping",
    "random",
)


@dataclass(frozen=True)
class ContenderSpec:
    """How a contender is built: its env must be privileged or not, and the planner mode."""

    name: str
    privileged: bool
    planner: str | None = None
    mode: str = "open_loop"
    friction: float | None = None
    """μ of the friction cone the planner keeps its plans in (None: not checked)."""


FRICTION_MU = 0.9
"""The cone ``continuation-friction`` plans in: a tenth inside MuJoCo's μ = 1, the margin for the
quasi-static model (no inertia, point contacts) and the contact model's softness."""


_SPECS = {
    "agent": ContenderSpec("agent", False),
    "continuation": ContenderSpec("continuation", True, "continuation", "open_loop"),
    "continuation-friction": ContenderSpec("continuation-friction", True, "continuation",
                                           "open_loop", FRICTION_MU),
    "continuation-reconstructed": ContenderSpec(
        "continuation-reconstructed", False, "continuation", "open_loop"
    ),
    "continuation-replan": ContenderSpec("continuation-replan", False, "continuation", "replan"),
    "continuation-replan-friction": ContenderSpec("continuation-replan-friction", False,
                                                  "continuation", "replan", FRICTION_MU),
    "shooting": ContenderSpec("shooting", True, "shooting", "open_loop"),
    "tipping": ContenderSpec("tipping", False, "tipping"),
    "random": ContenderSpec("random", False),
}


def spec(name: str) -> ContenderSpec:
    """The spec of a contender; unknown names raise, listing the known ones."""
    if name not in _SPECS:
        raise InvalidInputError(f"unknown contender {name!r}; choose from {', '.join(CONTENDERS)}")
    return _SPECS[name]


class RandomPolicy:
    """Uniform random actions in the env's action space (seeded)."""

    def __init__(self, env, seed: int = 0):
        self.space = env.action_space
        self.rng = np.random.default_rng(seed)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """A uniform random action."""
        if isinstance(self.space, gym.spaces.Discrete):
            return np.int64(self.space.start + self.rng.integers(self.space.n)), state
        low, high = self.space.low, self.space.high
        return self.rng.uniform(low, high).astype(self.space.dtype), state


def make_contender(name: str, env, agent=None, seed: int = 0, horizon_steps: int = 40):
    """A policy for contender ``name`` acting in ``env`` (made with the contender's spec).

    Args:
        name: one of :data:`CONTENDERS`.
        env: the env instance it will act in.
        agent: the loaded :class:`~rollrl.training.AgentPolicy` (for ``agent``).
        seed: seed of random contenders and planners.
        horizon_steps: planning horizon in env steps.
    """
    s = spec(name)
    if s.name == "agent":
        if agent is None:
            raise InvalidInputError("contender 'agent' needs --checkpoint")
        return agent
    if s.name == "random":
        return RandomPolicy(env, seed)
    from rollrl.envs.poly_roll import PolyRollEnv, TippingPolicy

    if s.planner == "tipping":
        return TippingPolicy(env)
    if isinstance(env.unwrapped, PolyRollEnv):
        raise InvalidInputError(
            f"contender {name!r} plans plate motions for the plate envs; rollrl/PolyRoll-v0 "
            "is driven by tipping, agent or random"
        )
    from rollrl.envs.planner import planner_policy

    settings = {"mode": s.mode, "horizon_steps": horizon_steps, "seed": seed}
    if s.planner != "continuation":
        settings["method"] = s.planner
    if s.friction is not None:
        settings["friction"] = s.friction
    return planner_policy(env, **settings)
