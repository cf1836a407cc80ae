"""Pose correction from the reconstruction: an iterated EKF update of (R, o) on SO(3) × R³.

Notation (docs/design.md §3.2, §3.6–3.7; :mod:`rollrl.sensing.pose`): the estimate (R̂, ô) maps the
estimate's body frame to the world; ρ̂ is the streaming spherical-harmonic fit of the body in
that frame (coefficients f [p], degree N), ρ̄ = f₀₀/√(4π) its mean radius; c₁, c₂ the contacts
located by the F/T sensor on the upper and lower plate; e_z the plates' normal.

If pose and shape were right, the body-frame contacts p₁ = Rᵀ(c₁ − o), p₂ = Rᵀ(c₂ − o) would be
the support points of the fitted body in the directions n = Rᵀe_z and −n: on the surface, with
outward normal N̂(p₁) = n and N̂(p₂) = −n.  The residual, 8 numbers in m,

    r(R, o) = [ρ̂(p̂₁) − |p₁|,  ρ̄ (N̂(p₁) − n),  ρ̂(p̂₂) − |p₂|,  ρ̄ (N̂(p₂) + n)],

measures how far they are from that, with N̂(p) the unit gradient of F(x) = |x| − ρ̂(x/|x|)
(outward for a star-shaped body) at the surface point above p̂.  The pose is perturbed as
R = exp([δθ]×) R̂, o = ô + δo, δ = (δθ, δo) ∈ R⁶, with the dead-reckoned estimate as the prior
δ ~ N(0, P) and r ~ N(0, σ² I): the iterated extended Kalman filter (Bell & Cathey 1993, a
Gauss–Newton method on the MAP cost ‖r(δ)‖²/σ² + δᵀP⁻¹δ) takes

    K_i = P J_iᵀ (J_i P J_iᵀ + σ² I)⁻¹,   δ_{i+1} = K_i (J_i δ_i − r(δ_i)),

J_i = ∂r/∂δ at δ_i (forward differences), and P ← (I − K J) P.  Directions the contacts do not
see (a sphere's rotation, a body's symmetry) keep their prior.  The normalized residual
‖r‖/(σ√8) before and after the update is what a policy may observe; the normalized innovation
squared r₀ᵀ S₀⁻¹ r₀ (S₀ = J₀ P J₀ᵀ + σ² I at the prior) is what a gate should test, since a
drifted prior makes ‖r₀‖ large however good the map.  σ must cover the map's error at the
contacts: below it an update makes the pose worse even on a degree-12 fit of the true body
(benchmarks/diagnose_pose_correction.py).  Batched over sub-envs
(each its own coefficients); no loops over them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rollrl.errors import InvalidInputError
from rollrl.geometry.harmonics import degree_from_count, real_sph_harm
from rollrl.geometry.so3 import exp_so3

_EZ = np.array([0.0, 0.0, 1.0])


def _rho(f: np.ndarray, x: np.ndarray) -> np.ndarray:
    """ρ̂ of each row's coefficients f [n, p] in the directions of points x [n, m, 3] -> [n, m]."""
    N = degree_from_count(f.shape[1])
    u = np.arctan2(x[..., 1], x[..., 0])
    v = np.arctan2(x[..., 2], np.hypot(x[..., 0], x[..., 1]))
    return np.einsum("nmp,np->nm", real_sph_harm(N, u, v).value, f)


def surface_residual_and_normal(f: np.ndarray, p: np.ndarray, step: float = 1e-6):
    """(ρ̂(p̂) − |p| [n, m], outward unit normal N̂ [n, m, 3]) of body-frame points p [n, m, 3].

    N̂ is the gradient of F(x) = |x| − ρ̂(x/|x|) at x = ρ̂(p̂) p̂ by central differences of
    ``step`` (m): error O(step²·ρ̂‴) ≈ 1e-12 relative at 1 µm on a 30 mm body.
    """
    r = np.linalg.norm(p, axis=-1)
    d = p / r[..., None]
    rho = _rho(f, p)
    x = rho[..., None] * d
    e = np.eye(3) * step
    xs = np.concatenate([x[..., None, :] + e, x[..., None, :] - e], axis=-2)  # [n, m, 6, 3]
    n_, m_ = x.shape[:2]
    F = np.linalg.norm(xs, axis=-1) - _rho(f, xs.reshape(n_, m_ * 6, 3)).reshape(n_, m_, 6)
    g = (F[..., :3] - F[..., 3:]) / (2 * step)
    return rho - r, g / np.linalg.norm(g, axis=-1, keepdims=True)


def contact_residual(f: np.ndarray, R: np.ndarray, o: np.ndarray, c_upper: np.ndarray,
                     c_lower: np.ndarray) -> np.ndarray:
    """r(R, o) of the module doc, [n, 8] (m): fits f [n, p], poses R [n, 3, 3], o [n, 3]."""
    c = np.stack([c_upper, c_lower], axis=1) - o[:, None, :]
    p = np.einsum("nji,nkj->nki", R, c)  # Rᵀ(c − o), [n, 2, 3]
    n = np.einsum("nji,j->ni", R, _EZ)  # Rᵀ e_z
    radial, normal = surface_residual_and_normal(f, p)
    scale = (f[:, 0] / np.sqrt(4 * np.pi))[:, None]
    return np.concatenate([
        radial[:, :1], scale * (normal[:, 0] - n), radial[:, 1:], scale * (normal[:, 1] + n)
    ], axis=1)


