"""Planar geometry: rotations in the plane, angle wrapping, and smooth curves with a free side.

Notation (seed 001 eqs. 1–4 and 29; world frame (x, y), angles counter-clockwise positive):

- J = [[0, −1], [1, 0]]: rotation by +90° (:func:`rot90`); R(θ): rotation by θ (:func:`rot`).
- U: a planar curve p(t) with parameter t.  The *free side* is where a body touching it is.
  N: the unit normal pointing into the free side (N = ∇D/|∇D| for an implicit D(X) that is
  > 0 on the free side); T = J N the unit tangent.  ``side`` = +1 when the free side lies to
  the right of p′(t), −1 to the left, so that T = side · p′/|p′|.
- s: arc length along T (ds/dt = side·|p′|); φ_U: the angle of T, with dφ_U/ds = κ_u.
- κ_u = 1/ρ_u: the signed curvature of U, > 0 where U is convex (it bulges into the free side,
  e.g. the outside of a circle, κ_u = 1/R), < 0 where it is concave (the inside of a circle,
  κ_u = −1/R); κ_u = side·(p′ × p″)/|p′|³ = TᵀHT/|∇D| with H the Hessian of D.

The gliding and rolling of a convex effector along such a curve are in
:mod:`rollrl.dynamics.planar`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rollrl._validation import as_array, positive
from rollrl.errors import ConvergenceError, InvalidInputError, SingularConfigurationError

__all__ = [
    "Circle",
    "CurveFrame",
    "Ellipse",
    "GraphCurve",
    "Line",
    "PlanarCurve",
    "PolynomialCurve",
    "SineBump",
    "cross2",
    "rot",
    "rot90",
    "wrap_angle",
]


def rot90(v: np.ndarray) -> np.ndarray:
    """J v, the vectors v [..., 2] turned by +90° (J = [[0, −1], [1, 0]]; seed 001 eq. 29)."""
    v = np.asarray(v, dtype=np.float64)
    out = np.empty(v.shape)
    out[..., 0] = -v[..., 1]
    out[..., 1] = v[..., 0]
    return out


def rot(theta) -> np.ndarray:
    """R(θ) = [[cos θ, −sin θ], [sin θ, cos θ]], θ [...] -> [..., 2, 2]."""
    th = np.asarray(theta, dtype=np.float64)
    c, s = np.cos(th), np.sin(th)
    R = np.empty((*th.shape, 2, 2))
    R[..., 0, 0] = c
    R[..., 0, 1] = -s
    R[..., 1, 0] = s
    R[..., 1, 1] = c
    return R


def wrap_angle(theta) -> np.ndarray:
    """θ wrapped to (−π, π].  Any shape."""
    return np.pi - np.remainder(np.pi - np.asarray(theta, dtype=np.float64), 2.0 * np.pi)


def _pairs(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Stack two equally shaped arrays along a new last axis of length 2."""
    out = np.empty((*np.shape(x), 2))
    out[..., 0] = x
    out[..., 1] = y
    return out


def cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The scalar cross product a × b = a_x b_y − a_y b_x of planar vectors, [..., 2] -> [...]."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _free_side(free_side: str) -> int:
    if free_side not in ("left", "right"):
        raise InvalidInputError(f"free_side must be 'left' or 'right', got {free_side!r}")
    return 1 if free_side == "right" else -1


# Gauss–Legendre nodes for arc lengths.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(24)


# -- curves ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class CurveFrame:
    """Differential geometry of U at parameters t (each batched like t).

    Attributes:
        point: p(t), [..., 2] (m).
        normal: N, unit, into the free side, [..., 2].
        tangent: T = J N, [..., 2].
        curvature: κ_u (1/m), > 0 convex, < 0 concave.
        speed: ds/dt = side·|p′| (m per unit of t).
    """

    point: np.ndarray
    normal: np.ndarray
    tangent: np.ndarray
    curvature: np.ndarray
    speed: np.ndarray


