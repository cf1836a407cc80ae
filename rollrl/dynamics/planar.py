"""Planar curves, convex end effectors, and the gliding / rolling kinematics of seed 001 §3.

Notation (seed 001 eqs. 1–12; world frame (x, y), angles counter-clockwise positive):

- U: the unknown surface, a planar curve p(t) with parameter t.  The *free side* is where the
  end effector is.  N: the unit normal pointing into the free side (N = ∇D/|∇D| for an
  implicit D(X) that is > 0 on the free side); T = J N the unit tangent, J = [[0, −1], [1, 0]]
  (seed eq. 29).  ``side`` = +1 when the free side lies to the right of p′(t), −1 to the left,
  so that T = side · p′/|p′|.
- s: arc length along T (ds/dt = side·|p′|); φ_U: the angle of T, with dφ_U/ds = κ_u.
- κ_u = 1/ρ_u: the signed curvature of U, > 0 where U is convex (it bulges into the free side,
  e.g. the outside of a circle, κ_u = 1/R), < 0 where it is concave (the inside of a circle,
  κ_u = −1/R); κ_u = side·(p′ × p″)/|p′|³ = TᵀHT/|∇D| with H the Hessian of D.
- E: the known end effector, a convex body; in its own frame (origin A, its centre of gravity)
  its boundary is Y_E(τ), counter-clockwise, with arc length σ, tangent angle β_E and curvature
  κ_e = 1/ρ_e > 0.
- θ (the seed's θ₃): the effector's orientation, R(θ) its rotation: a body point Y is at
  X = X_A + R(θ) Y (eq. 4).  At the contact the effector's outward normal is −N, so its body
  contact point is the support point of E in the body direction R(θ)ᵀ(−N).
- v = ds/dt: the speed of the contact point along U, the seed's control input (eqs. 5, 9).

Gliding (eqs. 5–8): one body point Y_B of E slides on U with Ẋ_B = v T, and the effector keeps
its attitude relative to U (the same point stays in contact), so θ − φ_U is constant:

    θ̇ = v κ_u = v/ρ_u                        (eqs. 7–8)
    Ẋ_A = v T − θ̇ J R(θ) Y_B                 (eq. 6; the seed's [[sin θ, cos θ], [−cos θ, sin θ]]
                                               is −J R(θ)).

Rolling (eqs. 9–12): no slip, so the contact traverses equal arc lengths on both bodies; with
T = J N the body contact point moves clockwise on E, σ̇ = −v, and θ = φ_U + π − β_E gives

    θ̇ = v (κ_e + κ_u) = v (1/ρ_e + 1/ρ_u) on convex U (eq. 9),  v (1/ρ_e − 1/|ρ_u|) on concave
        U (eq. 12; the OCR prints "convex" for both, the sign shows which is meant)
    Ẋ_A = −θ̇ J R(θ) Y_B                       (eq. 11: a rotation about the contact point).

A convex effector follows U only where the relative curvature κ_e + κ_u > 0: on a concave
stretch with |ρ_u| < ρ_e it would cut into U (a two-point contact, or interference).  The
integrators stop there with a diagnosis (``status = "curvature"``, the reason and the time),
and the rates raise :class:`~rollrl.errors.SingularConfigurationError`.

The integrators (:func:`roll`, :func:`glide`) integrate the rate equations above (eqs. 6, 8,
9, 11, 12) with an adaptive Runge–Kutta method and report the *closure* error
|X_A − (X_U − R(θ) Y_E)|, the distance between the integrated pose and the pose that the contact
geometry dictates: it measures how well the rates and the geometry agree (integrator tolerance).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.integrate

from rollrl._validation import as_array, positive
from rollrl.errors import ConvergenceError, InvalidInputError, SingularConfigurationError

__all__ = [
    "Circle",
    "DiskEffector",
    "Effector",
    "Ellipse",
    "EllipseEffector",
    "GraphCurve",
    "Line",
    "PlanarCurve",
    "PlanarMotion",
    "PolynomialCurve",
    "SineBump",
    "glide",
    "gliding_rate",
    "roll",
    "rolling_rate",
    "rot",
    "rot90",
]

_J = np.array([[0.0, -1.0], [1.0, 0.0]])
"""J: rotation by +90° (seed eq. 29, T = J N)."""


def rot90(v: np.ndarray) -> np.ndarray:
    """J v, the vectors v [..., 2] turned by +90°."""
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


def _pairs(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Stack two equally shaped arrays along a new last axis of length 2."""
    out = np.empty((*np.shape(x), 2))
    out[..., 0] = x
    out[..., 1] = y
    return out


