"""Coordinate-free rolling kinematics by Darboux frames of the contact curves (docs/design.md §3.4).

Cui & Dai (seed 003): two bodies roll on each other along a contact curve on each; the angular
velocity of the moving body follows from the speed along the curves and three invariants of
each curve.  This module computes those invariants (two derivations), the angular velocity,
and the contact curves of the rolling models of :mod:`rollrl.kinematics` so that the formula
can be checked against them.

Notation (seed 003 §II–III; surface names as in :mod:`rollrl.geometry.surface`):

- A curve in a surface's chart: α(t) = (u(t), v(t)) with α̇, α̈ (a :class:`ChartCurve`), traced
  at r(t) = c(α(t)) in the body frame of the surface.  Arclength s, speed σ = ds/dt = |ṙ| =
  |c_α α̇| = |M α̇|.
- Darboux frame E = [e₁, e₂, e₃] (columns of a [..., 3, 3] matrix): e₁ = ṙ/σ the unit tangent,
  e₃ = ν the chosen unit normal of the surface, ν = s·n with ``normal_sign`` s = ±1 and n the
  chart's normal (outward for a closed body, towards the object for a plate), e₂ = e₃ × e₁.
- Darboux equations, ′ = d/ds (the paper's eqs. 2–3):

      e₁′ =            k_g e₂ + k_n e₃
      e₂′ = −k_g e₁           + τ_g e₃
      e₃′ = −k_n e₁ − τ_g e₂

  k_g the geodesic curvature, k_n the normal curvature, τ_g the geodesic torsion.  Signs:
  k_g = r″·e₂ > 0 when the curve turns towards e₂ (to the left, seen from the tip of e₃);
  k_n = r″·e₃ > 0 when it bends towards e₃, so k_n = −1/r on a sphere of radius r with the
  outward normal and +1/r with the inward one (the paper's eqs. 18 and 21).  Flipping ν flips
  k_g and k_n; τ_g = e₂′·e₃ does not change.  A geodesic has k_g = 0, a line of curvature
  τ_g = 0.
- The same invariants from Montana's forms (Gauss frame [x, y, n], M, K, T at α): with
  w = M α̇ (the velocity in [x, y]), t = w/σ, J = [[0, −1], [1, 0]] and θ the angle of t from x,

      k_n = −s tᵀ K t,    τ_g = −(J t)ᵀ K t,    k_g = s (θ̇ + T w)/σ   (Liouville's formula).

  K is positive definite on a convex body with the outward normal, hence the minus sign in
  k_n; with K = diag(κ₁, κ₂) and t = (cos θ, sin θ): τ_g = (κ₁ − κ₂) sin θ cos θ.
- Rolling (seed 003 §III): the fixed body 1 carries the contact curve L (unprimed invariants),
  the moving body 2 the curve L′ (primed).  No slip: both are traversed at the same speed σ;
  their Darboux frames are made to coincide, e₁ = e₁′ and e₃ = e₃′ pointing *out of* the fixed
  body and *into* the moving body (s = +1 on the fixed body, s = −1 on the moving one, for
  charts oriented as rollrl's).  Induced invariants k* = k′ − k.  The angular velocity of the
  moving body relative to the fixed one, in the fixed body's frame (the paper's eq. 16):

      ω = σ (−τ_g* e₁ + k_n* e₂ − k_g* e₃).

  The moving body's pose follows from the coinciding frames: R = E E′ᵀ (E′ in the moving
  body's frame), p = r − R r′.
- Pure rolling, ω·e₃ = −σ k_g* = 0, holds iff k_g = k_g′ (the paper's Corollary 1).

On the paper's text: eq. 16 (derived in §III.B) is right and is what this module implements.
Its Examples 1 and 4 (eq. 19 and the sphere on a plane) print the e₃ component with the
opposite sign, −σ k and −σ(cot δ/R₂ + k), where eq. 16 gives +σ k and +σ(cot δ/R₂ + k); the
textbook disk (heading θ, k = dθ/ds, ω·e_z = θ̇ = σ k), which the paper's Remark 1 invokes,
confirms eq. 16.  Example 2 and Example 5 agree with eq. 16.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np

from rollrl._validation import as_array, positive
from rollrl.errors import InvalidInputError, SingularConfigurationError
from rollrl.geometry.analytic import Plane
from rollrl.geometry.planar_curves import rot90
from rollrl.geometry.surface import Surface, SurfaceJet, contact_geometry_from_jet

__all__ = [
    "ChartCurve",
    "DarbouxInvariants",
    "InducedInvariants",
    "RollingContactCurves",
    "coinciding_pose",
    "darboux_invariants",
    "darboux_invariants_from_forms",
    "disk_rim",
    "induced_invariants",
    "is_pure_rolling",
    "montana_angular_velocity",
    "montana_contact_curves",
    "plates_contact_curves",
    "rolling_angular_velocity",
    "spin_rate",
    "strip_invariants",
]

#: Speeds σ at or below this (m/s) are treated as zero: the Darboux frame is undefined there.
MIN_SPEED = 1e-12

def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", a, b)


def _mv(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...ij,...j->...i", A, b)


def _normal_sign(normal_sign: float) -> float:
    try:
        s = float(normal_sign)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"normal_sign must be +1 or -1, got {normal_sign!r}") from exc
    if s not in (1.0, -1.0):
        raise InvalidInputError(f"normal_sign must be +1 or -1, got {normal_sign!r}")
    return s


def _check_speed(sigma: np.ndarray, what: str, min_speed: float) -> None:
    if np.any(sigma <= min_speed):
        flat = sigma.reshape(-1)
        i = int(np.argmin(flat))
        raise SingularConfigurationError(
            f"{what}: the curve does not move (speed σ = {flat[i]:.3g} m/s ≤ {min_speed:g} at "
            f"flat index {i}, {int(np.sum(flat <= min_speed))} such points); the Darboux frame "
            "(e₁ = ṙ/σ) is undefined where σ = 0"
        )


def _five_point(a: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Central differences (ȧ, ä) at the middle of five samples a [5, ...] spaced dt (O(dt⁴))."""
    dt = positive("dt", dt)
    if a.ndim < 2 or a.shape[0] != 5:
        raise InvalidInputError(f"samples must be [5, ..., {a.shape[-1]}], got {a.shape}")
    d1 = (a[0] - 8.0 * a[1] + 8.0 * a[3] - a[4]) / (12.0 * dt)
    d2 = (-a[0] + 16.0 * a[1] - 30.0 * a[2] + 16.0 * a[3] - a[4]) / (12.0 * dt * dt)
    return d1, d2


