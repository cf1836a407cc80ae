"""The batched rolling env: one task definition over a physics backend, B sub-envs as arrays.

Notation: as :mod:`rollrl.envs.task` (R, R₀, R_g, ΔR_g = R_g R₀ᵀ, R̂, E = ΔR_g R̂ᵀ, e, θ, p, δ,
a, v, ℓ) and :mod:`rollrl.envs.physics` (c_top, c_bot, d, p_top, wrench (F, M)).  B is the
number of sub-envs; every array here is batched over B on its first axis.

:class:`RollingCore` holds everything an episode needs (reset distribution, observation,
reward, termination, sensing estimate, in-env planner) and steps all B sub-envs with array
operations; the single gymnasium envs are ``RollingCore(num_envs=1)`` and the vector envs
``RollingCore(num_envs=n)`` with auto-reset, so the three cannot drift apart.

Randomness: sub-env b draws its episode k from the counter-based stream (key_b, k)
(:mod:`rollrl.envs._streams`), so sub-env b of a vector env seeded s reproduces a single env
reset with seed s + b, and a batched reset of any subset needs no loop.

Sensing (PlateRoll without ``privileged``): each control step runs k = round(dt·sensor_rate)
sensor periods (:class:`SensingConfig`); after each, the physics' wrench goes through the
six-axis F/T sensor model (:class:`~rollrl.sensing.ForceTorqueSensor`, by default the ATI
Nano17's noise), which locates both contacts; :class:`~rollrl.sensing.PoseIntegrator`
integrates R̂ (body frame = the world axes at the episode start, origin the midpoint of the
first contacts) from the step's readings and the commanded plate motion at fourth order, and
optionally :func:`~rollrl.sensing.correction.correct_pose` corrects it on the reconstruction;
the last reading's body-frame samples feed the streaming reconstruction
(:class:`~rollrl.reconstruction.streaming.SHStatistics`) and the coverage
(:class:`~rollrl.sensing.DirectionCoverage`).  Nothing of the true state reaches the
observation then; the reward, success and ``info`` use the truth.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from rollrl.dynamics.plates_forces import contact_axis_ratio
from rollrl.envs import _streams
from rollrl.envs.cost_to_go import sphere_cost_to_go
from rollrl.envs.objects import RollingObject
from rollrl.envs.physics import GripperPhysics
from rollrl.envs.planner import InEnvPlanner, PlannerConfig
from rollrl.envs.task import (
    ObservationField,
    ObservationLayout,
    TaskConfig,
    check_start_position,
)
from rollrl.errors import InvalidInputError, RollrlError
from rollrl.geometry.harmonics import degree_from_count
from rollrl.geometry.radial import harmonic_radius, shape_operator
from rollrl.geometry.so3 import exp_so3, matrix_to_quat, quat_to_matrix, quat_to_rotvec
from rollrl.planning import OrientationContactGoal, OrientationGoal

__all__ = ["RESET_OPTIONS", "RollingCore", "SensingConfig"]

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


@dataclass(frozen=True)
class SensingConfig:
    """Settings of the sensing observations (PlateRoll without ``privileged``)."""

    shape_degree: int = 4
    """Degree N of the reconstructed (and observed) ρ: (N + 1)² coefficients (0: the size
    only, a sphere of the mean sample radius)."""
    shape_lambda: float = 1e-7
    """Regularization λ of the streaming fit (docs/design.md §3.7; m = 2 penalty)."""
    shape_every: int = 10
    """Refit the shape every this many steps of an episode (the observation holds the last fit
    in between): a refit rebuilds XᵀX and solves a p × p system per sub-env (~50 µs each)."""
    coverage_subdivisions: int = 2
    """Icosphere level of the coverage directions (2: 162 directions)."""
    coverage_radius: float = float(np.deg2rad(15.0))
    """Angular radius (rad) within which a sample covers a direction."""
    sensor_rate: float = 200.0 / 3.0
    """Rate of the F/T readings (Hz).  A control step of dt is split into
    k = round(dt·sensor_rate) ≥ 1 sensor periods of dt/k: the physics advances one period at a
    time, the sensor is read after each, and the pose is integrated over the readings at fourth
    order (the reconstruction still takes the step's last reading).  200/3 ≈ 66.7 Hz gives
    k = 10 at dt = 0.15 s (15 ms periods, a whole number of MuJoCo's 1 ms steps); 1/dt
    reproduces the control-rate integration of before.  Chosen from the drift-vs-cost
    measurement (README, Sensing): 40 Hz (k = 6) only just meets 0.1 % per radian rolled (p95)
    on aspect-4 bodies, 66.7 Hz meets it six times over; every physics call costs about as
    much as a step, so the env runs at ~1/k of the one-reading speed while the physics
    dominates."""
    pose_correction: bool = False
    """Correct (R̂, ô) with the reconstruction after every step once it has coverage: an
    iterated EKF update from the step's last located contacts
    (:func:`~rollrl.sensing.correction.correct_pose`) against a map of the samples taken while
    the pose was trusted (``correction_trust``).  Off by default: it does not reduce the drift
    in the env yet (docs/results.md, *Pose correction*)."""
    correction_coverage: float = 0.5
    """Coverage from which a sub-env's pose is corrected (its fit must also exist)."""
    correction_sigma: float = 2e-4
    """Least σ of each component of the correction's residual, m; a row's σ is the larger of
    this and its fit's residual standard deviation (the map's error dominates: a σ below it
    makes updates worse than none)."""
    correction_drift: float | None = None
    """Growth of the pose prior between corrections: σ_θ grows by this × the angle rolled
    (rad/rad) and σ_o by this × ρ̄ × the angle rolled (linearly: the drift is systematic).
    None: the integration's measured drift envelope at the step's readings
    (:func:`drift_envelope`, 6 % per radian at one reading per step, 0.019 % at ten)."""
    correction_revisit: int = 10
    """A correction uses a reading only where it closes a loop: the body directions of both
    contacts (at the predicted pose) were first covered at least this many steps ago, so the
    map there was built from samples of an earlier pass (a fresh region is extrapolation, and
    the last steps' samples carry the same drift as the pose)."""
    correction_max_sigma: float = 0.1
    """Largest σ_θ the prior grows to (rad; σ_o to this × ρ̄): the residual is linear in the
    pose only within ~0.1 rad (the contacts' correspondence on the map), and a wider prior lets
    a Gauss–Newton step leave that basin (measured: episodes ending 1–3 rad off without it)."""
    correction_trust: float = 2e-3
    """The correction's map takes a step's samples only while the pose is trusted to this,
    σ_θ·ρ̄ + σ_o ≤ it (m): samples located with a drifted pose would carry the drift into the
    map against which the pose is corrected."""
    correction_gate: float = 3.0
    """Reject an update whose normalized innovation √(rᵀS⁻¹r/8) before it exceeds this, S =
    J P Jᵀ + σ²I the innovation's covariance (a χ² gate against map errors and wrong
    matches; normalizing by σ alone rejected every update once the drift exceeded a few σ)."""
    observe_pose_residual: bool = False
    """Add the observation field ``pose_residual``: the correction's normalized residual
    ‖r‖/(σ√8) after the update and the prior's σ_θ (rad); zeros where not corrected."""

    def __post_init__(self):
        if not 0 <= int(self.shape_degree) <= 10:
            raise InvalidInputError(f"shape_degree must be in [0, 10], got {self.shape_degree}")
        if not self.shape_lambda >= 0:
            raise InvalidInputError(f"shape_lambda must be ≥ 0, got {self.shape_lambda}")
        if int(self.shape_every) < 1:
            raise InvalidInputError(f"shape_every must be ≥ 1, got {self.shape_every}")
        rate = self.sensor_rate
        if isinstance(rate, bool) or not isinstance(rate, int | float | np.number) or not (
                np.isfinite(rate) and rate > 0):
            raise InvalidInputError(f"sensor_rate must be a finite number > 0 (Hz), got {rate!r}")
        if not 0.0 <= self.correction_coverage <= 1.0:
            raise InvalidInputError(f"correction_coverage must be in [0, 1], got "
                                    f"{self.correction_coverage!r}")
        if int(self.correction_revisit) < 1:
            raise InvalidInputError(f"correction_revisit must be ≥ 1, got "
                                    f"{self.correction_revisit!r}")
        for name in ("correction_sigma", "correction_drift", "correction_gate",
                     "correction_trust", "correction_max_sigma"):
            v = getattr(self, name)
            if v is None and name == "correction_drift":
                continue
            if not (np.isfinite(v) and v > 0):
                raise InvalidInputError(f"{name} must be a finite number > 0, got {v!r}")

    def readings_per_step(self, dt: float) -> int:
        """The F/T readings per control step of dt seconds, k = round(dt·sensor_rate).

        Raises:
            InvalidInputError: k < 1 (the rate is below one reading per step) or k > 10⁴.
        """
        k = round(dt * self.sensor_rate)
        if not 1 <= k <= 10_000:
            raise InvalidInputError(
                f"sensor_rate = {self.sensor_rate} Hz gives k = round(dt·rate) = {k} readings per "
                f"control step of dt = {dt} s; it must be in [1, 10000] (rate ≥ {0.5 / dt:.4g} "
                f"Hz)")
        return k


def drift_envelope(k: int) -> float:
    """Drift of the dead-reckoned rotation per radian rolled at k readings per step, rad/rad.

    0.06·k^(−2.5): an envelope of the p95 drift measured on the worst body, the 12.5/15/45 mm
    cigar, by ``benchmarks/bench_sensing.py`` (k = 1: 6.3 %, k = 5: 0.12 %, k = 6: 0.096 %,
    k = 10: 0.017 %; the rule gives 6 %, 0.11 %, 0.068 %, 0.019 %).
    """
    return 0.06 * float(k) ** -2.5


class _RowNormals:
    """A stand-in for the sensor's ``Generator``: standard normals per sub-env stream.

    Row b of a draw of shape [B, ...] comes from (key_b, counter_b, call), so the sensor noise of
    a sub-env does not depend on the other sub-envs; ``begin`` starts a step's draws.
    """

    def __init__(self, num_envs: int):
        self.key = np.zeros(num_envs, dtype=np.uint64)
        self.counter = np.zeros(num_envs, dtype=np.uint64)
        self.call = 0

    def begin(self, key: np.ndarray, counter: np.ndarray) -> None:
        self.key, self.counter, self.call = key, counter, 0

    def standard_normal(self, shape) -> np.ndarray:
        shape = tuple(np.atleast_1d(shape))
        n = int(np.prod(shape[1:])) if len(shape) > 1 else 1
        self.call += 1
        z = _streams.normal(self.key, self.counter, _streams.NOISE_STREAM + 16 * self.call, n)
        return z.reshape(shape)


class _Sensing:
    """Sensor, pose integration, streaming reconstruction and coverage of B sub-envs."""

    def __init__(self, num_envs: int, config: SensingConfig, noise, grasp_force: float):
        from rollrl.reconstruction.streaming import SHStatistics
        from rollrl.sensing import DirectionCoverage, ForceTorqueSensor, PoseIntegrator

        B = num_envs
        self.config = config
        self.sensor = ForceTorqueSensor(noise, seed=0)
        self.noise = _RowNormals(B)
        self.sensor.rng = self.noise
        self.pose = PoseIntegrator(B)
        self.stats = SHStatistics(B, config.shape_degree)
        self.coverage = DirectionCoverage(B, config.coverage_subdivisions, config.coverage_radius)
        self.p = self.stats.p
        # The correction's map: only samples taken while the pose was trusted.
        self.anchor = SHStatistics(B, config.shape_degree)
        self.anchor_f = np.zeros((B, self.p))
        self.known = np.zeros(B, dtype=bool)  # rows whose correction map was given (use_map)
        self.known_sigma = np.zeros(B)
        self.upper = np.zeros((B, 3))  # last valid located contacts
        self.lower = np.zeros((B, 3))
        self.coefficients = np.zeros((B, self.p))
        self._readings: list[tuple[np.ndarray, ...]] = []  # the current step's readings
        self.P = np.zeros((B, 6, 6))  # covariance of the pose estimate (δθ, δo), rad², m²
        self.residual = np.zeros(B)  # the last correction's normalized residual (0: none)
        # Step at which each coverage direction was first covered (a large number: not yet).
        self.first_seen = np.full(self.coverage.covered.shape, np.iinfo(np.int64).max // 2)
        self.corrections = np.zeros(B, dtype=np.int64)  # accepted updates this episode

    def begin_step(self, key, counter) -> None:
        """Start the noise draws of a control step (all its readings) for keys/counters [k]."""
        self.noise.begin(key, counter)

    def _measure(self, physics: GripperPhysics, rows=None):
        """Read the F/T sensor of rows (all if None) and locate their contacts.

        The noise of successive readings within one step comes from successive calls of the
        step's stream (:meth:`begin_step`), so every reading of a sub-env has its own draws.
        """
        F, M = physics.wrench()
        s = physics.plate_position()
        if rows is not None:
            F, M, s = F[rows], M[rows], s[rows]
        FF = np.sum(F * F, axis=1, keepdims=True)
        axis_point = s + np.cross(F, M) / np.where(FF > 0, FF, 1.0)  # on the wrench axis
        reading = self.sensor.measure(s, axis_point, F)
        est = self.sensor.locate_contacts(reading, s, s[:, 2])
        ok = est.valid
        dst = np.flatnonzero(ok) if rows is None else rows[ok]
        self.upper[dst], self.lower[dst] = est.upper[ok], est.lower[ok]
        return est

    def reset(self, rows, physics: GripperPhysics, key, counter) -> None:
        rows = np.asarray(rows)
        self.begin_step(key[rows], counter[rows])
        est = self._measure(physics, rows)
        mask = np.zeros(physics.num_envs, dtype=bool)
        mask[rows] = True
        # A sub-env without a valid first reading starts from the plate geometry: upper contact
        # under the plate's centre, lower contact below it on z = 0.
        bad = rows[~est.valid]
        if bad.size:
            s = physics.plate_position()
            self.upper[bad] = s[bad]
            self.lower[bad] = s[bad] * np.array([1.0, 1.0, 0.0])
        self.pose.reset(mask, self.upper, self.lower)
        self.P[mask] = 0.0  # the estimate's frame is its start pose: known exactly
        self.residual[mask] = 0.0
        self.first_seen[mask] = np.iinfo(np.int64).max // 2
        self.corrections[mask] = 0
        self.stats.reset(mask)
        self.anchor.reset(mask)
        self.anchor_f[mask] = 0.0
        self.known[mask] = False
        self.coverage.reset(mask)
        valid = np.zeros(physics.num_envs, dtype=bool)
        valid[rows[est.valid]] = True
        self._add(valid)
        self._refit(rows, physics)

    def read(self, physics: GripperPhysics, v_up: np.ndarray) -> None:
        """One sensor period ended: read the sensor and locate the contacts (kept for the step).

        Args:
            physics: the backend, after the period.
            v_up: the upper plate's velocity over the period, [B, 3] (ġ in z).
        """
        est = self._measure(physics)
        self._readings.append((est.upper, est.lower, est.valid, v_up))

    def end_step(self, physics: GripperPhysics, h: float, refit, t: np.ndarray) -> None:
        """Close a control step of k periods of h seconds.

        Integrates the pose over its readings
        (:meth:`~rollrl.sensing.PoseIntegrator.update_readings`), adds the last reading's
        samples to the reconstruction and coverage, refits rows ``refit``; t [B] is the step
        count after this step.
        """
        up, low, valid, v_up = (np.stack(a, axis=1) for a in zip(*self._readings, strict=True))
        self._readings = []
        R_before = self.pose.R.copy()
        self.pose.update_readings(up, low, valid, v_up, np.zeros_like(v_up), h)
        if self.config.pose_correction:
            self._correct(R_before, valid[:, -1], t, valid.shape[1])
        was = self.coverage.covered.copy()
        self._add(valid[:, -1])
        if self.config.pose_correction:
            self._add_anchor(valid[:, -1], physics)
        fresh = self.coverage.covered & ~was
        self.first_seen[fresh] = np.broadcast_to(t[:, None], fresh.shape)[fresh]
        if len(refit):
            self._refit(refit, physics)

    def _correct(self, R_before: np.ndarray, valid: np.ndarray, t: np.ndarray, k: int) -> None:
        """Propagate the pose prior over the step; correct the rows that close a loop.

        The prior's error δ = (δθ, δo) is world-frame, so the step's rotation G turns it
        (P ← G P Gᵀ blockwise), and its standard deviation grows *linearly* with the angle
        rolled (σ ← min(σ + c·Δθ, ``correction_max_sigma``): the integration's drift is
        systematic, not a random walk), with c = ``correction_drift`` or the integration's drift
        envelope at k readings per step.
        A row is corrected when its coverage and fit exist, and the body directions of both
        located contacts (at the predicted pose) are within the coverage radius of directions
        first covered ≥ ``correction_revisit`` steps ago; its measurement σ is the fit's own
        residual (at least ``correction_sigma``); the update is kept where the normalized
        innovation passes the gate.
        """
        from rollrl.geometry.so3 import rotation_angle_between
        from rollrl.sensing.correction import correct_pose

        cfg = self.config
        rolled = rotation_angle_between(self.pose.R, R_before)
        radius = np.maximum(self.coefficients[:, 0] / np.sqrt(4 * np.pi), 1e-3)
        G = np.zeros((len(rolled), 6, 6))
        G[:, :3, :3] = G[:, 3:, 3:] = self.pose.R @ np.swapaxes(R_before, 1, 2)
        self.P = G @ self.P @ np.swapaxes(G, 1, 2)
        c_drift = drift_envelope(k) if cfg.correction_drift is None else cfg.correction_drift
        for blk, scale in ((slice(0, 3), 1.0), (slice(3, 6), radius)):
            sd = np.sqrt(np.trace(self.P[:, blk, blk], axis1=1, axis2=2) / 3.0)
            cap = cfg.correction_max_sigma * scale
            grow = np.maximum(np.minimum(sd + c_drift * scale * rolled, cap) ** 2 - sd**2, 0.0)
            self.P[:, blk, blk] += grow[:, None, None] * np.eye(3)
        rows = np.flatnonzero(valid & (self.known | (
            (self.coverage.fraction >= cfg.correction_coverage) & (self.anchor.count >= self.p))))
        if rows.size == 0:
            return
        c = np.stack([self.upper[rows], self.lower[rows]], axis=1) - self.pose.o[rows, None]
        pts = np.einsum("nji,nkj->nki", self.pose.R[rows], c)  # body frame, [n, 2, 3]
        d = pts / np.linalg.norm(pts, axis=-1, keepdims=True)
        near = np.einsum("nki,ji->nkj", d, self.coverage.directions) >= self.coverage.cos_radius
        old = self.first_seen[rows] <= (t[rows] - cfg.correction_revisit)[:, None]  # [n, K]
        revisit = np.all(np.any(near & old[:, None, :], axis=2), axis=1) | self.known[rows]
        rows = rows[revisit]
        if rows.size == 0:
            return
        sigma = np.where(self.known[rows], self.known_sigma[rows],
                         np.maximum(cfg.correction_sigma, self.fit_error(rows)))
        res = correct_pose(self.anchor_f[rows], self.pose.R[rows], self.pose.o[rows],
                           self.P[rows], self.upper[rows], self.lower[rows], sigma)
        # The gate; and the update must fit the contacts better than the prior did (a
        # Gauss–Newton step that lands in another basin of the map raises the residual).
        keep = (np.sqrt(res.nis / 8.0) <= cfg.correction_gate) & (
            res.residual_after < res.residual_before)
        rows = rows[keep]
        self.pose.R[rows], self.pose.o[rows], self.P[rows] = res.R[keep], res.o[keep], res.P[keep]
        self.residual[rows] = res.residual_after[keep]
        self.corrections[rows] += 1

    def fit_error(self, rows: np.ndarray) -> np.ndarray:
        """The fit's residual standard deviation √(RSS/(n − p)) of rows [k] (m), [k].

        RSS = yᵀy − 2fᵀXᵀy + fᵀXᵀXf from the streaming statistics and the current fit f.
        """
        stats, f = self.anchor, self.anchor_f[rows, :self.p]
        if self.anchor_f.shape[1] != self.p:  # a larger given map elsewhere: zero-padded
            f = np.where(self.known[rows, None], 0.0, f)
        b = stats.rho_moments[rows]
        G = stats.gram(rows)
        rss = stats.sum_rho2[rows] - 2 * np.sum(f * b, axis=1) + np.einsum(
            "ni,nij,nj->n", f, G, f)
        dof = np.maximum(stats.count[rows] - self.p, 1.0)
        return np.sqrt(np.maximum(rss, 0.0) / dof)

    def use_map(self, rows, coefficients, sigma) -> None:
        """Correct rows against a given map until their next reset (a known shape).

        Args:
            rows: sub-envs, [k] int.
            coefficients: ρ of each row's body in the *estimate's* frame (the world axes at the
                episode start, origin the midpoint of the first contacts), [k, p'] (m), any
                degree.
            sigma: the map's error (m), one number or [k].
        """
        rows = np.asarray(rows, dtype=np.int64)
        f = np.asarray(coefficients, dtype=np.float64)
        if f.ndim != 2 or f.shape[0] != rows.size:
            raise InvalidInputError(f"use_map: coefficients must be [k = {rows.size}, p], got "
                                    f"{f.shape}")
        sig = np.broadcast_to(np.asarray(sigma, dtype=np.float64), rows.shape)
        if not np.all(np.isfinite(sig) & (sig > 0)):
            raise InvalidInputError(f"use_map: sigma must be finite and > 0 m, got {sigma!r}")
        if f.shape[1] != self.anchor_f.shape[1]:
            grown = np.zeros((self.anchor_f.shape[0], f.shape[1]))
            grown[:, :min(f.shape[1], self.p)] = self.anchor_f[:, :min(f.shape[1], self.p)]
            self.anchor_f = grown
        self.anchor_f[rows] = f
        self.known[rows] = True
        self.known_sigma[rows] = sig

    def _add_anchor(self, valid: np.ndarray, physics: GripperPhysics) -> None:
        """Add the samples of rows whose pose is trusted (σ_θ·ρ̄ + σ_o ≤ correction_trust)."""
        radius = np.maximum(self.coefficients[:, 0] / np.sqrt(4 * np.pi), 1e-3)
        sd_t = np.sqrt(np.trace(self.P[:, :3, :3], axis1=1, axis2=2) / 3.0)
        sd_o = np.sqrt(np.trace(self.P[:, 3:, 3:], axis1=1, axis2=2) / 3.0)
        trusted = valid & ~self.known & (sd_t * radius + sd_o <= self.config.correction_trust)
        if not trusted.any():
            return
        pts, mask = self.pose.body_points(self.upper, self.lower, trusted)
        self.anchor.add(pts, mask)
        rows = np.flatnonzero(trusted & (self.anchor.count >= self.p))
        if rows.size:
            self.anchor_f[rows, :self.p] = self._solve(self.anchor, rows, physics)

    def _add(self, valid: np.ndarray) -> None:
        pts, mask = self.pose.body_points(self.upper, self.lower, valid)
        self.stats.add(pts, mask)
        self.coverage.add(pts, mask)

    def _refit(self, rows: np.ndarray, physics: GripperPhysics) -> None:
        """Refit the shape of rows from their streaming statistics (docs/design.md §3.7).

        At a fixed λ > 0 the fit is the regularized normal equations
        f = (XᵀX + nλD)⁻¹ Xᵀy on the statistics' own XᵀX (``gram``), Xᵀy and D, solved
        directly: the same coefficients as ``SHStatistics.solve(λ)`` (tested), without its
        spectral decomposition (for GCV, dof, RSS), which costs ~5× as much.  λ = 0 uses
        ``solve``.  Rows without a fit (fewer samples than coefficients, as ``solve`` rules)
        observe the sphere of the mean sample radius.
        """
        if rows.size == 0:
            return
        self.coefficients[rows] = self._solve(self.stats, rows, physics)

    def _solve(self, stats, rows: np.ndarray, physics: GripperPhysics) -> np.ndarray:
        """The fit of :meth:`_refit` from ``stats`` at rows, [k, p] (m)."""
        lam = self.config.shape_lambda
        n = stats.count[rows]
        f = np.zeros((rows.size, self.p))
        valid = n >= stats.p
        if lam > 0:
            fit = rows[valid]
            if fit.size:
                A = stats.gram(fit) + (n[valid] * lam)[:, None, None] * np.diag(stats.delta)
                f[valid] = np.linalg.solve(A, stats.rho_moments[fit][..., None])[..., 0]
        else:
            sol = stats.solve(0.0, envs=rows)
            valid = sol.valid
            f[valid] = sol.coefficients[valid]
        bad = ~valid
        if bad.any():
            with np.errstate(invalid="ignore", divide="ignore"):
                r = stats.rho_moments[rows, 0] * np.sqrt(4 * np.pi) / n  # mean ρ
            r = np.where(np.isfinite(r) & (n > 0), r, 0.5 * physics.plate_position()[rows, 2])
            f[bad, 0] = r[bad] * np.sqrt(4 * np.pi)
        return f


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
        object_weights: np.ndarray | None = None,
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
            else _Sensing(B, sensing, sensor_noise, getattr(physics, "grasp_force", 5.0))
        )
        # Sensor periods per control step (one physics call each; 1 without sensing).
        self.readings_per_step = 1 if self.sensing is None else sensing.readings_per_step(task.dt)
        self.shape_degree = shape_degree
        if (world_shape or critic_state) and shape_degree is None:
            raise InvalidInputError("world_shape and critic_state need a body to observe "
                                    "(PlateRoll-v0); this env has no shape")
        self.world_shape = bool(world_shape)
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
            else InEnvPlanner(planner, B, task.dt, task.max_speed, task.success_threshold)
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
            p = (self.shape_degree + 1) ** 2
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
        if self.sensing is not None:
            self.sensing.reset(rows, self.physics, self.key, self._noise_counter())
        self._errors(rows)
        self.prev_error[rows] = self.error[rows]
        self.prev_cost_to_go[rows] = self.cost_to_go[rows]
        self.prev_position_error[rows] = self._position_error(rows)
        self.episode[rows] += np.uint64(1)
        if self.planner is not None:
            self.planner.reset(rows, self.estimated_state(rows),
                               [self.planner_goal(int(r)) for r in rows],
                               [self.planner_model(int(r)) for r in rows])
            self.planner.act(rows, self.estimated_state(rows))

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
                obs[:, L.slices["shape"]] = self._true_shape[self.physics.object_index[sl]]
                obs[:, L.slices["coverage"]] = 1.0
            else:
                s = self.sensing
                obs[:, L.slices["contact_axis"]] = (s.upper[sl] - s.lower[sl]) / ell
                obs[:, L.slices["shape"]] = s.coefficients[sl] / (ell * np.sqrt(4 * np.pi))
                obs[:, L.slices["coverage"]] = s.coverage.fraction[sl][:, None]
                if "pose_residual" in L:
                    sigma_theta = np.sqrt(np.trace(s.P[sl, :3, :3], axis1=1, axis2=2) / 3.0)
                    obs[:, L.slices["pose_residual"]] = np.stack([s.residual[sl], sigma_theta],
                                                                 axis=1)
        if "shape_world" in L:
            if self.sensing is None:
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
        was_singular = self.physics.singular()
        v = a * task.max_speed * ~was_singular[:, None]
        self._advance(v)
        self.travel += np.linalg.norm(v, axis=1) * task.dt
        self.last_action = a
        singular = self.physics.singular()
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
        reward = sum(terms.values())
        self.prev_error = self.error.copy()
        self.prev_cost_to_go = self.cost_to_go.copy()
        self.prev_position_error = pos_err
        terminated = success | singular
        truncated = (self.t >= task.max_steps) & ~terminated
        if self.planner is not None:
            self.planner.act(np.arange(self.num_envs), self.estimated_state())
        info = self.info(success, singular, terms, pos_err)
        return reward, terminated, truncated, info

    def _advance(self, v: np.ndarray) -> None:
        """Move the plates at v [B, 2] for one control step; sense at the sensor's rate.

        Without sensing: one physics call of dt.  With sensing: k = ``readings_per_step`` calls
        of h = dt/k, each followed by an F/T reading; the plate velocity (v, ġ) of each period
        (ġ from the measured gap) is zero for a sub-env that the singularity rule stopped, whose
        plate no longer moves.  Then the pose is integrated over the k readings (fourth order,
        :meth:`~rollrl.sensing.PoseIntegrator.update_readings`) and the step's last reading
        feeds the reconstruction and the coverage.
        """
        task = self.task
        self.t += 1
        if self.sensing is None:
            self.physics.step(v, task.dt)
            return
        k = self.readings_per_step
        h = task.dt / k
        self.sensing.begin_step(self.key, self._noise_counter())
        for _ in range(k):  # sequential in time; batched over the sub-envs
            live = ~self.physics.singular()[:, None]
            gap0 = self.physics.plate_position()[:, 2]
            self.physics.step(v, h)
            gdot = (self.physics.plate_position()[:, 2] - gap0) / h
            self.sensing.read(self.physics, np.concatenate([v, gdot[:, None]], axis=1) * live)
        refit = np.flatnonzero(self.t % self.sensing.config.shape_every == 0)
        self.sensing.end_step(self.physics, h, refit, self.t)

    def info(self, success=None, singular=None, terms=None, pos_err=None) -> dict[str, np.ndarray]:
        """The info arrays of every sub-env (fresh arrays; ground truth where named so)."""
        B = self.num_envs
        if success is None:  # after a reset
            success = self.error < self.task.success_threshold
            if self.task.position_goal:
                success &= self._position_error() < self.task.position_threshold
            singular = self.physics.singular()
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
        zero = np.zeros(B)
        for name in ("reward_progress", "reward_action", "reward_success", "reward_singular"):
            info[name] = zero.copy() if terms is None else terms[name]
        if self.task.position_goal:
            info["reward_position"] = zero.copy() if terms is None else terms["reward_position"]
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

    def planner_goal(self, row: int):
        """The planning goal of sub-env ``row``, in the frame of :meth:`estimated_state`."""
        R = self.R_goal[row] if self.sensing is None else self.goal_rotation[row]
        if self.task.position_goal:
            return OrientationContactGoal(R, self.goal_xy[row], self.task.length_scale)
        return OrientationGoal(R)

    def planner_model(self, row: int):
        """The kinematic model the planner uses for sub-env ``row``.

        The plate–ball's own model; the true surface with privileged observations (an oracle);
        otherwise the current reconstruction, if it exists and is convex, else a sphere of the
        mean sample radius.
        """
        from rollrl.geometry import Sphere
        from rollrl.kinematics.plates import PlateBall, Plates

        system = getattr(self.physics, "system", None)
        if isinstance(system, PlateBall):
            return system
        if self.sensing is None:
            return _plates_for(self.objects[self.physics.object_index[row]].surface)
        try:
            surface = self.sensing.stats.to_surface(row, self.sensing.config.shape_lambda,
                                                    convexity="raise")
            return Plates(surface)
        except RollrlError:  # no fit yet, or a non-convex one: a sphere of the mean radius
            r = float(self.sensing.coefficients[row, 0] / np.sqrt(4 * np.pi))
            return Plates(Sphere(max(r, 1e-3)))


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