def _cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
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
        kappa = self.side * _cross2(dp, ddp) / speed**3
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


# -- end effectors ----------------------------------------------------------------------------
class Effector(ABC):
    """A strictly convex end effector, its boundary Y_E(τ) in its own frame (counter-clockwise).

    Attributes:
        name: used in messages.
    """

    name: str = "effector"

    @abstractmethod
    def jet(self, tau) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Y_E, Y_E′, Y_E″ at parameters τ [...], each [..., 2] (body frame, m)."""

    @abstractmethod
    def support_parameter(self, n) -> np.ndarray:
        """τ of the boundary point whose outward normal is the body direction n [..., 2]."""

    def boundary(self, tau) -> np.ndarray:
        """Y_E(τ), [..., 2]."""
        return self.jet(tau)[0]

    def curvature(self, tau) -> np.ndarray:
        """κ_e(τ) = 1/ρ_e > 0 (1/m)."""
        _, d, dd = self.jet(tau)
        return _cross2(d, dd) / np.linalg.norm(d, axis=-1) ** 3

    def tangent_angle(self, tau) -> np.ndarray:
        """β_E(τ), the angle of the counter-clockwise tangent in the body frame."""
        d = self.jet(tau)[1]
        return np.arctan2(d[..., 1], d[..., 0])

    def arc_speed(self, tau) -> np.ndarray:
        """dσ/dτ = |Y_E′(τ)| (m)."""
        return np.linalg.norm(self.jet(tau)[1], axis=-1)


class DiskEffector(Effector):
    """A disk of radius ρ_e centred at ``center`` in the effector frame (κ_e = 1/ρ_e).

    Args:
        radius: ρ_e (m).
        center: Y_c, the disk's centre relative to the effector's centre of gravity (m).
    """

    def __init__(self, radius: float, center=(0.0, 0.0)):
        self.radius = positive("radius", radius)
        self.center = as_array("center", center, (2,))
        self.name = f"DiskEffector(radius={self.radius:g}, center={self.center.tolist()})"

    def jet(self, tau):
        """Y_c + ρ (cos τ, sin τ) and its derivatives."""
        tau = np.asarray(tau, dtype=np.float64)
        c, s = np.cos(tau), np.sin(tau)
        r = self.radius
        return (
            self.center + r * np.stack([c, s], -1),
            r * np.stack([-s, c], -1),
            -r * np.stack([c, s], -1),
        )

    def support_parameter(self, n):
        """τ = angle of n."""
        n = np.asarray(n, dtype=np.float64)
        return np.arctan2(n[..., 1], n[..., 0])


class EllipseEffector(Effector):
    """An elliptic end effector Y_c + (a cos τ, b sin τ) (body axes; ρ_e varies along it).

    Args:
        a: semi-axis along the body x-axis (m).
        b: semi-axis along the body y-axis (m).
        center: its centre relative to the centre of gravity (m).
    """

    def __init__(self, a: float, b: float, center=(0.0, 0.0)):
        self.a = positive("a", a)
        self.b = positive("b", b)
        self.center = as_array("center", center, (2,))
        self.name = f"EllipseEffector(a={self.a:g}, b={self.b:g})"

    def jet(self, tau):
        """Y_c + (a cos τ, b sin τ) and its derivatives."""
        tau = np.asarray(tau, dtype=np.float64)
        c, s = np.cos(tau), np.sin(tau)
        return (
            self.center + np.stack([self.a * c, self.b * s], -1),
            np.stack([-self.a * s, self.b * c], -1),
            np.stack([-self.a * c, -self.b * s], -1),
        )

    def support_parameter(self, n):
        """The normal of (a cos τ, b sin τ) is ∝ (b cos τ, a sin τ): τ = atan2(b n_y, a n_x)."""
        n = np.asarray(n, dtype=np.float64)
        return np.arctan2(self.b * n[..., 1], self.a * n[..., 0])


# -- rates ----------------------------------------------------------------------------------
def rolling_rate(v, kappa_e, kappa_u) -> np.ndarray:
    """θ̇ = v (κ_e + κ_u) (seed eqs. 9 and 12), broadcasting.

    Raises:
        SingularConfigurationError: κ_e + κ_u ≤ 0 somewhere (a concave stretch with
            |ρ_u| ≤ ρ_e, which the effector cannot follow).
    """
    ke, ku = np.asarray(kappa_e, dtype=np.float64), np.asarray(kappa_u, dtype=np.float64)
    rel = ke + ku
    if np.any(rel <= 0):
        i = np.unravel_index(np.argmin(rel), rel.shape)
        raise SingularConfigurationError(
            f"rolling: relative curvature κ_e + κ_u = {rel[i]:.4g} 1/m ≤ 0 (ρ_e = "
            f"{1 / np.broadcast_to(ke, rel.shape)[i]:.4g} m on a concave stretch with ρ_u = "
            f"{1 / np.broadcast_to(ku, rel.shape)[i]:.4g} m): the effector cannot follow it"
        )
    return np.asarray(v, dtype=np.float64) * rel


def gliding_rate(v, kappa_u) -> np.ndarray:
    """θ̇ = v κ_u = v/ρ_u (seed eq. 8): the effector keeps its attitude relative to U."""
    return np.asarray(v, dtype=np.float64) * np.asarray(kappa_u, dtype=np.float64)


# -- integrated motions -------------------------------------------------------------------------
@dataclass
class PlanarMotion:
    """A gliding or rolling motion of an effector along U, sampled at times t [n].

    Attributes:
        mode: "roll" or "glide".
        t: times (s).
        s: arc length of the contact along U from the start (m).
        curve_param: the contact's parameter on U.
        effector_param: τ, the contact's parameter on E (constant when gliding).
        theta: θ (rad), continuous.
        theta_dot: θ̇ from eqs. 8/9/12 (rad/s).
        position: X_A, [n, 2] (m).
        velocity: Ẋ_A from eqs. 6/11, [n, 2] (m/s).
        contact: X_B on U, [n, 2] (m).
        normal: N at the contact, [n, 2].
        kappa_u: κ_u at the contact (1/m).
        kappa_e: κ_e at the contact (1/m).
        speed: v (m/s).
        closure_error: max over the samples of |X_A − (X_B − R(θ) Y_E)| (m).
        status: "ok", or why the motion stopped early ("curvature").
        reason: a sentence with the numbers ("" when ok).
        t_stop: the time of the stop (s), None when ok.
    """

    mode: str
    t: np.ndarray
    s: np.ndarray
    curve_param: np.ndarray
    effector_param: np.ndarray
    theta: np.ndarray
    theta_dot: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    contact: np.ndarray
    normal: np.ndarray
    kappa_u: np.ndarray
    kappa_e: np.ndarray
    speed: np.ndarray
    closure_error: float
    status: str = "ok"
    reason: str = ""
    t_stop: float | None = None

    def body_point(self, Y) -> np.ndarray:
        """World trajectory of the effector's body point Y [2], [n, 2] (e.g. for a cycloid)."""
        Y = as_array("Y", Y, (2,))
        return self.position + np.einsum("nij,j->ni", rot(self.theta), Y)


