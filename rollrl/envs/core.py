"""The batched rolling env: one task definition over a physics backend, B sub-envs as arrays.

Notation: as :mod:`rollrl.envs.task` (R, R₀, R_g, ΔR_g = R_g R₀ᵀ, R̂, E = ΔR_g R̂ᵀ, e, θ, p, δ,
a, v, ℓ) and :mod:`rollrl.envs.physics` (c_top, c_bot, d, p_top, wrench (F, M)).  B is the
number of sub-envs; every array here is batched over B on its first axis.

:class:`RollingCore` holds everything an episode needs (reset distribution, observation,
reward, termination, the planner's view and the in-env planner) and steps all B sub-envs with array
operations; the single gymnasium envs are ``RollingCore(num_envs=1)`` and the vector envs
``RollingCore(num_envs=n)`` with auto-reset, so the three cannot drift apart.

Randomness: sub-env b draws its episode k from the counter-based stream (key_b, k)
(:mod:`rollrl.envs._streams`), so sub-env b of a vector env seeded s reproduces a single env
reset with seed s + b, and a batched reset of any subset needs no loop.

Sensing (PlateRoll without ``privileged``): the estimate of pose, contacts and shape from the
F/T readings is a :class:`~rollrl.envs.sensing_estimate.SensingEstimate` (its module doc);
the core steps it with the physics, observes it, and plans on it.  Nothing of the true state
reaches the observation then; the reward, success and ``info`` use the truth.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from rollrl.dynamics.plates_forces import contact_axis_ratio, limit_lift_change
from rollrl.envs import _streams
from rollrl.envs.cost_to_go import sphere_cost_to_go
from rollrl.envs.objects import RollingObject
from rollrl.envs.physics import GripperPhysics
from rollrl.envs.planner import InEnvPlanner, PlannerConfig
from rollrl.envs.sensing_estimate import SensingConfig, SensingEstimate
from rollrl.envs.task import (
    ObservationField,
    ObservationLayout,
    TaskConfig,
    check_start_position,
)
from rollrl.errors import InvalidInputError
from rollrl.geometry.harmonics import degree_from_count
from rollrl.geometry.radial import harmonic_radius, shape_operator
from rollrl.geometry.so3 import exp_so3, matrix_to_quat, quat_to_matrix, quat_to_rotvec
from rollrl.planning import OrientationContactGoal, OrientationGoal

__all__ = ["RESET_OPTIONS", "RollingCore"]

RESET_OPTIONS = ("initial_orientation", "goal_orientation", "initial_position", "goal_position",
                 "object")
"""Keys ``reset(options=...)`` accepts (``goal_position`` needs a position goal, ``object`` an
object set)."""

_CLIP = 10.0
"""Bound of the length-normalized observation fields (values are clipped into ±_CLIP)."""

WORLD_DIRECTIONS = np.concatenate([
    np.vstack([np.eye(3), -np.eye(3)]),
    np.array([(x, y, z) for x in (1, -1) for y in (1, -1) for z in (1, -1)]) / np.sqrt(3.0),
])
"""The 14 fixed world directions d_k of ``shape_world`` (±axes, then the 8 cube diagonals)."""

CRITIC_STATE_SIZE = 3 + 4 + 3 + 3 + len(WORLD_DIRECTIONS) + 6
"""Size of the ``critic_state`` field (:meth:`RollingCore.observe`)."""


class RollingCore:
    """B sub-envs of a rolling task over one physics backend (module doc).

    Args:
        task: the task settings.
        physics: the backend, with ``physics.num_envs`` = B.
        objects_named: whether ``reset`` may choose among several objects (PlateRoll).
        privileged: observe the true pose, contact axis and shape instead of sensing.
        sensing: settings of the sensing observations (PlateRoll without ``privileged``); None
            for the plate–ball, whose dead-reckoned orientation is exact.
        shape_degree: degree of the observed shape coefficients (PlateRoll), None for none.
        sensor_noise: :class:`~rollrl.sensing.SensorNoise` of the F/T sensor (sensing only).
        planner: the in-env planner settings, or None.
        residual: add the planner's action to the agent's (needs ``planner``).
        object_weights: each body's chance to start an episode ([n] ≥ 0, normalized here);
            None: all alike.
        shape_observed_degree: observe the leading coefficients of the shape up to this
            degree (≤ ``shape_degree``); None: all of them.
    """

    def __init__(
        self,
        task: TaskConfig,
        physics: GripperPhysics,
        *,
        objects_named: bool,
        privileged: bool,
        sensing: SensingConfig | None,
        shape_degree: int | None,
        sensor_noise=None,
        planner: PlannerConfig | None = None,
        residual: bool = False,
        world_shape: bool = False,
        critic_state: bool = False,
        world_shape_truth: bool = False,
        object_weights: np.ndarray | None = None,
        shape_observed_degree: int | None = None,
    ):
        if residual and planner is None:
            raise InvalidInputError("residual=True needs a planner (planner='continuation')")
        self.task = task
        self.physics = physics
        self.num_envs = B = physics.num_envs
        self.objects: tuple[RollingObject, ...] = tuple(physics.objects)
        self.objects_named = objects_named
        # Episodes draw body i with probability object_weights[i] (None: uniformly).
        self._object_cdf = None
        if object_weights is not None:
            w = np.asarray(object_weights, dtype=np.float64)
            if w.shape != (len(self.objects),) or not np.all(np.isfinite(w)) or np.any(w < 0) \
                    or w.sum() <= 0:
                raise InvalidInputError(
                    f"object_weights must be {len(self.objects)} finite weights ≥ 0 with a "
                    f"positive sum, got {object_weights!r}")
            self._object_cdf = np.cumsum(w / w.sum())
        self._long_axes = None  # [n, 3] body frame, computed for the first spin episodes
        self.privileged = privileged
        self.residual = residual
        self.sensing = (
            None if sensing is None or privileged
            else SensingEstimate(B, sensing, sensor_noise)
        )
        # Sensor periods per control step (one physics call each; 1 without sensing).
        self.readings_per_step = 1 if self.sensing is None else sensing.readings_per_step(task.dt)
        self.shape_degree = shape_degree
        if shape_observed_degree is not None and (
                shape_degree is None or not 0 <= shape_observed_degree <= shape_degree):
            raise InvalidInputError(f"shape_observed_degree must be in [0, shape_degree = "
                                    f"{shape_degree}], got {shape_observed_degree!r}")
        self.shape_observed_degree = (shape_degree if shape_observed_degree is None
                                      else shape_observed_degree)
        if (world_shape or critic_state) and shape_degree is None:
            raise InvalidInputError("world_shape and critic_state need a body to observe "
                                    "(PlateRoll-v0); this env has no shape")
        if world_shape_truth and not world_shape:
            raise InvalidInputError("world_shape_truth=True needs world_shape=True")
        self.world_shape = bool(world_shape)
        # The world-frame fields from the truth while the rest is sensing (a diagnosis).
        self.world_shape_truth = bool(world_shape_truth)
        self.critic_state = bool(critic_state)
        if shape_degree is not None:
            from rollrl.envs.objects import ObjectSet

            bodies = ObjectSet("", "", self.objects)
            self._true_coefficients = bodies.coefficients(shape_degree)  # m, observed degree
            self._true_shape = self._true_coefficients / (task.length_scale * np.sqrt(4 * np.pi))
            # The critic's truth: every body at the largest degree any of them has.
            self._full_coefficients = bodies.coefficients(
                max(degree_from_count(o.coefficients.shape[0]) for o in self.objects))
        self.planner = (
            None if planner is None
            else InEnvPlanner(planner, B, task.dt, task.max_speed, task.success_threshold,
                              physics.grasp_force)
        )
        self.layout = self._layout()
        # Per-sub-env episode state.
        self.key = _streams.seed_key(np.arange(B))
        self.episode = np.zeros(B, dtype=np.uint64)
        self.t = np.zeros(B, dtype=np.int64)
        eye = np.broadcast_to(np.eye(3), (B, 3, 3))
        self.R_goal = eye.copy()
        self.R_start = eye.copy()
        self.goal_rotation = eye.copy()  # ΔR_g
        self.q_goal = np.tile([1.0, 0.0, 0.0, 0.0], (B, 1))
        self.goal_xy = np.zeros((B, 2))
        self.prev_error = np.zeros(B)
        self.prev_position_error = np.zeros(B)
        self.travel = np.zeros(B)
        self.last_action = np.zeros((B, 2))
        self.over_ratio = np.zeros(B, dtype=bool)  # max_friction_ratio passed since the reset
        self.error = np.zeros(B)
        self.est_error = np.zeros(B)
        # Planner cost-to-go shaping (rollrl.envs.cost_to_go): the mean radius of every body.
        self._mean_radius = np.array([o.coefficients[0] for o in self.objects]) / np.sqrt(
            4 * np.pi)
        self.cost_to_go = np.zeros(B)
        self.prev_cost_to_go = np.zeros(B)
        self.E = eye.copy()  # E = ΔR_g R̂ᵀ, what the observation sees
        self.q_E = np.tile([1.0, 0.0, 0.0, 0.0], (B, 1))

    def set_task(self, **changes) -> TaskConfig:
        """Change task settings of every sub-env from the next reset on (e.g. a curriculum).

        Only the reset distribution and success settings may change (``goal_max_angle``,
        ``success_threshold``); the observation layout stays as built.  Returns the new task.

        Raises:
            InvalidInputError: an unknown or unchangeable field, or an invalid value.
        """
        allowed = ("goal_max_angle", "success_threshold")
        bad = sorted(set(changes) - set(allowed))
        if bad:
            raise InvalidInputError(f"set_task: {bad[0]!r} cannot change during a run "
                                    f"(changeable: {', '.join(allowed)})")
        self.task = dataclasses.replace(self.task, **changes)
        return self.task

    # -- observation layout ------------------------------------------------------------------------
    def _layout(self) -> ObservationLayout:
        f = [
            ObservationField("orientation_error", 3, -np.pi, np.pi),
            ObservationField("orientation_error_quat", 4, -1.0, 1.0),
            ObservationField("time_left", 1, 0.0, 1.0),
        ]
        if self.task.clock_periods:
            f.append(ObservationField("clock", 2 * len(self.task.clock_periods), -1.0, 1.0))
        if self.task.position_goal:
            f.append(ObservationField("position_error", 2, -_CLIP, _CLIP))
        if self.shape_degree is not None:
            p = (self.shape_observed_degree + 1) ** 2
            f += [
                ObservationField("contact_axis", 3, -_CLIP, _CLIP),
                ObservationField("shape", p, -_CLIP, _CLIP),
                ObservationField("coverage", 1, 0.0, 1.0),
            ]
            if self.sensing is not None and self.sensing.config.observe_pose_residual:
                f.append(ObservationField("pose_residual", 2, 0.0, _CLIP))
            if self.world_shape:
                f += [
                    ObservationField("shape_world", len(WORLD_DIRECTIONS), 0.0, _CLIP),
                    ObservationField("contact_curvature", 6, -_CLIP, _CLIP),
                ]
        if self.planner is not None:
            f.append(ObservationField("planner_action", 2, -1.0, 1.0))
        if self.critic_state:  # last: an asymmetric actor drops the trailing columns
            f.append(ObservationField("critic_state", CRITIC_STATE_SIZE, -_CLIP, _CLIP))
        return ObservationLayout(f)

    @property
    def actor_size(self) -> int:
        """Leading observation columns an actor may see (all but ``critic_state``)."""
        L = self.layout
        return L.size - (CRITIC_STATE_SIZE if self.critic_state else 0)

    def _world_geometry(self, F, R, o, c_up, c_low) -> np.ndarray:
        """``shape_world`` and ``contact_curvature`` of one body per row, [k, 14 + 6].

        F [k, p]: ρ's coefficients (m) in a frame that R [k, 3, 3] and o [k, 3] map to the
        world (x_world = R x + o); c_up, c_low [k, 3]: the contacts (world).  Columns:
        ρ(Rᵀd_k)/ℓ at the 14 :data:`WORLD_DIRECTIONS`, then ℓ·(S_xx, S_xy, S_yy) of the
        shape operator S at the body points along Rᵀ(c − o), rotated to the world
        (R S Rᵀ; the plates' tangent plane is the world xy), upper contact first.
        """
        ell = self.task.length_scale
        Rt = np.swapaxes(R, 1, 2)
        k = F.shape[0]
        dirs = np.einsum("kij,mj->kmi", Rt, WORLD_DIRECTIONS)
        radii = harmonic_radius(F, dirs) / ell
        u = np.einsum("kij,knj->kni", Rt, np.stack([c_up, c_low], axis=1) - o[:, None])
        F2 = np.repeat(F, 2, axis=0)
        _, S = shape_operator(lambda pts: harmonic_radius(F2, pts), u.reshape(2 * k, 3))
        R2 = np.repeat(R, 2, axis=0)
        Sw = R2 @ S @ np.swapaxes(R2, 1, 2)
        curv = ell * np.stack([Sw[:, 0, 0], Sw[:, 0, 1], Sw[:, 1, 1]], axis=1).reshape(k, 6)
        return np.concatenate([radii, curv], axis=1)

    def _true_geometry(self, sl, F) -> np.ndarray:
        """:meth:`_world_geometry` of the true bodies (coefficients F per object) at rows sl."""
        c_top, c_bot = self.physics.contacts()
        obj = self.physics.object_index[sl]
        return self._world_geometry(F[obj], self.physics.rotation()[sl],
                                    self.physics.position()[sl], c_top[sl], c_bot[sl])

    # -- seeding ----------------------------------------------------------------------------------
    def seed(self, rows, seeds) -> None:
        """Seed sub-envs ``rows`` (int seeds, [k]); their next reset is their episode 0."""
        rows = np.asarray(rows, dtype=np.int64)
        self.key[rows] = _streams.seed_key(np.asarray(seeds, dtype=np.int64))
        self.episode[rows] = 0

    # -- reset ------------------------------------------------------------------------------------
    def _check_options(self, options: dict) -> dict:
        if not isinstance(options, dict):
            raise InvalidInputError(f"reset options must be a dict, got {type(options).__name__}")
        allowed = set(RESET_OPTIONS)
        if not self.task.position_goal:
            allowed.discard("goal_position")
        if not self.objects_named:
            allowed.discard("object")
        unknown = sorted(set(options) - allowed)
        if unknown:
            hint = ""
            if "goal_position" in unknown:
                hint = " ('goal_position' needs position_goal=True)"
            elif "object" in unknown:
                hint = " ('object' needs an env with an object set, e.g. PlateRoll-v0)"
            raise InvalidInputError(
                f"reset: unknown option(s) {unknown}{hint}; valid options are {sorted(allowed)}"
            )
        out = {}
        for name in ("initial_orientation", "goal_orientation"):
            if name in options:
                q = _as_vector(name, options[name], 4)
                nq = np.linalg.norm(q)
                if nq < 1e-9:
                    raise InvalidInputError(f"reset option {name!r}: the quaternion (w, x, y, z) "
                                            f"must be non-zero, got {q.tolist()}")
                out[name] = q / nq
        for name in ("initial_position", "goal_position"):
            if name in options:
                out[name] = _as_vector(name, options[name], 2)
        if "initial_position" in out:
            check_start_position("reset option 'initial_position'", out["initial_position"])
        if "object" in options:
            out["object"] = self._object_index(options["object"])
        return out

    def _object_index(self, value) -> int:
        if isinstance(value, str):
            names = [o.name for o in self.objects]
            if value not in names:
                raise InvalidInputError(
                    f"reset option 'object': no object named {value!r} in this set (names like "
                    f"{names[0]!r} .. {names[-1]!r})"
                )
            return names.index(value)
        if isinstance(value, bool) or not isinstance(value, int | np.integer):
            raise InvalidInputError(
                f"reset option 'object' must be an index or a name, got {value!r}"
            )
        if not 0 <= int(value) < len(self.objects):
            raise InvalidInputError(f"reset option 'object' must be in [0, {len(self.objects)}), "
                                    f"got {value}")
        return int(value)

    def reset(self, rows, options: list[dict | None] | None = None) -> None:
        """Start new episodes in sub-envs ``rows`` (int [k]); ``options[i]`` for ``rows[i]``.

        Raises:
            InvalidInputError: an unknown option key or a bad value (the message names it).
        """
        rows = np.asarray(rows, dtype=np.int64)
        k = rows.size
        if k == 0:
            return
        checked = [self._check_options(o) if o else {} for o in (options or [None] * k)]
        task = self.task
        key, ep = self.key[rows], self.episode[rows]
        z = _streams.normal(key, ep, _streams.RESET_STREAM, 12)
        w = _streams.uniform(key, ep, _streams.RESET_STREAM + 1, 4)
        q0 = _streams.haar_quaternions(z[:, 0:4])
        q_goal = _streams.haar_quaternions(z[:, 4:8])
        axis = z[:, 8:11] / np.linalg.norm(z[:, 8:11], axis=1, keepdims=True)
        if self._object_cdf is None:
            obj = np.minimum((w[:, 1] * len(self.objects)).astype(np.int64), len(self.objects) - 1)
        else:
            obj = np.minimum(np.searchsorted(self._object_cdf, w[:, 1], side="right"),
                             len(self.objects) - 1)
        xy0 = np.zeros((k, 2))
        radius = task.goal_position_radius * np.sqrt(w[:, 2])
        phase = 2 * np.pi * w[:, 3]
        offset = radius[:, None] * np.stack([np.cos(phase), np.sin(phase)], axis=1)
        goal_given = np.zeros(k, dtype=bool)
        for i, o in enumerate(checked):  # explicit options (evaluation suites; not the hot path)
            if "initial_orientation" in o:
                q0[i] = o["initial_orientation"]
            if "goal_orientation" in o:
                q_goal[i] = o["goal_orientation"]
                goal_given[i] = True
            if "initial_position" in o:
                xy0[i] = o["initial_position"]
            if "object" in o:
                obj[i] = o["object"]
        R0 = quat_to_matrix(q0)
        R_goal = quat_to_matrix(q_goal)
        if task.goal_max_angle is not None:
            near = exp_so3(axis * (w[:, :1] * task.goal_max_angle)) @ R0
            R_goal = np.where(goal_given[:, None, None], R_goal, near)
        if task.spin_fraction > 0:
            chosen = [not ("initial_orientation" in o or "goal_orientation" in o)
                      for o in checked]
            R0, R_goal = self._spin_episodes(key, ep, obj, np.array(chosen), R0, R_goal)
            q0 = matrix_to_quat(R0)
        goal_xy = xy0 + offset
        for i, o in enumerate(checked):
            if "goal_position" in o:
                goal_xy[i] = o["goal_position"]
        self.physics.reset(rows, q0, xy0, obj)
        self.R_start[rows] = R0
        self.R_goal[rows] = R_goal
        self.q_goal[rows] = matrix_to_quat(R_goal)
        self.goal_rotation[rows] = R_goal @ np.swapaxes(R0, 1, 2)
        self.goal_xy[rows] = goal_xy
        self.t[rows] = 0
        self.travel[rows] = 0.0
        self.last_action[rows] = 0.0
        self.over_ratio[rows] = False
        if self.sensing is not None:
            self.sensing.reset(rows, self.physics, self.key, self._noise_counter())
        self._errors(rows)
        self.prev_error[rows] = self.error[rows]
        self.prev_cost_to_go[rows] = self.cost_to_go[rows]
        self.prev_position_error[rows] = self._position_error(rows)
        self.episode[rows] += np.uint64(1)
        if self.planner is not None:
            truth = self.planner.config.truth
            states = self._planner_state(rows)
            self.planner.reset(rows, states,
                               [self.planner_goal(int(r), truth=truth) for r in rows],
                               [self.planner_model(int(r), truth=truth) for r in rows],
                               functools.partial(self.planner_model, truth=truth))
            self.planner.act(rows, states)

    def _spin_episodes(self, key, ep, obj, free, R0, R_goal):
        """(R₀, R_g) with the spin episodes of TaskConfig.spin_fraction drawn in (its doc).

        Rows ``free`` (no explicit start or goal) become spin episodes with probability
        spin_fraction: R₀ = Rot(e_z, φ) A, A the rotation taking the body's long axis a to
        s·e_z (s = ±1) about a × e_z; R_g = Rot(e_z, ψ) R₀.
        """
        task = self.task
        if self._long_axes is None:
            from rollrl.envs.objects import long_axis

            self._long_axes = np.array([long_axis(o) for o in self.objects])
        u = _streams.uniform(key, ep, _streams.SPIN_STREAM, 5)
        spin = free & (u[:, 0] < task.spin_fraction)
        a = self._long_axes[obj]
        target = np.zeros_like(a)
        target[:, 2] = np.where(u[:, 1] < 0.5, 1.0, -1.0)
        c = np.cross(a, target)  # |c| = sin of the angle between a and s·e_z
        s, cos = np.linalg.norm(c, axis=1), np.sum(a * target, axis=1)
        # a antiparallel to s·e_z (|c| = 0, cos < 0): half a turn about e_x, which is ⊥ e_z.
        c = np.where((s < 1e-12)[:, None], np.array([1.0, 0.0, 0.0]),
                     c / np.maximum(s, 1e-300)[:, None])
        A = exp_so3(c * np.arctan2(s, cos)[:, None])
        ez = np.array([0.0, 0.0, 1.0])
        start = exp_so3(ez * (2 * np.pi * u[:, 2:3])) @ A
        mag = task.success_threshold + (task.spin_max_angle - task.success_threshold) * u[:, 3]
        psi = np.where(u[:, 4] < 0.5, mag, -mag)
        goal = exp_so3(ez * psi[:, None]) @ start
        return (np.where(spin[:, None, None], start, R0),
                np.where(spin[:, None, None], goal, R_goal))

    def _noise_counter(self) -> np.ndarray:
        return (self.episode << np.uint64(24)) + self.t.astype(np.uint64)

    # -- errors -----------------------------------------------------------------------------------
    def _errors(self, rows=None) -> None:
        """True θ, the observed E = ΔR_g R̂ᵀ, its quaternion and θ̂ for rows (all if None)."""
        sl = slice(None) if rows is None else rows
        R = self.physics.rotation() if rows is None else self.physics.rotation()[rows]
        E_true = self.R_goal[sl] @ np.swapaxes(R, 1, 2)
        q_true = matrix_to_quat(E_true)
        self.error[sl] = 2.0 * np.arctan2(np.linalg.norm(q_true[:, 1:], axis=1), q_true[:, 0])
        if self.task.reward.cost_to_go > 0:
            radius = self._mean_radius[self.physics.object_index[sl]]
            self.cost_to_go[sl] = sphere_cost_to_go(quat_to_rotvec(q_true), radius)
        if self.sensing is None:
            self.E[sl], self.q_E[sl] = E_true, q_true
            self.est_error[sl] = self.error[sl]
        else:
            E = self.goal_rotation[sl] @ np.swapaxes(self.sensing.pose.R[sl], 1, 2)
            q = matrix_to_quat(E)
            self.E[sl], self.q_E[sl] = E, q
            self.est_error[sl] = 2.0 * np.arctan2(np.linalg.norm(q[:, 1:], axis=1), q[:, 0])

    def _lower_contact(self, rows=None) -> np.ndarray:
        """p: the lower contact's (x, y), measured with sensing, true otherwise, [k, 2]."""
        if self.sensing is not None:
            p = self.sensing.lower[:, :2]
        else:
            p = self.physics.contacts()[1][:, :2]
        return p if rows is None else p[rows]

    def _position_error(self, rows=None) -> np.ndarray:
        if not self.task.position_goal:
            return np.zeros(self.num_envs if rows is None else len(rows))
        true = self.physics.contacts()[1][:, :2]
        g = self.goal_xy
        d = np.linalg.norm(g - true, axis=1)
        return d if rows is None else d[rows]

    # -- observation ------------------------------------------------------------------------------
    def observe(self, rows=None) -> np.ndarray:
        """Observations of rows (default all), float32 [k, D], inside the layout's bounds."""
        sl = slice(None) if rows is None else np.asarray(rows)
        L = self.layout
        k = self.num_envs if rows is None else len(rows)
        obs = np.empty((k, L.size))
        q = self.q_E[sl]
        obs[:, L.slices["orientation_error"]] = quat_to_rotvec(q)
        obs[:, L.slices["orientation_error_quat"]] = q
        obs[:, L.slices["time_left"]] = (1.0 - self.t[sl] / self.task.max_steps)[:, None]
        if "clock" in L:
            phase = 2 * np.pi * self.t[sl][:, None] / np.array(self.task.clock_periods)
            obs[:, L.slices["clock"]] = np.concatenate([np.sin(phase), np.cos(phase)], axis=1)
        ell = self.task.length_scale
        if "position_error" in L:
            obs[:, L.slices["position_error"]] = (self.goal_xy[sl] - self._lower_contact(sl)) / ell
        if "shape" in L:
            if self.sensing is None:
                c_top, c_bot = self.physics.contacts()
                obs[:, L.slices["contact_axis"]] = (c_top[sl] - c_bot[sl]) / ell
                p = (self.shape_observed_degree + 1) ** 2
                obs[:, L.slices["shape"]] = self._true_shape[self.physics.object_index[sl], :p]
                obs[:, L.slices["coverage"]] = 1.0
            else:
                s = self.sensing
                obs[:, L.slices["contact_axis"]] = (s.upper[sl] - s.lower[sl]) / ell
                p = (self.shape_observed_degree + 1) ** 2
                obs[:, L.slices["shape"]] = s.coefficients[sl, :p] / (ell * np.sqrt(4 * np.pi))
                obs[:, L.slices["coverage"]] = s.coverage.fraction[sl][:, None]
                if "pose_residual" in L:
                    sigma_theta = np.sqrt(np.trace(s.P[sl, :3, :3], axis1=1, axis2=2) / 3.0)
                    obs[:, L.slices["pose_residual"]] = np.stack([s.residual[sl], sigma_theta],
                                                                 axis=1)
        if "shape_world" in L:
            if self.world_shape_truth:
                g = self._true_geometry(sl, self._full_coefficients)
            elif self.sensing is None:
                g = self._true_geometry(sl, self._true_coefficients)
            else:
                s = self.sensing
                g = self._world_geometry(s.coefficients[sl], s.pose.R[sl], s.pose.o[sl],
                                         s.upper[sl], s.lower[sl])
            n = len(WORLD_DIRECTIONS)
            obs[:, L.slices["shape_world"]] = g[:, :n]
            obs[:, L.slices["contact_curvature"]] = g[:, n:]
        if self.planner is not None:
            obs[:, L.slices["planner_action"]] = self.planner.action[sl]
        if "critic_state" in L:
            obs[:, L.slices["critic_state"]] = self._critic_state(sl)
        np.clip(obs, L.low, L.high, out=obs)
        return obs.astype(np.float32)

    def _critic_state(self, sl) -> np.ndarray:
        """The truth an asymmetric critic sees, [k, CRITIC_STATE_SIZE].

        True e = log(R_g Rᵀ) (3) and its quaternion (4), the true contact axis (c_top − c_bot)/ℓ
        (3), the rotation vector of the pose estimate's error R̂ R₀ Rᵀ (3; zeros without
        sensing), and :meth:`_world_geometry` of
        the true body at its full degree (14 + 6).
        """
        R = self.physics.rotation()[sl]
        q = matrix_to_quat(self.R_goal[sl] @ np.swapaxes(R, 1, 2))
        c_top, c_bot = self.physics.contacts()
        axis = (c_top[sl] - c_bot[sl]) / self.task.length_scale
        if self.sensing is None:
            est = np.zeros((axis.shape[0], 3))
        else:  # R̂ estimates R R₀ᵀ: its error is R̂ R₀ Rᵀ
            est = quat_to_rotvec(matrix_to_quat(
                self.sensing.pose.R[sl] @ self.R_start[sl] @ np.swapaxes(R, 1, 2)))
        geo = self._true_geometry(sl, self._full_coefficients)
        return np.concatenate([quat_to_rotvec(q), q, axis, est, geo], axis=1)

    # -- step -------------------------------------------------------------------------------------
    def check_action(self, action) -> np.ndarray:
        """Validate actions [B, 2]: raise on a wrong shape or a NaN/inf, clip to [−1, 1]."""
        try:
            a = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(f"action must be a numeric array, got {action!r}") from exc
        if a.shape != (self.num_envs, 2):
            want = "(2,)" if self.num_envs == 1 else f"({self.num_envs}, 2)"
            raise InvalidInputError(
                f"action must have shape {want} (upper-plate velocity (v_x, v_y) / max_speed), "
                f"got {np.shape(action)}"
            )
        if not np.all(np.isfinite(a)):
            bad = np.argwhere(~np.isfinite(a))[0].tolist()
            raise InvalidInputError(f"action contains a non-finite value at {bad}: "
                                    f"{a[tuple(bad)]}")
        return np.clip(a, -1.0, 1.0)

    def step(self, action) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """Step every sub-env; returns (reward [B], terminated [B], truncated [B], info arrays).

        The observation after the step is :meth:`observe`.  Actions are validated by
        :meth:`check_action` (clip out of range, raise on NaN or a wrong shape).
        """
        task, rw = self.task, self.task.reward
        a = self.check_action(action)
        if self.residual:
            a = np.clip(a + self.planner.action, -1.0, 1.0)
        if task.max_lift_change is not None:
            a = limit_lift_change(a, self.last_action, self.contact_axis(), task.max_speed,
                                  task.max_lift_change)
        was_singular = self._stopped()
        if task.max_friction_ratio is not None:
            ratio0 = contact_axis_ratio(*self.physics.contacts(), strict=False)
        v = a * task.max_speed * ~was_singular[:, None]
        self._advance(v)
        self.travel += np.linalg.norm(v, axis=1) * task.dt
        self.last_action = a
        ratio = None  # the friction ratio at the step's end, where a rule or the reward needs it
        if task.max_friction_ratio is not None or rw.friction > 0:
            ratio = contact_axis_ratio(*self.physics.contacts(), strict=False)
        if task.max_friction_ratio is not None:
            self.over_ratio |= (ratio > task.max_friction_ratio) & (ratio > ratio0)
        singular = self._stopped()
        self._errors()
        pos_err = self._position_error()
        success = self.error < task.success_threshold
        if task.position_goal:
            success &= pos_err < task.position_threshold
        new_singular = singular & ~was_singular
        terms = {
            "reward_progress": rw.progress * (self.prev_error - self.error),
            "reward_action": -rw.action * np.sum(a * a, axis=1),
            "reward_success": rw.success * success,
            "reward_singular": -rw.singular * new_singular,
        }
        if task.position_goal:
            terms["reward_position"] = rw.position * (self.prev_position_error - pos_err) / (
                task.length_scale)
        if rw.cost_to_go > 0:
            terms["reward_cost_to_go"] = rw.cost_to_go * (
                self.prev_cost_to_go - self.cost_to_go) / task.length_scale
        if rw.friction > 0:  # a lost contact (ratio inf) counts as 2
            rho = np.minimum(ratio, 2.0)
            terms["reward_friction"] = -rw.friction * np.maximum(
                0.0, rho - task.soft_friction_ratio) ** 2
        reward = sum(terms.values())
        self.prev_error = self.error.copy()
        self.prev_cost_to_go = self.cost_to_go.copy()
        self.prev_position_error = pos_err
        terminated = success | singular
        truncated = (self.t >= task.max_steps) & ~terminated
        if self.planner is not None:
            self.planner.act(np.arange(self.num_envs), self._planner_state())
        info = self.info(success, singular, terms, pos_err)
        return reward, terminated, truncated, info

    def contact_axis(self) -> np.ndarray:
        """The contact axis c_top − c_bot [B, 3] the gripper knows: located, else true."""
        if self.sensing is None:
            c_top, c_bot = self.physics.contacts()
            return c_top - c_bot
        return self.sensing.upper - self.sensing.lower

    def _stopped(self) -> np.ndarray:
        """Sub-envs ended by the singularity rule or by ``max_friction_ratio``, bool [B]."""
        return self.physics.singular() | self.over_ratio

    def _advance(self, v: np.ndarray) -> None:
        """Move the plates at v [B, 2] for one control step; sense at the sensor's rate.

        Without sensing: one physics call of dt.  With sensing: k = ``readings_per_step`` calls
        of h = dt/k, each followed by an F/T reading; the plate velocity (v, ġ) of each period
        (ġ from the measured gap) is zero for a sub-env that the singularity rule stopped, whose
        plate no longer moves.  Then the pose is integrated over the k readings (fourth order,
        :meth:`~rollrl.sensing.PoseIntegrator.update_readings`) and the step's last reading
        feeds the reconstruction and the coverage.
        """
        self.t += 1
        if self.sensing is None:
            self.physics.step(v, self.task.dt)
        else:
            self.sensing.advance(self.physics, v, self.task.dt, self.readings_per_step, self.key,
                                 self._noise_counter(), self.t)

    def info(self, success=None, singular=None, terms=None, pos_err=None) -> dict[str, np.ndarray]:
        """The info arrays of every sub-env (fresh arrays; ground truth where named so)."""
        B = self.num_envs
        if success is None:  # after a reset
            success = self.error < self.task.success_threshold
            if self.task.position_goal:
                success &= self._position_error() < self.task.position_threshold
            singular = self._stopped()
            pos_err = self._position_error()
        c_top, c_bot = self.physics.contacts()
        info = {
            "orientation": self.physics.orientation(),
            "goal_orientation": self.q_goal.copy(),
            "orientation_error": self.error.copy(),
            "is_success": success.copy(),
            "plate_travel": self.travel.copy(),
            "object_position": self.physics.position(),
            "contact_position": c_bot[:, :2].copy(),
            "friction_ratio": contact_axis_ratio(c_top, c_bot, strict=False),
            "steps": self.t.copy(),
            "singular": singular.copy(),
        }
        if self.task.position_goal:
            info["goal_position"] = self.goal_xy.copy()
            info["position_error"] = pos_err.copy()
        if self.objects_named:
            info["object"] = self.physics.object_index.copy()
        if self.sensing is not None:
            info["estimated_orientation_error"] = self.est_error.copy()
            info["coverage"] = self.sensing.coverage.fraction
        if self.planner is not None:
            info["planner_action"] = self.planner.action.copy()
        if self.task.max_lift_change is not None:  # the executed action, after the guard
            info["action"] = self.last_action.copy()
        zero = np.zeros(B)
        for name in ("reward_progress", "reward_action", "reward_success", "reward_singular"):
            info[name] = zero.copy() if terms is None else terms[name]
        if self.task.position_goal:
            info["reward_position"] = zero.copy() if terms is None else terms["reward_position"]
        if self.task.reward.friction > 0:
            info["reward_friction"] = zero.copy() if terms is None else terms["reward_friction"]
        if self.task.reward.cost_to_go > 0:
            info["cost_to_go"] = self.cost_to_go.copy()
            info["reward_cost_to_go"] = zero.copy() if terms is None else terms[
                "reward_cost_to_go"]
        return info

    # -- the planner's view ------------------------------------------------------------------------
    def estimated_state(self, rows=None) -> np.ndarray:
        """x̂ in the Plates layout [k, 17]: the truth, or the sensing estimate (its own frame)."""
        x = self.physics.state()
        if self.sensing is not None:
            pose = self.sensing.pose
            x[:, :9] = pose.R.reshape(-1, 9)
            x[:, 9:12] = pose.o
        return x if rows is None else x[np.asarray(rows)]

    def _planner_state(self, rows=None) -> np.ndarray:
        """The in-env planner's x [k, 17]: the truth with ``PlannerConfig.truth``, else x̂."""
        if not self.planner.config.truth:
            return self.estimated_state(rows)
        x = self.physics.state()
        return x if rows is None else x[np.asarray(rows)]

    def planner_goal(self, row: int, truth: bool = False):
        """The planning goal of sub-env ``row``, in the frame of :meth:`estimated_state`.

        ``truth``: in the world frame of the true state instead (a privileged planner).
        """
        R = self.R_goal[row] if self.sensing is None or truth else self.goal_rotation[row]
        if self.task.position_goal:
            return OrientationContactGoal(R, self.goal_xy[row], self.task.length_scale)
        return OrientationGoal(R)

    def planner_model(self, row: int, truth: bool = False):
        """The kinematic model the planner uses for sub-env ``row``.

        The plate–ball's own model; the true surface with privileged observations or ``truth``
        (an oracle); otherwise the current reconstruction, if it exists and is convex, else a
        sphere of the mean sample radius.
        """
        from rollrl.kinematics.plates import PlateBall, Plates

        system = getattr(self.physics, "system", None)
        if isinstance(system, PlateBall):
            return system
        if self.sensing is None or truth:
            return _plates_for(self.objects[self.physics.object_index[row]].surface)
        return Plates(self.sensing.surface(row))


_PLATES_CACHE: dict[int, object] = {}


def _plates_for(surface):
    """One Plates model per true surface (planner oracles are reused across episodes)."""
    from rollrl.kinematics.plates import Plates

    key = id(surface)
    if key not in _PLATES_CACHE:
        _PLATES_CACHE[key] = Plates(surface)
    return _PLATES_CACHE[key]


def _as_vector(name: str, value, size: int) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"reset option {name!r} must be numeric, got {value!r}") from exc
    if v.shape != (size,):
        raise InvalidInputError(f"reset option {name!r} must have shape ({size},), got {v.shape}")
    if not np.all(np.isfinite(v)):
        raise InvalidInputError(f"reset option {name!r} must be finite, got {v.tolist()}")
    return v