# -- curves in a chart -------------------------------------------------------------------------
@dataclass(frozen=True)
class ChartCurve:
    """A curve in a surface's chart at a batch of instants: α, α̇, α̈, each [..., 2].

    The three arrays are validated (finite, trailing dimension 2) and broadcast to one shape.

    Attributes:
        alpha: chart parameters α = (u, v), [..., 2].
        alpha_dot: α̇ (1/s in chart units), [..., 2].
        alpha_ddot: α̈ (1/s²), [..., 2].
    """

    alpha: np.ndarray
    alpha_dot: np.ndarray
    alpha_ddot: np.ndarray

    def __post_init__(self) -> None:
        arrays = [
            as_array(name, getattr(self, name), (2,))
            for name in ("alpha", "alpha_dot", "alpha_ddot")
        ]
        try:
            arrays = np.broadcast_arrays(*arrays)
        except ValueError as exc:
            raise InvalidInputError(
                "ChartCurve: alpha, alpha_dot and alpha_ddot must broadcast to one shape, got "
                f"{[a.shape for a in arrays]}"
            ) from exc
        for name, a in zip(("alpha", "alpha_dot", "alpha_ddot"), arrays, strict=True):
            object.__setattr__(self, name, np.array(a))

    @classmethod
    def from_samples(cls, samples, dt: float, *, unwrap: bool = False) -> ChartCurve:
        """Five-point central differences of α sampled at t − 2dt, t − dt, t, t + dt, t + 2dt.

        Errors are O(dt⁴) plus the samples' noise divided by dt (α̇) and dt² (α̈).

        Args:
            samples: α at the five instants, [5, ..., 2].
            dt: sample spacing (s), > 0.
            unwrap: unwrap jumps larger than π between neighbouring samples by 2π (the azimuth
                of a chart by direction crossing ±π).

        Returns:
            The curve at the middle sample.
        """
        a = as_array("samples", samples, (2,))
        if unwrap:
            a = np.unwrap(a, axis=0)
        d1, d2 = _five_point(a, dt)
        return cls(a[2], d1, d2)

    @classmethod
    def from_point_derivatives(
        cls, surface: Surface, alpha, r_dot, r_ddot
    ) -> ChartCurve:
        """The chart curve through α whose point r = c(α) moves with ṙ and r̈ (body frame).

        ṙ = c_α α̇ and r̈ = c_α α̈ + c_uu u̇² + 2 c_uv u̇ v̇ + c_vv v̇², with c_α = [x, y] M
        (Gauss frame and metric), so α̇ = M⁻¹[x, y]ᵀṙ and α̈ = M⁻¹[x, y]ᵀ(r̈ − c_αα[α̇, α̇]):
        exact for ṙ, r̈ of a curve on the surface, and the tangential projection otherwise.
        Differentiating r rather than α keeps the error that of the curve in space: near a
        pole of an azimuth–elevation chart α(t) bends sharply (u̇ ∝ 1/cos v) where r(t) does
        not, so differences of α lose accuracy there and differences of r do not; the
        conversion costs only the condition of M (∝ 1/cos v).

        Args:
            surface: the surface whose chart α is in.
            alpha: α, [..., 2] (off the chart's singular points).
            r_dot: ṙ, [..., 3] (m/s).
            r_ddot: r̈, [..., 3] (m/s²).
        """
        alpha = as_array("alpha", alpha, (2,))
        r_dot, r_ddot = as_array("r_dot", r_dot, (3,)), as_array("r_ddot", r_ddot, (3,))
        jet = surface.jet(alpha)
        g = contact_geometry_from_jet(jet, name=surface.name)
        tangent = g.frame[..., :, :2]  # [x, y]

        def to_chart(w: np.ndarray) -> np.ndarray:
            xy = np.einsum("...ji,...j->...i", tangent, w)
            return np.linalg.solve(g.metric, xy[..., None])[..., 0]

        alpha_dot = to_chart(r_dot)
        ud, vd = alpha_dot[..., :1], alpha_dot[..., 1:]
        second = jet.c_uu * ud * ud + 2.0 * jet.c_uv * ud * vd + jet.c_vv * vd * vd
        return cls(alpha, alpha_dot, to_chart(r_ddot - second))

    def scaled(self, factor) -> ChartCurve:
        """The same curve run through λ = ``factor`` times faster at this instant.

        α̇ → λα̇ and α̈ → λ²α̈ (the local reparametrization t → λt): σ scales by λ, the Darboux
        frame (for λ > 0) and the invariants do not change.
        """
        lam = np.asarray(factor, dtype=np.float64)[..., None]
        return ChartCurve(self.alpha, lam * self.alpha_dot, lam * lam * self.alpha_ddot)


