"""Surfaces with closed-form charts: plane, sphere, ellipsoid, cylinder.

Charts (α = (u, v)):

- :class:`Plane`: c = o + u·e₁ + v·e₂, normal e₁ × e₂ (orthonormal chart: M = I, K = 0, T = 0).
- :class:`Sphere`: c = center + r·d(u, v) with d = (cos v cos u, cos v sin u, sin v), u the
  azimuth and v the elevation (|v| < π/2 off the poles).  K = I/r, T = (tan v / r, 0).
- :class:`Ellipsoid`: c = center + diag(a, b, c)·d(u, v), same angles (not an orthogonal
  chart unless a = b; the general M of :mod:`rollrl.geometry.surface` covers it).
- :class:`FittedEllipsoid`: any ellipsoid, c = center + R diag(a) d(u, v) (R its principal
  axes; the fitted ellipsoids of :mod:`rollrl.reconstruction`).
- :class:`Cylinder`: c = center + (a cos u, a sin u, v), u the angle and v the height (not
  closed, not a direction chart); M = diag(a, 1), K = diag(1/a, 0), T = 0.
"""

from __future__ import annotations

import numpy as np

from rollrl._validation import as_array, directions, positive
from rollrl.errors import InvalidInputError
from rollrl.geometry.charts import direction_jet, direction_parameters
from rollrl.geometry.surface import Surface, SurfaceJet

__all__ = ["Cylinder", "Ellipsoid", "FittedEllipsoid", "Plane", "Sphere", "ellipsoid_radius"]


def _scaled_direction_jet(center: np.ndarray, scale, uv) -> SurfaceJet:
    """Jet of c = center + scale·d(u, v): scale r (sphere) or the semi-axes A [3] (ellipsoid)."""
    d = direction_jet(np.asarray(uv, dtype=np.float64))
    return SurfaceJet(
        center + scale * d.c, scale * d.c_u, scale * d.c_v, scale * d.c_uu, scale * d.c_uv,
        scale * d.c_vv,
    )


class Plane(Surface):
    """The plane through ``origin`` spanned by orthonormal ``e1``, ``e2``; normal e₁ × e₂.

    The default is the plane z = 0 with normal +e_z (the lower plate, facing the object).
    """

    is_convex = False

    def __init__(self, origin=(0.0, 0.0, 0.0), e1=(1.0, 0.0, 0.0), e2=(0.0, 1.0, 0.0)):
        self.origin = as_array("origin", origin, (3,))
        self.e1 = as_array("e1", e1, (3,))
        self.e2 = as_array("e2", e2, (3,))
        gram = np.array([[self.e1 @ self.e1, self.e1 @ self.e2], [0.0, self.e2 @ self.e2]])
        if not np.allclose(gram, [[1.0, 0.0], [0.0, 1.0]], atol=1e-9):
            raise ValueError(f"Plane: e1 = {self.e1} and e2 = {self.e2} must be orthonormal")
        self.name = f"Plane(normal={np.cross(self.e1, self.e2).round(6).tolist()})"

    def jet(self, uv):
        """Point and derivatives of the chart (closed form), [..., 2] -> [..., 3] each."""
        uv = np.asarray(uv, dtype=np.float64)
        zero = np.zeros((*uv.shape[:-1], 3))
        c = self.origin + uv[..., :1] * self.e1 + uv[..., 1:] * self.e2
        return SurfaceJet(
            c, zero + self.e1, zero + self.e2, zero.copy(), zero.copy(), zero.copy()
        )


class Sphere(Surface):
    """Sphere of radius ``radius`` (m) about ``center``; chart by azimuth u and elevation v."""

    is_convex = True
    centrally_symmetric = True

    def __init__(self, radius: float, center=(0.0, 0.0, 0.0)):
        self.radius = positive("radius", radius)
        self.center = as_array("center", center, (3,))
        self.name = f"Sphere(radius={self.radius:g})"

    def jet(self, uv):
        """Point and derivatives of the chart (closed form), [..., 2] -> [..., 3] each."""
        return _scaled_direction_jet(self.center, self.radius, uv)

    def support_parameters(self, n, uv0=None, **_):
        """Chart parameters of s(n) in closed form (``uv0`` is not needed)."""
        return direction_parameters(directions("n", n))

    def support_point(self, n, uv0=None):
        """s(n) in closed form, [..., 3] -> [..., 3]."""
        n = directions("n", n)
        return self.center + self.radius * n / np.linalg.norm(n, axis=-1, keepdims=True)