def _speed_function(speed) -> Callable[[float], float]:
    if callable(speed):
        return speed
    v = float(speed)
    if not np.isfinite(v):
        raise InvalidInputError(f"speed must be finite, got {speed}")
    return lambda t: v


def _integrate(mode, curve, effector, speed, duration, t0, theta0, n_samples, rtol):
    duration = positive("duration", duration)
    if int(n_samples) < 2:
        raise InvalidInputError(f"n_samples must be ≥ 2, got {n_samples}")
    vf = _speed_function(speed)
    fr0 = curve.frame(np.array(float(t0)))
    # The body contact point: outward normal −N in the body frame.
    n_body = rot(-float(theta0)) @ (-fr0.normal)
    tau0 = float(effector.support_parameter(n_body))
    Y0 = effector.boundary(tau0)
    XA0 = fr0.point - rot(theta0) @ Y0

    def kappas(y):
        tu, tau = y[0], y[1]
        return float(curve.curvature(tu)), float(effector.curvature(tau))

    def rhs(t, y):
        tu, tau, th = y[0], y[1], y[2]
        v = vf(t)
        fr = curve.frame(tu)
        ku = float(fr.curvature)
        if mode == "roll":
            ke = float(effector.curvature(tau))
            thd = v * (ke + ku)  # eqs. 9, 12
            taud = -v / float(effector.arc_speed(tau))  # σ̇ = −v
            YB = effector.boundary(tau)
            XAd = -thd * (_J @ (rot(th) @ YB))  # eq. 11
        else:
            thd = v * ku  # eq. 8
            taud = 0.0
            YB = effector.boundary(tau)
            XAd = v * fr.tangent - thd * (_J @ (rot(th) @ YB))  # eq. 6
        return np.array([v / float(fr.speed), taud, thd, XAd[0], XAd[1]])

    def curvature_event(t, y):
        ku, ke = kappas(y)
        return ke + ku

    curvature_event.terminal = True
    curvature_event.direction = -1
    if curvature_event(0.0, [t0, tau0]) <= 0:
        ku, ke = kappas([t0, tau0])
        raise SingularConfigurationError(
            f"{mode}: at the start κ_e + κ_u = {ke + ku:.4g} 1/m ≤ 0: the effector cannot follow "
            f"{curve.name} there"
        )
    y0 = np.array([float(t0), tau0, float(theta0), XA0[0], XA0[1]])
    t_eval = np.linspace(0.0, duration, int(n_samples))
    sol = scipy.integrate.solve_ivp(
        rhs, (0.0, duration), y0, method="DOP853", t_eval=t_eval, rtol=rtol, atol=rtol * 1e-2,
        events=curvature_event,
    )
    if not sol.success:
        raise ConvergenceError(f"{mode}: the integrator failed: {sol.message}")
    status, reason, t_stop = "ok", "", None
    if sol.t_events[0].size:
        t_stop = float(sol.t_events[0][0])
        status = "curvature"
        ku, ke = kappas(sol.y_events[0][0])
        reason = (
            f"{mode}: at t = {t_stop:.4g} s the relative curvature κ_e + κ_u reached 0 "
            f"(κ_u = {ku:.4g} 1/m, ρ_e = {1 / ke:.4g} m): a concave stretch tighter than the "
            "effector"
        )
    tu, tau, th = sol.y[0], sol.y[1], sol.y[2]
    XA = sol.y[3:5].T
    fr = curve.frame(tu)
    v = np.array([vf(ti) for ti in sol.t])
    ke = effector.curvature(tau)
    YB = effector.boundary(tau)
    R = rot(th)
    RY = np.einsum("nij,nj->ni", R, YB)
    if mode == "roll":
        thd = v * (ke + fr.curvature)
        XAd = -thd[:, None] * rot90(RY)
    else:
        thd = v * fr.curvature
        XAd = v[:, None] * fr.tangent - thd[:, None] * rot90(RY)
    closure = float(np.max(np.linalg.norm(XA - (fr.point - RY), axis=-1)))
    s = curve.arc_length(float(t0), tu)
    return PlanarMotion(
        mode, sol.t, s, tu, tau, th, thd, XA, XAd, fr.point, fr.normal, fr.curvature, ke, v,
        closure, status, reason, t_stop,
    )  # fmt: skip


