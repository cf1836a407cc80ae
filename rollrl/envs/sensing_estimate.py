"""The sensing estimate of a rolling env: what PlateRoll observes instead of the truth.

Notation: as :mod:`rollrl.envs.task` (R, R₀, R̂, ô) and :mod:`rollrl.envs.physics` (c_top,
c_bot, d, p_top, wrench (F, M)).  B is the number of sub-envs; every array is batched over B on
its first axis.  The estimate's frame is the world axes at the episode start with its origin at
the midpoint of the first located contacts, so R̂ estimates R R₀ᵀ.

Each control step of dt runs k = round(dt·sensor_rate) sensor periods (:class:`SensingConfig`);
after each, the physics' wrench goes through the six-axis F/T sensor model
(:class:`~rollrl.sensing.ForceTorqueSensor`, by default the ATI Nano17's noise), which locates
both contacts; :class:`~rollrl.sensing.PoseIntegrator` integrates R̂ from the step's readings
and the commanded plate motion at fourth order, and optionally
:func:`~rollrl.sensing.correction.correct_pose` corrects it on the reconstruction; the last
reading's body-frame samples feed the streaming reconstruction
(:class:`~rollrl.reconstruction.streaming.SHStatistics`) and the coverage
(:class:`~rollrl.sensing.DirectionCoverage`).  :class:`SensingEstimate` holds that state for
B sub-envs; :class:`~rollrl.envs.core.RollingCore` owns one (PlateRoll without
``privileged``) and observes it.

Randomness: the sensor noise of sub-env b in a step comes from its counter-based stream
(key_b, counter_b) (:mod:`rollrl.envs._streams`), independent of the other sub-envs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rollrl.envs import _streams
from rollrl.envs.physics import GripperPhysics
from rollrl.errors import InvalidInputError, RollrlError

__all__ = ["SensingConfig", "SensingEstimate", "drift_envelope"]


PLANNER_SHAPES = ("harmonics", "ellipsoid")
"""The bodies a sensing env's planners can plan on (:attr:`SensingConfig.planner_shape`)."""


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
    planner_shape: str = "harmonics"
    """The body the planners of a sensing env plan on (:meth:`SensingEstimate.surface`; the
    observation is the same either way): ``harmonics``, the streaming radial fit where it is
    convex, else a sphere of its mean radius; ``ellipsoid``, the ellipsoid whose support map
    best passes through every located contact with its plate's normal
    (:func:`~rollrl.reconstruction.ellipsoid_fit.fit_ellipsoid`: convex from the first
    reading, closed-form support map)."""
    ellipsoid_prior: float = 0.1
    """The ellipsoid fit's pull towards the sphere of the contacts' mean height
    (``prior_weight``; 0.1: on the long held-out ellipsoids, fitted to the true contacts of the
    headline agent's own rolling, 0.7–2.2 % off over the whole sphere after 8 steps against
    4.7–12 % at 1, ``benchmarks/diagnose_shape_representation.py --stream``)."""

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
        if self.planner_shape not in PLANNER_SHAPES:
            raise InvalidInputError(f"planner_shape must be one of {', '.join(PLANNER_SHAPES)}, "
                                    f"got {self.planner_shape!r}")
        if not (np.isfinite(self.ellipsoid_prior) and self.ellipsoid_prior > 0):
            raise InvalidInputError(f"ellipsoid_prior must be a finite number > 0, got "
                                    f"{self.ellipsoid_prior!r}")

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
    a sub-env does not depend on the other sub-envs; ``begin`` starts a step's draws.  With
    ``readings`` = k set, a draw of shape [B, k, ...] is the k readings of a step at once:
    reading j's part is what the j-th of k successive single-reading draws would give, each
    reading taking ``draws`` calls (:data:`~rollrl.sensing.ForceTorqueSensor.NOISE_DRAWS`).
    """

    def __init__(self, num_envs: int):
        self.key = np.zeros(num_envs, dtype=np.uint64)
        self.counter = np.zeros(num_envs, dtype=np.uint64)
        self.call = 0
        self.readings: int | None = None
        self.draws = 1
        self._first = 0  # self.call before the batched readings

    def begin(self, key: np.ndarray, counter: np.ndarray) -> None:
        self.key, self.counter, self.call = key, counter, 0

    def begin_readings(self, k: int, draws: int) -> None:
        """The next draws are k readings of ``draws`` calls each, batched ([B, k, ...])."""
        self.readings, self.draws, self._first = int(k), int(draws), self.call

    def end_readings(self) -> None:
        """Back to single draws, after the k readings' calls."""
        self.call = self._first + self.readings * self.draws
        self.readings = None

    def standard_normal(self, shape) -> np.ndarray:
        shape = tuple(np.atleast_1d(shape))
        self.call += 1
        if self.readings is None:
            n = int(np.prod(shape[1:])) if len(shape) > 1 else 1
            z = _streams.normal(self.key, self.counter, _streams.NOISE_STREAM + 16 * self.call, n)
            return z.reshape(shape)
        k = self.readings
        if len(shape) < 2 or shape[1] != k or self.call - self._first > self.draws:
            raise RollrlError(f"_RowNormals: a batched draw of {k} readings must have shape "
                              f"[B, {k}, ...] and come within its {self.draws} calls, got "
                              f"{shape} as call {self.call - self._first}")
        n = int(np.prod(shape[2:]))
        calls = self._first + self.draws * np.arange(k) + (self.call - self._first)
        z = _streams.normal(self.key, self.counter, _streams.NOISE_STREAM + 16 * calls, n)
        return z.reshape(shape)