class Ellipsoid(Surface):
    """Ellipsoid x²/a² + y²/b² + z²/c² = 1 about ``center`` (semi-axes in m).

    Support point in closed form: s(n) = A²n / √(nᵀA²n), A = diag(a, b, c).
    """

    is_convex = True
    centrally_symmetric = True

    def __init__(self, semi_axes, center=(0.0, 0.0, 0.0)):
        axes = as_array("semi_axes", semi_axes, (3,))
        for i, a in enumerate(axes):
            positive(f"semi_axes[{i}]", a)
        self.semi_axes = axes
        self.center = as_array("center", center, (3,))
        self.name = f"Ellipsoid(semi_axes={axes.round(6).tolist()})"

    def jet(self, uv):
        """Point and derivatives of the chart (closed form), [..., 2] -> [..., 3] each."""
        return _scaled_direction_jet(self.center, self.semi_axes, uv)

    def support_parameters(self, n, uv0=None, **_):
        """Chart parameters of s(n) in closed form (``uv0`` is not needed)."""
        s = self.support_point(n) - self.center
        return direction_parameters(s / self.semi_axes)

    def support_point(self, n, uv0=None):
        """s(n) in closed form, [..., 3] -> [..., 3]."""
        n = directions("n", n)
        a2n = self.semi_axes**2 * n
        return self.center + a2n / np.sqrt(np.sum(n * a2n, axis=-1, keepdims=True))


def ellipsoid_radius(semi_axes, d: np.ndarray, rotation: np.ndarray | None = None,
                     center: np.ndarray | None = None) -> np.ndarray:
    """ρ(d): distance from the origin along unit directions d [..., 3] to an ellipsoid, [...].

    The ellipsoid of semi-axes A = diag(a, b, c) (m) placed by x ↦ R x + c_o (``rotation`` R
    [3, 3], default I; ``center`` c_o [3] m, default 0) is (y − c_o)ᵀ M (y − c_o) = 1 with
    M = R A⁻² Rᵀ; the ray t·d meets it at the larger root
    t = (dᵀM c_o + √((dᵀM c_o)² − dᵀMd (c_oᵀM c_o − 1))) / dᵀMd, positive while the origin is
    inside (c_oᵀM c_o < 1).  Unplaced (R = I, c_o = 0) it is 1/√((d_x/a)² + (d_y/b)² + (d_z/c)²),
    the radius of the ellipsoid object families (:mod:`rollrl.envs.objects`).

    Raises:
        InvalidInputError: a semi-axis that is not positive, or an origin outside the body.
    """
    axes = as_array("semi_axes", semi_axes, (3,))
    for i, a in enumerate(axes):
        positive(f"semi_axes[{i}]", a)
    d = np.asarray(d, dtype=np.float64)
    if rotation is None and center is None:
        return 1.0 / np.sqrt((d[..., 0] / axes[0]) ** 2 + (d[..., 1] / axes[1]) ** 2
                             + (d[..., 2] / axes[2]) ** 2)
    R = np.eye(3) if rotation is None else as_array("rotation", rotation, (3, 3))
    c = np.zeros(3) if center is None else as_array("center", center, (3,))
    M = R @ np.diag(1.0 / axes**2) @ R.T
    inside = c @ M @ c - 1.0
    if not inside < 0:
        raise InvalidInputError(f"center: the origin must lie inside the placed ellipsoid "
                                f"ellipsoid (c_oᵀ M c_o < 1), got {inside + 1:.6g}")
    dMd = np.einsum("...i,ij,...j->...", d, M, d)
    dMc = d @ (M @ c)
    return (dMc + np.sqrt(dMc**2 - dMd * inside)) / dMd


class Cylinder(Surface):
    """Circular cylinder of radius a about the z axis through ``center`` (not closed).

    Chart c(u, v) = center + (a cos u, a sin u, v): u the angle, v the height; outward normal
    (cos u, sin u, 0).  Orthogonal chart: M = diag(a, 1), K = diag(1/a, 0), T = 0.  A helix
    u = t, v = h t (reduced pitch h) has k_n = −a/(a² + h²), τ_g = h/(a² + h²), k_g = 0 with the
    outward normal (Cui & Dai, seed 003 eq. 21).
    """

    is_convex = False
    azimuth_elevation_chart = False  # (u, v) are angle and height, not a direction chart

    def __init__(self, radius: float, center=(0.0, 0.0, 0.0)):
        self.radius = positive("radius", radius)
        self.center = as_array("center", center, (3,))
        self.name = f"Cylinder(radius={self.radius:g})"

    def jet(self, uv) -> SurfaceJet:
        """Point and partial derivatives to second order at α = uv ([..., 2])."""
        uv = np.asarray(uv, dtype=np.float64)
        u, v = uv[..., 0], uv[..., 1]
        a = self.radius
        cu, su, z = np.cos(u), np.sin(u), np.zeros_like(u)
        c = self.center + np.stack([a * cu, a * su, v], axis=-1)
        c_u = np.stack([-a * su, a * cu, z], axis=-1)
        c_v = np.stack([z, z, z + 1.0], axis=-1)
        c_uu = np.stack([-a * cu, -a * su, z], axis=-1)
        zero = np.zeros_like(c)
        return SurfaceJet(c, c_u, c_v, c_uu, zero, zero.copy())