@dataclass(frozen=True)
class DarbouxInvariants:
    """The Darboux frame and invariants of a curve at a batch of instants (module notation).

    Attributes:
        point: the curve's point r, in the body frame of its surface, [..., 3].
        sigma: speed σ = ds/dt (m/s), [...].
        frame: Darboux frame [e₁, e₂, e₃] as columns, body frame, [..., 3, 3].
        k_g: geodesic curvature (1/m), [...].
        k_n: normal curvature (1/m), [...].
        tau_g: geodesic torsion (1/m), [...].
    """

    point: np.ndarray
    sigma: np.ndarray
    frame: np.ndarray
    k_g: np.ndarray
    k_n: np.ndarray
    tau_g: np.ndarray

    @property
    def e1(self) -> np.ndarray:
        """Unit tangent e₁, [..., 3]."""
        return self.frame[..., :, 0]

    @property
    def e2(self) -> np.ndarray:
        """e₂ = e₃ × e₁, [..., 3]."""
        return self.frame[..., :, 1]

    @property
    def e3(self) -> np.ndarray:
        """The chosen surface normal e₃, [..., 3]."""
        return self.frame[..., :, 2]

    def darboux_matrix(self) -> np.ndarray:
        """A with d/ds [e₁, e₂, e₃]ᵀ = A [e₁, e₂, e₃]ᵀ, as printed in the paper, [..., 3, 3].

        A = [[0, k_g, k_n], [−k_g, 0, τ_g], [−k_n, −τ_g, 0]].
        """
        z = np.zeros_like(self.k_g)
        rows = [
            np.stack([z, self.k_g, self.k_n], -1),
            np.stack([-self.k_g, z, self.tau_g], -1),
            np.stack([-self.k_n, -self.tau_g, z], -1),
        ]
        return np.stack(rows, -2)


