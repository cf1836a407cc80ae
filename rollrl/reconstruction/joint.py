"""Pose and shape estimated together ("rolling SLAM"): loop closures that re-locate the samples.

Notation (docs/design.md §3.6–3.7; :mod:`rollrl.sensing.correction`): per sub-env and step t the
dead-reckoned pose (R̂_t, ô_t) (:class:`~rollrl.sensing.PoseIntegrator`) and the located contacts
c₁, c₂ (world, m); the joint estimate is the dead reckoning plus a world-frame offset
δ_t = (δθ_t, δo_t),

    R̃_t = exp([δθ_t]×) R̂_t,   õ_t = ô_t + δo_t,

and a map ρ̂ of degree N (coefficients f [p]) in the estimate's frame.  Each step:

1. **Prior.**  The step's dead-reckoned rotation G = R̂_t R̂_{t−1}ᵀ turns the offset (δ ← Gδ
   blockwise; the world-frame error turns with the body) and its covariance (P ← G P Gᵀ); the
   standard deviation grows linearly in the angle rolled Δθ, σ ← min(σ + c·Δθ, σ_max) (× ρ̄ for
   σ_o), c the integration's drift per radian (its error is systematic, not a random walk).
2. **Loop closure.**  Where both contacts' body directions at the prior lie within the coverage
   radius of a sample at least ``revisit`` steps old, the iterated EKF of
   :func:`~rollrl.sensing.correct_pose` updates the pose against the map, kept where its
   normalized innovation passes the gate and it lowers the residual (as in the env's
   correction).
3. **Re-location.**  The update's change Δ = δ_t⁺ − δ_t is spread over the steps since the last
   accepted update s < τ ≤ t in proportion to the angle rolled since s (the drift grows with
   it), each share turned back into step τ's world frame: δ_τ += w_τ (G_{τ←t} Δθ, G_{τ←t} Δo),
   w_τ = (a_τ − a_s)/(a_t − a_s), a the cumulative dead-reckoned angle, G_{τ←t} = R̂_τ R̂_tᵀ.
   Every sample is then p_τ = R̃_τᵀ(c_τ − õ_τ) with its own corrected pose.
4. **Map.**  Every ``every`` steps the map is refitted from the re-located samples at least
   ``revisit`` steps old (those of the last steps carry the current pose's drift and would pull
   the update back towards it), by penalized least squares f = (XᵀWX + nλD)⁻¹XᵀWy,
   D = diag([l(l+1)]²) (docs/design.md §3.7), each sample giving its radius and, by default,
   its normal ± R̃_τᵀe_z (:func:`hermite_design`: three rows), weighted by how well its pose
   was known when placed (``weighted``); its measurement σ is the larger of ``min_sigma`` and
   the fit's RMS radial residual.

Why (benchmarks/diagnose_map_error.py, docs/results.md *Pose correction*): on the
12.5/15/45 mm cigar at one reading per step the env's degree-4 map is ≈ 2 mm (radial) and
≈ 10 mm (ρ̄·normal) off at the contacts, most of it from samples located with the drifting pose
(≈ 9 mm displaced); with the true poses a degree-12 fit at λ = 1e-7 is 0.03 / 0.5 mm off at its
own samples but 1.2 / 4.9 mm (p90) at contacts that revisit them — two samples a step leave
gaps between the paths — and 0.45 / 1.8 mm with the normals fitted as well.

**What it does not do (measured, same script, part 4):** with its own map it does not beat
dead reckoning in any variant measured (weighted: no update passes, the estimate is dead
reckoning's; unweighted: worse, 0.49 rad mean against 0.35), and fed the *true* poses the
unweighted variants pull a perfect estimate 0.07–0.35 rad off: the self-built map's error at
revisited contacts is still of the order of σ, and updates every step accumulate its bias.
Against a known degree-12 map the same filter cuts the drift (0.35 → 0.13 rad mean).

Batched over B sub-envs: every operation is on [B, ...] arrays (the refit solves B p × p
systems at once); a step costs O(B·T) for the re-location and, every ``every`` steps, the design
matrix of 2T samples × p harmonics and B solves of p × p.
"""

from __future__ import annotations

import numpy as np

from rollrl.errors import InvalidInputError
from rollrl.geometry.harmonics import n_coefficients, real_sph_harm
from rollrl.geometry.so3 import exp_so3, log_so3, rotation_angle_between
from rollrl.reconstruction.harmonic_fit import penalty_weights
from rollrl.sensing.correction import correct_pose

__all__ = ["RollingSLAM", "hermite_design"]


