"""The reorientation task: settings, reward weights and the observation layout (physics-free).

Notation (docs/design.md §2; world frame z up, lower plate z = 0):

- R: true object orientation (body to world), R₀ at the episode start, R_g the goal; the
  *goal rotation* ΔR_g = R_g R₀ᵀ is the world-frame rotation the episode asks for.
- R̂: the estimated rotation since the start (R̂ = R R₀ᵀ when it is exact); the world-frame error
  rotation is E = ΔR_g R̂ᵀ (= R_g Rᵀ when exact), e = log(E) its rotation vector and
  θ = |e| ∈ [0, π] the orientation error (rad).  Expressing e in the world (plate) frame, where
  the actions act, is what makes the task learnable (measured: docs/design.md §5.2).
- p: (x, y) of the lower contact, p_g its goal (position goals only), δ = |p_g − p| (m).
- a ∈ [−1, 1]²: the normalized action; the upper plate moves at v = a·max_speed (m/s).
- ℓ: the length scale that normalizes lengths in observations (m).

Reward of a step (weights :class:`RewardWeights`)::

    r = w_progress (θ_prev − θ) + w_position (δ_prev − δ)/ℓ − w_action |a|²
        + w_success·[success] − w_singular·[singular] + w_cost_to_go (c_prev − c)/ℓ
        − w_friction max(0, ρ − ρ_soft)²

c is the continuation planner's cost-to-go: the plate travel it needs from the true error
rotation, for the sphere of the body's mean radius (:mod:`rollrl.envs.cost_to_go`; off by
default).  The progress and cost-to-go terms are potential-based shaping (Φ = −θ, Φ = −c).
ρ = |d_xy|/d_z is the friction ratio at the step's end (``info["friction_ratio"]``; 2 while a
contact is lost) and ρ_soft = ``soft_friction_ratio``: the friction cost (off by default) teaches
paths that keep the contacts well inside the cone, which MuJoCo's plates need (docs/results.md,
*In MuJoCo physics*).

Success: θ < success_threshold (and δ < position_threshold with a position goal), judged on
the true state; it terminates the episode, as does the singularity rule of the physics (and,
with ``max_friction_ratio``, a friction ratio above it).  The time limit truncates.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar

import numpy as np

from rollrl._validation import from_mapping
from rollrl.errors import InvalidInputError

__all__ = [
    "START_POSITION_LIMIT",
    "ConfiguredEnv",
    "EnvConfig",
    "ObservationField",
    "ObservationLayout",
    "RewardWeights",
    "TaskConfig",
    "Weights",
    "check_start_position",
]

START_POSITION_LIMIT = 0.075
"""Bound (m) on |x| and |y| of an episode's initial lower contact, in every physics: half the
half-size of the MuJoCo gripper's plates (``MuJoCoGripperConfig.plate_half_size`` = 0.15 m), so
that the analytic and the MuJoCo envs accept the same starts."""


def check_start_position(name: str, xy: np.ndarray, limit: float = START_POSITION_LIMIT):
    """Raise unless the start (x, y) = ``xy`` [2] (m) lies within ±``limit`` of the centre."""
    if np.any(np.abs(xy) > limit):
        raise InvalidInputError(
            f"{name} = {np.asarray(xy).tolist()} must lie within ±{limit} m of the plates' "
            "centre in x and y (half the MuJoCo plates' half-size)"
        )


class Weights:
    """Base of the envs' reward-weight dataclasses: every field a finite number ≥ 0.

    Subclasses are frozen dataclasses whose fields are the weights; ``from_value`` builds one
    from None (the defaults), an instance, or a mapping of its fields (unknown keys raise).
    """

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v) \
                    or v < 0:
                raise InvalidInputError(f"reward.{f.name} ({type(self).__name__}) must be a "
                                        f"finite number ≥ 0, got {v!r}")

    @classmethod
    def from_value(cls, value):
        """An instance from None (defaults), an instance, or a mapping of its fields."""
        if value is None:
            return cls()
        if isinstance(value, cls):
            return value
        if isinstance(value, Mapping):
            return from_mapping(cls, value, "reward", "weight(s)")
        raise InvalidInputError(f"reward must be a {cls.__name__} or a mapping, got {value!r}")


@dataclass(frozen=True)
class RewardWeights(Weights):
    """Weights of the reward terms (module doc); all ≥ 0."""

    progress: float = 10.0
    """Per radian of orientation-error decrease (w_progress)."""
    position: float = 10.0
    """Per length scale ℓ of contact-position-error decrease (position goals only)."""
    action: float = 0.01
    """Cost per |a|² of the executed normalized action."""
    success: float = 10.0
    """Bonus on the step that reaches the goal."""
    singular: float = 1.0
    """Penalty on the step that hits the singularity rule (the episode ends there)."""
    cost_to_go: float = 0.0
    """Per length scale ℓ of decrease of the planner's cost-to-go c (module doc); 0: off."""
    friction: float = 0.0
    """Cost per step of max(0, ρ − soft_friction_ratio)², ρ the friction ratio (module doc);
    0: off."""


