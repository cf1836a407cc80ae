"""Planners inside the rolling envs: a baseline policy and a source of actions for learning.

Notation (docs/design.md §3.8; :mod:`rollrl.planning`): x the plates state [17] (R, o, p_top, p_bot)
x̂ the env's *estimated* state (the truth for the plate–ball and privileged envs; the sensing
estimate otherwise), u the planned plate velocity (m/s), a = u/max_speed the env action.

Two ways to run the planner through the same loop as an agent:

1. :func:`planner_policy` (single envs): an object with SB3's ``predict(observation, state,
   episode_start, deterministic)`` that plans from ``env.unwrapped.estimated_state()`` towards
   ``env.unwrapped.planner_goal()`` at every episode start, with the model
   ``env.unwrapped.planner_model()``, and in "replan" mode re-plans from the estimated state
   as it goes, on the model the env offers then (the reconstruction as it is refitted)
   (:class:`~rollrl.planning.policy.PlannerPolicy`).  Evaluate it like any agent.
2. ``planner="continuation"`` (or ``"shooting"``, or a dict of :class:`PlannerConfig` fields;
   an env argument, single and vector envs): the env runs one planner
   per sub-env and reports its next action in ``info["planner_action"]`` and at the end of the
   observation (expert actions for imitation); with ``residual=True`` the executed action is
   clip(planner action + agent action, −1, 1) (residual learning: a zero action follows the
   planner).  This is Python work per sub-env and per step (a plan takes tens of ms): meant
   for evaluation, demonstrations and residual agents, not for the 10⁵ steps/s path.  Off
   (the default), it costs nothing.

The plan runs on the control grid of the env (n_steps = ``horizon_steps`` intervals of dt), so
what the endpoint map integrates is what the env executes; planned speeds above max_speed are
clipped by the env (a longer horizon lowers them).
"""

from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass

import numpy as np

from rollrl._validation import from_mapping
from rollrl.dynamics.plates_forces import GraspSpec
from rollrl.errors import InvalidInputError
from rollrl.geometry.mesh import surface_mesh
from rollrl.planning import (
    ContinuationConfig,
    ContinuationPlanner,
    EndpointMap,
    FourierBasis,
    PlannerPolicy,
    ShootingPlanner,
)
from rollrl.reconstruction.harmonic_fit import ReconstructionWarning

__all__ = ["METHODS", "EnvPlannerPolicy", "InEnvPlanner", "PlannerConfig", "planner_policy"]


METHODS = ("continuation", "shooting")
"""Planners the envs run: the continuation planner (docs/design.md §3.8), the shooting baseline."""


@dataclass(frozen=True)
class PlannerConfig:
    """Settings of the in-env planner."""

    method: str = "continuation"
    """"continuation" (:class:`~rollrl.planning.ContinuationPlanner`) or "shooting"
    (:class:`~rollrl.planning.ShootingPlanner`, the least-squares baseline)."""
    mode: str = "replan"
    """"replan" (from the estimated state every ``replan_every`` steps) or "open_loop"."""
    horizon_steps: int = 20
    """Control intervals of a plan (of the env's dt each)."""
    harmonics: int = 2
    """Fourier harmonics K per input (2K + 1 coefficients each)."""
    replan_every: int = 5
    """Steps between re-plans in "replan" mode."""
    tol: float | None = None
    """Planner tolerance on |r| (rad); None: a tenth of the env's success threshold."""
    seed: int = 0
    """Seed of the planner's random initial guess and perturbations."""
    truth: bool = False
    """Plan from the true state with the true body, whatever the env observes (a privileged
    teacher: demonstrations for imitation of the true-shape planner, or a diagnosis); off, the
    planner sees what the agent sees (the estimate and the reconstruction)."""
    friction: float | None = None
    """Keep plans inside the friction cone of this μ (continuation only): the quasi-static force
    ratio at both contacts along a plan, with the body's weight at ``density`` and the env's
    grasp force, must stay ≤ μ, else the planner restarts from a new guess
    (:class:`~rollrl.dynamics.plates_forces.GraspSpec` ``enforce``; docs/design.md §3.2).
    The analytic physics holds contacts at any ratio, MuJoCo's only inside its cone
    (``MuJoCoGripperConfig.friction``, μ = 1).  None: not checked."""
    friction_repair: bool = True
    """With ``friction``: move a converged plan that leaves the cone back inside it (and inside
    the plates' speed bound) before a restart (``ContinuationConfig.friction_iters``, docs/
    design.md §3.8); false: restart at once, the planner before the repair (which trained the
    committed ``plateroll_imitation_friction.yaml`` agents)."""
    density: float = 1000.0
    """The body's density (kg/m³) for its weight in the friction check (MuJoCo's default
    ``object_density``); the mass is density × the volume of the planner's body's mesh."""

    def __post_init__(self):
        for name in ("truth", "friction_repair"):
            if not isinstance(getattr(self, name), bool):
                raise InvalidInputError(f"planner {name} must be true or false, got "
                                        f"{getattr(self, name)!r}")
        if self.friction is not None and not (
                isinstance(self.friction, (int, float)) and not isinstance(self.friction, bool)
                and np.isfinite(self.friction) and self.friction > 0):
            raise InvalidInputError(f"planner friction must be None or a finite μ > 0, got "
                                    f"{self.friction!r}")
        if not (isinstance(self.density, (int, float)) and not isinstance(self.density, bool)
                and np.isfinite(self.density) and self.density > 0):
            raise InvalidInputError(f"planner density must be a finite number > 0 (kg/m³), got "
                                    f"{self.density!r}")
        if self.friction is not None and self.method != "continuation":
            raise InvalidInputError(f"planner friction needs method 'continuation' (the shooting "
                                    f"baseline does not check the cone), got {self.method!r}")
        if self.method not in METHODS:
            raise InvalidInputError(f"planner method must be one of {METHODS}, got "
                                    f"{self.method!r}")
        if self.mode not in ("replan", "open_loop"):
            raise InvalidInputError(f"planner mode must be 'replan' or 'open_loop', got "
                                    f"{self.mode!r}")
        for name in ("horizon_steps", "replan_every"):
            if int(getattr(self, name)) < 1:
                raise InvalidInputError(f"planner {name} must be ≥ 1, got {getattr(self, name)}")
        if int(self.harmonics) < 0:
            raise InvalidInputError(f"planner harmonics must be ≥ 0, got {self.harmonics}")
        if self.tol is not None and not self.tol > 0:
            raise InvalidInputError(f"planner tol must be > 0, got {self.tol}")

    @classmethod
    def from_value(cls, value) -> PlannerConfig | None:
        """None (no planner), a method name (defaults), a mapping of fields, or a config."""
        if value is None or isinstance(value, cls):
            return value
        if isinstance(value, str) and value in METHODS:
            return cls(method=value)
        if isinstance(value, dict):
            return from_mapping(cls, value, "planner", "setting(s)")
        raise InvalidInputError(
            f"planner must be None, one of {METHODS}, a dict or a PlannerConfig, got {value!r}"
        )