def _perturbed(R, o, delta):
    return exp_so3(delta[:, :3]) @ R, o + delta[:, 3:]


@dataclass(frozen=True)
class CorrectionResult:
    """One update of n sub-envs.

    Attributes:
        R: corrected rotations [n, 3, 3].
        o: corrected origins [n, 3] (m).
        P: posterior covariance of (δθ, δo) [n, 6, 6] (rad², m²).
        residual_before: ‖r‖/(σ√8) at the prior estimate, [n].
        residual_after: the same at the corrected estimate, [n].
        nis: the normalized innovation squared r₀ᵀ S₀⁻¹ r₀ at the prior, S₀ = J P Jᵀ + σ² I
            [n] (χ² with 8 degrees of freedom where the prior and σ are right): the gate.
    """

    R: np.ndarray
    o: np.ndarray
    P: np.ndarray
    residual_before: np.ndarray
    residual_after: np.ndarray
    nis: np.ndarray


def correct_pose(f, R, o, P, c_upper, c_lower, sigma: float, iterations: int = 3,
                 fd_step: float = 1e-7) -> CorrectionResult:
    """Iterated EKF update of the poses of n sub-envs from their contacts (module doc).

    Args:
        f: each row's fitted coefficients (estimate's body frame), [n, p] (m).
        R: prior rotations R̂ [n, 3, 3].
        o: prior origins ô [n, 3] (m).
        P: prior covariance of δ = (δθ, δo), [n, 6, 6] (rad², m²), symmetric positive
            semi-definite.
        c_upper: located upper contacts [n, 3] (world, m).
        c_lower: located lower contacts [n, 3].
        sigma: standard deviation σ of each residual component (m), one number or one per
            row [n]: the map's error at the contacts plus their location error.  A σ below the
            map's true error makes the update worse than none (diagnose_pose_correction.py).
        iterations: Gauss–Newton iterations.
        fd_step: forward-difference step of the Jacobian (rad; m after scaling by ρ̄).

    Returns:
        A :class:`CorrectionResult`.
    """
    f = np.asarray(f, dtype=np.float64)
    n = f.shape[0]
    sig = np.asarray(sigma, dtype=np.float64)
    if sig.ndim > 1 or (sig.ndim == 1 and sig.shape != (n,)) or not np.all(
            np.isfinite(sig) & (sig > 0)):
        raise InvalidInputError(f"correct_pose: sigma must be a finite number > 0 m or one per "
                                f"row [{n}], got {sigma!r}")
    if int(iterations) < 1:
        raise InvalidInputError(f"correct_pose: iterations must be ≥ 1, got {iterations}")
    sig = np.broadcast_to(sig, (n,))
    scale = f[:, 0] / np.sqrt(4 * np.pi)  # ρ̄ [n]
    steps = np.concatenate([np.full((n, 3), fd_step), fd_step * scale[:, None] * np.ones(3)],
                           axis=1)  # [n, 6]
    s2 = (sig * sig)[:, None, None]
    delta = np.zeros((n, 6))
    nis = None
    r0 = contact_residual(f, R, o, c_upper, c_lower)
    r = r0
    J = np.zeros((n, 8, 6))
    K = np.zeros((n, 6, 8))
    for _ in range(int(iterations)):
        Ri, oi = _perturbed(R, o, delta)
        r = contact_residual(f, Ri, oi, c_upper, c_lower)
        for j in range(6):  # the six pose directions (not a loop over sub-envs)
            dj = delta.copy()
            dj[:, j] += steps[:, j]
            Rj, oj = _perturbed(R, o, dj)
            J[:, :, j] = (contact_residual(f, Rj, oj, c_upper, c_lower) - r) / steps[:, j:j + 1]
        S = J @ P @ np.swapaxes(J, 1, 2) + s2 * np.eye(8)
        K = np.linalg.solve(S, J @ P).swapaxes(1, 2)  # P Jᵀ S⁻¹ (S, P symmetric)
        if nis is None:
            nis = np.einsum("ni,ni->n", r0, np.linalg.solve(S, r0[..., None])[..., 0])
        delta = np.einsum("nij,nj->ni", K, np.einsum("nij,nj->ni", J, delta) - r)
    R1, o1 = _perturbed(R, o, delta)
    r1 = contact_residual(f, R1, o1, c_upper, c_lower)
    P1 = (np.eye(6) - K @ J) @ P
    P1 = 0.5 * (P1 + np.swapaxes(P1, 1, 2))
    norm = sig * np.sqrt(8.0)
    return CorrectionResult(R1, o1, P1, np.linalg.norm(r0, axis=1) / norm,
                            np.linalg.norm(r1, axis=1) / norm, nis)