@dataclass(frozen=True)
class TaskConfig:
    """Settings of the reorientation task shared by every rolling env."""

    dt: float = 0.15
    """Control period: each action is held this long (s)."""
    max_speed: float = 0.1
    """Plate speed of a unit action (m/s)."""
    max_steps: int = 80
    """Time limit in steps (truncation)."""
    success_threshold: float = 0.1
    """Success when the orientation error θ is below this (rad)."""
    goal_max_angle: float | None = None
    """None: goal orientation uniform on SO(3); else the goal rotation ΔR_g has a uniform
    random axis and an angle uniform in [0, goal_max_angle] (rad)."""
    spin_fraction: float = 0.0
    """Fraction of *spin episodes* (a training distribution; suites pin 0): the body starts
    standing on its long axis (:func:`~rollrl.envs.objects.long_axis` along ±e_z, turned
    uniformly about e_z) and the goal is that start turned about the plates' normal e_z by ψ,
    |ψ| uniform in [success_threshold, spin_max_angle], either sign.  No plate velocity turns
    the body about the contact axis at first order (docs/design.md §3.10): only loops of the
    plates do, the skill the agents lacked (docs/results.md, issue 13)."""
    spin_max_angle: float = 0.6
    """The largest |ψ| of a spin episode (rad)."""
    max_friction_ratio: float | None = None
    """A training rule (suites pin None): an episode whose friction ratio |d_xy|/d_z (the
    tangential/normal force ratio the contacts must transmit, ``info["friction_ratio"]``)
    rose during a step to above this ends as the singularity rule ends one (terminated,
    ``info["singular"]``, the singular penalty); a start above it may still turn back.  The
    analytic contacts hold at any ratio; in MuJoCo a plate loses the body once the ratio nears
    0.9–1 (docs/results.md, *In MuJoCo physics*).  None: no limit; else > 0."""
    max_lift_change: float | None = None
    """The carriage guard (an actuation setting, not pinned by the suites; None: off): the
    most, in m/s, by which an action may turn the upper plate's vertical speed down from the
    last action's at the current contact axis — the env replaces the action by the closest one
    that obeys it (:func:`~rollrl.dynamics.plates_forces.limit_lift_change`; the located
    contact axis with sensing, the true one without).  The upper plate is a carriage that the
    grasp force alone presses down, at f_g/m = 10 m/s² in MuJoCo: a sudden turn from rising to
    falling opens a gap and a tilted body falls away (docs/results.md, *In MuJoCo physics*).
    ``info["action"]`` is the executed action.  Else > 0."""
    soft_friction_ratio: float = 0.6
    """ρ_soft of the friction cost (``reward.friction``): ratios above it cost, > 0."""
    position_goal: bool = False
    """Also ask for a lower-contact position p_g (observed, rewarded, needed for success)."""
    position_threshold: float = 0.005
    """Position success tolerance δ (m), with a position goal."""
    goal_position_radius: float = 0.03
    """Goal positions are uniform in the disc of this radius about the start (m)."""
    length_scale: float = 0.03
    """ℓ, normalizing lengths in observations and the position reward (m)."""
    reward: RewardWeights = field(default_factory=RewardWeights)
    """The reward weights."""
    clock_periods: tuple[int, ...] = ()
    """Periods P (steps) of clock features (sin, cos)(2π t/P) in the observation; () none.
    Time-varying features: a driftless system like the plates is not asymptotically stabilized
    by a smooth time-invariant feedback (Brockett's condition); a clock lets a smooth policy
    be a time-varying one."""

    def __post_init__(self):
        for name in ("dt", "max_speed", "success_threshold", "position_threshold",
                     "goal_position_radius", "length_scale"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and not isinstance(v, bool) and np.isfinite(v)
                    and v > 0):
                raise InvalidInputError(f"{name} must be a positive finite number, got {v!r}")
        if isinstance(self.max_steps, bool) or not isinstance(self.max_steps, int | np.integer) \
                or self.max_steps < 1:
            raise InvalidInputError(f"max_steps must be an integer ≥ 1, got {self.max_steps!r}")
        if self.success_threshold >= np.pi:
            raise InvalidInputError(
                f"success_threshold must be < π rad, got {self.success_threshold}"
            )
        f = self.spin_fraction
        if isinstance(f, bool) or not isinstance(f, int | float) or not 0 <= f <= 1:
            raise InvalidInputError(f"spin_fraction must be a number in [0, 1], got {f!r}")
        a = self.spin_max_angle
        if isinstance(a, bool) or not isinstance(a, int | float) \
                or not self.success_threshold < a <= np.pi:
            raise InvalidInputError(
                f"spin_max_angle must be a number in (success_threshold = "
                f"{self.success_threshold}, π] rad, got {a!r}")
        lim = self.max_friction_ratio
        if lim is not None and (isinstance(lim, bool) or not isinstance(lim, int | float)
                                or not np.isfinite(lim) or lim <= 0):
            raise InvalidInputError(f"max_friction_ratio must be None or a finite number > 0, "
                                    f"got {lim!r}")
        lift = self.max_lift_change
        if lift is not None and (isinstance(lift, bool) or not isinstance(lift, int | float)
                                 or not np.isfinite(lift) or lift <= 0):
            raise InvalidInputError(f"max_lift_change must be None or a finite number > 0 "
                                    f"(m/s), got {lift!r}")
        soft = self.soft_friction_ratio
        if isinstance(soft, bool) or not isinstance(soft, int | float) or not np.isfinite(soft) \
                or soft <= 0:
            raise InvalidInputError(f"soft_friction_ratio must be a finite number > 0, "
                                    f"got {soft!r}")
        if self.goal_max_angle is not None and not 0 < self.goal_max_angle <= np.pi:
            raise InvalidInputError(
                f"goal_max_angle must be None or in (0, π] rad, got {self.goal_max_angle!r}"
            )
        periods = self.clock_periods
        if isinstance(periods, int | np.integer):
            periods = (periods,)
        try:
            ok = not isinstance(periods, str) and all(
                not isinstance(p, bool) and int(p) == p and p >= 2 for p in periods)
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise InvalidInputError(f"clock_periods must be a list of integers ≥ 2 (steps), got "
                                    f"{self.clock_periods!r}")
        object.__setattr__(self, "clock_periods", tuple(int(p) for p in periods))
        if not isinstance(self.reward, RewardWeights):
            object.__setattr__(self, "reward", RewardWeights.from_value(self.reward))
        object.__setattr__(self, "position_goal", bool(self.position_goal))


