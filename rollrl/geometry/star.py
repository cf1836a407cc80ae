"""Star-shaped surfaces given by a spherical-harmonic radius function (docs/design.md §3.7).

Notation (docs/design.md §3.1, §3.7; as :mod:`rollrl.geometry.surface` and its harmonics):

- α = (u, v): azimuth and elevation (rad) of the body-frame direction
  d(u, v) = (cos v cos u, cos v sin u, sin v).
- ρ(u, v) = Σ_{l≤N} Σ_{|m|≤l} f_lm Y_lm(u, v) > 0: the radius (m); f: the coefficients, [p],
  p = (N + 1)², ordered by l, then m = −l..l (real orthonormal harmonics, no Condon–Shortley
  phase).
- c(u, v) = ρ(u, v) d(u, v): the chart (body frame, about the body origin), so the chart
  parameters of a surface point are the direction angles of the point itself.  Its partials
  follow from those of ρ and d, e.g. c_u = ρ_u d + ρ d_u, c_uv = ρ_uv d + ρ_u d_v + ρ_v d_u +
  ρ d_uv; M, K, T, the Gauss frame and the support map then come from
  :class:`~rollrl.geometry.surface.Surface`.
- Normal n = c_u × c_v/|c_u × c_v|, outward (c_u × c_v = ρ² cos v d + tangential terms).
- κ₁ ≤ κ₂: principal curvatures (eigenvalues of K); strictly convex ⇔ κ₁ > 0 everywhere.

The chart is singular at the poles v = ±π/2 (c_u = 0 there); the support solve steps on the
sphere of directions and passes over them (see :meth:`Surface.support_parameters`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rollrl._validation import as_array, integer, positive
from rollrl.errors import InvalidInputError, NonConvexSurfaceError
from rollrl.geometry.charts import radial_jet
from rollrl.geometry.harmonics import (
    degree_from_count,
    harmonic_indices,
    harmonic_series,
    n_coefficients,
    project_onto_harmonics,
    sphere_quadrature,
)
from rollrl.geometry.surface import Surface, SurfaceJet


@dataclass(frozen=True)
class ConvexityReport:
    """Result of a convexity check of a closed surface on a grid of chart points.

    Attributes:
        is_convex: True when every principal curvature on the grid is > 0 (and, for a surface
            of revolution, the poles are smooth).
        min_curvature: the smallest principal curvature κ₁ found (1/m).
        max_curvature: the largest principal curvature κ₂ found (1/m).
        argmin: chart parameters α where κ₁ is smallest, [2].
        n_points: number of grid points checked.
        message: one line saying what was found, for error messages and logs.
    """

    is_convex: bool
    min_curvature: float
    max_curvature: float
    argmin: np.ndarray
    n_points: int
    message: str


def principal_curvature_range(
    surface: Surface, uv: np.ndarray, *, chunk: int = 4096
) -> tuple[float, float, np.ndarray]:
    """Smallest and largest principal curvature of ``surface`` over chart points uv ([n, 2]).

    Returns:
        (min κ₁, max κ₂, α at the min κ₁ [2]), evaluated in chunks to bound memory.
    """
    lo, hi, where = np.inf, -np.inf, uv[0]
    for start in range(0, uv.shape[0], chunk):
        block = uv[start : start + chunk]
        kappa = np.linalg.eigvalsh(surface.geometry(block, strict=False).curvature)
        i = int(np.argmin(kappa[:, 0]))
        if kappa[i, 0] < lo:
            lo, where = float(kappa[i, 0]), block[i].copy()
        hi = max(hi, float(kappa[:, 1].max()))
    return lo, hi, where


class StarSurface(Surface):
    """A closed star-shaped surface c(u, v) = ρ(u, v) d(u, v) with ρ a spherical-harmonic series.

    At construction ρ is checked to be positive on a grid (an error names the minimum), and
    :attr:`is_convex` is set by :meth:`convexity_check` (κ₁ > 0 on a grid).  The support point
    uses the generic warm-started Newton solve, cold-started from the best point of a coarse
    grid of the surface (so it starts in the right basin even far from a sphere).

    Args:
        coefficients: f, [p] with p = (N + 1)², ordered by l then m = −l..l (m).
        degree: N; inferred from the number of coefficients when None.
        name: used in error messages; defaults to ``StarSurface(degree=N)``.
        check_grid: elevation nodes of the construction checks (positivity and convexity);
            default max(32, 3(N + 1)), with twice as many azimuths.

    Attributes:
        coefficients: f, [p] (read-only).
        degree: N.
        min_radius: smallest ρ on the check grid (m).
        max_radius: largest ρ on the check grid (m).
        convexity: the :class:`ConvexityReport` of the construction check.
        is_convex: ``convexity.is_convex``.

    Raises:
        InvalidInputError: wrong number of coefficients, a non-finite entry, or ρ ≤ 0 somewhere
            on the check grid.
    """

    azimuth_elevation_chart = True

    def __init__(
        self,
        coefficients,
        degree: int | None = None,
        *,
        name: str | None = None,
        check_grid: int | None = None,
    ):
        f = as_array("coefficients", coefficients)
        if f.ndim != 1:
            raise InvalidInputError(
                f"StarSurface: coefficients must be a 1-D array [(N + 1)²], got shape {f.shape}"
            )
        if degree is None:
            degree = degree_from_count(f.shape[0])
        elif f.shape[0] != n_coefficients(degree):
            raise InvalidInputError(
                f"StarSurface: degree {degree} needs {n_coefficients(degree)} coefficients, "
                f"got {f.shape[0]}"
            )
        self.coefficients = f.copy()
        self.coefficients.flags.writeable = False
        self.degree = int(degree)
        self.name = name or f"StarSurface(degree={self.degree})"
        self._check_grid = int(check_grid or max(32, 3 * (self.degree + 1)))
        self._seeds: tuple[np.ndarray, np.ndarray] | None = None

        q = sphere_quadrature(self._check_grid)
        rho = self.radius(q.u, q.v)
        i = int(np.argmin(rho))
        if rho[i] <= 0.0:
            raise InvalidInputError(
                f"{self.name}: the radius ρ must be > 0 over the whole sphere; its minimum on a "
                f"{q.shape[0]}×{q.shape[1]} grid is ρ = {rho[i]:.4g} m at (u, v) = "
                f"({q.u[i]:.4f}, {q.v[i]:.4f}) rad"
            )
        self.min_radius = float(rho[i])
        self.max_radius = float(rho.max())
        self.convexity = self.convexity_check(self._check_grid)
        self.is_convex = self.convexity.is_convex
        # Y_lm(−d) = (−1)^l Y_lm(d): ρ is even (the body symmetric about the origin) iff every
        # odd-degree coefficient vanishes.
        odd = np.repeat(np.arange(self.degree + 1) % 2 == 1, 2 * np.arange(self.degree + 1) + 1)
        self.centrally_symmetric = bool(np.all(self.coefficients[odd] == 0.0))

    # -- constructors ----------------------------------------------------------------------------
    @classmethod
    def sphere(cls, radius: float, degree: int = 0) -> StarSurface:
        """A sphere of ``radius`` (m) about the origin: f_00 = radius·√(4π), all else zero."""
        f = np.zeros(n_coefficients(degree))
        f[0] = positive("radius", radius) * np.sqrt(4 * np.pi)
        return cls(f, degree, name=f"StarSurface.sphere(radius={radius:g}, degree={degree})")

    @classmethod
    def random(
        cls,
        degree: int = 4,
        *,
        seed: int | np.random.Generator = 0,
        radius: float = 0.03,
        amplitude: float = 0.15,
        name: str | None = None,
    ) -> StarSurface:
        """A random smooth star-shaped body about a sphere of ``radius``, reproducible by seed.

        f_00 = radius·√(4π), so the mean radius is ``radius``, and every other coefficient of
        degree l ≥ 1 is drawn independently from N(0, σ_l²) with σ_l = amplitude·f_00/(l + 1)³:
        the fast decay keeps the surface smooth, and for small amplitudes (0.15 at degree ≤ 8
        in the tests) close to the sphere and strictly convex.  Convexity is not guaranteed:
        read :attr:`is_convex` (the construction check) before using the support map.

        Args:
            degree: N ≥ 0, the largest harmonic degree.
            seed: an integer seed of ``numpy.random.default_rng`` or a Generator (drawn from,
                p − 1 standard normals in coefficient order).
            radius: the mean radius (m), > 0.
            amplitude: the relative size of the perturbation, ≥ 0 (0 gives the sphere).
            name: used in error messages; defaults to one naming the arguments.

        Example:
            >>> star = StarSurface.random(4, seed=0)
            >>> star.degree, bool(star.is_convex), round(star.min_radius, 3)
            (4, True, 0.029)
        """
        degree = integer("degree", degree)
        radius = positive("radius", radius)
        try:
            amplitude = float(amplitude)
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(f"amplitude must be a number ≥ 0, got {amplitude!r}") from exc
        if not (np.isfinite(amplitude) and amplitude >= 0.0):
            raise InvalidInputError(f"amplitude must be a finite number ≥ 0, got {amplitude!r}")
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        l, _ = harmonic_indices(degree)
        f = np.zeros(n_coefficients(degree))
        f[0] = radius * np.sqrt(4 * np.pi)
        f[1:] = rng.normal(size=f.size - 1) * amplitude * f[0] / (l[1:] + 1.0) ** 3
        if name is None:
            drawn = "" if isinstance(seed, np.random.Generator) else f", seed={seed!r}"
            name = (f"StarSurface.random(degree={degree}{drawn}, radius={radius:g}, "
                    f"amplitude={amplitude:g})")
        return cls(f, degree, name=name)

    @classmethod
    def from_function(
        cls,
        rho_fn: Callable[[np.ndarray, np.ndarray], np.ndarray],
        degree: int,
        *,
        n_quad: int | None = None,
        name: str | None = None,
    ) -> StarSurface:
        """Least-squares projection of a radius function onto the harmonics of degree ≤ N.

        The fit minimizes Σ_i w_i (ρ(u_i, v_i) − Σ_k f_k Y_k(u_i, v_i))² over a product
        quadrature (:func:`~rollrl.geometry.harmonics.sphere_quadrature`) with n_quad ≥ N + 1
        elevation nodes, on which the harmonics are exactly orthonormal, so this is the L²
        projection (the weighted normal equations have XᵀWX = I there, so f = XᵀWy): a
        band-limited ρ of degree ≤ N is recovered to rounding.

        Args:
            rho_fn: ρ(u, v) in m for arrays of azimuths and elevations (rad), vectorized.
            degree: N.
            n_quad: elevation nodes of the quadrature, default 2(N + 1) + 8.
            name: name of the surface.

        Raises:
            InvalidInputError: n_quad < N + 1, ρ not finite or of the wrong shape, or the fit
                not positive.
        """
        f = project_onto_harmonics(rho_fn, degree, n_quad, caller="from_function",
                                   arg="n_quad", what="rho_fn(u, v)", each="radius per point")
        return cls(f, degree, name=name or f"StarSurface.from_function(degree={degree})")

    # -- geometry --------------------------------------------------------------------------------
    def radius(self, u, v) -> np.ndarray:
        """ρ(u, v) in m for azimuths and elevations (rad) of any broadcasting shapes."""
        return harmonic_series(self.coefficients, u, v)[0]

    def radius_jet(self, uv) -> list[np.ndarray]:
        """[ρ, ρ_u, ρ_v, ρ_uu, ρ_uv, ρ_vv] at α = uv ([..., 2]), each [...]."""
        uv = as_array("uv", uv, (2,))
        return harmonic_series(self.coefficients, uv[..., 0], uv[..., 1], derivatives=2)

    def jet(self, uv) -> SurfaceJet:
        """Point and partials of c = ρ d at α = uv ([..., 2]), each [..., 3] (body frame)."""
        uv = as_array("uv", uv, (2,))
        return radial_jet([x[..., None] for x in self.radius_jet(uv)], uv)

    def convexity_check(self, n_grid: int | None = None) -> ConvexityReport:
        """Principal curvatures on an n_grid × 2 n_grid grid (Gauss–Legendre in sin v, uniform u).

        The grid avoids the poles, where K in this chart is ill-conditioned (it is the ratio of
        quantities vanishing like cos² v); its nearest nodes are about 2.4/n_grid rad away.

        Args:
            n_grid: elevation nodes, default that of the construction check.

        Returns:
            A :class:`ConvexityReport` (is_convex ⇔ κ₁ > 0 at every grid point).
        """
        q = sphere_quadrature(int(n_grid or self._check_grid))
        uv = np.stack([q.u, q.v], axis=-1)
        lo, hi, where = principal_curvature_range(self, uv)
        ok = lo > 0.0
        msg = (
            f"{self.name}: κ₁ ≥ {lo:.4g} 1/m (min at (u, v) = ({where[0]:.4f}, {where[1]:.4f})), "
            f"κ₂ ≤ {hi:.4g} 1/m on a {q.shape[0]}×{q.shape[1]} grid: "
            + ("strictly convex" if ok else "not convex")
        )
        return ConvexityReport(ok, lo, hi, where, uv.shape[0], msg)

    # -- support map -----------------------------------------------------------------------------
    def require_convex(self) -> None:
        """Raise :class:`NonConvexSurfaceError` (with the curvature found) unless convex."""
        if not self.is_convex:
            raise NonConvexSurfaceError(
                f"{self.convexity.message}; the support map s(n) and the plates model need a "
                "strictly convex surface"
            )

    def initial_parameters(self, n: np.ndarray) -> np.ndarray:
        """The point of a coarse surface grid (16 × 32) maximizing ⟨c, n⟩, [..., 3] -> [..., 2].

        On a convex surface this lands within a grid cell of s(n), inside Newton's basin, even
        where s(n) is far from the direction n (elongated shapes).
        """
        if self._seeds is None:
            q = sphere_quadrature(16)
            uv = np.stack([q.u, q.v], axis=-1)
            self._seeds = (uv, self.point(uv))
        uv, pts = self._seeds
        n = np.asarray(n, dtype=np.float64)
        best = np.argmax(np.einsum("...i,ki->...k", n, pts), axis=-1)
        return uv[best]