def _grasp(model, config: PlannerConfig, grasp_force: float) -> GraspSpec | None:
    """The friction check of ``config.friction`` on ``model``'s body (None without one).

    Its weight and centre of mass from its mesh (a ball's in closed form) at ``config.density``.
    """
    if config.friction is None:
        return None
    surface = getattr(model, "surface", None)
    if surface is None:  # the plate–ball: a homogeneous ball about its centre
        mass, com = config.density * 4.0 / 3.0 * np.pi * float(model.radius) ** 3, (0.0, 0.0, 0.0)
    else:
        mesh = surface_mesh(surface, _MESH_SUBDIVISIONS)
        mass, com = config.density * mesh.volume(), tuple(mesh.centroid())
    return GraspSpec(grasp_force=grasp_force, mu=float(config.friction), mass=mass, com=com,
                     enforce=True)


_MESH_SUBDIVISIONS = 4
"""Of the mesh that gives a body's volume and centroid for the friction check (5,120 faces: the
volume 0.3–1 % below the body's on ellipsoids of aspect 1.3–4)."""


def _build_planner(model, config: PlannerConfig, dt: float, max_speed: float,
                   tol: float, grasp_force: float):
    basis = FourierBasis(model.n_inputs, config.harmonics, horizon=config.horizon_steps * dt)
    emap = EndpointMap(model, basis, n_steps=config.horizon_steps)
    if config.method == "shooting":
        return ShootingPlanner(emap, tol=tol, control_scale=0.5 * max_speed, seed=config.seed)
    return ContinuationPlanner(
        emap, ContinuationConfig(tol=tol, control_scale=0.5 * max_speed, max_speed=max_speed,
                                 friction_iters=ContinuationConfig.friction_iters
                                 if config.friction_repair else 0),
        seed=config.seed,
        grasp=_grasp(model, config, grasp_force),
    )


def _build_policy(model, config: PlannerConfig, dt: float, max_speed: float,
                  tol: float, grasp_force: float, model_now=None) -> PlannerPolicy:
    """The planner on ``model`` as a policy.

    In "replan" mode with ``model_now`` (a callable giving the model to plan on now) each
    re-plan plans on that model where its body changed (a reconstruction refitted during the
    episode).
    """
    planner = _build_planner(model, config, dt, max_speed, tol, grasp_force)
    refresh = None
    if config.mode == "replan" and model_now is not None:
        def refresh():
            # The streaming fit's own warnings (a fit that swings out between samples) would
            # repeat at every re-plan; what the planner makes of the fit is its plan.
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ReconstructionWarning)
                now = model_now()
            if _same_body(now, policy.planner.emap.system):
                return None
            return _build_planner(now, config, dt, max_speed, tol, grasp_force)
    # Re-plans shrink the horizon towards the first plan's end; a shortest horizon of
    # replan_every steps lets the last plan run to its end (a longer one would restart the
    # horizon every time and never let a plan finish).
    policy = PlannerPolicy(planner, mode=config.mode, replan_every=config.replan_every,
                           max_speed=max_speed,
                           min_steps=min(config.replan_every, config.horizon_steps),
                           refresh=refresh)
    return policy