class EnvConfig:
    """Base of the envs' typed configurations (frozen dataclasses): the flat-argument view.

    An env's configuration is a frozen dataclass whose fields are either *components* (config
    dataclasses such as :class:`TaskConfig`, named in ``FLAT``) or plain options.  Its defaults
    are the env's defaults, written once, in the dataclass.  The flat keyword arguments of
    ``gymnasium.make``, ``make_vec_env`` and a YAML ``env.kwargs`` map onto it: a flat argument
    is a field of a component (``FLAT[component]`` lists them; ``RENAME`` gives the few whose
    flat name differs from the field's) or a plain option of the same name.

    Example:
        >>> from rollrl.envs.plate_roll import PlateRollConfig
        >>> PlateRollConfig.from_kwargs(dt=0.1, shape_degree=2).task.dt
        0.1
    """

    FLAT: ClassVar[dict[str, tuple[str, ...]]] = {}
    """Component field → the flat argument names of its fields."""
    RENAME: ClassVar[dict[str, str]] = {}
    """Flat argument name → the component field's name, where they differ."""

    @classmethod
    def _components(cls) -> dict[str, str]:
        """Flat argument → the component holding it (plain options are absent)."""
        return {name: comp for comp, names in cls.FLAT.items() for name in names}

    @classmethod
    def argument_names(cls) -> tuple[str, ...]:
        """Every flat argument, in the order of the fields."""
        inside = cls._components()
        out: list[str] = []
        for f in fields(cls):  # type: ignore[arg-type]
            if f.name in cls.FLAT:
                out.extend(cls.FLAT[f.name])
            elif f.name not in inside:
                out.append(f.name)
        return tuple(out)

    @classmethod
    def from_kwargs(cls, base: EnvConfig | None = None, **flat: Any):
        """The config of the flat arguments ``flat``, over ``base`` (default: the defaults).

        Raises:
            InvalidInputError: an unknown argument (named, with the valid ones), or a bad value
                (named by the component's own check).
        """
        names = cls.argument_names()
        unknown = [k for k in flat if k not in names]
        if unknown:
            raise InvalidInputError(f"unknown argument {unknown[0]!r} of {cls.__name__} (its "
                                    f"arguments: {', '.join(names)})")
        config = cls() if base is None else base
        inside = cls._components()
        changes: dict[str, Any] = {k: v for k, v in flat.items() if k not in inside}
        for comp in cls.FLAT:
            given = {cls.RENAME.get(k, k): v for k, v in flat.items() if inside.get(k) == comp}
            if given:
                changes[comp] = dataclasses.replace(getattr(config, comp), **given)
        return dataclasses.replace(config, **changes) if changes else config

    def to_kwargs(self) -> dict[str, Any]:
        """The flat arguments of this config (``from_kwargs(**c.to_kwargs()) == c``)."""
        inside = self._components()
        out: dict[str, Any] = {}
        for name in self.argument_names():
            comp = inside.get(name)
            holder = self if comp is None else getattr(self, comp)
            out[name] = getattr(holder, self.RENAME.get(name, name) if comp else name)
        return out


