"""Gymnasium envs of rolling manipulation: analytic (batched) physics, object sets, planners.

| id | env | task | physics |
|---|---|---|---|
| ``rollrl/PlateBall-v0`` | :class:`PlateBallEnv` | reorient a sphere | plate–ball |
| ``rollrl/PlateRoll-v0`` | :class:`PlateRollEnv` | an unknown convex body | plates model |
| ``rollrl/PlateRollMuJoCo-v0`` | :class:`PlateRollMuJoCoEnv` | the same | MuJoCo |
| ``rollrl/PolyRoll-v0`` | :class:`PolyRollEnv` | tip a polyhedral part to a goal | exact rolls |

``import rollrl`` registers them with gymnasium (string entry points: nothing here is imported
until an env is made).  :func:`make_vec_env` gives the batched SB3 ``VecEnv`` and
:func:`make_vector_env` (or ``gymnasium.make_vec``) the gymnasium vector form.  The task is
written once (:mod:`rollrl.envs.core`) over the :class:`GripperPhysics` interface
(:mod:`rollrl.envs.physics`); :func:`planner_policy` and the ``planner=`` argument run the
continuation planner through the same loop as agents (:mod:`rollrl.envs.planner`).
"""

import gymnasium

from rollrl.envs.core import RESET_OPTIONS, RollingCore
from rollrl.envs.object_files import FileBody, load_bodies, load_objects
from rollrl.envs.objects import FAMILIES, ObjectSet, RollingObject, object_set
from rollrl.envs.physics import AnalyticPhysics, GripperPhysics, MuJoCoPhysics
from rollrl.envs.planner import EnvPlannerPolicy, PlannerConfig, planner_policy
from rollrl.envs.plate_ball import PlateBallConfig, PlateBallEnv
from rollrl.envs.plate_roll import (
    ObjectSetConfig,
    ObservationConfig,
    PhysicsConfig,
    PlateRollConfig,
    PlateRollEnv,
    PlateRollMuJoCoEnv,
)
from rollrl.envs.poly_roll import PolyRollConfig, PolyRollEnv, TippingPolicy, poly_object_set
from rollrl.envs.sensing_estimate import SensingConfig, SensingEstimate
from rollrl.envs.task import EnvConfig, ObservationLayout, RewardWeights, TaskConfig
from rollrl.errors import InvalidInputError

_VECTOR = ("InfoView", "RollingVecEnv", "RollingVectorEnv", "make_vec_env", "make_vector_env")


def __getattr__(name: str):
    # The vector envs import stable-baselines3 (and torch): only when asked for.
    if name in _VECTOR:
        from rollrl.envs import vector

        return getattr(vector, name)
    raise AttributeError(f"module 'rollrl.envs' has no attribute {name!r}")


ENV_IDS = tuple(k for k in gymnasium.registry if k.startswith("rollrl/"))
"""The registered env ids (registered in one place: ``rollrl._register_envs``)."""


def env_class(env_id: str) -> type:
    """The env class registered as ``env_id`` (its entry point, imported now).

    Raises:
        InvalidInputError: ``env_id`` is not registered (the message lists rollrl's ids).
    """
    try:
        entry = gymnasium.spec(env_id).entry_point
    except gymnasium.error.Error as exc:
        raise InvalidInputError(f"env id {env_id!r} is not registered (rollrl envs: "
                                f"{list(ENV_IDS)})") from exc
    return gymnasium.envs.registration.load_env_creator(entry) if isinstance(entry, str) \
        else entry

__all__ = [
    "ENV_IDS",
    "FAMILIES",
    "RESET_OPTIONS",
    "AnalyticPhysics",
    "EnvConfig",
    "EnvPlannerPolicy",
    "FileBody",
    "GripperPhysics",
    "InfoView",
    "MuJoCoPhysics",
    "ObjectSet",
    "ObjectSetConfig",
    "ObservationConfig",
    "ObservationLayout",
    "PhysicsConfig",
    "PlannerConfig",
    "PlateBallConfig",
    "PlateBallEnv",
    "PlateRollConfig",
    "PlateRollEnv",
    "PlateRollMuJoCoEnv",
    "PolyRollConfig",
    "PolyRollEnv",
    "RewardWeights",
    "RollingCore",
    "RollingObject",
    "RollingVecEnv",
    "RollingVectorEnv",
    "SensingConfig",
    "SensingEstimate",
    "TaskConfig",
    "TippingPolicy",
    "env_class",
    "load_bodies",
    "load_objects",
    "make_vec_env",
    "make_vector_env",
    "object_set",
    "planner_policy",
    "poly_object_set",
]