class SensingEstimate:
    """The F/T sensor, pose integration, streaming reconstruction and coverage of B sub-envs.

    With the optional pose correction (:class:`SensingConfig`); the module doc has the flow.

    Args:
        num_envs: B.
        config: the sensing settings.
        noise: the F/T sensor's :class:`~rollrl.sensing.SensorNoise` (None: noise-free).
    """

    def __init__(self, num_envs: int, config: SensingConfig, noise=None):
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
        self._readings: tuple[np.ndarray, ...] | None = None  # the current step's readings
        self.P = np.zeros((B, 6, 6))  # covariance of the pose estimate (δθ, δo), rad², m²
        self.residual = np.zeros(B)  # the last correction's normalized residual (0: none)
        # Step at which each coverage direction was first covered (a large number: not yet).
        self.first_seen = np.full(self.coverage.covered.shape, np.iinfo(np.int64).max // 2)
        self.corrections = np.zeros(B, dtype=np.int64)  # accepted updates this episode
        # The located contacts and their normals in the estimate's body frame, kept for the
        # ellipsoid planners' model only ([B, capacity, 2, 3], grown by doubling).
        self._keep = config.planner_shape == "ellipsoid"
        self._contacts = np.zeros((B, 64 if self._keep else 0, 2, 3))
        self._normals = np.zeros_like(self._contacts)
        self._kept = np.zeros(B, dtype=np.int64)

    def begin_step(self, key, counter) -> None:
        """Start the noise draws of a control step (all its readings) for keys/counters [k]."""
        self.noise.begin(key, counter)

    def _measure(self, physics: GripperPhysics, rows=None):
        """Read the F/T sensor of rows (all if None) and locate their contacts (one reading)."""
        F, M = physics.wrench()
        s = physics.plate_position()
        if rows is not None:
            F, M, s = F[rows], M[rows], s[rows]
        est = self._locate(F, M, s)
        ok = est.valid
        dst = np.flatnonzero(ok) if rows is None else rows[ok]
        self.upper[dst], self.lower[dst] = est.upper[ok], est.lower[ok]
        return est

    def _locate(self, F, M, s):
        """The sensor model and contact location of wrenches (F, M) [..., 3] at plates s.

        F, M, s [n, 3] are one reading; [B, k, 3] the k readings of a step at once (the noise
        of reading j is the j-th of k successive readings' draws of the step's stream,
        :meth:`begin_step`, so every reading of a sub-env has its own draws).
        """
        FF = np.sum(F * F, axis=-1, keepdims=True)
        axis_point = s + np.cross(F, M) / np.where(FF > 0, FF, 1.0)  # on the wrench axis
        if F.ndim == 3:
            self.noise.begin_readings(F.shape[1], self.sensor.NOISE_DRAWS)
        try:
            reading = self.sensor.measure(s, axis_point, F)
        finally:
            if F.ndim == 3:
                self.noise.end_readings()
        return self.sensor.locate_contacts(reading, s, s[..., 2])

    def reset(self, rows, physics: GripperPhysics, key, counter) -> None:
        """Start the estimate of sub-envs ``rows`` (int [k]) from a first reading.

        key, counter [B]: the noise streams (rows' entries are used).  R̂ starts at the
        identity at the midpoint of the located contacts, P at zero (the estimate's frame is
        its start pose), and the reconstruction, its map and the coverage empty but for the
        first reading's samples.
        """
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
        self._kept[mask] = 0
        self.stats.reset(mask)
        self.anchor.reset(mask)
        self.anchor_f[mask] = 0.0
        self.known[mask] = False
        self.coverage.reset(mask)
        valid = np.zeros(physics.num_envs, dtype=bool)
        valid[rows[est.valid]] = True
        self._add(valid)
        self._refit(rows, physics)

    def advance(self, physics: GripperPhysics, v: np.ndarray, dt: float, k: int, key, counter,
                t: np.ndarray) -> None:
        """Move the plates at v [B, 2] for one control step of dt, sensing k times.

        k physics calls of h = dt/k, each followed by an F/T reading: the wrench and plate
        position after each period are kept and read by the sensor all at once (:meth:`read`;
        the readings do not feed back into the physics); the plate velocity (v, ġ) of each
        period (ġ from the measured gap) is zero for a sub-env that the singularity rule
        stopped, whose plate no longer moves.  Then :meth:`end_step`
        integrates the pose over the k readings and feeds the step's last one to the
        reconstruction and the coverage, refitting the rows whose step count t [B] (after this
        step) is a multiple of ``shape_every``.  key, counter [B]: the step's noise streams.
        """
        h = dt / k
        self.begin_step(key, counter)
        B = physics.num_envs
        F, M, s, v_up = (np.empty((B, k, 3)) for _ in range(4))
        for j in range(k):  # sequential in time; batched over the sub-envs
            live = ~physics.singular()[:, None]
            gap0 = physics.plate_position()[:, 2]
            physics.step(v, h)
            s[:, j] = physics.plate_position()
            v_up[:, j] = np.concatenate([v, ((s[:, j, 2] - gap0) / h)[:, None]], axis=1) * live
            F[:, j], M[:, j] = physics.wrench()
        self.read(F, M, s, v_up)
        refit = np.flatnonzero(t % self.config.shape_every == 0)
        self.end_step(physics, h, refit, t)

    def surface(self, row: int):
        """The body the planners of sub-env ``row`` plan on, in the estimate's frame.

        By :attr:`SensingConfig.planner_shape`: the radial fit, if it exists and is convex, else
        a sphere of the mean sample radius (at least 1 mm); or the ellipsoid fitted to every
        located contact of the episode so far and its plate's normal.
        """
        from rollrl.geometry import Sphere

        if self._keep and self._kept[row] > 0:
            from rollrl.reconstruction.ellipsoid_fit import fit_ellipsoid

            k = self._kept[row]
            fit = fit_ellipsoid(self._contacts[row:row + 1, :k].reshape(1, -1, 3),
                                self._normals[row:row + 1, :k].reshape(1, -1, 3),
                                prior_weight=self.config.ellipsoid_prior)
            return fit.surface(0, name=f"the ellipsoid fitted to {2 * k} contacts")
        try:
            return self.stats.to_surface(row, self.config.shape_lambda, convexity="raise")
        except RollrlError:  # no fit yet, or a non-convex one: a sphere of the mean radius
            r = float(self.coefficients[row, 0] / np.sqrt(4 * np.pi))
            return Sphere(max(r, 1e-3))

    def read(self, F: np.ndarray, M: np.ndarray, s: np.ndarray, v_up: np.ndarray) -> None:
        """A control step's k sensor periods ended: read the sensor, locate the contacts.

        All k readings at once (the sensor model and the location are element-wise, and the
        readings do not feed back into the physics): the last valid located contacts are kept,
        the readings held for :meth:`end_step`.

        Args:
            F: the force on the upper plate after each period, [B, k, 3] (N).
            M: the torque about p_top after each period, [B, k, 3] (N·m).
            s: the upper plate's position p_top after each period, [B, k, 3].
            v_up: the upper plate's velocity over each period, [B, k, 3] (ġ in z).
        """
        est = self._locate(F, M, s)
        valid = est.valid
        k = valid.shape[1]
        rows = np.flatnonzero(valid.any(axis=1))
        last = k - 1 - np.argmax(valid[rows, ::-1], axis=1)  # each row's last valid reading
        self.upper[rows], self.lower[rows] = est.upper[rows, last], est.lower[rows, last]
        self._readings = (est.upper, est.lower, valid, v_up)

    def end_step(self, physics: GripperPhysics, h: float, refit, t: np.ndarray) -> None:
        """Close a control step of k periods of h seconds.

        Integrates the pose over its readings
        (:meth:`~rollrl.sensing.PoseIntegrator.update_readings`), adds the last reading's
        samples to the reconstruction and coverage, refits rows ``refit``; t [B] is the step
        count after this step.
        """
        up, low, valid, v_up = self._readings
        self._readings = None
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
        if self._keep and valid.any():
            rows = np.flatnonzero(valid)
            if self._kept.max() >= self._contacts.shape[1]:  # full: double the capacity
                grow = np.zeros_like(self._contacts)
                self._contacts = np.concatenate([self._contacts, grow], axis=1)
                self._normals = np.concatenate([self._normals, grow], axis=1)
            up = self.pose.R[rows, 2, :]  # the world's +z in the body frame: Rᵀ e_z
            slot = self._kept[rows]
            self._contacts[rows, slot] = pts[rows]
            self._normals[rows, slot] = np.stack([up, -up], axis=1)
            self._kept[rows] += 1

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
