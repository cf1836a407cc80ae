"""A convex body given by its support function in real spherical harmonics.

h(n) = max_{x ∈ K} ⟨x, n⟩ = Σ_k g_k Y_k(n) (the harmonics of :mod:`rollrl.geometry.harmonics`).
Between parallel plates the gap along n is h(n) + h(−n) and the contact points are ∇h, so the
plates sample h directly; and on elongated bodies h converges in harmonics several times faster
than the radial function ρ (``benchmarks/diagnose_shape_representation.py``).

h bounds a strictly convex body iff its radii-of-curvature tensor R = ∇²h + h·g is positive
definite everywhere on the unit sphere (∇² the covariant Hessian, g the sphere's metric); the
eigenvalues of R at n are the principal radii of curvature of the body at the point with outer
normal n.  In the chart d = (cos v cos u, cos v sin u, sin v), g = diag(cos² v, 1), Γ^v_uu =
sin v cos v and Γ^u_uv = −tan v, so in the orthonormal frame (∂_u / cos v, ∂_v)

    R = [[(h_uu − sin v cos v h_v)/cos² v + h, (h_uv + tan v h_u)/cos v],
         [(h_uv + tan v h_u)/cos v,            h_vv + h]].

(No well-kept library evaluates this tensor for harmonic support functions; pyshtools offers
the harmonics, not the convexity of a body they describe.)

The body as a :class:`~rollrl.geometry.surface.Surface` (:class:`SupportHarmonicSurface`): the
support point of the direction d(u, v) is the gradient of the 1-homogeneous extension of h,

    c(u, v) = h d + ∇_S h = h d + a d_u + b d_v,    a = h_u sec² v,  b = h_v,

(d_u, d_v tangent to the sphere, |d_u| = cos v, |d_v| = 1), so α = (u, v) ↦ c(α) parametrizes
the surface by its Gauss map: the outward normal at c(α) is d(α) itself and the support solve
is trivial, s(n) = c(direction_parameters(n)).  The partials of c to second order need h to
third order (:func:`~rollrl.geometry.harmonics.harmonic_series` with ``derivatives=3``) and d
to third order: d_uu = −cos v (cos u, sin u, 0), d_uv = −tan v d_u, d_vv = −d, d_uuu = −d_u,
d_uuv = sin v (cos u, sin u, 0), d_uvv = −d_u, d_vvv = −d_v.  With sec = sec v, tan = tan v:

    a_u = h_uu sec²,  a_v = sec² (h_uv + 2 tan h_u),  a_uu = h_uuu sec²,
    a_uv = sec² (h_uuv + 2 tan h_uu),  a_vv = sec² (h_uvv + 4 tan h_uv + 2 (2 tan² + sec²) h_u),

and, by the product rule (the d-components of c_v and c_uv cancel exactly since b = h_v),

    c_u  = h_u d + (h + a_u) d_u + h_uv d_v + a d_uu + h_v d_uv
    c_v  = a_v d_u + (h + h_vv) d_v + a d_uv
    c_uu = h_uu d + (2 h_u + a_uu − a) d_u + h_uuv d_v + (h + 2 a_u) d_uu + 2 h_uv d_uv
           + h_v d_uuv
    c_uv = a_uv d_u + (h_u + h_uvv) d_v + a_v d_uu + (h + a_u + h_vv) d_uv + a d_uuv
    c_vv = −(h + h_vv) d + (a_vv − a) d_u + (h_v + h_vvv) d_v + 2 a_v d_uv.

Like every azimuth–elevation chart this one is singular at the poles v = ±π/2 (c_u → 0 there);
:meth:`Surface.geometry` refuses those points, while the support point itself stays exact there
(h_u vanishes like cos v, multiplicatively, so a d_u = h_u d_u / cos² v keeps its digits).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from rollrl._validation import as_array, directions, positive
from rollrl.errors import InvalidInputError, NonConvexSurfaceError
from rollrl.geometry.charts import SurfaceJet, direction_jet, direction_parameters
from rollrl.geometry.harmonics import (
    degree_from_count,
    harmonic_indices,
    harmonic_series,
    n_coefficients,
    project_onto_harmonics,
    sphere_quadrature,
)
from rollrl.geometry.surface import Surface

__all__ = ["SupportHarmonicSurface", "radii_of_curvature", "support_is_convex"]


def radii_of_curvature(g, u, v) -> np.ndarray:
    """The tensor R = ∇²h + h·g of h = Σ g_k Y_k at (u, v), in the frame (∂_u/cos v, ∂_v).

    Args:
        g: support-function coefficients [(N + 1)²] (m).
        u: azimuth (rad), broadcasting with ``v``.
        v: elevation (rad), |v| < π/2 (the chart's poles are excluded).

    Returns:
        R, [..., 2, 2] (m): its eigenvalues are the principal radii of curvature at the point of
        the body whose outer normal is d(u, v).

    Raises:
        InvalidInputError: coefficients not a full degree, or a latitude at a pole.
    """
    g = as_array("g", g)
    degree_from_count(g.shape[-1])  # raises on a count that is not (N + 1)²
    u, v = np.broadcast_arrays(np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64))
    c, s = np.cos(v), np.sin(v)
    if np.any(np.abs(c) < 1e-12):
        raise InvalidInputError("radii_of_curvature: v must avoid the poles (|v| < π/2), got "
                                f"max |v| = {float(np.abs(v).max())}")
    h, hu, hv, huu, huv, hvv = harmonic_series(g, u, v, derivatives=2)
    a = (huu - s * c * hv) / (c * c) + h
    b = (huv + s / c * hu) / c
    d = hvv + h
    return np.stack([np.stack([a, b], axis=-1), np.stack([b, d], axis=-1)], axis=-2)


def support_is_convex(g, n_v: int = 64) -> bool:
    """Whether h = Σ g_k Y_k bounds a strictly convex body.

    R positive definite at every node of an n_v × 2 n_v Gauss grid
    (:func:`~rollrl.geometry.harmonics.sphere_quadrature`).
    """
    q = sphere_quadrature(n_v)
    R = radii_of_curvature(g, q.u, q.v)
    a, b, d = R[..., 0, 0], R[..., 0, 1], R[..., 1, 1]
    return bool(np.all(a + d > 0) and np.all(a * d - b * b > 0))


def _smallest_radius(g, n_v: int) -> tuple[float, float, float]:
    """(smallest eigenvalue of R, u, v where it is) over the n_v × 2 n_v Gauss grid."""
    q = sphere_quadrature(n_v)
    R = radii_of_curvature(g, q.u, q.v)
    a, b, d = R[..., 0, 0], R[..., 0, 1], R[..., 1, 1]
    lam = 0.5 * (a + d) - np.hypot(0.5 * (a - d), b)
    i = int(np.argmin(lam))
    return float(lam[i]), float(q.u[i]), float(q.v[i])


def _project(h_fn: Callable[[np.ndarray], np.ndarray], degree: int, n_v: int | None,
             caller: str) -> np.ndarray:
    """The coefficients of h_fn(n) (:func:`~rollrl.geometry.harmonics.project_onto_harmonics`)."""
    return project_onto_harmonics(
        lambda u, v: h_fn(direction_jet(np.stack([u, v], axis=-1)).c), degree, n_v,
        caller=caller, arg="n_v", what="h_fn(n)")


class SupportHarmonicSurface(Surface):
    """A strictly convex body whose support function is h = Σ_k g_k Y_k (module doc).

    The chart is c(u, v) = h d + ∇_S h (the support point of d(u, v)), so the outward normal at
    c(α) is d(α), the support point of n is c(direction_parameters(n)) in closed form and the
    support function is h itself: :meth:`support_point`, :meth:`support_function` and
    :meth:`width` are exact to rounding, with no Newton solve.  :meth:`jet` is exact too (h to
    third order by :func:`~rollrl.geometry.harmonics.harmonic_series`, then the product rule).

    Args:
        coefficients: g, [(N + 1)²] (m), ordered by l, then m = −l..l
            (:func:`~rollrl.geometry.harmonics.harmonic_indices`).
        check_convex: check that h is the support function of a strictly convex body (R
            positive definite on a max(64, 3(N + 1)) × 2 max(64, 3(N + 1)) Gauss grid,
            :func:`support_is_convex`).  With False the caller vouches for it: :attr:`is_convex`
            is True either way, and a non-convex h gives a self-intersecting "surface" whose
            c(α) is not the support point.
        name: used in error messages.

    Attributes:
        coefficients: g, [(N + 1)²] (read-only).
        degree: N.
        centrally_symmetric: True iff every coefficient of odd degree ≥ 3 is exactly zero
            (Y_lm(−n) = (−1)^l Y_lm(n); the degree-1 terms ⟨m, n⟩ only translate the body, and
            s(−n) = 2m − s(n) still holds).

    Raises:
        InvalidInputError: coefficients not a finite 1-D array of (N + 1)² entries, or a width
            h(n) + h(−n) ≤ 0 somewhere on the check grid.
        NonConvexSurfaceError: ``check_convex`` and R not positive definite somewhere on it.
    """

    is_convex = True
    azimuth_elevation_chart = True

    def __init__(self, coefficients, *, check_convex: bool = True,
                 name: str = "support-function body"):
        self.name = str(name)
        g = as_array("coefficients", coefficients)
        if g.ndim != 1:
            raise InvalidInputError(
                f"{self.name}: coefficients must be a 1-D array [(N + 1)²], got shape {g.shape}"
            )
        try:
            degree = degree_from_count(g.shape[0])
        except InvalidInputError as exc:
            raise InvalidInputError(f"{self.name}: coefficients: {exc}") from exc
        self.coefficients = g.copy()
        self.coefficients.flags.writeable = False
        self.degree = int(degree)
        l, _ = harmonic_indices(self.degree)
        self.centrally_symmetric = bool(np.all(g[(l % 2 == 1) & (l >= 3)] == 0.0))

        n_v = max(64, 3 * (self.degree + 1))
        q = sphere_quadrature(n_v)
        d = direction_jet(np.stack([q.u, q.v], axis=-1)).c
        w = self.width(d)
        i = int(np.argmin(w))
        if not w[i] > 0.0:
            raise InvalidInputError(
                f"{self.name}: coefficients: the width h(n) + h(−n) must be > 0 in every "
                f"direction; its minimum on a {q.shape[0]}×{q.shape[1]} grid is {w[i]:.4g} m "
                f"at n = {np.round(d[i], 4).tolist()}"
            )
        if check_convex and not support_is_convex(g, n_v):
            lam, u, v = _smallest_radius(g, n_v)
            raise NonConvexSurfaceError(
                f"{self.name}: coefficients: h is not the support function of a strictly convex "
                f"body: the radii-of-curvature tensor R = ∇²h + h·g has smallest eigenvalue "
                f"{lam:.4g} m ≤ 0 at (u, v) = ({u:.4f}, {v:.4f}) rad on a "
                f"{q.shape[0]}×{q.shape[1]} grid"
            )

    # -- constructors ------------------------------------------------------------------------------
    @classmethod
    def sphere(cls, radius: float, center=(0.0, 0.0, 0.0)) -> SupportHarmonicSurface:
        """The sphere of ``radius`` (m) about ``center`` (m, [3]): h = r + ⟨center, n⟩, degree 1.

        g_00 = r √(4π) and, with Y_1,−1 = κ n_y, Y_1,0 = κ n_z, Y_1,1 = κ n_x (κ = √(3/4π)),
        (g_1,−1, g_1,0, g_1,1) = (t_y, t_z, t_x)/κ.
        """
        r = positive("radius", radius)
        t = as_array("center", center, (3,))
        if t.ndim != 1:
            raise InvalidInputError(f"center must be one point [3], got shape {t.shape}")
        kappa = np.sqrt(3.0 / (4.0 * np.pi))
        g = np.array([r * np.sqrt(4.0 * np.pi), t[1] / kappa, t[2] / kappa, t[0] / kappa])
        return cls(g, name=f"SupportHarmonicSurface.sphere(radius={r:g})")

    @classmethod
    def from_function(
        cls,
        h_fn: Callable[[np.ndarray], np.ndarray],
        degree: int,
        *,
        n_v: int | None = None,
        check_convex: bool = True,
        name: str | None = None,
    ) -> SupportHarmonicSurface:
        """The L² projection of a support function h(n) onto the harmonics of degree ≤ N.

        g_k = Σ_i w_i h(n_i) Y_k(n_i) over the Gauss product quadrature
        (:func:`~rollrl.geometry.harmonics.sphere_quadrature`) with n_v ≥ N + 1 elevation
        nodes, on which the harmonics of degree ≤ N are exactly orthonormal: a band-limited h
        of degree ≤ N is recovered to rounding, any other h is aliased only by its degrees
        ≥ 2 n_v − N (negligible for a smooth h at the default n_v).

        Args:
            h_fn: h(n) in m for unit directions n [..., 3] -> [...], vectorized.
            degree: N.
            n_v: elevation nodes of the quadrature (2 n_v azimuths), default 2(N + 1) + 8.
            check_convex: passed to the constructor.
            name: name of the surface.

        Raises:
            InvalidInputError: n_v < N + 1, h not finite or of the wrong shape, or the
                projection's width not positive.
            NonConvexSurfaceError: the projection is not strictly convex (``check_convex``).
        """
        g = _project(h_fn, degree, n_v, "from_function")
        return cls(g, check_convex=check_convex,
                   name=name or f"SupportHarmonicSurface.from_function(degree={degree})")

    @classmethod
    def ellipsoid(
        cls,
        semi_axes,
        degree: int,
        *,
        rotation=None,
        center=None,
        n_v: int | None = None,
    ) -> SupportHarmonicSurface:
        """An ellipsoid's support function projected at degree N (:meth:`from_function`).

        The ellipsoid of semi-axes A = diag(a, b, c) (m) placed by x ↦ R x + m (``rotation``
        R [3, 3], default I; ``center`` m [3] in m, default 0) has h(n) = ⟨m, n⟩ +
        √(nᵀ R A² Rᵀ n).  h is not band-limited: the projection converges geometrically in N,
        the faster the rounder the body; a long body needs a high degree to stay convex.  The
        even part √(nᵀ R A² Rᵀ n) is projected (:meth:`from_function`'s quadrature) and its
        odd-degree coefficients, zero in exact arithmetic, are set to zero, so the body is
        :attr:`centrally_symmetric`; ⟨m, n⟩ enters the degree-1 coefficients exactly.

        Raises:
            InvalidInputError: a semi-axis that is not positive, a rotation that is not a
                proper rotation (to 1e-9), a bad center.
            NonConvexSurfaceError: the projection at this degree is not strictly convex.
        """
        axes = as_array("semi_axes", semi_axes, (3,))
        if axes.ndim != 1:
            raise InvalidInputError(f"semi_axes must be [3], got shape {axes.shape}")
        for i, a in enumerate(axes):
            positive(f"semi_axes[{i}]", a)
        R = np.eye(3) if rotation is None else as_array("rotation", rotation, (3, 3))
        if R.ndim != 2 or not (np.allclose(R.T @ R, np.eye(3), rtol=0, atol=1e-9)
                               and np.linalg.det(R) > 0):
            raise InvalidInputError(f"rotation must be a proper rotation matrix [3, 3] "
                                    f"(RᵀR = I, det R = 1), got {R.tolist()}")
        m = np.zeros(3) if center is None else as_array("center", center, (3,))
        if m.ndim != 1:
            raise InvalidInputError(f"center must be one point [3], got shape {m.shape}")
        n_coefficients(degree)  # validates the degree
        if degree < 1 and np.any(m != 0.0):
            raise InvalidInputError(f"ellipsoid: a center {m.tolist()} off the origin needs "
                                    f"degree ≥ 1, got {degree}")
        Q = R @ np.diag(axes**2) @ R.T

        def h_fn(n):
            return np.sqrt(np.einsum("...i,ij,...j->...", n, Q, n))

        g = _project(h_fn, degree, n_v, "ellipsoid")
        l, _ = harmonic_indices(degree)
        g[l % 2 == 1] = 0.0
        if degree >= 1:
            g[1:4] = np.array([m[1], m[2], m[0]]) / np.sqrt(3.0 / (4.0 * np.pi))
        name = (f"SupportHarmonicSurface.ellipsoid(semi_axes={axes.round(6).tolist()}, "
                f"degree={degree})")
        return cls(g, name=name)

    # -- the support function ----------------------------------------------------------------------
    def _h(self, n: np.ndarray, derivatives: int) -> tuple[np.ndarray, list[np.ndarray]]:
        """(α [..., 2], h and its partials at α) for directions n [..., 3] (not normalized)."""
        uv = direction_parameters(directions("n", n))
        return uv, harmonic_series(self.coefficients, uv[..., 0], uv[..., 1], derivatives)

    def support_function(self, n: np.ndarray, uv0: np.ndarray | None = None) -> np.ndarray:
        """h(n/|n|) = Σ_k g_k Y_k(n/|n|) (m), [..., 3] -> [...]; ``uv0`` is not needed."""
        return self._h(n, 0)[1][0]

    def width(self, n: np.ndarray) -> np.ndarray:
        """The width h(n) + h(−n) (m) along directions n [..., 3] -> [...]."""
        n = directions("n", n)
        return self.support_function(n) + self.support_function(-n)

    def support_parameters(self, n, uv0=None, *, tol: float = 1e-12, max_iter: int = 50):
        """α of s(n): the direction parameters of n, exact (the chart is the inverse Gauss map).

        ``uv0``, ``tol`` and ``max_iter`` are accepted for the interface and not needed.

        Returns:
            α, [..., 2], u ∈ (−π, π], v ∈ [−π/2, π/2].
        """
        return direction_parameters(directions("n", n))

    def support_point(self, n: np.ndarray, uv0: np.ndarray | None = None) -> np.ndarray:
        """s(n) = h d + h_u sec² v d_u + h_v d_v at (u, v) = direction_parameters(n), [..., 3]."""
        uv, (h, h_u, h_v) = self._h(n, 1)
        return self._point(uv, h, h_u, h_v)

    def _support_solve(self, n, uv0, tol: float, max_iter: int) -> tuple[np.ndarray, np.ndarray]:
        """(α, s(n)) in closed form (the base class's Newton solve is not needed)."""
        uv, (h, h_u, h_v) = self._h(n, 1)
        return uv, self._point(uv, h, h_u, h_v)

    @staticmethod
    def _point(uv: np.ndarray, h: np.ndarray, h_u: np.ndarray, h_v: np.ndarray) -> np.ndarray:
        dj = direction_jet(uv)
        cv = np.cos(uv[..., 1])
        a = h_u / (cv * cv)
        return h[..., None] * dj.c + a[..., None] * dj.c_u + h_v[..., None] * dj.c_v

    # -- the chart ---------------------------------------------------------------------------------
    def jet(self, uv) -> SurfaceJet:
        """Point c = h d + a d_u + b d_v and its partials to second order at α = uv ([..., 2]).

        The product rule of the module doc, h to third order; each [..., 3] (body frame).
        """
        uv = as_array("uv", uv, (2,))
        u, v = uv[..., 0], uv[..., 1]
        series = harmonic_series(self.coefficients, u, v, derivatives=3)
        c = self._point(uv, *series[:3])  # as support_point computes it, to the last bit
        h, h_u, h_v, h_uu, h_uv, h_vv, h_uuu, h_uuv, h_uvv, h_vvv = (x[..., None] for x in series)
        cv, sv = np.cos(v)[..., None], np.sin(v)[..., None]
        sec2 = 1.0 / (cv * cv)
        tv = sv / cv
        a = h_u * sec2
        a_u = h_uu * sec2
        a_v = sec2 * (h_uv + 2.0 * tv * h_u)
        a_uu = h_uuu * sec2
        a_uv = sec2 * (h_uuv + 2.0 * tv * h_uu)
        a_vv = sec2 * (h_uvv + 4.0 * tv * h_uv + 2.0 * (2.0 * tv * tv + sec2) * h_u)
        d = direction_jet(uv)
        horizontal = np.stack([np.cos(u), np.sin(u), np.zeros_like(u)], axis=-1)
        d_uuv = sv * horizontal  # ∂³d/∂u²∂v; d_uuu = d_uvv = −d_u and d_vvv = −d_v are inlined
        return SurfaceJet(
            c=c,
            c_u=h_u * d.c + (h + a_u) * d.c_u + h_uv * d.c_v + a * d.c_uu + h_v * d.c_uv,
            c_v=a_v * d.c_u + (h + h_vv) * d.c_v + a * d.c_uv,
            c_uu=(h_uu * d.c + (2.0 * h_u + a_uu - a) * d.c_u + h_uuv * d.c_v
                  + (h + 2.0 * a_u) * d.c_uu + 2.0 * h_uv * d.c_uv + h_v * d_uuv),
            c_uv=(a_uv * d.c_u + (h_u + h_uvv) * d.c_v + a_v * d.c_uu
                  + (h + a_u + h_vv) * d.c_uv + a * d_uuv),
            c_vv=(-(h + h_vv) * d.c + (a_vv - a) * d.c_u + (h_v + h_vvv) * d.c_v
                  + 2.0 * a_v * d.c_uv),
        )
