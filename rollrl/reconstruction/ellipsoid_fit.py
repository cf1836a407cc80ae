"""The ellipsoid whose support map best passes through located contacts, batched.

Notation (docs/design.md §3.7; :class:`~rollrl.reconstruction.quadric.FittedEllipsoid`):

- x_i: a body-frame contact point (m), n_i the body's outward unit normal there (the plate's
  normal turned into the body frame by the pose estimate).
- An ellipsoid of centre m and shape matrix W = R diag(a²) Rᵀ has the support map
  s(n) = m + W n / √(nᵀ W n); a contact is a point where s(n_i) = x_i.
- W = L Lᵀ with L lower triangular, its diagonal e^{ℓ₀}, e^{ℓ₂}, e^{ℓ₅} and ℓ₁, ℓ₃, ℓ₄ below it,
  so every parameter value is an ellipsoid (positive definite W): θ = (m, ℓ) ∈ R⁹.
- The fit minimizes Σ_i |s(n_i) − x_i|² + w r₀² |ℓ − ℓ₀|² + w |m|² over θ: the geometric error
  of the support map at the contacts (m) plus a prior towards the sphere of radius r₀ about
  the origin (r₀ = the mean height ⟨x_i, n_i⟩ of the contacts, ℓ₀ its parameters), of weight
  w (``prior_weight``; one unit is worth about one contact per parameter).  Where the contacts
  leave a direction of θ undetermined (one grasp pins neither the length nor the spin of a
  long body) the prior holds it at the sphere's value.

Unlike the algebraic quadric fit of :mod:`rollrl.reconstruction.quadric`, which fits points
only, has a bias away from the data's centroid and may return a hyperboloid, every estimate here
is a convex body, from the first reading on: the planners' model needs one.  And the normals
make the contact's *offset* along the plate data: on a tilted long body the two contacts of
one grasp are not opposite each other, and that tilt is what sets the friction ratio.  The
support-function harmonics of :mod:`rollrl.reconstruction.support_fit` use the same equations
but are not convex until the contacts cover the body.

Solved by Levenberg–Marquardt, batched over bodies (a 9 × 9 system per body per iteration; the
Jacobian in ℓ by central differences, in m the identity): scipy's least_squares solves one
problem per call, and the env refits B of them at once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rollrl.errors import InvalidInputError
from rollrl.geometry.analytic import FittedEllipsoid

__all__ = ["EllipsoidFit", "fit_ellipsoid"]

_STEP = 1e-6
"""Central-difference step in ℓ (dimensionless: a relative change of the semi-axes)."""


@dataclass(frozen=True)
class EllipsoidFit:
    """Fitted ellipsoids of B bodies.

    Attributes:
        params: θ = (m, ℓ), [B, 9] (warm start of the next fit).
        center: m, [B, 3] (m).
        shape: W, [B, 3, 3] (m²).
        rms: the RMS of |s(n_i) − x_i| over each body's contacts, [B] (m; 0 without contacts).
        count: contacts per body, [B].
    """

    params: np.ndarray
    center: np.ndarray
    shape: np.ndarray
    rms: np.ndarray
    count: np.ndarray

    def surface(self, row: int, name: str | None = None) -> FittedEllipsoid:
        """Body ``row`` as a :class:`FittedEllipsoid` (closed-form support map)."""
        alpha, R = np.linalg.eigh(self.shape[row])
        alpha, R = alpha[::-1], R[:, ::-1].copy()  # largest semi-axis first
        if np.linalg.det(R) < 0:
            R[:, 2] *= -1
        return FittedEllipsoid(self.center[row], np.sqrt(alpha), R, name=name)


def _shape(ell: np.ndarray) -> np.ndarray:
    """W = L Lᵀ of ℓ [..., 6], [..., 3, 3]."""
    L = np.zeros((*ell.shape[:-1], 3, 3))
    L[..., 0, 0] = np.exp(ell[..., 0])
    L[..., 1, 0] = ell[..., 1]
    L[..., 1, 1] = np.exp(ell[..., 2])
    L[..., 2, 0] = ell[..., 3]
    L[..., 2, 1] = ell[..., 4]
    L[..., 2, 2] = np.exp(ell[..., 5])
    return L @ np.swapaxes(L, -1, -2)


def _sphere_params(r: np.ndarray) -> np.ndarray:
    """ℓ of the sphere of radius r [B] (W = r² I), [B, 6]."""
    ell = np.zeros((r.shape[0], 6))
    ell[:, [0, 2, 5]] = np.log(r)[:, None]
    return ell


def _support_offset(ell: np.ndarray, n: np.ndarray) -> np.ndarray:
    """W n / √(nᵀ W n) for ℓ [B, 6] and normals n [B, K, 3], [B, K, 3]."""
    Wn = np.einsum("bij,bkj->bki", _shape(ell), n)
    return Wn / np.sqrt(np.einsum("bki,bki->bk", n, Wn))[..., None]


def _check(points, normals, mask):
    x = np.asarray(points, dtype=np.float64)
    nn = np.asarray(normals, dtype=np.float64)
    if x.ndim != 3 or x.shape[2] != 3 or nn.shape != x.shape:
        raise InvalidInputError(f"fit_ellipsoid: points and normals must both be [B, K, 3], got "
                                f"{x.shape} and {nn.shape}")
    valid = (np.ones(x.shape[:2], dtype=bool) if mask is None
             else np.asarray(mask, dtype=bool))
    if valid.shape != x.shape[:2]:
        raise InvalidInputError(f"fit_ellipsoid: mask must be [B, K] = {list(x.shape[:2])}, got "
                                f"{list(valid.shape)}")
    x = np.where(valid[..., None], x, 0.0)
    nn = np.where(valid[..., None], nn, [0.0, 0.0, 1.0])
    length = np.linalg.norm(nn, axis=-1)
    bad = valid & ~(np.isfinite(x).all(-1) & np.isfinite(nn).all(-1) & (length > 0))
    if bad.any():
        b, k = np.argwhere(bad)[0]
        raise InvalidInputError(
            f"fit_ellipsoid: contact [{b}, {k}] (point {x[b, k].tolist()}, normal "
            f"{nn[b, k].tolist()}) is not finite or has a zero normal; mask it out")
    return x, nn / np.where(length > 0, length, 1.0)[..., None], valid


def fit_ellipsoid(points, normals, mask=None, *, prior_weight: float = 1.0, init=None,
                  min_radius: float = 1e-3, iterations: int = 30,
                  tol: float = 1e-10) -> EllipsoidFit:
    """Fit an ellipsoid's support map to each body's contacts (module doc).

    Args:
        points: body-frame contacts x, [B, K, 3] (m).
        normals: the outward normals there, [B, K, 3] (normalized here).
        mask: which contacts are real, bool [B, K] (default all); a body without any gets the
            sphere of radius ``min_radius``.
        prior_weight: w > 0, the pull towards the sphere of the contacts' mean height.
        init: θ [B, 9] to start from (e.g. the previous fit's ``params``); default the prior.
        min_radius: the least r₀ (m).
        iterations: the most Levenberg–Marquardt iterations.
        tol: stop when no body's cost drops by more than this fraction.

    Raises:
        InvalidInputError: bad shapes or settings, a masked-in contact non-finite or with a zero
            normal.
    """
    w = float(prior_weight)
    if not (np.isfinite(w) and w > 0):
        raise InvalidInputError(f"fit_ellipsoid: prior_weight must be a finite number > 0, got "
                                f"{prior_weight!r}")
    if not (np.isfinite(min_radius) and min_radius > 0):
        raise InvalidInputError(f"fit_ellipsoid: min_radius must be > 0 m, got {min_radius!r}")
    x, n, valid = _check(points, normals, mask)
    B = x.shape[0]
    count = valid.sum(axis=1).astype(np.float64)
    height = np.einsum("bki,bki->bk", x, n) * valid
    r0 = np.maximum(height.sum(axis=1) / np.maximum(count, 1.0), min_radius)
    ell0 = _sphere_params(r0)
    prior = np.concatenate([np.zeros((B, 3)), ell0], axis=1)
    scale = np.sqrt(w) * np.concatenate([np.ones((B, 3)), np.repeat(r0[:, None], 6, axis=1)],
                                        axis=1)  # prior residual = scale ⊙ (θ − θ₀), m
    if init is None:
        theta = prior.copy()
    else:
        theta = np.asarray(init, dtype=np.float64).copy()
        if theta.shape != (B, 9) or not np.isfinite(theta).all():
            raise InvalidInputError(f"fit_ellipsoid: init must be a finite [B = {B}, 9], got "
                                    f"{np.shape(init)}")
    vm = valid[..., None].astype(np.float64)

    def residuals(th):
        r = (th[:, None, :3] + _support_offset(th[:, 3:], n) - x) * vm  # [B, K, 3]
        return r.reshape(B, -1), scale * (th - prior)

    def cost(th):
        r, p = residuals(th)
        return np.sum(r * r, axis=1) + np.sum(p * p, axis=1)

    r, p = residuals(theta)
    f = np.sum(r * r, axis=1) + np.sum(p * p, axis=1)
    tau = np.full(B, 1e-3)
    eye = np.eye(9)
    # Jacobian of the contact residuals: I in m (masked; fixed), central differences in ℓ.
    J = np.zeros((B, r.shape[1], 9))
    J[:, :, :3] = np.tile(np.eye(3), (x.shape[1], 1)) * vm.repeat(3, axis=1).reshape(B, -1, 1)
    for _ in range(iterations):
        for j in range(6):  # six columns: a loop over parameters, batched over bodies
            dp = np.zeros(6)
            dp[j] = _STEP
            plus = _support_offset(theta[:, 3:] + dp, n)
            minus = _support_offset(theta[:, 3:] - dp, n)
            J[:, :, 3 + j] = ((plus - minus) * vm).reshape(B, -1) / (2 * _STEP)
        JtJ = np.einsum("bri,brj->bij", J, J) + (scale**2)[:, :, None] * eye
        g = np.einsum("bri,br->bi", J, r) + scale * p
        D = np.einsum("bii->bi", JtJ)
        step = -np.linalg.solve(JtJ + (tau[:, None] * D)[:, :, None] * eye, g[..., None])[..., 0]
        trial = theta + step
        f_new = cost(trial)
        better = f_new < f
        theta = np.where(better[:, None], trial, theta)
        drop = np.where(better, (f - f_new) / np.maximum(f, 1e-300), 0.0)
        f = np.where(better, f_new, f)
        tau = np.where(better, np.maximum(tau / 3.0, 1e-9), tau * 4.0)
        r, p = residuals(theta)
        if np.all((drop < tol) & better | (~better & (tau > 1e6))):
            break
    rms = np.sqrt(np.sum(r * r, axis=1) / np.maximum(count, 1.0))
    return EllipsoidFit(theta, theta[:, :3].copy(), _shape(theta[:, 3:]), rms, count)
