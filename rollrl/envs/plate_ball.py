"""``rollrl/PlateBall-v0``: reorient a sphere rolled between two parallel plates.

Notation: as :mod:`rollrl.envs.task`, :mod:`rollrl.envs.physics` (docs/design.md §3.2): a sphere of
radius r between the plates rolls without slip or spin, ω = (−v_y, v_x, 0)/(2r), and its centre
moves at v/2 under an upper-plate velocity v.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import ClassVar

from rollrl._validation import positive
from rollrl.envs.base import RollingEnv
from rollrl.envs.core import RollingCore
from rollrl.envs.objects import RollingObject
from rollrl.envs.physics import AnalyticPhysics
from rollrl.envs.planner import PlannerConfig
from rollrl.envs.task import EnvConfig, TaskConfig
from rollrl.geometry import Sphere, StarSurface

__all__ = ["PlateBallConfig", "PlateBallEnv"]


class PlateBallEnv(RollingEnv):
    """Roll a sphere between two plates to a goal orientation.

    ## Description

    A sphere of radius r lies between two horizontal plates: the lower plate is fixed, the upper
    one presses on the ball and moves in its plane.  Rolling without slip or spin turns the ball
    by ω = (−v_y, v_x, 0)/(2r) for an upper-plate velocity v (docs/design.md §3.2): two inputs reach
    every orientation only through non-commuting plate motions (Lie brackets): straight strokes
    tilt the ball, loops turn it about the vertical.  The task is to reach a goal orientation
    (optionally with the lower contact at a goal position).

    ## Action space

    `Box(-1, 1, (2,), float32)`; the upper plate moves at v = a·max_speed for dt seconds.

    | index | action | min | max | unit |
    |---|---|---|---|---|
    | 0 | a_x: upper-plate velocity v_x / max_speed | −1 | 1 | – (× max_speed m/s) |
    | 1 | a_y: upper-plate velocity v_y / max_speed | −1 | 1 | – (× max_speed m/s) |

    Rule for bad actions: entries outside [−1, 1] are clipped; a wrong shape or a NaN/inf entry
    raises :class:`~rollrl.errors.InvalidInputError` naming ``action``.

    ## Observation space

    `Box(low, high, (7 + 1 [+ 2c] [+ 2] [+ 2],), float32)`: what the gripper knows.  The orientation
    of a known sphere follows from the commanded plate motion by dead reckoning, which is exact
    under rolling without slip; the error is expressed in the world (plate) frame, where the
    actions act.  E = R_g Rᵀ is the rotation still to go (R the orientation, R_g the goal).

    | index | field | meaning | min | max | unit |
    |---|---|---|---|---|---|
    | 0–2 | `orientation_error` | e = log(E): world-frame rotation vector | −π | π | rad |
    | 3–6 | `orientation_error_quat` | E as (w, x, y, z), w ≥ 0 | −1 | 1 | – |
    | 7 | `time_left` | 1 − t/max_steps | 0 | 1 | – |
    | (2c) | `clock` | sin(2π t/P_k) for each of the c periods, then the cosines ³ | −1 | 1 | – |
    | (2) | `position_error` | (p_g − p)/ℓ, lower contact to goal ¹ | −10 | 10 | ℓ |
    | last 2 | `planner_action` | the in-env planner's next action ² | −1 | 1 | – |

    In this order.  ¹ only with ``position_goal``; ² only with ``planner``; ³ only with
    ``clock_periods`` (time-varying features, :class:`~rollrl.envs.task.TaskConfig`).  Entries
    are clipped into the bounds (only the length-normalized ones can reach them).

    ## Rewards

    r = w_progress·(θ_prev − θ) + w_position·(δ_prev − δ)/ℓ − w_action·|a|² + w_success·[success]
    − w_singular·[singular], with θ = |e| (rad) and δ = |p_g − p| (m); the weights are the
    ``reward`` argument (:class:`~rollrl.envs.task.RewardWeights`: 10, 10, 0.01, 10, 1 by
    default; the position term only with a position goal).  Each term is in ``info`` as
    ``reward_progress``, ``reward_position``, ``reward_action``, ``reward_success``,
    ``reward_singular``; they sum to the reward.  The sphere never meets the singularity rule.
    With ``reward={"cost_to_go": w}`` (w > 0) a potential-based shaping term
    w·(c_prev − c)/ℓ is added, c the continuation planner's plate travel to the goal
    (:mod:`rollrl.envs.cost_to_go`), in ``info`` as ``reward_cost_to_go`` and ``cost_to_go`` (m).
    With ``reward={"friction": w}`` the step costs w·max(0, ρ − ρ_soft)², ρ the friction ratio
    at its end and ρ_soft the ``soft_friction_ratio`` argument (default 0.6), in ``info`` as
    ``reward_friction``.

    ## Starting state

    Orientation uniform on SO(3) (Haar), lower contact at the origin.  Goal orientation uniform
    on SO(3), or within ``goal_max_angle`` of the start (uniform axis, angle uniform in
    [0, goal_max_angle]); goal position uniform in the disc of radius ``goal_position_radius``
    about the start.  ``reset(options=...)`` overrides: `initial_orientation`,
    `goal_orientation` (quaternions (w, x, y, z)), `initial_position` ((x, y) in m, each
    within ±0.075 m, the bound of every env: ``task.START_POSITION_LIMIT``), `goal_position`
    ((x, y) in m); an unknown key or a bad value raises an error naming it.

    ## Episode end

    Terminated on success, θ < ``success_threshold`` (and δ < ``position_threshold`` with a
    position goal).  Truncated after ``max_steps`` steps (a time limit: bootstrap on it).

    ## Info

    `orientation`, `goal_orientation` (ground truth (w, x, y, z)), `orientation_error` (θ,
    rad), `is_success`, `plate_travel` (cumulative upper-plate path, m), `object_position`
    (centre, m), `contact_position` (lower contact (x, y), m), `friction_ratio` (|d_xy|/d_z,
    the quasi-static tangential/normal force ratio at the plates, to compare with μ), `steps`,
    `singular`, the reward terms, and `goal_position`, `position_error` (m) with a position
    goal, `planner_action` with a planner, `action` (the executed action) with
    ``max_lift_change``.

    ## Arguments

    Flat keyword arguments, or ``config=`` a :class:`PlateBallConfig` (typed, frozen; each default
    below is its field's default; override with ``dataclasses.replace``).

    | argument | default | meaning |
    |---|---|---|
    | `radius` | 0.03 | r, m |
    | `dt` | 0.15 | control period, s |
    | `max_speed` | 0.1 | plate speed of a unit action, m/s |
    | `max_steps` | 80 | time limit, steps |
    | `success_threshold` | 0.1 | rad |
    | `goal_max_angle` | None | rad; None: goals uniform on SO(3) |
    | `spin_fraction` | 0 | fraction of spin episodes: upright start, goal turned about e_z |
    | `spin_max_angle` | 0.6 | rad; the largest turn of a spin episode |
    | `max_friction_ratio` | None | end episodes whose friction ratio rises past it (training) |
    | `soft_friction_ratio` | 0.6 | ratio above which `reward.friction` costs |
    | `max_lift_change` | None | carriage guard: most an action turns ġ down, m/s (`TaskConfig`) |
    | `position_goal` | False | also ask for a lower-contact position |
    | `position_threshold` | 0.005 | m |
    | `goal_position_radius` | 0.03 | m |
    | `length_scale` | None | ℓ, m; None: the radius |
    | `reward` | None | :class:`RewardWeights` or a dict of its fields |
    | `clock_periods` | () | periods P_k of the clock features, steps (each ≥ 2) |
    | `planner` | None | "continuation", "shooting", a ``PlannerConfig`` or a dict of its fields |
    | `residual` | False | execute clip(planner action + action) |
    | `render_mode` | None | None, `"rgb_array"` or `"human"` (`rollrl.envs.render`) |

    ## Version history

    - v0: first version (analytic plate–ball kinematics, world-frame orientation error).
    """

    Config: ClassVar[type[PlateBallConfig]]  # set below the class

    def __init__(self, render_mode: str | None = None, config: PlateBallConfig | None = None,
                 **kwargs):
        super().__init__(self.build_core(1, config, **kwargs), render_mode)

    @classmethod
    def build_core(cls, num_envs: int, config: PlateBallConfig | None = None,
                   **kwargs) -> RollingCore:
        """The batched core of ``num_envs`` plate–ball sub-envs.

        Args:
            num_envs: number of sub-envs B.
            config: the typed configuration; None: built from ``kwargs``.
            **kwargs: flat arguments (the class doc's table) instead of ``config``.
        """
        c = cls.make_config(config, **kwargs)
        r = c.radius
        coef = StarSurface.sphere(r).coefficients.copy()
        ball = RollingObject(f"sphere(r={r:g})", "sphere", Sphere(r), (r, r, r), coef, r, True)
        physics = AnalyticPhysics(num_envs, [ball])
        return RollingCore(
            c.task, physics, objects_named=False, privileged=True, sensing=None,
            shape_degree=None, planner=c.planner, residual=c.residual,
        )


@dataclass(frozen=True)
class PlateBallConfig(EnvConfig):
    """The typed configuration of ``rollrl/PlateBall-v0`` (flat arguments: the env's table).

    ``length_scale`` None in the flat arguments means ℓ = the radius (the default radius is
    ℓ's default, 0.03 m, so the defaults agree).
    """

    FLAT: ClassVar[dict[str, tuple[str, ...]]] = {
        "task": tuple(f.name for f in fields(TaskConfig)),
    }

    radius: float = 0.03
    """r, m."""
    task: TaskConfig = field(default_factory=lambda: TaskConfig(max_steps=80))
    """The task (time limit 80 steps, ℓ = the radius)."""
    planner: PlannerConfig | None = None
    """The in-env planner (None, a method name, a mapping of fields or a PlannerConfig)."""
    residual: bool = False
    """Execute clip(planner action + action)."""

    def __post_init__(self):
        object.__setattr__(self, "radius", positive("radius", self.radius))
        object.__setattr__(self, "planner", PlannerConfig.from_value(self.planner))
        object.__setattr__(self, "residual", bool(self.residual))

    @classmethod
    def from_kwargs(cls, base: PlateBallConfig | None = None, **flat) -> PlateBallConfig:
        """As :meth:`EnvConfig.from_kwargs`; ℓ follows the radius unless given."""
        if flat.get("length_scale") is None and ("radius" in flat or "length_scale" in flat):
            flat["length_scale"] = positive("radius", flat.get("radius", (base or cls()).radius))
        return super().from_kwargs(base, **flat)


PlateBallEnv.Config = PlateBallConfig