def roll(curve: PlanarCurve, effector: Effector, speed, duration: float, t0: float = 0.0,
         theta0: float = 0.0, n_samples: int = 201, rtol: float = 1e-10) -> PlanarMotion:
    """Roll an effector along U without slip (seed eqs. 9–12), integrating the rate equations.

    Args:
        curve: U.
        effector: E.
        speed: v = ds/dt (m/s), a number or a function of time.
        duration: (s).
        t0: the contact's starting parameter on U.
        theta0: the effector's starting orientation θ (rad); the contact starts at its body
            point whose outward normal is −N.
        n_samples: output samples.
        rtol: relative tolerance of the integrator.

    Returns:
        A :class:`PlanarMotion`; ``status = "curvature"`` (with the time and the reason) when the
        contact reaches a concave stretch with |ρ_u| ≤ ρ_e.

    >>> m = roll(Line(), DiskEffector(0.05), speed=-0.1, duration=1.0, n_samples=3)
    >>> m.theta_dot.round(12).tolist(), m.position[:, 1].round(12).tolist()
    ([-2.0, -2.0, -2.0], [0.05, 0.05, 0.05])
    """
    return _integrate("roll", curve, effector, speed, duration, t0, theta0, n_samples, rtol)


def glide(curve: PlanarCurve, effector: Effector, speed, duration: float, t0: float = 0.0,
          theta0: float = 0.0, n_samples: int = 201, rtol: float = 1e-10) -> PlanarMotion:
    """Glide one body point of the effector along U (seed eqs. 5–8), integrating the rates.

    The touching body point is the one whose outward normal is −N at the start (orientation
    θ₀); the effector keeps its attitude relative to U, θ̇ = v κ_u.  Arguments and result as in
    :func:`roll` (``status = "curvature"`` when the effector's curvature near the point cannot
    follow a concave stretch).
    """
    return _integrate("glide", curve, effector, speed, duration, t0, theta0, n_samples, rtol)