def hermite_design(points: np.ndarray, normals: np.ndarray, degree: int):
    """Rows of ρ̂ = Σ f_k Y_k that fit a sample's radius *and* its surface normal, linear in f.

    A contact gives a body point p (d = p/|p| at azimuth u, elevation v) and the outward normal
    n there (± the plate normal).  With F(x) = |x| − ρ(x̂), ∇F ∝ d − (ρ_u/cos v · e_u + ρ_v e_v)/ρ
    (e_u = (−sin u, cos u, 0), e_v = (−sin v cos u, −sin v sin u, cos v)), so n ∥ ∇F gives, at
    ρ = |p|,

        ρ(u, v) = |p|,   ρ_u / cos v = −|p| (n·e_u)/(n·d),   ρ_v = −|p| (n·e_v)/(n·d),

    three equations in m.  points, normals [..., 3] -> (X [..., 3, p], y [..., 3]).
    """
    p = np.asarray(points, dtype=np.float64)
    nrm = np.asarray(normals, dtype=np.float64)
    r = np.linalg.norm(p, axis=-1)
    u = np.arctan2(p[..., 1], p[..., 0])
    v = np.arctan2(p[..., 2], np.hypot(p[..., 0], p[..., 1]))
    Y = real_sph_harm(degree, u, v, derivatives=1)
    d = p / r[..., None]
    e_u = np.stack([-np.sin(u), np.cos(u), np.zeros_like(u)], axis=-1)
    e_v = np.stack([-np.sin(v) * np.cos(u), -np.sin(v) * np.sin(u), np.cos(v)], axis=-1)
    nd = np.sum(nrm * d, axis=-1)
    X = np.stack([Y.value, Y.d_u / np.cos(v)[..., None], Y.d_v], axis=-2)
    y = np.stack([r, -r * np.sum(nrm * e_u, axis=-1) / nd, -r * np.sum(nrm * e_v, axis=-1) / nd],
                 axis=-1)
    return X, y


def _positive(name: str, value) -> float:
    v = float(value)
    if not (np.isfinite(v) and v > 0):
        raise InvalidInputError(f"RollingSLAM: {name} must be a finite number > 0, got {value!r}")
    return v


def _count(name: str, value, least: int) -> int:
    if isinstance(value, bool) or int(value) != value or int(value) < least:
        raise InvalidInputError(f"RollingSLAM: {name} must be an integer ≥ {least}, got {value!r}")
    return int(value)