def _same_body(a, b) -> bool:
    """Whether two kinematic models hold the same body.

    The same object, or surfaces of one type with the same data (radius, semi-axes, harmonic
    coefficients, centre and axes): a re-plan on it needs no new planner.
    """
    if a is b:
        return True
    sa, sb = getattr(a, "surface", None), getattr(b, "surface", None)
    if sa is None or sb is None or type(sa) is not type(sb):
        return False
    if sa is sb:
        return True
    seen = False
    for name in ("coefficients", "semi_axes", "radius", "center", "axes"):
        # data, not methods (a star's radius)
        va, vb = (None if callable(v) else v for v in (getattr(sa, name, None),
                                                        getattr(sb, name, None)))
        if va is None and vb is None:
            continue
        if va is None or vb is None or not np.array_equal(va, vb):
            return False
        seen = True
    return seen


class InEnvPlanner:
    """One continuation planner per sub-env, planned at resets, queried after every step.

    Args:
        config: the planner settings.
        num_envs: B.
        dt: the env's control period (s).
        max_speed: the env's action scale (m/s).
        success_threshold: the env's success threshold (rad), for the default tolerance.
        grasp_force: the env's grasp force (N), for ``config.friction``'s check.
    """

    def __init__(self, config: PlannerConfig, num_envs: int, dt: float, max_speed: float,
                 success_threshold: float, grasp_force: float = 5.0):
        self.config = config
        self.dt = dt
        self.max_speed = max_speed
        self.grasp_force = grasp_force
        self.tol = config.tol if config.tol is not None else 0.1 * success_threshold
        self.policies: list[PlannerPolicy | None] = [None] * num_envs
        self.action = np.zeros((num_envs, 2))

    def reset(self, rows, states: np.ndarray, goals: list, models: list,
              model_now=None) -> None:
        """Plan for the sub-envs ``rows`` from states [k, 17] to their goals with their models.

        ``model_now(row)``, where given, is the model to re-plan on now (the reconstruction as
        it improves; "replan" mode).
        """
        for i, r in enumerate(np.asarray(rows).tolist()):
            policy = _build_policy(models[i], self.config, self.dt, self.max_speed, self.tol,
                                   self.grasp_force,
                                   None if model_now is None else functools.partial(model_now, r))
            policy.reset(states[i], goals[i])
            self.policies[r] = policy
        self.action[rows] = 0.0

    def act(self, rows, states: np.ndarray) -> np.ndarray:
        """The planners' next actions for sub-envs ``rows`` at states [k, 17], [k, 2] in [−1, 1]."""
        out = np.zeros((len(rows), 2))
        for i, r in enumerate(np.asarray(rows).tolist()):
            policy = self.policies[r]
            if policy is not None:
                out[i] = np.clip(policy.predict(states[i])[0][:2], -1.0, 1.0)
        self.action[rows] = out
        return out

    def __getstate__(self):
        # Plans hold closures that do not pickle; an unpickled env re-plans at its next reset.
        state = self.__dict__.copy()
        state["policies"] = [None] * len(self.policies)
        return state


class EnvPlannerPolicy:
    """The continuation planner as a policy for one env (see :func:`planner_policy`).

    Args:
        env: a rolling env (wrappers are looked through with ``env.unwrapped``).
        config: planner settings.
    """

    def __init__(self, env, config: PlannerConfig | None = None):
        self.env = env
        self.config = config or PlannerConfig()
        self.policy: PlannerPolicy | None = None
        self._episode = None

    def reset(self) -> None:
        """Plan from the env's current estimated state (called at every new episode)."""
        core = self.env.unwrapped
        self.policy = _build_policy(
            core.planner_model(), self.config, core.task.dt, core.task.max_speed,
            self.config.tol if self.config.tol is not None else 0.1 * core.task.success_threshold,
            core.core.physics.grasp_force, core.planner_model,
        )
        self.policy.reset(core.estimated_state(), core.planner_goal())
        self._episode = core.episode_id

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """The planner's action for the env's current episode; (action [2], state) like SB3."""
        core = self.env.unwrapped
        if self.policy is None or core.episode_id != self._episode:
            self.reset()
        action, _ = self.policy.predict(core.estimated_state())
        return np.clip(np.asarray(action[:2], dtype=np.float32), -1.0, 1.0), state


def planner_policy(env, **settings) -> EnvPlannerPolicy:
    """A planner as a policy with ``predict`` for a single rolling env.

    Args:
        env: an env made by ``gymnasium.make("rollrl/PlateBall-v0")`` or PlateRoll.
        **settings: :class:`PlannerConfig` fields (method, mode, horizon_steps, harmonics,
            replan_every, tol, seed, truth, friction, friction_repair, density); unknown names
            raise.

    Example:
        >>> import gymnasium as gym, rollrl
        >>> env = gym.make("rollrl/PlateBall-v0", goal_max_angle=1.0)
        >>> policy = planner_policy(env)
        >>> obs, info = env.reset(seed=0)
        >>> action, _ = policy.predict(obs)
        >>> action.shape
        (2,)
    """
    return EnvPlannerPolicy(env, PlannerConfig.from_value(dict(settings)))
