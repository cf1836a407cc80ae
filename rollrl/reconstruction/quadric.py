"""Quadric surfaces P(X)ᵀβ = 1 by (recursive) least squares from contact points (seed 001 §6).

Notation (docs/design.md §3.7, seed 001 eqs. 32–34):

- X = (x, y, z): a body-frame contact point (m).
- P(X) = [x², y², z², xy, yz, zx, x, y, z]: the features; β [9]: the parameters; the
  surface is Q(X) = P(X)ᵀβ = 1, i.e. Xᵀ A X + bᵀ X = 1 with
  A = [[β₁, β₄/2, β₆/2], [β₄/2, β₂, β₅/2], [β₆/2, β₅/2, β₃]] and b = (β₇, β₈, β₉).
- Least squares over the rows M_i = P(X_i), N_i = 1: β = (MᵀM)⁻¹ MᵀN (seed eq. 34), the
  algebraic fit (it minimizes Σ (Q(X_i) − 1)², not the geometric distance).
- Ellipsoid ⇔ A positive definite; then c = −½ A⁻¹ b is the centre,
  (X − c)ᵀ A (X − c) = κ with κ = 1 + cᵀ A c > 0, and the semi-axes are √(κ/α_i) along the
  eigenvectors R = [r₁ r₂ r₃] of A (eigenvalues α_i).  Q(0) = 0 < 1: the body origin is always
  inside, so each ray t d (t > 0) meets the surface once, at
  ρ(d) = 2 / (bᵀd + √((bᵀd)² + 4 dᵀAd)) (the positive root of t² dᵀAd + t bᵀd = 1, written
  without cancellation).

Points are scaled by a length L (their RMS radius) before the fit, X' = X/L, so the features
are of order one; β' of the scaled problem maps back by β_quadratic = β'/L², β_linear = β'/L.

Recursive least squares (:class:`RecursiveQuadricFit`, on the shared
:class:`~rollrl.reconstruction.least_squares.RecursiveLeastSquares`): once the first
well-conditioned batch is solved exactly, each new batch Φ [k, 9] updates the estimate and the
covariance P = (MᵀM)⁻¹ by the Woodbury identity, K = P Φᵀ (I + Φ P Φᵀ)⁻¹, β ← β + K (1 − Φ β),
P ← P − K Φ P: O(81 k + k³) work, the estimate after every batch, and exactly the batch least
squares of all samples so far.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from rollrl.errors import InvalidInputError, NonConvexSurfaceError
from rollrl.geometry.analytic import FittedEllipsoid
from rollrl.geometry.star import StarSurface
from rollrl.reconstruction.least_squares import RecursiveLeastSquares
from rollrl.reconstruction.samples import to_spherical

FEATURE_NAMES = ("x²", "y²", "z²", "xy", "yz", "zx", "x", "y", "z")
"""Order of the features P(X) and of β."""


def quadric_features(points: np.ndarray) -> np.ndarray:
    """P(X) = [x², y², z², xy, yz, zx, x, y, z], [..., 3] -> [..., 9].

    >>> quadric_features(np.array([1.0, 2.0, 3.0])).tolist()
    [1.0, 4.0, 9.0, 2.0, 6.0, 3.0, 1.0, 2.0, 3.0]
    """
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    return np.stack([x * x, y * y, z * z, x * y, y * z, z * x, x, y, z], axis=-1)


def _unscale(beta_scaled: np.ndarray, L: float) -> np.ndarray:
    return beta_scaled * np.array([L**-2] * 6 + [L**-1] * 3)


@dataclass(frozen=True)
class QuadricFit:
    """A fitted quadric Q(X) = Xᵀ A X + bᵀ X = 1 and, if it is an ellipsoid, its shape.

    Attributes:
        beta: β, [9] (order :data:`FEATURE_NAMES`; units 1/m² and 1/m).
        A: [3, 3] (1/m²).
        b: [3] (1/m).
        n_samples: points used.
        algebraic_rms: RMS of Q(X_i) − 1 over the samples (dimensionless; from the recursive
            fit it is updated recursively and carries rounding of order 10⁻⁸ on exact data).
        condition: condition number of the scaled MᵀM (large: the points do not pin a quadric).
        is_ellipsoid: A positive definite.
        center: c, [3] (m) (NaN unless an ellipsoid).
        semi_axes: [3] (m), largest first (NaN unless an ellipsoid).
        axes: R, columns the principal directions of the semi-axes, [3, 3], det R = +1.
        eigenvalues: eigenvalues α of A, ascending, [3] (1/m²).
    """

    beta: np.ndarray
    A: np.ndarray
    b: np.ndarray
    n_samples: int
    algebraic_rms: float
    condition: float
    is_ellipsoid: bool
    center: np.ndarray
    semi_axes: np.ndarray
    axes: np.ndarray
    eigenvalues: np.ndarray

    @classmethod
    def from_beta(cls, beta, n_samples: int = 0, algebraic_rms=np.nan, condition=np.nan):
        """Derive A, b and the ellipsoid's centre, axes and semi-axes from β."""
        beta = np.asarray(beta, dtype=np.float64)
        A = np.array(
            [
                [beta[0], beta[3] / 2, beta[5] / 2],
                [beta[3] / 2, beta[1], beta[4] / 2],
                [beta[5] / 2, beta[4] / 2, beta[2]],
            ]
        )
        b = beta[6:9].copy()
        alpha, R = np.linalg.eigh(A)
        ok = bool(alpha[0] > 1e-12 * abs(alpha[-1]) and alpha[0] > 0)
        nan3 = np.full(3, np.nan)
        center, axes_len = nan3, nan3
        if ok:
            center = -0.5 * np.linalg.solve(A, b)
            kappa = 1.0 + center @ A @ center
            axes_len = np.sqrt(kappa / alpha)
        R = R.copy()  # ascending α: the largest semi-axis first
        if np.linalg.det(R) < 0:
            R[:, 2] *= -1
        return cls(
            beta, A, b, int(n_samples), float(algebraic_rms), float(condition), ok, center,
            axes_len, R, alpha,
        )  # fmt: skip

    def require_ellipsoid(self) -> None:
        """Raise :class:`NonConvexSurfaceError` unless the quadric is an ellipsoid."""
        if not self.is_ellipsoid:
            kind = "a hyperboloid" if self.eigenvalues[-1] > 0 else "not a closed surface"
            if abs(self.eigenvalues[0]) <= 1e-12 * abs(self.eigenvalues[-1]):
                kind = "a paraboloid or cylinder (A is singular)"
            raise NonConvexSurfaceError(
                f"the fitted quadric is not an ellipsoid (eigenvalues of A: "
                f"{np.array2string(self.eigenvalues, precision=4)} 1/m²; {kind}) from "
                f"{self.n_samples} samples (scaled condition {self.condition:.3g}).  The samples "
                "may cover too small a patch of the object, or the body is far from an "
                "ellipsoid: explore more of it, or use fit_star_surface"
            )

    def radius(self, u, v) -> np.ndarray:
        """ρ(u, v): distance from the origin to the surface along d(u, v) (m), broadcasting.

        Raises:
            NonConvexSurfaceError: not an ellipsoid.
        """
        self.require_ellipsoid()
        u, v = np.broadcast_arrays(np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64))
        cv = np.cos(v)
        d = np.stack([cv * np.cos(u), cv * np.sin(u), np.sin(v)], axis=-1)
        return self.radius_along(d)

    def radius_along(self, d: np.ndarray) -> np.ndarray:
        """ρ(d) for unit directions d [..., 3] (module doc), [...] (m)."""
        self.require_ellipsoid()
        a = np.einsum("...i,ij,...j->...", d, self.A, d)
        bd = d @ self.b
        return 2.0 / (bd + np.sqrt(bd * bd + 4.0 * a))

    def residuals(self, points) -> np.ndarray:
        """Q(X) − 1 at points [n, 3] (dimensionless)."""
        return quadric_features(np.asarray(points, dtype=np.float64)) @ self.beta - 1.0

    def surface(self, name: str | None = None) -> FittedEllipsoid:
        """The ellipsoid as an exact :class:`FittedEllipsoid` surface (closed-form support map).

        Raises:
            NonConvexSurfaceError: not an ellipsoid.
        """
        self.require_ellipsoid()
        return FittedEllipsoid(self.center, self.semi_axes, self.axes, name=name)

    def to_star_surface(self, degree: int = 16, name: str | None = None) -> StarSurface:
        """The ellipsoid's radius function projected onto harmonics of degree ≤ N.

        Exact for the sphere only; the error decays spectrally with N (faster for rounder
        ellipsoids whose centre is near the origin).

        Raises:
            NonConvexSurfaceError: not an ellipsoid.
        """
        self.require_ellipsoid()
        return StarSurface.from_function(
            self.radius, degree, name=name or f"QuadricFit.to_star_surface(degree={degree})"
        )


