"""Physics backends of the rolling envs: one interface, the analytic plates model behind it.

Notation (docs/design.md §2, §3.2; world frame z up, the lower plate is the plane z = 0):

- Object pose (R, o): body-to-world rotation [B, 3, 3] and the world position of the body
  origin [B, 3]; quaternions q = (w, x, y, z).
- Upper plate p_top = (x, y, g): the centre of its contact face, g the gap (m).
- Contacts c_top (upper plate), c_bot (lower plate), world [B, 3]; d = c_top − c_bot.
- Plate velocity v = (v_x, v_y) of the upper plate (m/s); the lower plate is fixed.
- Wrench (F, M) on the upper plate: F the force the object applies to it (N), M the torque
  about p_top (N·m), world axes (the convention of :mod:`rollrl.sensing.ft_sensor`).

The task (:mod:`rollrl.envs.core`) talks to physics only through :class:`GripperPhysics`, a
batched interface of B envs; any backend that implements it runs the same task, observation and
reward.  :class:`AnalyticPhysics` is the analytic one: the closed-form plate–ball for a single
sphere, otherwise ``Plates(ShapeBatch)`` (docs/design.md §3.2) with each env's object, integrated
by the kinematics' CF4 Lie-group integrator.  :class:`MuJoCoPhysics` implements the same
interface over one :class:`~rollrl.envs.mujoco_gripper.MuJoCoGripper` per env (full rigid-body
physics with soft contacts and a simulated F/T sensor), so ``PlateRollMuJoCo-v0`` is the same
task, observation and reward as ``PlateRoll-v0`` on another physics.

Singularity rule (documented for every backend): an env whose contact axis lies within
``singular_ratio`` of the plate plane (d_z < singular_ratio·|d|, where ġ and ω blow up as
d_z → 0), whose support solve failed, or whose state became non-finite is flagged
:meth:`GripperPhysics.singular`; its state is held at the last good one (never NaN) and it is
not moved again until it is reset.  The envs end such episodes (terminated, ``info["singular"]``).
The analytic backend checks d_z/|d| at every stage of its integrator and at the end of every
substep, so it sees the rule broken wherever the trajectory is sampled; a passage through the
singular band between two samples (a near-flat body turned over within one substep) is not
seen.  The object sets keep away from that by their admission rule (well convex bodies, aspect
≤ 3:1, whose d_z/|d| stays far above the threshold); for custom bodies raise ``substeps``.

Accuracy of the analytic truth (step control).  One CF4 step per control period is far from
the continuous kinematics where the contacts run fast over the body (elongated bodies rolled
over their flat side: the support point moves at |ω|·ρ, ρ the radius of curvature, up to
ρ/|d| ≈ 6 times faster than the rotation on an aspect-4 ellipsoid), and how fast they will run
within a step is not known at its start.  So :class:`AnalyticPhysics` controls the step size
per env from a Richardson estimate (one CF4 step of h against two of h/2, compared by the
geodesic angle; :mod:`rollrl.kinematics.base`): each :meth:`AnalyticPhysics.step` of dt keeps
the orientation error of every env within ``step_tolerance`` (default 1e-5 rad), whatever dt
and the plate speed; envs that need small steps take them alone.  ``step_tolerance=None``
restores fixed ``substeps``.  Measured in ``benchmarks/bench_truth.py``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from rollrl._validation import positive
from rollrl.envs.objects import RollingObject
from rollrl.errors import InvalidInputError, SingularConfigurationError
from rollrl.geometry.so3 import cross, matrix_to_quat
from rollrl.geometry.support import ShapeBatch
from rollrl.kinematics.base import MAX_SUBSTEPS, check_tolerance, propose_step
from rollrl.kinematics.plates import PlateBall, Plates
from rollrl.sensing.ft_sensor import squeeze_force

__all__ = ["AnalyticPhysics", "GripperPhysics", "MuJoCoPhysics"]


@runtime_checkable
class GripperPhysics(Protocol):
    """Batched physics of the two-plate gripper holding one object per env.

    All arrays are batched over the B envs on the first axis and describe the *current* state
    (after the last :meth:`reset` or :meth:`step`).

    Attributes:
        num_envs: B.
        objects: the bodies an env may hold; :meth:`reset` picks them by index.
        object_index: the object each env holds now, int [B].
        grasp_force: f_g, the grasp's normal force (N).
    """

    num_envs: int
    objects: Sequence[RollingObject]
    object_index: np.ndarray
    grasp_force: float

    def reset(
        self, rows: np.ndarray, orientation: np.ndarray, position_xy: np.ndarray,
        objects: np.ndarray,
    ) -> None:
        """Place object ``objects[i]`` (index) in env ``rows[i]`` touching both plates.

        Args:
            rows: env indices, int [k].
            orientation: q = (w, x, y, z), [k, 4].
            position_xy: (x, y) of the lower contact, [k, 2] (m).
            objects: indices into :attr:`objects`, int [k].
        """
        ...

    def step(self, plate_velocity: np.ndarray, dt: float) -> None:
        """Move the upper plates at v [B, 2] (m/s) for dt seconds (singular envs stay put)."""
        ...

    def rotation(self) -> np.ndarray:
        """R, [B, 3, 3]."""
        ...

    def orientation(self) -> np.ndarray:
        """Orientations q = (w, x, y, z), w ≥ 0, [B, 4]."""
        ...

    def position(self) -> np.ndarray:
        """o, [B, 3] (m)."""
        ...

    def plate_position(self) -> np.ndarray:
        """p_top = (x, y, g), [B, 3] (m)."""
        ...

    def contacts(self) -> tuple[np.ndarray, np.ndarray]:
        """(c_top, c_bot), each [B, 3] (m)."""
        ...

    def wrench(self) -> tuple[np.ndarray, np.ndarray]:
        """(F [B, 3] (N), M [B, 3] (N·m)) on the upper plate, M about p_top."""
        ...

    def singular(self) -> np.ndarray:
        """Envs flagged by the singularity rule since their last reset, bool [B]."""
        ...

    def state(self) -> np.ndarray:
        """States in the layout of :class:`~rollrl.kinematics.plates.Plates`, [B, 17]."""
        ...


APRIORI_MAX_STEPS = 3
"""Envs whose a-priori rule asks for at most this many CF4 steps take them unchecked (one
doubling trial costs about as much as three plain steps)."""


def phi_skip(tolerance: float) -> float:
    """The a-priori rule's largest phase bound per plain CF4 step, 0.1·(tol/1e-5)^{1/5} ≤ 0.2.

    Calibrated on every family, aspects 1–4 and the size extremes (``benchmarks/
    bench_truth.py --calibrate``): the worst one-step orientation error was 5e-8 rad at φ = 0.1
    and 1e-6 at φ = 0.2, growing as φ⁵; at the default tolerance (1e-5) the rule keeps a
    hundredfold margin.
    """
    return min(0.2, 0.1 * (tolerance / 1e-5) ** 0.2)


def rate_bound(obj: RollingObject) -> float:
    """K = 2ρ_max/w_min² (1/m): |v|·K bounds the relative rate of change of the contact axis d.

    ρ_max = 1/κ_min is the largest radius of curvature and w_min the smallest width: the
    contacts run over the body at most at ρ_max·|ω| each, and |ω| ≤ |v|/d_z ≤ |v|/w_min.  For an
    ellipsoid a ≤ b ≤ c, ρ_max = c²/a and w_min = 2a; for a harmonic body κ_min is the
    convexity check's and w_min ≥ 2ρ_min (the body holds the ball of its smallest radius).
    Another surface gets K = ∞ (always the doubling control).
    """
    if obj.semi_axes is not None:
        a, _, c = sorted(obj.semi_axes)
        return 2.0 * (c * c / a) / (2.0 * a) ** 2
    s = obj.surface
    convexity, r_min = getattr(s, "convexity", None), getattr(s, "min_radius", None)
    if convexity is None or r_min is None or not convexity.min_curvature > 0:
        return np.inf
    return 2.0 / (convexity.min_curvature * (2.0 * r_min) ** 2)


class AnalyticPhysics:
    """The analytic backend: rolling without slip or spin (docs/design.md §3.2), B envs as arrays.

    Args:
        num_envs: B.
        objects: the bodies envs may hold.  A single sphere uses the closed-form
            :class:`~rollrl.kinematics.plates.PlateBall`; anything else
            ``Plates(ShapeBatch(objects, ...))``.
        grasp_force: f_g, the normal force of the grasp (N), for :meth:`wrench`.
        substeps: CF4 steps per :meth:`step` (the plates model; the plate–ball is exact in
            one): the number of steps with ``step_tolerance=None``, else the fewest.
        singular_ratio: the singularity rule's threshold on d_z/|d| (module doc).
        step_tolerance: orientation error (rad) allowed per :meth:`step` and env, against
            the continuous kinematics; the step sizes are chosen per env by doubling control
            (module doc).  None: fixed ``substeps``.  In (0, 0.1].
        max_substeps: the controlled steps are at least dt/max_substeps (an env that would
            need more takes them at that size, counted in :attr:`last_substeps`).

    Attributes:
        last_substeps: accepted controlled steps of each env in the last :meth:`step`, int
            [B] (``substeps`` without step control; 0 for envs not stepped).
        last_rounds: batched doubling trials in the last :meth:`step` (0 on the a-priori path
            or without step control); the cost of a step grows with it.
    """

    def __init__(
        self,
        num_envs: int,
        objects: Sequence[RollingObject],
        grasp_force: float = 5.0,
        substeps: int = 1,
        singular_ratio: float = 0.05,
        step_tolerance: float | None = 1e-5,
        max_substeps: int = MAX_SUBSTEPS,
    ):
        if int(num_envs) < 1:
            raise InvalidInputError(f"num_envs must be ≥ 1, got {num_envs}")
        if isinstance(substeps, bool) or int(substeps) != substeps or int(substeps) < 1:
            raise InvalidInputError(f"substeps must be an integer ≥ 1, got {substeps!r}")
        if isinstance(max_substeps, bool) or int(max_substeps) != max_substeps \
                or int(max_substeps) < int(substeps):
            raise InvalidInputError(
                f"max_substeps must be an integer ≥ substeps ({substeps}), got {max_substeps!r}"
            )
        if not 0.0 < singular_ratio < 1.0:
            raise InvalidInputError(f"singular_ratio must be in (0, 1), got {singular_ratio}")
        self.num_envs = int(num_envs)
        self.objects = tuple(objects)
        self.grasp_force = positive("grasp_force", grasp_force)
        self.substeps = int(substeps)
        self.singular_ratio = float(singular_ratio)
        self.step_tolerance = check_tolerance("step_tolerance", step_tolerance)
        self.max_substeps = int(max_substeps)
        B = self.num_envs
        self._h_next = np.full(B, np.inf)  # each env's proposed next step (s)
        self._rate_bound = np.array([rate_bound(o) for o in self.objects])
        self.last_substeps = np.zeros(B, dtype=np.int64)
        self.last_rounds = 0
        ball = len(self.objects) == 1 and self.objects[0].family == "sphere"
        if ball:
            self.shapes = None
            self.system = PlateBall(self.objects[0].semi_axes[0])
        else:
            self.shapes = ShapeBatch(self.objects, np.zeros(B, dtype=np.int64))
            # The model raises inside a step when a stage state breaks the rule (bisected).
            self.system = Plates(self.shapes, min_gap_ratio=self.singular_ratio)
        self.object_index = np.zeros(B, dtype=np.int64)
        self.x = self.system.initial_state(batch=B) if ball else self._initial(
            np.arange(B), np.tile([1.0, 0, 0, 0], (B, 1)), np.zeros((B, 2))
        )
        self._flag = np.zeros(B, dtype=bool)
        self._c_top, self._c_bot = self._contacts(self.x)

    # -- construction of states -------------------------------------------------------------------
    def _initial(self, rows, q, xy) -> np.ndarray:
        if self.shapes is None:
            return self.system.initial_state(q, xy)
        sub = self.shapes.subset(rows)
        return Plates(sub, min_gap_ratio=self.singular_ratio).initial_state(q, xy)

    def _contacts(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.shapes is None:  # the sphere: contacts straight below and above the centre
            r = self.system.radius
            o = x[:, 9:12]
            return o + np.array([0.0, 0.0, r]), o - np.array([0.0, 0.0, r])
        return self.system.contacts(x)

    # -- GripperPhysics ---------------------------------------------------------------------------
    def reset(self, rows, orientation, position_xy, objects) -> None:
        """Place objects in envs ``rows`` (see :class:`GripperPhysics`); clears their flags."""
        rows = np.asarray(rows, dtype=np.int64)
        if rows.size == 0:
            return
        objects = np.asarray(objects, dtype=np.int64)
        if objects.min() < 0 or objects.max() >= len(self.objects):
            raise InvalidInputError(
                f"object index must be in [0, {len(self.objects)}), got {objects.tolist()}"
            )
        self.object_index[rows] = objects
        if self.shapes is not None:
            self.shapes.assign(rows, objects)
        self.x[rows] = self._initial(rows, orientation, position_xy)
        self._flag[rows] = False
        self._h_next[rows] = np.inf
        if self.shapes is None:
            c_top, c_bot = self._contacts(self.x[rows])
        else:
            c_top, c_bot = self.system.contacts(self.x)  # warm starts for the whole batch
            c_top, c_bot = c_top[rows], c_bot[rows]
        self._c_top[rows], self._c_bot[rows] = c_top, c_bot
        self._check(rows)

    def step(self, plate_velocity, dt: float) -> None:
        """Advance every unflagged env by dt under v [B, 2] (m/s); flag by the singularity rule.

        With ``step_tolerance`` each env takes its own controlled CF4 steps (module doc);
        without, ``substeps`` steps of dt/substeps.  The rule is checked at the end of every
        step and, through the model's own check (``min_gap_ratio`` = ``singular_ratio``), at
        every integrator stage.
        """
        u = np.asarray(plate_velocity, dtype=np.float64)
        if self.shapes is None:
            self.x = self.system.step(self.x, u, dt, validate=False)
            self._c_top, self._c_bot = self._contacts(self.x)
            self.last_substeps[:] = 1
            return
        if self.step_tolerance is not None:
            self._step_controlled(u, float(dt))
            return
        h = dt / self.substeps
        self.last_substeps[:] = np.where(self._flag, 0, self.substeps)
        for _ in range(self.substeps):
            live = np.flatnonzero(~self._flag)
            if live.size == self.num_envs:
                x_new = self._step_rows(None, self.x, u, h)
            else:
                x_new = self.x.copy()
                if live.size:
                    x_new[live] = self._step_rows(live, self.x[live], u[live], h)
            bad = ~np.all(np.isfinite(x_new), axis=1)
            x_new[bad] = self.x[bad]
            self._flag |= bad
            # Rows flagged now keep their last good state (never a state past the rule).
            c_top, c_bot = self.system.contacts(x_new)
            self._flag |= self.shapes.take_failures()
            self._hold_near(x_new, self.x, c_top, c_bot)

    def _hold_near(self, x_new, x_old, c_top, c_bot) -> None:
        """Adopt x_new with its contacts, holding rows that break the d_z/|d| rule at x_old."""
        d = c_top - c_bot
        near = d[:, 2] < self.singular_ratio * np.linalg.norm(d, axis=1)
        fresh = near & ~self._flag
        self._flag |= near
        x_new[fresh] = x_old[fresh]
        self.x = x_new
        if fresh.any():  # their contacts at the held state
            c_top, c_bot = self.system.contacts(self.x)
        self._c_top, self._c_bot = c_top, c_bot

    def _step_controlled(self, u: np.ndarray, dt: float) -> None:
        """Advance dt under per-env step control: the a-priori rule, else doubling control.

        A live env whose a-priori phase bound φ = |v|·dt·K (module doc) asks for at most
        ``APRIORI_MAX_STEPS`` steps of φ_skip takes them without an error estimate (the cheap
        path: short calls, e.g. a sensor read several times per control period, and slow or
        round bodies).  The other live envs run the loop of
        :meth:`~rollrl.kinematics.base.DriftlessSystem.step_controlled`, one batched doubling
        trial per round over the envs not yet at dt, with the singularity rule's checks and the
        support-solve warm starts of the rows.  The choice is each env's own, so an env's
        truth does not depend on the others in the batch.  On a
        ShapeBatch with the compiled kernels the whole call is one kernel call
        (:meth:`~rollrl.kinematics.plates.Plates.controlled_period`, the same queries per row);
        the numpy code below is the reference and takes the calls the kernel hands back.
        """
        B, tol = self.num_envs, self.step_tolerance
        x = self.x.copy()
        prev = self.x.copy()  # each row's state before its last accepted step
        steps = np.zeros(B, dtype=np.int64)
        live = ~self._flag
        phi = np.linalg.norm(u, axis=1) * dt * self._rate_bound[self.object_index]
        n_pri = np.maximum(np.ceil(phi / phi_skip(tol)), self.substeps).astype(np.int64)
        pri = live & (n_pri <= APRIORI_MAX_STEPS)
        h_max, h_min = dt / self.substeps, dt / self.max_substeps
        res = self.system.controlled_period(self.x, u, dt, pri, n_pri,
                                            self._h_next, h_min, h_max, tol, self._flag,
                                            self.singular_ratio)
        if res is not None:  # the whole call compiled (Plates.controlled_period)
            (self.x, self._c_top, self._c_bot, self.last_substeps, self.last_rounds, self._flag,
             self._h_next) = res
            return
        for j in range(int(n_pri[pri].max(initial=0))):
            rows = np.flatnonzero(pri & (n_pri > j) & ~self._flag)
            if not rows.size:
                break
            x_new = self._step_rows(None if rows.size == B else rows, x[rows], u[rows],
                                    dt / n_pri[rows])
            bad = ~np.all(np.isfinite(x_new), axis=1)
            self._flag[rows[bad]] = True
            self._flag |= self.shapes.take_failures()
            ok = rows[~self._flag[rows]]
            prev[ok] = x[ok]
            x[ok] = x_new[~self._flag[rows]]
            steps[ok] += 1
        h = np.clip(self._h_next, h_min, h_max)
        t = np.zeros(B)
        active = np.flatnonzero(live & ~pri)
        self.last_rounds = 0
        while active.size:
            self.last_rounds += 1
            rest = dt - t[active]
            ha = np.minimum(h[active], rest)
            ha = np.where(rest - ha < 1e-3 * ha, rest, ha)  # no sliver at the end
            fine, err = self._trial_rows(active, x[active], u[active], ha)
            self._flag |= self.shapes.take_failures()
            bad = ~np.all(np.isfinite(fine), axis=1)
            self._flag[active[bad]] = True
            allowed = tol * ha / dt
            ok = ((err <= allowed) | (ha <= h_min * (1 + 1e-9))) & ~self._flag[active]
            acc = active[ok]
            prev[acc] = x[acc]
            x[acc] = fine[ok]
            t[acc] += ha[ok]
            t[acc] = np.where(dt - t[acc] <= 1e-12 * dt, dt, t[acc])
            steps[acc] += 1
            # A step cut short by the end of dt keeps the earlier proposal.
            keep = ok & (ha < h[active] * (1 - 1e-12))
            h[active] = np.where(keep, h[active], np.maximum(propose_step(ha, err, allowed),
                                                             h_min))
            active = active[(t[active] < dt) & ~self._flag[active]]
        self._h_next = np.where(pri, self._h_next, h)
        self.last_substeps = steps
        c_top, c_bot = self.system.contacts(x)
        self._flag |= self.shapes.take_failures()
        self._hold_near(x, prev, c_top, c_bot)

    def _trial_rows(self, rows, x, u, h) -> tuple[np.ndarray, np.ndarray]:
        """One doubling trial of rows (steps h [k]): (two half steps [k, 17], ε [k]).

        Bisects the rows when the model raises singular; a singular row is flagged and
        returned unchanged with ε = 0.
        """
        if rows.size == self.num_envs:
            system = self.system
        else:
            system = Plates(self.shapes.subset(rows), min_gap_ratio=self.system.min_gap_ratio)
        try:
            fine, err = system.doubling_step(x, u, h)
        except SingularConfigurationError:
            if x.shape[0] == 1:
                self._flag[rows] = True
                return x.copy(), np.zeros(1)
            k = x.shape[0] // 2
            a = self._trial_rows(rows[:k], x[:k], u[:k], h[:k])
            b = self._trial_rows(rows[k:], x[k:], u[k:], h[k:])
            return np.concatenate([a[0], b[0]]), np.concatenate([a[1], b[1]])
        if rows.size != self.num_envs:
            self.shapes.merge(rows, system.surface)
        return fine, err

    def _step_rows(self, rows, x, u, dt) -> np.ndarray:
        """One CF4 step of rows (None: all); bisect the rows when the model raises singular.

        ``dt`` is a float or a step per row.
        """
        if rows is None:
            system = self.system
        else:
            system = Plates(self.shapes.subset(rows), min_gap_ratio=self.system.min_gap_ratio)
        try:
            out = system.step(x, u, dt, 1, validate=False)
        except SingularConfigurationError:
            rows = np.arange(self.num_envs) if rows is None else rows
            if x.shape[0] == 1:
                self._flag[rows] = True
                return x.copy()
            h = x.shape[0] // 2
            dt = np.broadcast_to(np.asarray(dt, dtype=np.float64), (x.shape[0],))
            return np.concatenate([
                self._step_rows(rows[:h], x[:h], u[:h], dt[:h]),
                self._step_rows(rows[h:], x[h:], u[h:], dt[h:]),
            ])
        if rows is not None:
            self.shapes.merge(rows, system.surface)
        return out

    def _check(self, rows) -> None:
        d = self._c_top[rows] - self._c_bot[rows]
        near = d[:, 2] < self.singular_ratio * np.linalg.norm(d, axis=1)
        self._flag[rows] |= near

    def rotation(self) -> np.ndarray:
        """R, [B, 3, 3] (a copy)."""
        return self.x[:, :9].reshape(-1, 3, 3).copy()

    def orientation(self) -> np.ndarray:
        """Orientations q = (w, x, y, z), w ≥ 0, [B, 4]."""
        return matrix_to_quat(self.x[:, :9].reshape(-1, 3, 3))

    def position(self) -> np.ndarray:
        """o, [B, 3] (m)."""
        return self.x[:, 9:12].copy()

    def plate_position(self) -> np.ndarray:
        """p_top = (x, y, g), [B, 3] (m)."""
        return self.x[:, 12:15].copy()

    def contacts(self) -> tuple[np.ndarray, np.ndarray]:
        """(c_top, c_bot), [B, 3] each (m)."""
        return self._c_top.copy(), self._c_bot.copy()

    def wrench(self) -> tuple[np.ndarray, np.ndarray]:
        """Quasi-static squeeze wrench: F = f_g d/d_z, M = (c_top − p_top) × F."""
        F = squeeze_force(self._c_top, self._c_bot, self.grasp_force)
        return F, cross(self._c_top - self.x[:, 12:15], F)

    def singular(self) -> np.ndarray:
        """Envs flagged by the singularity rule since their reset, bool [B]."""
        return self._flag.copy()

    def state(self) -> np.ndarray:
        """States in the Plates layout, [B, 17] (a copy)."""
        return self.x.copy()


class MuJoCoPhysics:
    """The MuJoCo backend: one :class:`~rollrl.envs.mujoco_gripper.MuJoCoGripper` per sub-env.

    MuJoCo simulates one gripper per model, so this backend steps its sub-envs in a Python loop
    (it is for evaluating policies and checking the analytic model, not for 10⁵ steps/s).  A
    sub-env builds a model for each object it is given and keeps it for later episodes.

    Singularity rule, as for every backend: d_z/|d| of MuJoCo's contact points below
    ``singular_ratio``, a lost contact, or a diverged simulation flags the sub-env; it is held
    (not stepped) until its next reset.

    Args:
        num_envs: B.
        objects: the bodies envs may hold (their true surfaces become MuJoCo geoms or meshes).
        grasp_force: f_g, N.
        timestep: MuJoCo's time step (s); the env's dt must be a whole multiple of it.
        config: :class:`~rollrl.envs.mujoco_gripper.MuJoCoGripperConfig`, or None.
        singular_ratio: the rule's threshold on d_z/|d|.
    """

    def __init__(self, num_envs: int, objects: Sequence[RollingObject], grasp_force: float = 5.0,
                 timestep: float = 1e-3, config=None, singular_ratio: float = 0.05):
        if int(num_envs) < 1:
            raise InvalidInputError(f"num_envs must be ≥ 1, got {num_envs}")
        if not 0.0 < singular_ratio < 1.0:
            raise InvalidInputError(f"singular_ratio must be in (0, 1), got {singular_ratio}")
        self.num_envs = B = int(num_envs)
        self.objects = tuple(objects)
        self.grasp_force = positive("grasp_force", grasp_force)
        self.timestep = positive("timestep", timestep)
        self.config = config
        self.singular_ratio = float(singular_ratio)
        self.object_index = np.zeros(B, dtype=np.int64)
        self._sims: list[dict] = [{} for _ in range(B)]
        self._flag = np.zeros(B, dtype=bool)
        self._x = np.zeros((B, 17))
        self._x[:, :9] = np.eye(3).ravel()
        self._c_top = np.zeros((B, 3))
        self._c_bot = np.zeros((B, 3))
        self._F = np.zeros((B, 3))
        self._M = np.zeros((B, 3))

    def _sim(self, row: int, obj: int):
        from rollrl.envs.mujoco_gripper import MuJoCoGripper

        sims = self._sims[row]
        if obj not in sims:
            sims[obj] = MuJoCoGripper(self.objects[obj].surface, self.grasp_force, self.timestep,
                                      self.config)
        return sims[obj]

    def _read(self, row: int) -> None:
        """Copy sub-env ``row``'s readouts; flag it on a lost contact or the d_z/|d| rule.

        A lost contact keeps the last contact points (MuJoCo reports none), so every readout
        stays finite.
        """
        sim = self._sim(row, int(self.object_index[row]))
        self._x[row] = sim.state()
        wrench = sim.wrench()
        self._F[row], self._M[row] = wrench.force, wrench.torque
        contacts = sim.contacts()
        c_top, c_bot = contacts.upper.point, contacts.lower.point
        if not (np.all(np.isfinite(c_top)) and np.all(np.isfinite(c_bot))):
            self._flag[row] = True
            return
        d = c_top - c_bot
        if d[2] < self.singular_ratio * np.linalg.norm(d):
            self._flag[row] = True
        self._c_top[row], self._c_bot[row] = c_top, c_bot

    def reset(self, rows, orientation, position_xy, objects) -> None:
        """Place objects in sub-envs ``rows`` and settle their grasps (see GripperPhysics)."""
        from rollrl.envs.mujoco_gripper import PhysicsDivergenceError

        objects = np.asarray(objects, dtype=np.int64)
        for i, r in enumerate(np.asarray(rows, dtype=np.int64).tolist()):
            if not 0 <= objects[i] < len(self.objects):
                raise InvalidInputError(
                    f"object index must be in [0, {len(self.objects)}), got {objects[i]}"
                )
            self.object_index[r] = objects[i]
            self._flag[r] = False
            try:
                self._sim(r, int(objects[i])).reset(orientation[i], position_xy[i])
            except PhysicsDivergenceError:
                self._flag[r] = True
                continue
            self._read(r)

    def step(self, plate_velocity, dt: float) -> None:
        """Move every unflagged sub-env's upper plate at v [B, 2] (m/s) for dt seconds."""
        from rollrl.envs.mujoco_gripper import PhysicsDivergenceError

        v = np.asarray(plate_velocity, dtype=np.float64)
        for r in np.flatnonzero(~self._flag).tolist():
            try:
                self._sim(r, int(self.object_index[r])).step(v[r], dt)
            except PhysicsDivergenceError:
                self._flag[r] = True
                continue
            self._read(r)

    def rotation(self) -> np.ndarray:
        """R, [B, 3, 3]."""
        return self._x[:, :9].reshape(-1, 3, 3).copy()

    def orientation(self) -> np.ndarray:
        """Orientations q = (w, x, y, z), w ≥ 0, [B, 4]."""
        return matrix_to_quat(self._x[:, :9].reshape(-1, 3, 3))

    def position(self) -> np.ndarray:
        """o, [B, 3] (m)."""
        return self._x[:, 9:12].copy()

    def plate_position(self) -> np.ndarray:
        """p_top = (x, y, g), [B, 3] (m); g is MuJoCo's face-to-face gap."""
        return self._x[:, 12:15].copy()

    def contacts(self) -> tuple[np.ndarray, np.ndarray]:
        """MuJoCo's (c_top, c_bot), [B, 3] each (m)."""
        return self._c_top.copy(), self._c_bot.copy()

    def wrench(self) -> tuple[np.ndarray, np.ndarray]:
        """The simulated F/T reading: force on the upper plate and torque about its face centre."""
        return self._F.copy(), self._M.copy()

    def singular(self) -> np.ndarray:
        """Sub-envs flagged by the rule since their reset, bool [B]."""
        return self._flag.copy()

    def state(self) -> np.ndarray:
        """States in the Plates layout, [B, 17]."""
        return self._x.copy()