class RollingSLAM:
    """Joint pose–shape estimate of B sub-envs over episodes of at most ``horizon`` steps.

    Args:
        n_envs: B.
        horizon: most steps per episode T (the buffers hold T steps).
        degree: degree N of the map.
        lam: regularization λ of the map's fit (m = 2 penalty).
        every: refit the map every this many steps.
        revisit: a sample closes a loop (and enters the map) once it is this many steps old.
        drift: growth c of the prior's σ per radian rolled (rad/rad); the env's
            ``drift_envelope(k)`` at k readings per step.
        max_sigma: cap of σ_θ (rad; σ_o to this × ρ̄), the residual's linear range.
        gate: largest normalized innovation √(rᵀS⁻¹r/8) of an accepted update.
        min_sigma: least measurement σ (m).
        min_samples: samples the map needs before it is used.
        radius: coverage radius of a sample's body direction (rad).
        relocate: re-locate the samples with the updates (False: each keeps the pose it had
            when taken — the ablation).
        normals: fit each sample's normal too (:func:`hermite_design`; False: radii only).
        weighted: weight a sample by σ²/(σ² + s²), σ = ``min_sigma``, s = σ_θ·ρ̄ + σ_o of the
            pose when it was placed (False: all alike).
    """

    def __init__(self, n_envs: int, horizon: int, *, degree: int = 12, lam: float = 1e-7,
                 every: int = 5, revisit: int = 10, drift: float = 0.06, max_sigma: float = 0.1,
                 gate: float = 3.0, min_sigma: float = 1e-3, min_samples: int = 20,
                 radius: float = float(np.deg2rad(15.0)), relocate: bool = True,
                 normals: bool = True, weighted: bool = True):
        self.n_envs = _count("n_envs", n_envs, 1)
        self.horizon = _count("horizon", horizon, 1)
        self.degree = _count("degree", degree, 0)
        self.p = n_coefficients(self.degree)
        if not (np.isfinite(lam) and lam > 0):
            raise InvalidInputError(f"RollingSLAM: lam must be a finite number > 0, got {lam!r}")
        self.lam = float(lam)
        self.every = _count("every", every, 1)
        self.revisit = _count("revisit", revisit, 1)
        self.min_samples = _count("min_samples", min_samples, 1)
        self.drift = _positive("drift", drift)
        self.max_sigma = _positive("max_sigma", max_sigma)
        self.gate = _positive("gate", gate)
        self.min_sigma = _positive("min_sigma", min_sigma)
        self.cos_radius = float(np.cos(_positive("radius", radius)))
        self.relocate = bool(relocate)
        self.normals = bool(normals)
        self.weighted = bool(weighted)
        self._delta_D = penalty_weights(self.degree, 2.0)
        B, T = self.n_envs, self.horizon
        self.t = np.zeros(B, dtype=np.int64)  # steps taken this episode
        self.C = np.zeros((B, T, 2, 3))  # located contacts (world)
        self.ok = np.zeros((B, T), dtype=bool)
        self.R_dr = np.zeros((B, T, 3, 3))  # dead-reckoned rotation at each step
        self.o_dr = np.zeros((B, T, 3))  # dead-reckoned origin at each step
        self.angle = np.zeros((B, T))  # cumulative dead-reckoned angle rolled a_τ
        self.offset = np.zeros((B, T, 6))  # δ_τ (smoothed)
        self.points = np.zeros((B, T, 2, 3))  # body-frame samples p_τ
        self.spread = np.zeros((B, T))  # σ_θ·ρ̄ + σ_o of the pose when p_τ was placed (m)
        self.delta = np.zeros((B, 6))  # δ at the last step
        self.P = np.zeros((B, 6, 6))
        self.f = np.zeros((B, self.p))
        self.sigma = np.full(B, self.min_sigma)
        self.has_map = np.zeros(B, dtype=bool)
        self.last_fix = np.full(B, -1, dtype=np.int64)  # step of the last accepted update
        self.corrections = np.zeros(B, dtype=np.int64)
        self._R_prev = np.broadcast_to(np.eye(3), (B, 3, 3)).copy()
        self._angle_prev = np.zeros(B)
        self.R = self._R_prev.copy()  # the joint estimate after the last step
        self.o = np.zeros((B, 3))

    def reset(self, mask, R_dr, o_dr) -> None:
        """Start rows ``mask`` [B] at the dead reckoning's start pose (δ = 0, P = 0).

        Args:
            mask: [B] bool.
            R_dr: the dead-reckoned rotations now, [B, 3, 3] (rows outside mask ignored).
            o_dr: the dead-reckoned origins now, [B, 3].
        """
        m = np.asarray(mask, dtype=bool)
        self.t[m] = 0
        self.ok[m] = False
        self.offset[m] = 0.0
        self.delta[m] = 0.0
        self.P[m] = 0.0
        self.f[m] = 0.0
        self.sigma[m] = self.min_sigma
        self.has_map[m] = False
        self.last_fix[m] = -1
        self.corrections[m] = 0
        self._angle_prev[m] = 0.0
        self._R_prev[m] = np.asarray(R_dr)[m]
        self.R[m] = np.asarray(R_dr)[m]
        self.o[m] = np.asarray(o_dr)[m]

    def update(self, R_dr, o_dr, c_upper, c_lower, valid) -> None:
        """Close a step (module doc, 1–4) from the dead reckoning after it and its contacts.

        Args:
            R_dr: dead-reckoned rotations after the step, [B, 3, 3].
            o_dr: dead-reckoned origins, [B, 3] (m).
            c_upper: the step's located upper contacts, [B, 3] (world, m).
            c_lower: located lower contacts, [B, 3].
            valid: [B] bool, contacts located this step.
        """
        R_dr = np.asarray(R_dr, dtype=np.float64)
        o_dr = np.asarray(o_dr, dtype=np.float64)
        valid = np.asarray(valid, dtype=bool)
        B = self.n_envs
        if R_dr.shape != (B, 3, 3) or o_dr.shape != (B, 3) or valid.shape != (B,):
            raise InvalidInputError(f"RollingSLAM.update: R_dr [B={B}, 3, 3], o_dr [B, 3] and "
                                    f"valid [B] expected, got {R_dr.shape}, {o_dr.shape}, "
                                    f"{valid.shape}")
        if np.any(self.t >= self.horizon):
            late = np.flatnonzero(self.t >= self.horizon)
            raise InvalidInputError(f"RollingSLAM.update: rows {late} ran past horizon = "
                                    f"{self.horizon} steps")
        c = np.stack([np.asarray(c_upper, dtype=np.float64),
                      np.asarray(c_lower, dtype=np.float64)], axis=1)
        valid = valid & np.all(np.isfinite(c), axis=(1, 2))
        c = np.where(valid[:, None, None], c, 0.0)
        rows_all = np.arange(B)
        t = self.t.copy()
        # 1. The prior: transport and linear growth.
        G = R_dr @ np.swapaxes(self._R_prev, 1, 2)
        rolled = rotation_angle_between(R_dr, self._R_prev)
        self.delta[:, :3] = np.einsum("bij,bj->bi", G, self.delta[:, :3])
        self.delta[:, 3:] = np.einsum("bij,bj->bi", G, self.delta[:, 3:])
        G6 = np.zeros((B, 6, 6))
        G6[:, :3, :3] = G6[:, 3:, 3:] = G
        self.P = G6 @ self.P @ np.swapaxes(G6, 1, 2)
        radius = np.maximum(np.where(self.has_map, np.abs(self.f[:, 0]) / np.sqrt(4 * np.pi),
                                     np.linalg.norm(c[:, 0] - c[:, 1], axis=1) / 2), 1e-3)
        for blk, scale in ((slice(0, 3), 1.0), (slice(3, 6), radius)):
            sd = np.sqrt(np.trace(self.P[:, blk, blk], axis1=1, axis2=2) / 3.0)
            grow = np.maximum(np.minimum(sd + self.drift * scale * rolled,
                                         self.max_sigma * scale) ** 2 - sd**2, 0.0)
            self.P[:, blk, blk] += grow[:, None, None] * np.eye(3)
        angle = self._angle_prev + rolled
        self.C[rows_all, t] = c
        self.ok[rows_all, t] = valid
        self.R_dr[rows_all, t] = R_dr
        self.o_dr[rows_all, t] = o_dr
        self.angle[rows_all, t] = angle
        R_est = exp_so3(self.delta[:, :3]) @ R_dr
        o_est = o_dr + self.delta[:, 3:]
        # 2. Loop closure where both contacts revisit samples ≥ revisit steps old.
        rows = np.flatnonzero(valid & self.has_map)
        if rows.size:
            p = np.einsum("nji,nkj->nki", R_est[rows], c[rows] - o_est[rows, None])
            d = p / np.linalg.norm(p, axis=-1, keepdims=True)
            old = self.ok[rows] & (np.arange(self.horizon) <= (t[rows] - self.revisit)[:, None])
            q = self.points[rows].reshape(rows.size, -1, 3)
            q = q / np.maximum(np.linalg.norm(q, axis=-1, keepdims=True), 1e-12)
            near = np.einsum("nki,nmi->nkm", d, q) >= self.cos_radius  # [n, 2, 2T]
            near &= np.repeat(old, 2, axis=1)[:, None, :]
            rows = rows[np.all(np.any(near, axis=2), axis=1)]
        if rows.size:
            res = correct_pose(self.f[rows], R_est[rows], o_est[rows], self.P[rows],
                               c[rows, 0], c[rows, 1], self.sigma[rows])
            keep = (np.sqrt(res.nis / 8.0) <= self.gate) & (
                res.residual_after < res.residual_before)
            rows, Rn, on, Pn = rows[keep], res.R[keep], res.o[keep], res.P[keep]
            if rows.size:
                new = np.concatenate([log_so3(Rn @ np.swapaxes(R_dr[rows], 1, 2)),
                                      on - o_dr[rows]], axis=1)
                change = new - self.delta[rows]
                if self.relocate:
                    self._spread(rows, t[rows], change)
                self.delta[rows] = new
                self.P[rows] = Pn
                R_est[rows], o_est[rows] = Rn, on
                self.last_fix[rows] = t[rows]
                self.corrections[rows] += 1
        self.offset[rows_all, t] = self.delta
        self.spread[rows_all, t] = radius * np.sqrt(np.trace(self.P[:, :3, :3], axis1=1, axis2=2)
                                                    / 3.0) + np.sqrt(
            np.trace(self.P[:, 3:, 3:], axis1=1, axis2=2) / 3.0)
        self.points[rows_all, t] = np.einsum("bji,bkj->bki", R_est, c - o_est[:, None])
        self.R, self.o = R_est, o_est
        self._R_prev, self._angle_prev = R_dr.copy(), angle
        self.t += 1
        # 4. The map, every ``every`` steps.
        due = self.t % self.every == 0
        if due.any():
            self._refit(np.flatnonzero(due))

    def _spread(self, rows: np.ndarray, t: np.ndarray, change: np.ndarray) -> None:
        """Step 3 of the module doc for rows [n] whose update at step t [n] changed δ by [n, 6]."""
        tau = np.arange(self.horizon)
        s = self.last_fix[rows]
        a = self.angle[rows]  # [n, T]
        a_s = np.where(s >= 0, a[np.arange(rows.size), np.maximum(s, 0)], 0.0)
        a_t = a[np.arange(rows.size), t]
        span = (tau > s[:, None]) & (tau <= t[:, None])
        with np.errstate(invalid="ignore", divide="ignore"):
            w = np.where((a_t - a_s)[:, None] > 1e-12, (a - a_s[:, None]) / (a_t - a_s)[:, None],
                         (tau - s[:, None]) / np.maximum(t - s, 1)[:, None])
        w = np.where(span, np.clip(w, 0.0, 1.0), 0.0)
        back = self.R_dr[rows] @ np.swapaxes(self.R_dr[rows, t], 1, 2)[:, None]  # G_{τ←t}
        share = np.concatenate([np.einsum("ntij,nj->nti", back, change[:, :3]),
                                np.einsum("ntij,nj->nti", back, change[:, 3:])], axis=2)
        self.offset[rows] += w[..., None] * share
        # The samples of the spread steps at their new poses.
        Rt = exp_so3(self.offset[rows, :, :3]) @ self.R_dr[rows]  # [n, T, 3, 3]
        ot = self.o_dr[rows] + self.offset[rows, :, 3:]
        pts = np.einsum("ntji,ntkj->ntki", Rt, self.C[rows] - ot[:, :, None])
        self.points[rows] = np.where(span[..., None, None], pts, self.points[rows])

    def _refit(self, rows: np.ndarray) -> None:
        """Step 4 of the module doc for rows [n]."""
        T = self.horizon
        old = self.ok[rows] & (np.arange(T) <= (self.t[rows] - 1 - self.revisit)[:, None])
        mask = np.repeat(old, 2, axis=1)  # [n, 2T]
        pts = self.points[rows].reshape(rows.size, 2 * T, 3)
        r = np.linalg.norm(pts, axis=-1)
        safe = np.where(mask[..., None], pts, np.array([1.0, 0.0, 0.0]))
        if self.weighted:
            sd = np.repeat(self.spread[rows], 2, axis=1)
            wt = np.where(mask, self.min_sigma**2 / (self.min_sigma**2 + sd**2), 0.0)
        else:
            wt = mask.astype(np.float64)
        if self.normals:  # each sample's normal: ± R̃_τᵀ e_z, the plates' normal
            Rt = exp_so3(self.offset[rows, :, :3]) @ self.R_dr[rows]  # [n, T, 3, 3]
            nz = np.stack([Rt[:, :, 2, :], -Rt[:, :, 2, :]], axis=2).reshape(rows.size, 2 * T, 3)
            nz = np.where(mask[..., None], nz, safe)  # unused buffer rows: a harmless sample
            X, y = hermite_design(safe, nz, self.degree)  # [n, 2T, 3, p], [n, 2T, 3]
            X = (X * np.sqrt(wt)[..., None, None]).reshape(rows.size, 6 * T, self.p)
            y = (np.where(mask[..., None], y, 0.0) * np.sqrt(wt)[..., None]).reshape(
                rows.size, 6 * T)
        else:
            u = np.arctan2(safe[..., 1], safe[..., 0])
            v = np.arctan2(safe[..., 2], np.hypot(safe[..., 0], safe[..., 1]))
            X = real_sph_harm(self.degree, u, v).value * np.sqrt(wt)[..., None]
            y = np.where(mask, r, 0.0) * np.sqrt(wt)
        n = wt.sum(axis=1)
        A = np.einsum("nmi,nmj->nij", X, X) + (n * self.lam)[:, None, None] * np.diag(
            self._delta_D)
        A += (n <= 0)[:, None, None] * np.eye(self.p)  # an empty map stays zero
        f = np.linalg.solve(A, np.einsum("nmi,nm->ni", X, y)[..., None])[..., 0]
        resid = np.einsum("nmi,ni->nm", X, f) - y  # zero where the weight is
        if self.normals:
            resid = resid.reshape(rows.size, 2 * T, 3)[..., 0]  # the radial rows
        rms = np.sqrt(np.sum(resid**2, axis=1) / np.maximum(n, 1e-12))
        ready = n >= self.min_samples
        self.f[rows[ready]] = f[ready]
        self.sigma[rows[ready]] = np.maximum(self.min_sigma, rms[ready])
        self.has_map[rows] = ready
