"""Convex end effectors and the gliding / rolling kinematics of seed 001 §3 along planar curves.

Notation (seed 001 eqs. 1–12; world frame (x, y), angles counter-clockwise positive; the
curves U and their conventions are those of :mod:`rollrl.geometry.planar_curves`):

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
from rollrl.geometry.planar_curves import PlanarCurve, cross2, rot, rot90

__all__ = [
    "DiskEffector",
    "Effector",
    "EllipseEffector",
    "PlanarMotion",
    "glide",
    "gliding_rate",
    "roll",
    "rolling_rate",
]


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
        return cross2(d, dd) / np.linalg.norm(d, axis=-1) ** 3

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
            XAd = -thd * rot90(rot(th) @ YB)  # eq. 11
        else:
            thd = v * ku  # eq. 8
            taud = 0.0
            YB = effector.boundary(tau)
            XAd = v * fr.tangent - thd * rot90(rot(th) @ YB)  # eq. 6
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

    >>> from rollrl.geometry.planar_curves import Line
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