_MAX_CONDITION = 1e12
"""Largest condition number of the scaled MᵀM accepted: beyond it the points do not pin β."""


_RLS_START_CONDITION = 1e8
"""The recursive (covariance) form starts once the scaled MᵀM is this well conditioned."""


def _singular_message(cond: float) -> str:
    return (
        f"the contact points do not determine a quadric (condition number of the scaled MᵀM "
        f"{cond:.3g} ≥ {_MAX_CONDITION:g}): they lie (nearly) on a plane, a band or a conic.  "
        "At least 9 points spread over the object are needed: explore more of it"
    )


def fit_quadric(points) -> QuadricFit:
    """Batch least-squares quadric P(X)ᵀβ = 1 through body-frame points [n, 3] (n ≥ 9).

    Raises:
        InvalidInputError: bad points (shape, NaN, a point at the origin), fewer than 9 points
            or points that do not determine a quadric.

    >>> d = np.random.default_rng(0).normal(size=(50, 3))
    >>> d /= np.linalg.norm(d, axis=1, keepdims=True)
    >>> q = fit_quadric(d * [0.03, 0.02, 0.01])
    >>> q.is_ellipsoid, q.semi_axes.round(12).tolist()
    (True, [0.03, 0.02, 0.01])
    """
    s = to_spherical(points)
    if s.n < 9:
        raise InvalidInputError(
            f"fit_quadric: a quadric has 9 parameters and needs at least 9 points, got {s.n}"
        )
    L = float(np.sqrt(np.mean(s.rho**2)))
    M = quadric_features(s.points / L)
    sv = np.linalg.svd(M, compute_uv=False)
    cond = float((sv[0] / sv[-1]) ** 2) if sv[-1] > 0 else np.inf
    if not cond < _MAX_CONDITION:
        raise InvalidInputError(_singular_message(cond))
    beta_s = scipy.linalg.lstsq(M, np.ones(s.n), lapack_driver="gelsd")[0]
    beta = _unscale(beta_s, L)
    rms = float(np.sqrt(np.mean((M @ beta_s - 1.0) ** 2)))
    return QuadricFit.from_beta(beta, s.n, rms, cond)


