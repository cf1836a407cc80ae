"""``rollrl/PlateRoll-v0``: reorient an unknown convex object rolled between two plates.

Notation: as :mod:`rollrl.envs.task`, :mod:`rollrl.envs.physics` and :mod:`rollrl.envs.core`
(docs/design.md §3.2, §3.6, §3.7): the true surface drives the plates model; the gripper sees its
plate positions and the F/T sensor on the upper plate, from which it locates the contacts c₁,
c₂, integrates the pose R̂ and reconstructs ρ as spherical harmonics.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from rollrl._validation import integer
from rollrl.envs.base import RollingEnv
from rollrl.envs.core import RollingCore
from rollrl.envs.objects import is_hard
from rollrl.envs.objects import object_set as _object_set
from rollrl.envs.physics import AnalyticPhysics, MuJoCoPhysics
from rollrl.envs.planner import PlannerConfig
from rollrl.envs.sensing_estimate import SensingConfig
from rollrl.envs.task import EnvConfig, TaskConfig
from rollrl.errors import InvalidInputError
from rollrl.sensing.ft_sensor import noise_model

__all__ = ["ObjectSetConfig", "ObservationConfig", "PhysicsConfig", "PlateRollConfig",
           "PlateRollEnv", "PlateRollMuJoCoEnv"]

PHYSICS = ("analytic", "mujoco")
"""Physics backends of PlateRoll (:mod:`rollrl.envs.physics`)."""


class PlateRollEnv(RollingEnv):
    """Roll an unknown convex object between two plates to a goal orientation.

    ## Description

    Each episode draws a convex body from an object set (ellipsoids, superellipsoids, smooth
    random star-shaped bodies; fixed ``train`` and held-out ``test`` splits,
    :mod:`rollrl.envs.objects`).  Its true shape drives the kinematics of docs/design.md §3.2 (roll
    without slip or spin; ġ, ω and ȯ depend on the contact geometry, so the same plate motion
    turns different bodies differently).  The gripper does not know the shape: by default it
    observes what sensing gives (docs/design.md §3.6–3.7): contacts located by F/T sensing, the pose
    integrated from them and from the plate motion, and a streaming spherical-harmonic
    reconstruction of the body from the contact samples.  ``privileged=True`` replaces these by
    the ground truth (for ablations).

    ## Action space

    `Box(-1, 1, (2,), float32)`; the upper plate moves at v = a·max_speed for dt seconds.

    | index | action | min | max | unit |
    |---|---|---|---|---|
    | 0 | a_x: upper-plate velocity v_x / max_speed | −1 | 1 | – (× max_speed m/s) |
    | 1 | a_y: upper-plate velocity v_y / max_speed | −1 | 1 | – (× max_speed m/s) |

    Rule for bad actions: entries outside [−1, 1] are clipped; a wrong shape or a NaN/inf entry
    raises :class:`~rollrl.errors.InvalidInputError` naming ``action``.

    ## Observation space

    `Box(low, high, (12 + p [+ 2c] [+ 2] [+ 2] [+ 20] [+ 2] [+ 33],), float32)` with
    p = (n + 1)², n = ``shape_observed_degree`` (default: ``shape_degree``).
    R̂ is the estimated rotation since the episode start (integrated from the located contacts and
    the plate motion; with ``privileged`` the true R R₀ᵀ), ΔR_g = R_g R₀ᵀ the goal rotation the
    episode asks for (a task input: no absolute body frame exists for an unknown object), and
    E = ΔR_g R̂ᵀ the world-frame rotation still to go.

    | size | field | meaning | min | max | unit |
    |---|---|---|---|---|---|
    | 3 | `orientation_error` | e = log(E), world frame | −π | π | rad |
    | 4 | `orientation_error_quat` | E as (w, x, y, z), w ≥ 0 | −1 | 1 | – |
    | 1 | `time_left` | 1 − t/max_steps | 0 | 1 | – |
    | (2c) | `clock` | as `PlateBall-v0`, with ``clock_periods`` | −1 | 1 | – |
    | (2) | `position_error` | (p_g − p)/ℓ, p the located lower contact ¹ | −10 | 10 | ℓ |
    | 3 | `contact_axis` | (c₁ − c₂)/ℓ located from the F/T reading ³ | −10 | 10 | ℓ |
    | p | `shape` | f/(ℓ√(4π)), the reconstruction of ρ ³ ⁴ | −10 | 10 | – |
    | 1 | `coverage` | fraction of the sphere of directions sampled ³ | 0 | 1 | – |
    | (2) | `pose_residual` | pose correction's normalized residual, σ_θ ⁶ | 0 | 10 | –, rad |
    | (14) | `shape_world` | ρ̂(R̂ᵀd_k)/ℓ: radius along 14 world directions ⁷ | 0 | 10 | ℓ |
    | (6) | `contact_curvature` | ℓ·(S_xx, S_xy, S_yy), upper then lower contact ⁷ | −10 | 10 | – |
    | (2) | `planner_action` | the in-env planner's next action ² | −1 | 1 | – |
    | (33) | `critic_state` | the truth, for an asymmetric critic only ⁸ | −10 | 10 | mixed |

    In this order.  ¹ only with ``position_goal``; ² only with ``planner``; ⁶ only with
    ``observe_pose_residual`` (sensing only); ⁷ only with ``world_shape``; ⁸ only with
    ``critic_state``; ³ with
    ``privileged``: the true contacts, the true body-frame coefficients, and 1; ⁴ in the
    estimate's frame: world axes at the episode start, origin at the midpoint of the first
    located contacts.  Entries are clipped into the bounds.

    The reconstruction is refitted every ``shape_every`` steps (λ = ``shape_lambda``); until a
    fit exists (fewer samples than coefficients) ``shape`` is the sphere of the mean sample
    radius.  A reading without a located contact keeps the last located contacts.

    ⁷ The reconstruction (the true body's degree-N projection with ``privileged``) placed in the
    world by the pose estimate (the true pose): its radius ρ̂ at the body directions R̂ᵀd_k of
    the fixed world directions :data:`~rollrl.envs.core.WORLD_DIRECTIONS` (±x, ±y, ±z, then the
    8 cube diagonals), and its shape operator S (:func:`rollrl.geometry.radial.shape_operator`)
    at the body directions of both located contacts, rotated to the world: the plates' plane
    is the world xy, so these are the contact curvature forms that Montana's equations turn
    into contact motion (docs/design.md §3.2).  ``shape`` holds the same body in the estimate's
    frame, where the policy cannot place it.  With ``world_shape_truth`` both fields are the
    true body's at its full degree in its true pose at the true contacts while the rest stays
    sensing: what a perfect reconstruction and pose estimate would give (a diagnosis).

    ⁸ The true e (3) and its quaternion (4), the true contact axis /ℓ (3), the rotation vector
    of the pose estimate's error (3; zeros with ``privileged``) and the true body's
    ``shape_world`` and ``contact_curvature`` at its full degree (20).  For asymmetric
    actor–critic training only (``policy.asymmetric`` in a training config): the actor drops
    these trailing columns, so the deployed policy sees sensing alone.

    ## Rewards

    As `PlateBall-v0`: r = w_progress·(θ_prev − θ) + w_position·(δ_prev − δ)/ℓ − w_action·|a|²
    + w_success·[success] − w_singular·[singular], on the *true* errors θ and δ; the terms are
    in ``info`` (``reward_progress``, ``reward_position``, ``reward_action``,
    ``reward_success``, ``reward_singular``) and sum to the reward; the optional cost-to-go
    shaping term as `PlateBall-v0`, with the sphere of the body's mean radius.

    ## Starting state

    Object uniform over the chosen set and split, orientation uniform on SO(3), lower contact at
    the origin; goal orientation uniform on SO(3) or within ``goal_max_angle`` of the start.
    ``reset(options=...)`` overrides: `initial_orientation`, `goal_orientation` (quaternions
    (w, x, y, z) of the true body), `initial_position` ((x, y), m, each within ±0.075 m as in
    MuJoCo), `goal_position` ((x, y), m), `object`
    (index into the set, or its name, e.g. ``"star/test/3"``); an unknown key or a bad value
    raises an error naming it.

    ## Episode end

    Terminated on success (true θ < ``success_threshold``, and δ < ``position_threshold`` with a
    position goal) or by the singularity rule: a contact axis within ``singular_ratio`` of the
    plate plane (d_z < singular_ratio·|d|, where ġ and ω blow up), a support solve that fails,
    or a non-finite state ends the episode with ``info["singular"] = True`` and the state held
    (never NaN); so does, with ``max_friction_ratio``, a friction ratio that rose above it.
    Truncated after ``max_steps`` steps.

    ## Info

    As `PlateBall-v0` (`orientation`, `goal_orientation`, `orientation_error`, `is_success`,
    `plate_travel`, `object_position`, `contact_position`, `friction_ratio`, `steps`,
    `singular`, reward terms),
    plus `object` (index in the set); with sensing `estimated_orientation_error` (rad) and
    `coverage`; `action` with ``max_lift_change``.

    ## Arguments

    Flat keyword arguments, or ``config=`` a :class:`PlateRollConfig` (typed, frozen; each default
    below is its field's default; override with ``dataclasses.replace``).

    | argument | default | meaning |
    |---|---|---|
    | `object_set` | "mixed" | "ellipsoids", "superellipsoids", "star", "mixed" or "sphere" |
    | `split` | None | "train" (None) or "test" (held out); with `objects`, a `split` tag ¹ |
    | `objects_per_family` | None | bodies per family (None: 32 train, 8 test; more extend them) |
    | `objects` | None | an object file (YAML; `rollrl.envs.object_files`) instead of a set ¹ |
    | `hard_weight` | 1.0 | how much more often a hard body (aspect ≥ 2.5, size extremes) is drawn |
    | `privileged` | False | observe the ground truth instead of sensing |
    | `dt`, `max_speed`, `success_threshold` | | as `PlateBall-v0` |
    | `goal_max_angle`, `position_goal`, `position_threshold` | | as `PlateBall-v0` |
    | `spin_fraction`, `spin_max_angle` | 0, 0.6 | as `PlateBall-v0` (training only; suites pin 0) |
    | `max_friction_ratio` | None | as `PlateBall-v0` (training only; suites pin None) |
    | `soft_friction_ratio` | 0.6 | as `PlateBall-v0` (the friction cost's threshold) |
    | `max_lift_change` | None | as `PlateBall-v0`: the carriage guard (m/s; not pinned by suites) |
    | `goal_position_radius`, `reward`, `clock_periods` | | as `PlateBall-v0` |
    | `planner`, `residual` | | as `PlateBall-v0` |
    | `max_steps` | 100 | time limit, steps |
    | `length_scale` | 0.03 | ℓ, m |
    | `shape_degree` | 4 | degree N of the reconstruction and the observed shape (0: size only) |
    | `shape_observed_degree` | None | observe only its leading (n + 1)² coefficients (None: N) |
    | `shape_lambda` | 1e-7 | λ of the streaming fit |
    | `shape_every` | 10 | steps between refits |
    | `sensor_noise` | "nano17" | F/T noise: "nano17", "noise-free" (or None), SensorNoise, dict ⁵ |
    | `sensor_rate` | 66.7 | F/T readings per second (Hz, 200/3); k = round(dt·rate) per step ⁵ |
    | `pose_correction` | False | correct R̂, ô with the reconstruction (iterated EKF) ⁶ |
    | `observe_pose_residual` | False | add the observation field `pose_residual` ⁶ |
    | `planner_shape` | "harmonics" | the body planners plan on: "harmonics" or "ellipsoid" |
    | `ellipsoid_prior` | 0.1 | the ellipsoid fit's pull towards a sphere |
    | `grasp_force` | 5.0 | N |
    | `substeps` | 1 | CF4 steps per control period (the fewest, with `step_tolerance`) |
    | `step_tolerance` | 1e-5 | truth's orientation error allowed per step (rad; None: fixed |
    | | | `substeps`); step sizes chosen per env (:mod:`rollrl.envs.physics`) |
    | `singular_ratio` | 0.05 | the singularity rule's d_z/|d| threshold |
    | `physics` | "analytic" | "analytic" or "mujoco" (= `PlateRollMuJoCo-v0`) |
    | `mujoco_timestep` | 0.001 | MuJoCo's step (s), mujoco only: ≤ solref/2 (2 ms), dividing dt |
    | `world_shape` | False | the shape in the world frame (`shape_world`, `contact_curvature`) ⁷ |
    | `critic_state` | False | append the true state for an asymmetric critic (`critic_state`) ⁸ |
    | `world_shape_truth` | False | diagnosis: the world-frame fields of the true body and pose ⁷ |
    | `render_mode` | None | None, `"rgb_array"` or `"human"` (`rollrl.envs.render`) |

    ¹ With an object file, `split` None takes every body of the file, a name only the bodies
    tagged with it.

    ⁵ The default noise is the ATI Nano17 (SI-12-0.12) datasheet's resolution as white noise
    (:data:`~rollrl.sensing.NANO17`, cited in :mod:`rollrl.sensing.ft_sensor`); "noise-free" is
    the ablation.  Each control step runs k sensor periods of dt/k: the physics advances one
    period, the sensor is read and the pose integrated over it (:class:`SensingConfig`); the
    reconstruction takes the step's last reading.  The noise of sub-env b is drawn from its own
    counter-based stream, so seeds give identical rollouts.

    ⁶ Once a sub-env's coverage reaches 0.5 and its fit exists, the step's last located contacts
    correct (R̂, ô): they must lie on the reconstructed surface where its normal is ±e_z
    (:mod:`rollrl.sensing.correction`).  `pose_residual` (2, after `coverage`, bounds [0, 10]):
    the update's normalized residual and the prior's σ_θ (rad), zeros before the first update.

    ## Version history

    - v0: first version (analytic plates kinematics with the true shape; F/T sensing, pose
      integration and streaming SH reconstruction for the observations).  Since issue 19 the
      sensor is read at ``sensor_rate`` (66.7 Hz: 10 readings per step) and has the Nano17 noise
      by default (before: one reading per step, noise-free; ``sensor_rate=1/dt,
      sensor_noise="noise-free"`` restores that).  Issue 19 also made the
      analytic truth step-controlled by default (``step_tolerance=1e-5``; ``None`` gives the
      earlier one-CF4-step dynamics, up to 0.1 rad off the kinematics on aspect-4 bodies).
    """

    Config: ClassVar[type[PlateRollConfig]]  # set below PlateRollConfig

    def __init__(self, render_mode: str | None = None, config: PlateRollConfig | None = None,
                 **kwargs):
        super().__init__(self.build_core(1, config, **kwargs), render_mode)

    @classmethod
    def build_core(cls, num_envs: int, config: PlateRollConfig | None = None,
                   **kwargs) -> RollingCore:
        """The batched core of ``num_envs`` PlateRoll sub-envs.

        Args:
            num_envs: number of sub-envs B.
            config: the typed configuration; None: built from ``kwargs``.
            **kwargs: flat arguments (the class doc's table) instead of ``config``.
        """
        c = cls.make_config(config, **kwargs)
        objects = c.objects.bodies()
        weights = c.objects.weights(objects)
        p = c.physics
        if p.backend == "mujoco":
            backend = MuJoCoPhysics(num_envs, objects, grasp_force=p.grasp_force,
                                    timestep=p.mujoco_timestep, singular_ratio=p.singular_ratio)
        else:
            backend = AnalyticPhysics(num_envs, objects, grasp_force=p.grasp_force,
                                      substeps=p.substeps, singular_ratio=p.singular_ratio,
                                      step_tolerance=p.step_tolerance)
        o = c.observation
        return RollingCore(
            c.task, backend, objects_named=True, privileged=o.privileged, sensing=c.sensing,
            shape_degree=c.sensing.shape_degree, sensor_noise=noise_model(c.sensor_noise),
            planner=c.planner, residual=c.residual, world_shape=o.world_shape,
            critic_state=o.critic_state, world_shape_truth=o.world_shape_truth,
            object_weights=weights,
            shape_observed_degree=o.shape_observed_degree,
        )


@dataclass(frozen=True)
class ObjectSetConfig:
    """Which bodies a PlateRoll env draws (:mod:`rollrl.envs.objects`, object files)."""

    object_set: str = "mixed"
    """"ellipsoids", "superellipsoids", "star", "mixed", "sphere", ... (an object set's name)."""
    split: str | None = None
    """"train" (None) or "test"; with ``objects``, the file's bodies tagged with it (None: all)."""
    objects_per_family: int | None = None
    """Bodies per family (None: 32 train, 8 test; more extend them)."""
    objects: str | Path | None = None
    """An object file (YAML, :mod:`rollrl.envs.object_files`) instead of a set."""
    hard_weight: float = 1.0
    """How much more often a hard body (:func:`~rollrl.envs.objects.is_hard`) starts an episode
    than any other (1: every body equally often)."""

    def __post_init__(self):
        n = self.objects_per_family
        if n is not None and (isinstance(n, bool) or not isinstance(n, int)
                              or not 1 <= n <= 10000):
            raise InvalidInputError(f"objects_per_family must be None or an integer in "
                                    f"[1, 10000], got {n!r}")
        if self.objects is not None and not isinstance(self.objects, str | Path):
            raise InvalidInputError(f"objects must be the path of an object file, got "
                                    f"{self.objects!r}")
        w = self.hard_weight
        if isinstance(w, bool) or not isinstance(w, int | float) or not 0 < w < np.inf:
            raise InvalidInputError(f"hard_weight must be a finite number > 0, got {w!r}")

    def weights(self, bodies) -> np.ndarray | None:
        """Each body's chance to start an episode ([n], sums to 1), or None for all alike."""
        if self.hard_weight == 1:
            return None
        w = np.array([self.hard_weight if is_hard(b) else 1.0 for b in bodies])
        return w / w.sum()

    def bodies(self) -> tuple:
        """The bodies (:class:`~rollrl.envs.objects.RollingObject`), loaded or generated now."""
        if self.objects is None:
            return _object_set(self.object_set, self.split or "train",
                               self.objects_per_family).objects
        from rollrl.envs.object_files import load_bodies

        bodies = load_bodies(self.objects)
        if self.split is not None:
            bodies = [b for b in bodies if b.split == self.split]
        if not bodies:
            raise InvalidInputError(f"objects: no body of {str(self.objects)!r} has split "
                                    f"{self.split!r}")
        return tuple(b.object for b in bodies)


@dataclass(frozen=True)
class PhysicsConfig:
    """The gripper physics of a PlateRoll env (:mod:`rollrl.envs.physics`)."""

    backend: str = "analytic"
    """"analytic" (the plates model) or "mujoco" (= ``PlateRollMuJoCo-v0``); flat: ``physics``."""
    grasp_force: float = 5.0
    """Grasp force, N."""
    substeps: int = 1
    """CF4 steps per control period (the fewest, with ``step_tolerance``); analytic only."""
    step_tolerance: float | None = 1e-5
    """Truth's orientation error allowed per step (rad; None: fixed ``substeps``); analytic
    only."""
    singular_ratio: float = 0.05
    """The singularity rule's d_z/|d| threshold."""
    mujoco_timestep: float = 1e-3
    """MuJoCo's step (s), mujoco only: ≤ solref/2 (2 ms), dividing dt."""

    def __post_init__(self):
        if self.backend not in PHYSICS:
            raise InvalidInputError(f"physics must be one of {PHYSICS}, got {self.backend!r}")
        object.__setattr__(self, "substeps", integer("substeps", self.substeps, 1))


@dataclass(frozen=True)
class ObservationConfig:
    """What a PlateRoll env observes besides the task fields (the class doc's table)."""

    privileged: bool = False
    """Observe the ground truth instead of sensing."""
    world_shape: bool = False
    """Add the shape in the world frame (``shape_world``, ``contact_curvature``)."""
    critic_state: bool = False
    """Append the true state for an asymmetric critic (``critic_state``)."""
    world_shape_truth: bool = False
    """With ``world_shape``: those fields from the true body (full degree) in its true pose at
    the true contacts, the rest sensing — a diagnosis of what a perfect reconstruction and
    pose estimate would give the policy, not a deployable observation."""
    shape_observed_degree: int | None = None
    """Degree of the observed ``shape`` coefficients: the leading ones of the reconstruction
    (None: all, the reconstruction's ``shape_degree``; 0: the size only).  Lets the fit (and
    ``shape_world``) use degree N while the policy sees fewer coefficients."""

    def __post_init__(self):
        for name in ("privileged", "world_shape", "critic_state", "world_shape_truth"):
            object.__setattr__(self, name, bool(getattr(self, name)))
        if self.world_shape_truth and not self.world_shape:
            raise InvalidInputError("world_shape_truth=True replaces the world-frame fields "
                                    "by the truth: it needs world_shape=True, got "
                                    "world_shape=False")
        if self.shape_observed_degree is not None:
            object.__setattr__(self, "shape_observed_degree",
                               integer("shape_observed_degree", self.shape_observed_degree, 0))


_SENSING_ARGUMENTS = ("shape_degree", "shape_lambda", "shape_every", "sensor_rate",
                      "pose_correction", "observe_pose_residual", "planner_shape",
                      "ellipsoid_prior")


@dataclass(frozen=True)
class PlateRollConfig(EnvConfig):
    """The typed configuration of ``rollrl/PlateRoll-v0`` (flat arguments: the env's table).

    Example:
        >>> import dataclasses
        >>> c = PlateRollConfig.from_kwargs(split="test", dt=0.1)
        >>> c = dataclasses.replace(c, task=dataclasses.replace(c.task, max_steps=50))
        >>> c.task.dt, c.task.max_steps, c.objects.split, c.to_kwargs()["max_steps"]
        (0.1, 50, 'test', 50)
    """

    FLAT: ClassVar[dict[str, tuple[str, ...]]] = {
        "objects": tuple(f.name for f in fields(ObjectSetConfig)),
        "observation": tuple(f.name for f in fields(ObservationConfig)),
        "task": tuple(f.name for f in fields(TaskConfig)),
        "sensing": _SENSING_ARGUMENTS,
        "physics": ("grasp_force", "substeps", "step_tolerance", "singular_ratio", "physics",
                    "mujoco_timestep"),
    }
    RENAME: ClassVar[dict[str, str]] = {"physics": "backend"}

    objects: ObjectSetConfig = field(default_factory=ObjectSetConfig)
    """The bodies."""
    observation: ObservationConfig = field(default_factory=ObservationConfig)
    """Privileged or sensing observations, the optional world-frame and critic fields."""
    task: TaskConfig = field(default_factory=lambda: TaskConfig(max_steps=100))
    """The task (time limit 100 steps)."""
    sensing: SensingConfig = field(default_factory=SensingConfig)
    """Sensing, pose integration and the streaming reconstruction."""
    sensor_noise: Any = "nano17"
    """F/T noise: "nano17", "noise-free" (or None), a SensorNoise or a dict of its fields."""
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    """The gripper physics."""
    planner: PlannerConfig | None = None
    """The in-env planner (None, a method name, a mapping of fields or a PlannerConfig)."""
    residual: bool = False
    """Execute clip(planner action + action)."""

    def __post_init__(self):
        noise_model(self.sensor_noise)  # a bad noise fails here, naming it
        d = self.observation.shape_observed_degree
        if d is not None and d > self.sensing.shape_degree:
            raise InvalidInputError(f"shape_observed_degree must be at most shape_degree "
                                    f"({self.sensing.shape_degree}), got {d}")
        object.__setattr__(self, "planner", PlannerConfig.from_value(self.planner))
        object.__setattr__(self, "residual", bool(self.residual))
        if self.physics.backend == "mujoco":  # checked here, not when a model is first built
            from rollrl.envs.mujoco_gripper import check_timestep, steps_per_period

            steps_per_period(self.task.dt,
                             check_timestep("mujoco_timestep", self.physics.mujoco_timestep))


PlateRollEnv.Config = PlateRollConfig


class PlateRollMuJoCoEnv(PlateRollEnv):
    """`PlateRoll-v0` in MuJoCo physics (``rollrl/PlateRollMuJoCo-v0``).

    ## Description

    The same task, spaces, reward, reset options and ``info`` as :class:`PlateRollEnv` (one
    task definition over another :class:`~rollrl.envs.physics.GripperPhysics`), so a policy
    trained on the analytic env is evaluated here unchanged.  The physics is
    :class:`~rollrl.envs.physics.MuJoCoPhysics`: the fixed lower plate, the upper plate on a
    carriage driven in x, y and pressing with the grasp force in z, the object as its true
    shape (native geom or convex mesh), soft contacts tuned to roll without slip or spin
    (:mod:`rollrl.envs.mujoco_gripper`), and its simulated F/T sensor feeding the same sensing
    pipeline.  Slip and spin, which the analytic model excludes, are what MuJoCo makes of them.

    ## Arguments

    As `PlateRoll-v0` (``physics`` is fixed to "mujoco"; ``substeps`` and ``step_tolerance``
    are unused).  MuJoCo
    simulates one gripper per model: there is no batched vector form (use SB3's
    ``DummyVecEnv`` or ``SubprocVecEnv`` over single envs).

    ## Version history

    - v0: first version.
    """

    @classmethod
    def make_config(cls, config: PlateRollConfig | None = None, **kwargs) -> PlateRollConfig:
        """As :meth:`PlateRollEnv.make_config`, on MuJoCo physics.

        ``physics`` must be absent or "mujoco" (a config: ``physics.backend == "mujoco"``).
        """
        if config is None:
            if kwargs.get("physics", "mujoco") != "mujoco":
                raise InvalidInputError("PlateRollMuJoCo-v0 runs on MuJoCo: drop the physics "
                                        "argument")
            return super().make_config(None, **{**kwargs, "physics": "mujoco"})
        config = super().make_config(config)
        if config.physics.backend != "mujoco":
            raise InvalidInputError("PlateRollMuJoCo-v0 runs on MuJoCo: its config needs "
                                    "physics.backend = 'mujoco'")
        return config