def strip_invariants(
    point, velocity, acceleration, normal, normal_rate, *, min_speed: float = MIN_SPEED
) -> DarbouxInvariants:
    """Darboux frame and invariants of a curve carrying a unit normal field (a strip).

    A curve on a surface with e₃ = ±n is the usual case (:func:`darboux_invariants`); a curve
    body such as the rim of a disk, with e₃ the unit vector towards the centre in the disk's
    plane, is another (:func:`disk_rim`).  With ν the normal field:

        σ = |ṙ|,  e₁ = ṙ/σ,  e₃ = ν,  e₂ = ν × e₁,
        k_g = r̈·e₂/σ²,  k_n = r̈·e₃/σ²,  τ_g = −ν̇·e₂/σ.

    Args:
        point: r, [..., 3].
        velocity: ṙ, [..., 3].
        acceleration: r̈, [..., 3].
        normal: ν, unit and orthogonal to ṙ, [..., 3].
        normal_rate: ν̇, [..., 3].
        min_speed: speeds σ ≤ min_speed (m/s) raise.

    Returns:
        The invariants, batched over the broadcast leading shape.

    Raises:
        InvalidInputError: bad shapes, non-finite values, ν not unit or not orthogonal to ṙ.
        SingularConfigurationError: σ ≤ min_speed (the frame is undefined).
    """
    names = ("point", "velocity", "acceleration", "normal", "normal_rate")
    arrays = [
        as_array(nm, a, (3,))
        for nm, a in zip(names, (point, velocity, acceleration, normal, normal_rate), strict=True)
    ]
    try:
        r, rd, rdd, nu, nud = np.broadcast_arrays(*arrays)
    except ValueError as exc:
        raise InvalidInputError(
            f"strip_invariants: inputs must broadcast, got {[a.shape for a in arrays]}"
        ) from exc
    sigma = np.linalg.norm(rd, axis=-1)
    _check_speed(sigma, "strip_invariants", min_speed)
    e1 = rd / sigma[..., None]
    bad_unit = np.abs(np.linalg.norm(nu, axis=-1) - 1.0)
    bad_orth = np.abs(_dot(nu, e1))
    if np.any(bad_unit > 1e-9) or np.any(bad_orth > 1e-9):
        raise InvalidInputError(
            "strip_invariants: the normal must be a unit vector orthogonal to the velocity "
            f"(max ||ν| − 1| = {bad_unit.max():.3g}, max |ν·e₁| = {bad_orth.max():.3g})"
        )
    e2 = np.cross(nu, e1)
    s2 = sigma * sigma
    return DarbouxInvariants(
        point=np.array(r),
        sigma=sigma,
        frame=np.stack([e1, e2, np.array(nu)], axis=-1),
        k_g=_dot(rdd, e2) / s2,
        k_n=_dot(rdd, nu) / s2,
        tau_g=-_dot(nud, e2) / sigma,
    )


def _check_regular(surface: Surface, jet: SurfaceJet, area: np.ndarray) -> None:
    """Raise where |c_u × c_v| is negligible against the larger of |c_u|², |c_v|².

    (Against the larger square, not |c_u||c_v|: at a pole of a spherical chart c_u → 0 while
    c_u stays orthogonal to c_v, which a test relative to |c_u||c_v| does not see.)
    """
    big = np.maximum(np.linalg.norm(jet.c_u, axis=-1), np.linalg.norm(jet.c_v, axis=-1))
    bad = area <= 1e-10 * np.maximum(big * big, 1e-300)
    if np.any(bad):
        raise SingularConfigurationError(
            f"{surface.name}: the chart is singular (c_u × c_v ≈ 0) at {int(np.sum(bad))} curve "
            "points, e.g. at a pole of a spherical chart; use another chart there"
        )


def _curve_jet(surface: Surface, curve: ChartCurve) -> tuple[SurfaceJet, np.ndarray, np.ndarray]:
    """The chart's jet at α and the rates ċ_u, ċ_v along the curve."""
    jet = surface.jet(curve.alpha)
    ud, vd = curve.alpha_dot[..., :1], curve.alpha_dot[..., 1:]
    cu_dot = jet.c_uu * ud + jet.c_uv * vd
    cv_dot = jet.c_uv * ud + jet.c_vv * vd
    return jet, cu_dot, cv_dot


def darboux_invariants(
    surface: Surface,
    curve: ChartCurve,
    *,
    normal_sign: float = 1.0,
    min_speed: float = MIN_SPEED,
) -> DarbouxInvariants:
    """Darboux invariants of a chart curve from the curve's derivatives and the normal's.

    ṙ = c_u u̇ + c_v v̇,  r̈ = c_uu u̇² + 2 c_uv u̇ v̇ + c_vv v̇² + c_u ü + c_v v̈, and ṅ from
    differentiating n = c_u × c_v / |c_u × c_v| along the curve; then :func:`strip_invariants`
    with ν = s n.  (:func:`darboux_invariants_from_forms` is the second derivation.)

    Args:
        surface: the surface; its chart's normal n is outward for a closed body.
        curve: α, α̇, α̈, [..., 2].
        normal_sign: s = +1 (e₃ = n) or −1 (e₃ = −n).
        min_speed: speeds σ ≤ min_speed (m/s) raise.

    Returns:
        The invariants; point and frame in the surface's body frame.

    Raises:
        InvalidInputError: bad shapes, non-finite values, normal_sign not ±1.
        SingularConfigurationError: σ = 0, or the chart is singular at α.
    """
    s = _normal_sign(normal_sign)
    jet, cu_dot, cv_dot = _curve_jet(surface, curve)
    ud, vd = curve.alpha_dot[..., :1], curve.alpha_dot[..., 1:]
    udd, vdd = curve.alpha_ddot[..., :1], curve.alpha_ddot[..., 1:]
    rd = jet.c_u * ud + jet.c_v * vd
    rdd = cu_dot * ud + cv_dot * vd + jet.c_u * udd + jet.c_v * vdd
    N = np.cross(jet.c_u, jet.c_v)
    area = np.linalg.norm(N, axis=-1)
    _check_regular(surface, jet, area)
    n = N / area[..., None]
    N_dot = np.cross(cu_dot, jet.c_v) + np.cross(jet.c_u, cv_dot)
    n_dot = (N_dot - _dot(n, N_dot)[..., None] * n) / area[..., None]
    _check_speed(np.linalg.norm(rd, axis=-1), f"darboux_invariants on {surface.name}", min_speed)
    return strip_invariants(jet.c, rd, rdd, s * n, s * n_dot, min_speed=min_speed)