class RecursiveQuadricFit:
    """Sequential (recursive) least squares for the quadric P(X)ᵀβ = 1 (module doc).

    Args:
        scale: the length L (m) the points are divided by; default the RMS radius of the
            first batch.

    Attributes:
        n_samples: points added so far.

    >>> rls = RecursiveQuadricFit()
    >>> d = np.random.default_rng(1).normal(size=(60, 3))
    >>> d /= np.linalg.norm(d, axis=1, keepdims=True)
    >>> for batch in np.split(d * [0.03, 0.02, 0.01], 6):
    ...     rls.add(batch)
    >>> rls.estimate().semi_axes.round(10).tolist()
    [0.03, 0.02, 0.01]
    """

    def __init__(self, scale: float | None = None):
        self.scale = None if scale is None else float(scale)
        self.n_samples = 0
        # The shared sequential least squares (rows P(X')ᵀ, targets 1) of the scaled problem.
        self._rls = RecursiveLeastSquares(
            9,
            start_condition=_RLS_START_CONDITION,
            max_condition=_MAX_CONDITION,
            name="RecursiveQuadricFit",
            ill_posed_message=_singular_message,
        )

    def add(self, points) -> None:
        """Add a batch of body-frame contact points [k, 3] (or one point [3]).

        Raises:
            InvalidInputError: non-finite points or points at the origin.
        """
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim == 1:
            pts = pts[None]
        if pts.shape[0] == 0:
            return
        s = to_spherical(pts, name="points", min_radius_ratio=1e-3)
        if self.scale is None:
            self.scale = float(np.sqrt(np.mean(s.rho**2)))
        Phi = quadric_features(s.points / self.scale)
        self.n_samples += Phi.shape[0]
        self._rls.add(Phi, np.ones(Phi.shape[0]))

    def estimate(self) -> QuadricFit:
        """The current least-squares quadric.

        Raises:
            InvalidInputError: fewer than 9 points, or points that do not determine a quadric.
        """
        if self.n_samples < 9:
            raise InvalidInputError(
                f"RecursiveQuadricFit: a quadric needs at least 9 points, got {self.n_samples}"
            )
        beta = self._rls.solution()
        rms = float(np.sqrt(self._rls.rss() / self.n_samples))
        return QuadricFit.from_beta(
            _unscale(beta, self.scale),  # type: ignore[arg-type]
            self.n_samples,
            rms,
            self._rls.condition,
        )

    def surface(self, name: str | None = None) -> FittedEllipsoid:
        """The current estimate as a :class:`FittedEllipsoid` (raises unless an ellipsoid)."""
        return self.estimate().surface(name)