class ConfiguredEnv:
    """Mixin of an env whose arguments are a typed configuration ``Config`` (an EnvConfig).

    The env takes ``config=`` one, or its flat keyword arguments.
    """

    Config: ClassVar[type[EnvConfig]]
    """The env's typed configuration (subclasses set it)."""

    @classmethod
    def make_config(cls, config: EnvConfig | None = None, **kwargs) -> EnvConfig:
        """``config`` (an instance of ``cls.Config``), or the config of the flat ``kwargs``.

        Raises:
            InvalidInputError: both given, a config of another env, an unknown flat argument or
                a bad value (each named).
        """
        if config is None:
            return cls.Config.from_kwargs(**kwargs)
        if kwargs:
            raise InvalidInputError(f"{cls.__name__}: pass either config or flat arguments, "
                                    f"got config and {sorted(kwargs)}")
        if not isinstance(config, cls.Config):
            raise InvalidInputError(f"{cls.__name__}: config must be a {cls.Config.__name__}, "
                                    f"got {type(config).__name__}")
        return config

    @classmethod
    def argument_names(cls) -> tuple[str, ...]:
        """The flat arguments of ``cls`` besides ``render_mode`` (the class doc's table)."""
        return cls.Config.argument_names()


@dataclass(frozen=True)
class ObservationField:
    """One named block of the flat observation vector.

    Attributes:
        name: field name (documented in the env's observation table).
        size: number of entries.
        low: lower bound of every entry.
        high: upper bound of every entry (values are clipped into [low, high]).
    """

    name: str
    size: int
    low: float
    high: float


class ObservationLayout:
    """The ordered fields of an env's observation, their slices and the Box bounds.

    Args:
        fields: the fields in order.
    """

    def __init__(self, fields_: list[ObservationField]):
        self.fields = tuple(fields_)
        self.slices: dict[str, slice] = {}
        start = 0
        for f in self.fields:
            self.slices[f.name] = slice(start, start + f.size)
            start += f.size
        self.size = start
        self.low = np.concatenate([np.full(f.size, f.low) for f in self.fields]).astype(np.float32)
        self.high = np.concatenate([np.full(f.size, f.high) for f in self.fields]).astype(
            np.float32
        )

    @property
    def names(self) -> tuple[str, ...]:
        """Field names in order."""
        return tuple(f.name for f in self.fields)

    def __contains__(self, name: str) -> bool:
        return name in self.slices