def darboux_invariants_from_forms(
    surface: Surface,
    curve: ChartCurve,
    *,
    normal_sign: float = 1.0,
    min_speed: float = MIN_SPEED,
) -> DarbouxInvariants:
    """Darboux invariants from Montana's forms M, K, T and the direction of motion.

    k_n = −s tᵀKt, τ_g = −(Jt)ᵀKt and Liouville's k_g = s(θ̇ + T w)/σ (module notation), with
    θ̇ = (w × ẇ)/σ², ẇ = Ṁ α̇ + M α̈ and Ṁ from the jet (ẋ from ċ_u, ṅ = [x, y] K w,
    ẏ = ṅ × x + n × ẋ).  Agrees with :func:`darboux_invariants`; it exercises the curvature
    and torsion forms of :mod:`rollrl.geometry.surface` that Montana's equations use.

    Args:
        surface: the surface.
        curve: α, α̇, α̈, [..., 2].
        normal_sign: s = +1 (e₃ = n) or −1 (e₃ = −n).
        min_speed: speeds σ ≤ min_speed (m/s) raise.

    Returns:
        The invariants; point and frame in the surface's body frame.

    Raises:
        InvalidInputError: bad shapes, non-finite values, normal_sign not ±1.
        SingularConfigurationError: σ = 0, or the chart is singular at α.
    """
    s = _normal_sign(normal_sign)
    jet, cu_dot, cv_dot = _curve_jet(surface, curve)
    _check_regular(surface, jet, np.linalg.norm(np.cross(jet.c_u, jet.c_v), axis=-1))
    g = contact_geometry_from_jet(jet, name=surface.name)
    x, y, n = g.frame[..., :, 0], g.frame[..., :, 1], g.frame[..., :, 2]
    M, K, T = g.metric, g.curvature, g.torsion
    w = _mv(M, curve.alpha_dot)
    sigma = np.linalg.norm(w, axis=-1)
    _check_speed(sigma, f"darboux_invariants_from_forms on {surface.name}", min_speed)
    t = w / sigma[..., None]
    Jt = rot90(t)
    Kt = _mv(K, t)
    e1 = x * t[..., :1] + y * t[..., 1:]
    e2 = s * (x * Jt[..., :1] + y * Jt[..., 1:])
    e3 = s * n
    # Liouville: k_g = s (θ̇ + T w)/σ with θ the angle of t = w/σ from x.
    len_u = M[..., 0, 0]
    x_dot = (cu_dot - _dot(x, cu_dot)[..., None] * x) / len_u[..., None]
    Kw = _mv(K, w)
    n_dot = x * Kw[..., :1] + y * Kw[..., 1:]
    y_dot = np.cross(n_dot, x) + np.cross(n, x_dot)
    M_dot = np.zeros_like(M)
    M_dot[..., 0, 0] = _dot(x, cu_dot)
    M_dot[..., 0, 1] = _dot(x_dot, jet.c_v) + _dot(x, cv_dot)
    M_dot[..., 1, 1] = _dot(y_dot, jet.c_v) + _dot(y, cv_dot)
    w_dot = _mv(M_dot, curve.alpha_dot) + _mv(M, curve.alpha_ddot)
    theta_dot = (w[..., 0] * w_dot[..., 1] - w[..., 1] * w_dot[..., 0]) / (sigma * sigma)
    return DarbouxInvariants(
        point=jet.c,
        sigma=sigma,
        frame=np.stack([e1, e2, e3], axis=-1),
        k_g=s * (theta_dot + _dot(T, w)) / sigma,
        k_n=-s * _dot(t, Kt),
        tau_g=-_dot(Jt, Kt),
    )


# -- rolling ------------------------------------------------------------------------------------
class InducedInvariants(NamedTuple):
    """Induced invariants k* = k′ − k (moving minus fixed), each [...] (1/m)."""

    k_g: np.ndarray
    k_n: np.ndarray
    tau_g: np.ndarray


def _speed(fixed: DarbouxInvariants, moving: DarbouxInvariants, rtol: float) -> np.ndarray:
    try:
        sf, sm = np.broadcast_arrays(fixed.sigma, moving.sigma)
    except ValueError as exc:
        raise InvalidInputError(
            f"fixed and moving curves have incompatible batch shapes {np.shape(fixed.sigma)} "
            f"and {np.shape(moving.sigma)}"
        ) from exc
    mismatch = np.abs(sf - sm) > rtol * np.maximum(sf, sm)
    if np.any(mismatch):
        i = np.unravel_index(int(np.argmax(np.abs(sf - sm))), sf.shape)
        raise InvalidInputError(
            f"rolling without slip traverses both contact curves at the same speed, got "
            f"σ = {sf[i]:.12g} (fixed) and σ′ = {sm[i]:.12g} (moving) at index {i} "
            f"(relative tolerance {rtol:g})"
        )
    return sf