class FittedEllipsoid(Surface):
    """An ellipsoid with centre c, semi-axes a and principal axes R (columns), body frame.

    Chart by the directions of the principal frame: c(u, v) = c + R (a ⊙ d(u, v)), so the
    poles of the chart are ±a₃ r₃.  Support point in closed form:
    s(n) = c + W n / √(nᵀ W n) with W = R diag(a²) Rᵀ.  :meth:`radial_distance` gives the
    distance from the body origin along a direction (the chart is not radial, so this is not
    called ``radius``: a ``radius`` method marks a radial chart, as on a StarSurface).

    Args:
        center: c, [3] (m).
        semi_axes: a, [3] (m), > 0.
        axes: R, [3, 3], orthonormal.
        name: used in messages.
    """

    is_convex = True
    centrally_symmetric = True
    azimuth_elevation_chart = True

    def __init__(self, center, semi_axes, axes, name: str | None = None):
        self.center = np.asarray(center, dtype=np.float64).reshape(3)
        self.semi_axes = np.asarray(semi_axes, dtype=np.float64).reshape(3)
        self.axes = np.asarray(axes, dtype=np.float64).reshape(3, 3)
        if not np.all(np.isfinite(self.semi_axes)) or np.any(self.semi_axes <= 0):
            raise InvalidInputError(f"FittedEllipsoid: semi_axes must be > 0, got {self.semi_axes}")
        if np.abs(self.axes.T @ self.axes - np.eye(3)).max() > 1e-9:
            raise InvalidInputError("FittedEllipsoid: axes must be an orthonormal matrix")
        W = self.axes @ np.diag(self.semi_axes**2) @ self.axes.T
        self._W = 0.5 * (W + W.T)
        self.shape_matrix = self._W
        """W = R diag(a²) Rᵀ (m²): s(n) = c + W n / √(nᵀWn) (what :class:`ShapeBatch` reads)."""
        Ainv = self.axes @ np.diag(self.semi_axes**-2) @ self.axes.T
        self._A = 0.5 * (Ainv + Ainv.T)  # (X − c)ᵀ A (X − c) = 1
        self.name = name or (
            f"FittedEllipsoid(semi_axes={self.semi_axes.round(6).tolist()}, "
            f"center={self.center.round(6).tolist()})"
        )

    def jet(self, uv) -> SurfaceJet:
        """Point and partials of c + R (a ⊙ d(u, v)), [..., 2] -> [..., 3] each."""
        d = direction_jet(np.asarray(uv, dtype=np.float64))
        Ra = self.axes * self.semi_axes  # R diag(a)
        lin = [x @ Ra.T for x in (d.c, d.c_u, d.c_v, d.c_uu, d.c_uv, d.c_vv)]
        return SurfaceJet(self.center + lin[0], *lin[1:])

    def initial_parameters(self, n: np.ndarray) -> np.ndarray:
        """Chart parameters of s(n) (exact; the closed form needs no start)."""
        return self.support_parameters(n)

    def support_parameters(self, n, uv0=None, **_):
        """Chart parameters of s(n) in closed form, [..., 3] -> [..., 2]."""
        s = self.support_point(n) - self.center
        return direction_parameters((s @ self.axes) / self.semi_axes)

    def support_point(self, n, uv0=None):
        """s(n) in closed form, [..., 3] -> [..., 3]."""
        n = directions("n", n)
        Wn = n @ self._W
        return self.center + Wn / np.sqrt(np.sum(n * Wn, axis=-1, keepdims=True))

    def radial_distance(self, u, v) -> np.ndarray:
        """Distance from the body origin to the surface along d(u, v) (m).

        Raises:
            InvalidInputError: the origin is not inside the ellipsoid.
        """
        u, v = np.broadcast_arrays(np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64))
        cv = np.cos(v)
        d = np.stack([cv * np.cos(u), cv * np.sin(u), np.sin(v)], axis=-1)
        # |t d − c|²_A = 1:  t² dᵀAd − 2t dᵀAc + cᵀAc − 1 = 0, positive root.
        k0 = float(self.center @ self._A @ self.center) - 1.0
        if k0 >= 0:
            raise InvalidInputError(
                f"{self.name}: the body origin is not inside the ellipsoid, so it has no radius "
                "function about the origin"
            )
        a = np.einsum("...i,ij,...j->...", d, self._A, d)
        bh = -(d @ (self._A @ self.center))
        return -k0 / (bh + np.sqrt(bh * bh - a * k0))