class PlanarCurve(ABC):
    """A smooth planar curve p(t) with a free side (module doc for the conventions).

    Subclasses implement :meth:`jet`; they may override :meth:`closest_parameter` with a closed
    form.

    Attributes:
        side: +1 if the free side is to the right of p′(t), −1 if to the left.
        t_range: (t_min, t_max): the parameter interval searched for closest points (for a
            periodic curve one period).
        periodic: whether p(t + t_max − t_min) = p(t).
        name: used in messages.
    """

    side: int
    t_range: tuple[float, float]
    periodic: bool = False
    name: str = "curve"

    @abstractmethod
    def jet(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """p(t), p′(t), p″(t), each [..., 2], for parameters t [...]."""

    def point(self, t) -> np.ndarray:
        """p(t), [..., 2] (m)."""
        return self.jet(t)[0]

    def frame(self, t) -> CurveFrame:
        """N, T, κ_u and ds/dt at parameters t (see :class:`CurveFrame`)."""
        p, dp, ddp = self.jet(np.asarray(t, dtype=np.float64))
        speed = np.linalg.norm(dp, axis=-1)
        if np.any(speed <= 0):
            raise SingularConfigurationError(f"{self.name}: p′(t) = 0 (not a regular curve)")
        T = self.side * dp / speed[..., None]
        N = -rot90(T)  # T = J N ⇔ N = −J T
        kappa = self.side * cross2(dp, ddp) / speed**3
        return CurveFrame(p, N, T, kappa, self.side * speed)

    def curvature(self, t) -> np.ndarray:
        """κ_u(t) (1/m), > 0 where U is convex towards the free side."""
        return self.frame(t).curvature

    def tangent_angle(self, t) -> np.ndarray:
        """φ_U(t), the angle of T in (−π, π] (unwrap along a path for a continuous angle)."""
        T = self.frame(t).tangent
        return np.arctan2(T[..., 1], T[..., 0])

    def arc_length(self, t0: float, t1) -> np.ndarray:
        """s(t1) − s(t0) along T (m; negative when moving against T), t1 [...] -> [...].

        Composite 24-point Gauss–Legendre quadrature of ds/dt (error ≪ 1e-12 on smooth
        curves for pieces of unit parameter length).
        """
        t1 = np.asarray(t1, dtype=np.float64)
        out = np.empty(t1.shape)
        for idx, b in np.ndenumerate(t1):
            n = max(1, int(np.ceil(abs(b - t0) / 0.25)))
            edges = np.linspace(t0, b, n + 1)
            h = 0.5 * np.diff(edges)
            mid = 0.5 * (edges[1:] + edges[:-1])
            nodes = mid[:, None] + h[:, None] * _GL_X[None]
            speed = np.linalg.norm(self.jet(nodes)[1], axis=-1)
            out[idx] = self.side * float(np.sum(h[:, None] * _GL_W[None] * speed))
        return out

    def _grid(self, n: int = 512) -> np.ndarray:
        a, b = self.t_range
        return np.linspace(a, b, n, endpoint=not self.periodic)

    def closest_parameter(self, X, t0=None, tol: float = 1e-13, max_iter: int = 30) -> np.ndarray:
        """The parameter t of the point of U closest to X (the foot of the normal through X).

        Newton's method on g(t) = p′·(p − X) from ``t0`` (a warm start) or from the best
        point of a grid over ``t_range``.

        Args:
            X: points [..., 2] (m).
            t0: starting parameters [...] (None: grid search).
            tol: convergence tolerance on the Newton step, relative to the parameter range.
            max_iter: Newton iterations.

        Raises:
            ConvergenceError: Newton did not converge (X near the evolute of U, where the
                closest point is not unique).
        """
        X = np.asarray(X, dtype=np.float64)
        shape = X.shape[:-1]
        scale = self.t_range[1] - self.t_range[0]
        if t0 is not None and X.shape == (2,):  # the simulator's hot path: one point, warm
            t = float(t0)
            x0, y0 = float(X[0]), float(X[1])
            for _ in range(max_iter):
                p, dp, ddp = self.jet(t)
                rx, ry = float(p[0]) - x0, float(p[1]) - y0
                g = float(dp[0]) * rx + float(dp[1]) * ry
                dg = float(ddp[0]) * rx + float(ddp[1]) * ry + float(dp[0] ** 2 + dp[1] ** 2)
                if not dg > 0:
                    return self.closest_parameter(X, None, tol, max_iter)
                step = g / dg
                t -= step
                if abs(step) < tol * scale:
                    return np.array(t)
            return self.closest_parameter(X, None, tol, max_iter)
        if t0 is None:
            grid = self._grid()
            P = self.point(grid)  # [n, 2]
            d2 = np.sum((X[..., None, :] - P) ** 2, axis=-1)
            t = grid[np.argmin(d2, axis=-1)]
        else:
            t = np.broadcast_to(np.asarray(t0, dtype=np.float64), shape).copy()
        for _ in range(max_iter):
            p, dp, ddp = self.jet(t)
            r = p - X
            g = np.sum(dp * r, axis=-1)
            dg = np.sum(ddp * r, axis=-1) + np.sum(dp * dp, axis=-1)
            if np.any(dg <= 0):
                if t0 is not None:  # a bad warm start: restart from the grid
                    return self.closest_parameter(X, None, tol, max_iter)
                raise ConvergenceError(
                    f"{self.name}: no unique closest point (a point lies beyond the centre of "
                    "curvature)"
                )
            step = g / dg
            t = t - step
            if np.all(np.abs(step) < tol * scale):
                return t
        raise ConvergenceError(
            f"{self.name}: closest-point Newton did not converge in {max_iter} iterations "
            f"(last step {np.abs(step).max():.3g})"
        )

    def signed_distance(self, X, t0=None) -> tuple[np.ndarray, np.ndarray]:
        """(δ, t): the distance of X from U, > 0 on the free side, and the foot's parameter."""
        t = self.closest_parameter(X, t0)
        fr = self.frame(t)
        return np.sum((np.asarray(X, dtype=np.float64) - fr.point) * fr.normal, axis=-1), t


class Line(PlanarCurve):
    """The line p(t) = p₀ + t d̂ (κ_u = 0).

    Args:
        point: p₀ (m).
        direction: d (normalized here).
        free_side: "left" (default: for d = (1, 0) the free side is above, y > 0) or "right".
    """

    def __init__(self, point=(0.0, 0.0), direction=(1.0, 0.0), free_side: str = "left"):
        self.p0 = as_array("point", point, (2,))
        d = as_array("direction", direction, (2,))
        if not np.linalg.norm(d) > 0:
            raise InvalidInputError("Line: direction must be non-zero")
        self.d = d / np.linalg.norm(d)
        self.side = _free_side(free_side)
        self.t_range = (-10.0, 10.0)
        self.name = f"Line(point={self.p0.tolist()}, direction={self.d.round(6).tolist()})"

    def jet(self, t):
        """p, p′, p″ of the line."""
        t = np.asarray(t, dtype=np.float64)[..., None]
        return self.p0 + t * self.d, np.broadcast_to(self.d, (*t.shape[:-1], 2)), np.zeros(
            (*t.shape[:-1], 2)
        )

    def closest_parameter(self, X, t0=None, tol=1e-13, max_iter=30):
        """Closed form t = (X − p₀)·d̂."""
        return np.sum((np.asarray(X, dtype=np.float64) - self.p0) * self.d, axis=-1)


class Ellipse(PlanarCurve):
    """The ellipse p(t) = c + R(α) (a cos t, b sin t), counter-clockwise.

    Args:
        a: semi-axis along the ellipse's own x-axis (m).
        b: semi-axis along its y-axis (m).
        center: c (m).
        angle: α, the angle of its x-axis (rad).
        outside: the free side is the outside (convex, κ_u > 0) or the inside (concave).
    """

    periodic = True

    def __init__(self, a: float, b: float, center=(0.0, 0.0), angle: float = 0.0,
                 outside: bool = True):
        self.a = positive("a", a)
        self.b = positive("b", b)
        self.center = as_array("center", center, (2,))
        self.angle = float(angle)
        self._R = rot(self.angle)
        self.outside = bool(outside)
        self.side = 1 if outside else -1
        self.t_range = (0.0, 2 * np.pi)
        self.name = (
            f"Ellipse(a={self.a:g}, b={self.b:g}, center={self.center.tolist()}, "
            f"angle={self.angle:g}, outside={self.outside})"
        )

    def jet(self, t):
        """p, p′, p″ of the ellipse."""
        t = np.asarray(t, dtype=np.float64)
        ca, sa = self.a * np.cos(t), self.b * np.sin(t)
        dca, dsa = -self.a * np.sin(t), self.b * np.cos(t)
        R = self._R
        p = _pairs(R[0, 0] * ca + R[0, 1] * sa, R[1, 0] * ca + R[1, 1] * sa)
        dp = _pairs(R[0, 0] * dca + R[0, 1] * dsa, R[1, 0] * dca + R[1, 1] * dsa)
        return self.center + p, dp, -p

    def conic_parameters(self) -> np.ndarray:
        """β of the conic x²β₀ + y²β₁ + xyβ₂ + xβ₃ + yβ₄ = 1 through this ellipse, [5].

        Raises:
            InvalidInputError: the origin lies on the ellipse (no such normalization).
        """
        A0 = self._R @ np.diag([self.a**-2, self.b**-2]) @ self._R.T
        c = self.center
        k = 1.0 - c @ A0 @ c
        if abs(k) < 1e-12:
            raise InvalidInputError(f"{self.name}: the origin lies on the ellipse")
        b = -2.0 * A0 @ c
        return np.array([A0[0, 0], A0[1, 1], 2 * A0[0, 1], b[0], b[1]]) / k


class Circle(Ellipse):
    """The circle of radius R about ``center`` (closed-form closest points).

    Args:
        radius: R (m).
        center: (m).
        outside: free side outside (κ_u = 1/R: an epicycloid when a disk rolls on it) or inside
            (κ_u = −1/R: a hypocycloid).
    """

    def __init__(self, radius: float, center=(0.0, 0.0), outside: bool = True):
        super().__init__(radius, radius, center, 0.0, outside)
        self.radius = self.a
        self.name = f"Circle(radius={self.radius:g}, center={self.center.tolist()}, " \
                    f"outside={self.outside})"

    def closest_parameter(self, X, t0=None, tol=1e-13, max_iter=30):
        """Closed form t = atan2 of X − c (the centre itself has no closest point)."""
        r = np.asarray(X, dtype=np.float64) - self.center
        if np.any(np.linalg.norm(r, axis=-1) < 1e-12 * self.radius):
            raise ConvergenceError(f"{self.name}: the centre has no unique closest point")
        return np.arctan2(r[..., 1], r[..., 0])


class GraphCurve(PlanarCurve):
    """The graph y = f(x), p(t) = (t, f(t)), with the free side above (or below).

    Args:
        f: f(x), and its derivatives ``df``, ``d2f`` (callables on arrays).
        x_range: the interval searched for closest points (m).
        free_side: "above" (default) or "below".
        name: used in messages.
    """

    def __init__(
        self,
        f: Callable[[np.ndarray], np.ndarray],
        df: Callable[[np.ndarray], np.ndarray],
        d2f: Callable[[np.ndarray], np.ndarray],
        x_range=(-1.0, 1.0),
        free_side: str = "above",
        name: str = "GraphCurve",
    ):
        if free_side not in ("above", "below"):
            raise InvalidInputError(f"free_side must be 'above' or 'below', got {free_side!r}")
        self.f, self.df, self.d2f = f, df, d2f
        self.side = -1 if free_side == "above" else 1  # above = left of p′ = (1, f′)
        lo, hi = (float(v) for v in x_range)
        if not hi > lo:
            raise InvalidInputError(f"x_range must be increasing, got {x_range}")
        self.t_range = (lo, hi)
        self.name = name

    def jet(self, t):
        """The jet p = (t, f), p′ = (1, f′), p″ = (0, f″)."""
        t = np.asarray(t, dtype=np.float64)
        return (
            _pairs(t, self.f(t)),
            _pairs(np.ones_like(t), self.df(t)),
            _pairs(np.zeros_like(t), self.d2f(t)),
        )


class PolynomialCurve(GraphCurve):
    """y = Σᵢ cᵢ xⁱ (``coefficients`` c₀, c₁, … in increasing degree), free side above."""

    def __init__(self, coefficients, x_range=(-1.0, 1.0), free_side: str = "above"):
        c = as_array("coefficients", coefficients)
        if c.ndim != 1 or c.size < 1:
            raise InvalidInputError(f"coefficients must be a non-empty vector, got {c.shape}")
        self.coefficients = c
        pv = np.polynomial.polynomial
        c1, c2 = pv.polyder(c, 1), pv.polyder(c, 2)
        super().__init__(
            lambda x: pv.polyval(x, c), lambda x: pv.polyval(x, c1), lambda x: pv.polyval(x, c2),
            x_range, free_side, f"PolynomialCurve({c.tolist()})",
        )  # fmt: skip


class SineBump(GraphCurve):
    """y = c + a sin(kx) + b cos(kx) (linear in (c, a, b) for a known wavenumber k).

    Args:
        amplitude: A = √(a² + b²) (m).
        wavelength: 2π/k (m).
        offset: c (m).
        phase: ϕ, with a = A cos ϕ, b = A sin ϕ (rad).
        x_range: interval searched for closest points (m).
        free_side: "above" or "below".
    """

    def __init__(self, amplitude: float, wavelength: float, offset: float = 0.0,
                 phase: float = 0.0, x_range=(-1.0, 1.0), free_side: str = "above"):
        self.k = 2 * np.pi / positive("wavelength", wavelength)
        self.params = np.array(
            [float(offset), amplitude * np.cos(phase), amplitude * np.sin(phase)]
        )
        c, a, b = self.params
        k = self.k
        super().__init__(
            lambda x: c + a * np.sin(k * x) + b * np.cos(k * x),
            lambda x: k * (a * np.cos(k * x) - b * np.sin(k * x)),
            lambda x: -k * k * (a * np.sin(k * x) + b * np.cos(k * x)),
            x_range,
            free_side,
            f"SineBump(amplitude={amplitude:g}, wavelength={wavelength:g}, offset={offset:g})",
        )