def induced_invariants(fixed: DarbouxInvariants, moving: DarbouxInvariants) -> InducedInvariants:
    """k_g* = k_g′ − k_g, k_n* = k_n′ − k_n, τ_g* = τ_g′ − τ_g (the paper's eq. 12)."""
    return InducedInvariants(
        moving.k_g - fixed.k_g, moving.k_n - fixed.k_n, moving.tau_g - fixed.tau_g
    )


def rolling_angular_velocity(
    fixed: DarbouxInvariants, moving: DarbouxInvariants, *, rtol: float = 1e-6
) -> np.ndarray:
    """Cui–Dai's ω = σ(−τ_g* e₁ + k_n* e₂ − k_g* e₃) of the moving body (the paper's eq. 16).

    Args:
        fixed: invariants of the fixed body's contact curve L, e₃ pointing out of the fixed
            body (``normal_sign=+1`` for rollrl's charts).
        moving: invariants of the moving body's curve L′, e₃ pointing into the moving body
            (``normal_sign=-1``), at the same instants.
        rtol: relative tolerance on σ = σ′ (no slip).

    Returns:
        ω, the angular velocity of the moving body relative to the fixed one, in the fixed
        body's frame (the frame of ``fixed.frame``), [..., 3] (rad/s).

    Raises:
        InvalidInputError: the speeds differ (the curves slip) or the batches do not match.
    """
    sigma = _speed(fixed, moving, rtol)
    ks = induced_invariants(fixed, moving)
    comps = sigma[..., None] * np.stack([-ks.tau_g, ks.k_n, -ks.k_g], axis=-1)
    return _mv(fixed.frame, comps)


def spin_rate(
    fixed: DarbouxInvariants, moving: DarbouxInvariants, *, rtol: float = 1e-6
) -> np.ndarray:
    """ω·e₃ = −σ k_g* = σ(k_g − k_g′): the spin about the contact normal (rad/s), [...]."""
    sigma = _speed(fixed, moving, rtol)
    return sigma * (fixed.k_g - moving.k_g)


def is_pure_rolling(
    fixed: DarbouxInvariants, moving: DarbouxInvariants, *, atol: float = 1e-9
) -> np.ndarray:
    """Whether ω·e₃ = 0, i.e. k_g = k_g′ within ``atol`` (1/m) (Corollary 1), bool [...]."""
    return np.abs(fixed.k_g - moving.k_g) <= atol


def coinciding_pose(
    fixed: DarbouxInvariants, moving: DarbouxInvariants
) -> tuple[np.ndarray, np.ndarray]:
    """Pose (R, p) of the moving body in the fixed body's frame that makes the frames coincide.

    R E′ = E, so R = E E′ᵀ; the contact points coincide, p = r − R r′.  Returns R [..., 3, 3]
    and p [..., 3].  Along a rolling motion, Ṙ Rᵀ = [ω]× with ω from
    :func:`rolling_angular_velocity`.
    """
    R = fixed.frame @ np.swapaxes(moving.frame, -1, -2)
    return R, fixed.point - _mv(R, moving.point)


@dataclass(frozen=True)
class RollingContactCurves:
    """The contact curves of a rolling motion on the fixed and the moving body.

    Attributes:
        fixed_surface: surface of the fixed body (its chart's normal points out of it).
        fixed: the contact curve L in its chart, [..., 2].
        moving_surface: surface of the moving body (chart normal outward).
        moving: the contact curve L′ in its chart, [..., 2].
    """

    fixed_surface: Surface
    fixed: ChartCurve
    moving_surface: Surface
    moving: ChartCurve

    def invariants(
        self, method: Literal["curve", "forms"] = "curve"
    ) -> tuple[DarbouxInvariants, DarbouxInvariants]:
        """(L, L′) invariants with e₃ out of the fixed body (s = +1 on L, s = −1 on L′).

        Args:
            method: "curve" (:func:`darboux_invariants`) or "forms"
                (:func:`darboux_invariants_from_forms`).
        """
        if method not in ("curve", "forms"):
            raise InvalidInputError(f"method must be 'curve' or 'forms', got {method!r}")
        fn = darboux_invariants if method == "curve" else darboux_invariants_from_forms
        return (
            fn(self.fixed_surface, self.fixed, normal_sign=1.0),
            fn(self.moving_surface, self.moving, normal_sign=-1.0),
        )

    def angular_velocity(
        self, method: Literal["curve", "forms"] = "curve", *, rtol: float = 1e-6
    ) -> np.ndarray:
        """Cui–Dai's ω of the moving body in the fixed body's frame, [..., 3]."""
        fixed, moving = self.invariants(method)
        return rolling_angular_velocity(fixed, moving, rtol=rtol)


# -- the models of rollrl.kinematics ---------------------------------------------------------
def montana_contact_curves(
    model, x, u, u_dot=None, *, rel_step: float = 1e-5
) -> RollingContactCurves:
    """Contact curves of a :class:`~rollrl.kinematics.montana.MontanaContact` motion.

    Body f is the fixed body (curve α_f on ``model.surface_f``), body o the moving one (α_o on
    ``model.surface_o``): :meth:`MontanaContact.pose` places o in f's frame.  α̇ comes from the
    vector fields, ẋ = Σ gᵢ(x) uᵢ; α̈ = D(g u)(x)[ẋ] + g(x) u̇ with the directional derivative
    by central differences of the fields along ẋ (a state step of ``rel_step``; the fields use
    second derivatives of the charts, so α̈ would need third ones in closed form).

    Args:
        model: a MontanaContact (with or without the spin input).
        x: states (u_f, v_f, u_o, v_o, ψ), [B, 5].
        u: inputs at these states, [B, m].
        u_dot: their time derivatives, [B, m] (zero if omitted).
        rel_step: length of the difference step in the state space (rad); the default
            gives α̈, hence k_g, to ~1e-10 relative.

    Returns:
        The curves, batched over B.
    """
    x = model.check_state(x)
    u = model.check_input(u, x.shape[0])
    u_dot = np.zeros_like(u) if u_dot is None else model.check_input(u_dot, x.shape[0], "u_dot")
    rel_step = positive("rel_step", rel_step)
    xd = model.velocity(x, u)
    speed = np.linalg.norm(xd, axis=-1, keepdims=True)
    h = np.where(speed > 0, rel_step / np.where(speed > 0, speed, 1.0), 0.0)
    safe_h = np.where(h > 0, h, 1.0)
    xdd = (model.velocity(x + h * xd, u) - model.velocity(x - h * xd, u)) / (2.0 * safe_h)
    xdd = np.where(h > 0, xdd, 0.0) + model.velocity(x, u_dot)
    return RollingContactCurves(
        fixed_surface=model.surface_f,
        fixed=ChartCurve(x[:, 0:2], xd[:, 0:2], xdd[:, 0:2]),
        moving_surface=model.surface_o,
        moving=ChartCurve(x[:, 2:4], xd[:, 2:4], xdd[:, 2:4]),
    )


def montana_angular_velocity(model, x, u) -> np.ndarray:
    """Angular velocity Ω of body o relative to body f, in f's frame, from Montana's inputs.

    Montana's input ω is f's angular velocity relative to o in f's contact frame, so
    Ω = −F_f ω = −(ω_x x_f + ω_y y_f [+ ω_z n_f]) (the inverse of
    :meth:`MontanaContact.inputs_from_angular_velocity`).  x [B, 5], u [B, m] -> [B, 3].
    """
    x = model.check_state(x)
    u = model.check_input(u, x.shape[0])
    frame = model.surface_f.gauss_frame(x[:, 0:2])
    w = np.zeros((x.shape[0], 3))
    w[:, : u.shape[1]] = u
    return -_mv(frame, w)


_BOTTOM_PLATE = Plane()  # z = 0, normal +e_z (towards the object above it)
_TOP_PLATE = Plane(e1=(0.0, 1.0, 0.0), e2=(1.0, 0.0, 0.0))  # chart (u, v) -> (v, u, 0); normal −e_z


def plates_contact_curves(
    model, x, u, *, contact: Literal["bottom", "top"] = "bottom", dt: float = 2e-3
) -> RollingContactCurves:
    """Contact curves of a :class:`~rollrl.kinematics.plates.Plates` motion at one plate.

    The plate is the fixed body, in its own (translating, not rotating) frame, so the relative
    angular velocity is the object's world ω.  Its curve is the contact point relative to the
    plate, in the chart of :class:`~rollrl.geometry.analytic.Plane`: the lower plate is z = 0
    with normal +e_z and chart (x, y); the upper plate has normal −e_z and chart (y, x) (both
    normals point at the object).  The object's curve is the chart parameters of its support
    point s(∓n), n = Rᵀe_z.  Derivatives by five-point differences on the state integrated ±dt
    and ±2dt under the input held constant (backwards with −u: the system is driftless), so
    u̇ = 0: of the plate chart's parameters directly (the chart is linear), and of the
    object's contact point in its body frame, which :meth:`ChartCurve.from_point_derivatives`
    turns into chart rates.  Differences of the object's chart parameters would fail near a
    pole of its chart (u̇ ∝ 1/cos v there: 3° from the pole of the ellipsoid with semi-axes
    (35, 30, 22) mm at 5 cm/s they miss the no-slip speed by up to 7e-6 and ω by 3e-4);
    differences of the point in space do not (4e-11 and 2e-10 there, down to 0.1°;
    ``benchmarks/diagnose_cuidai_pole.py``).

    Args:
        model: a Plates model.
        x: states, [B, 17].
        u: plate velocities, [B, m] (m/s).
        contact: "bottom" (lower plate) or "top" (upper plate).
        dt: the difference step (s).  At the default the stencil's O(dt⁴) truncation and
            the rounding of the integrated states (amplified by 1/dt²) give ω to ~1e-9
            relative on a 3 cm ellipsoid at 5 cm/s, at and near the poles of its chart as
            elsewhere; smaller steps are noisier, not better.

    Returns:
        The curves at x, batched over B.
    """
    if contact not in ("bottom", "top"):
        raise InvalidInputError(f"contact must be 'bottom' or 'top', got {contact!r}")
    x = model.check_state(x)
    u = model.check_input(u, x.shape[0])
    dt = positive("dt", dt)
    states = [
        model.step(model.step(x, -u, dt), -u, dt),
        model.step(x, -u, dt),
        x,
        model.step(x, u, dt),
        model.step(model.step(x, u, dt), u, dt),
    ]
    surface = model.surface
    uv_mid = None
    fixed_samples, moving_samples = [], []
    for k in (2, 0, 1, 3, 4):  # the middle state first: it warm-starts the others' support solve
        xs = states[k]
        R = model.rotation(xs)
        c_top, c_bot = model.contacts(xs)
        n = R[:, 2, :]
        if contact == "bottom":
            rel = c_bot[:, :2] - xs[:, 15:17]
            fixed_samples.append((k, rel))
            uv = surface.support_parameters(-n, uv_mid)
        else:
            rel = c_top - xs[:, 12:15]
            fixed_samples.append((k, rel[:, [1, 0]]))
            uv = surface.support_parameters(n, uv_mid)
        if uv_mid is None:
            uv_mid = uv
        moving_samples.append((k, surface.point(uv)))
    fixed = np.stack([a for _, a in sorted(fixed_samples, key=lambda p: p[0])])
    moving = np.stack([a for _, a in sorted(moving_samples, key=lambda p: p[0])])
    r_dot, r_ddot = _five_point(moving, dt)
    return RollingContactCurves(
        fixed_surface=_BOTTOM_PLATE if contact == "bottom" else _TOP_PLATE,
        fixed=ChartCurve.from_samples(fixed, dt),
        moving_surface=surface,
        moving=ChartCurve.from_point_derivatives(surface, uv_mid, r_dot, r_ddot),
    )


# -- what the paper's examples need ---------------------------------------------------------
def disk_rim(radius: float, phi, phi_dot, phi_ddot=0.0) -> DarbouxInvariants:
    """Darboux invariants of the rim of a disk (a curve body), e₃ pointing to the centre.

    The disk lies in its body x–z plane with its centre at the origin and its axis along body
    +y; the rim point at angle φ is r(φ) = a (sin φ, 0, −cos φ) (φ = 0 at the bottom when the
    body frame is upright), e₃ = −r/a.  For φ̇ > 0, e₁ = (cos φ, 0, sin φ) and e₂ = +e_y (the
    axis); k_g = 0, k_n = 1/a, τ_g = 0 (the paper's eq. 18).  Treated as a strip, the disk is
    the paper's "degenerated surface".

    Args:
        radius: a (m).
        phi: rim angle φ, [...] (rad).
        phi_dot: φ̇, [...] (rad/s), nonzero.
        phi_ddot: φ̈, [...] (rad/s²).

    Returns:
        The invariants in the disk's body frame, σ = a |φ̇|.

    Example:
        >>> import numpy as np
        >>> rim = disk_rim(0.1, 0.3, 2.0)
        >>> [round(float(v), 12) + 0.0 for v in (rim.sigma, rim.k_g, rim.k_n, rim.tau_g)]
        [0.2, 0.0, 10.0, 0.0]
    """
    a = positive("radius", radius)
    phi, phi_dot, phi_ddot = np.broadcast_arrays(
        as_array("phi", phi), as_array("phi_dot", phi_dot), as_array("phi_ddot", phi_ddot)
    )
    c, s = np.cos(phi), np.sin(phi)
    z = np.zeros_like(phi)
    tangent = np.stack([c, z, s], axis=-1)
    inward = np.stack([-s, z, c], axis=-1)
    point = -a * inward
    velocity = a * phi_dot[..., None] * tangent
    acceleration = a * phi_ddot[..., None] * tangent + a * (phi_dot**2)[..., None] * inward
    normal_rate = -phi_dot[..., None] * tangent
    return strip_invariants(point, velocity, acceleration, inward, normal_rate)
