"""Cui–Dai's coordinate-free rolling (docs/design.md §3.4), checked against independent derivations.

- Darboux invariants against closed forms (sphere, cylinder helix, lines of curvature, Euler's
  theorem), against finite differences of the curve's own Darboux frame, and between the two
  derivations of the module (curve derivatives vs Montana's forms).
- The angular-velocity formula against the rotation R = E E′ᵀ that makes the frames coincide,
  differentiated numerically; the paper's examples; and the rolling models of
  rollrl.kinematics (Montana's equations, the plates model) along the same contact curves.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from rollrl.errors import InvalidInputError, SingularConfigurationError
from rollrl.geometry import Cylinder, Ellipsoid, Plane, Sphere
from rollrl.geometry.so3 import log_so3, matrix_to_quat, random_rotations
from rollrl.kinematics.cuidai import (
    ChartCurve,
    coinciding_pose,
    darboux_invariants,
    darboux_invariants_from_forms,
    disk_rim,
    induced_invariants,
    is_pure_rolling,
    montana_angular_velocity,
    montana_contact_curves,
    plates_contact_curves,
    rolling_angular_velocity,
    spin_rate,
    strip_invariants,
)
from rollrl.kinematics.montana import MontanaContact
from rollrl.kinematics.plates import Plates

METHODS = [darboux_invariants, darboux_invariants_from_forms]
METHOD_IDS = ["curve", "forms"]
AXES = (0.05, 0.035, 0.025)
PLATE_AXES = (0.035, 0.03, 0.022)


@pytest.fixture
def rng():
    return np.random.default_rng(2024)


def _stencil1(f, h):
    """Five-point first derivative at the middle of samples f[0..4] (axis 0)."""
    return (f[0] - 8 * f[1] + 8 * f[3] - f[4]) / (12 * h)


def _assert_rows_close(actual, desired, rtol):
    """|actual − desired| ≤ rtol |desired| row by row (vectors along the last axis)."""
    err = np.linalg.norm(actual - desired, axis=-1)
    ref = np.linalg.norm(desired, axis=-1)
    worst = np.max(err / ref)
    assert worst <= rtol, f"worst relative error {worst:.3g} > {rtol:g}"


def _rot_z(theta):
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rot_y(phi):
    c, s = np.cos(phi), np.sin(phi)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


# -- random smooth chart curves with closed-form derivatives ---------------------------------------
class RandomCurve:
    """α(t) = α₀ + a t + b t² + c sin(w t), a batch of B curves, with α̇ and α̈ in closed form."""

    def __init__(self, rng, B, center, spread, speed):
        self.a0 = center + rng.uniform(-spread, spread, (B, 2))
        self.a = rng.uniform(-speed, speed, (B, 2))
        self.b = rng.uniform(-speed, speed, (B, 2))
        self.c = rng.uniform(-0.3 * speed, 0.3 * speed, (B, 2))
        self.w = rng.uniform(1.0, 3.0, (B, 1))

    def alpha(self, t):
        return self.a0 + self.a * t + self.b * t * t + self.c * np.sin(self.w * t)

    def chart_curve(self, t):
        ad = self.a + 2 * self.b * t + self.c * self.w * np.cos(self.w * t)
        add = 2 * self.b - self.c * self.w**2 * np.sin(self.w * t)
        return ChartCurve(self.alpha(t), ad, add)


def _frame_by_differences(surface, alpha_fn, t, sign, h1=1e-4):
    """Darboux frame [e₁, e₂, e₃] at t from the chart points and normals only (no derivatives)."""
    pts = np.stack([surface.point(alpha_fn(t + k * h1)) for k in (-2, -1, 0, 1, 2)])
    rd = _stencil1(pts, h1)
    e1 = rd / np.linalg.norm(rd, axis=-1, keepdims=True)
    e3 = sign * surface.normal(alpha_fn(t))
    return np.stack([e1, np.cross(e3, e1), e3], axis=-1), np.linalg.norm(rd, axis=-1)


def _invariants_by_differences(surface, alpha_fn, t, sign, h2=1e-3):
    """σ, k_g, k_n, τ_g from d/ds of the numerically built frame: A_ij = (de_i/ds)·e_j."""
    frames = np.stack(
        [_frame_by_differences(surface, alpha_fn, t + k * h2, sign)[0] for k in (-2, -1, 0, 1, 2)]
    )
    E, sigma = _frame_by_differences(surface, alpha_fn, t, sign)
    E_dot = _stencil1(frames, h2)
    A = np.einsum("bki,bkj->bij", E_dot, E) / sigma[:, None, None]  # A_ij = ė_i·e_j / σ
    return sigma, A[:, 0, 1], A[:, 0, 2], A[:, 1, 2], A


# -- closed forms -------------------------------------------------------------------------------
@pytest.mark.parametrize("method", METHODS, ids=METHOD_IDS)
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_sphere_latitudes_and_great_circles(method, sign):
    r = 0.04
    sphere = Sphere(r)
    v0 = np.array([-0.9, -0.3, 0.0, 0.5, 1.1])
    u0 = np.array([0.2, -2.0, 3.0, 1.0, -0.7])
    for udot in (1.7, -0.6):  # east and west
        lat = method(
            sphere, ChartCurve(np.stack([u0, v0], -1), [udot, 0.0], [0.0, 0.0]), normal_sign=sign
        )
        # Eastwards the latitude circle turns towards the north pole: left of e₁ seen from
        # outside.  k_n = −1/r with the outward normal, +1/r with the inward one.
        np.testing.assert_allclose(lat.k_g, sign * np.sign(udot) * np.tan(v0) / r, atol=1e-10)
        np.testing.assert_allclose(lat.k_n, -sign / r, rtol=1e-12)
        np.testing.assert_allclose(lat.tau_g, 0.0, atol=1e-10)
        np.testing.assert_allclose(lat.sigma, r * np.cos(v0) * abs(udot), rtol=1e-12)
    # Meridians (great circles), also at a varying speed along them.
    mer = method(
        sphere, ChartCurve(np.stack([u0, v0], -1), [0.0, -0.8], [0.0, 2.5]), normal_sign=sign
    )
    np.testing.assert_allclose(mer.k_g, 0.0, atol=1e-10)
    np.testing.assert_allclose(mer.k_n, -sign / r, rtol=1e-12)
    np.testing.assert_allclose(mer.tau_g, 0.0, atol=1e-10)
    np.testing.assert_allclose(mer.e3, sign * sphere.normal(np.stack([u0, v0], -1)), atol=1e-15)
    np.testing.assert_allclose(np.cross(mer.e3, mer.e1), mer.e2, atol=1e-15)


@pytest.mark.parametrize("method", METHODS, ids=METHOD_IDS)
def test_cylinder_helix_closed_form_and_paper_eq21(method):
    a = 0.03
    cyl = Cylinder(a)
    beta = np.array([-1.2, -0.4, 0.0, 0.3, 0.9, np.pi / 2])  # angle from the circumference
    speed = 0.07
    # Velocity in the Gauss frame [x (around), y = +e_z]: w = M α̇ = speed (cos β, sin β).
    alpha_dot = np.stack([speed * np.cos(beta) / a, speed * np.sin(beta)], -1)
    helix = method(cyl, ChartCurve(np.stack([beta, 0 * beta], -1), alpha_dot, [0.0, 0.0]))
    np.testing.assert_allclose(helix.k_n, -(np.cos(beta) ** 2) / a, atol=1e-12)
    np.testing.assert_allclose(helix.tau_g, np.sin(beta) * np.cos(beta) / a, atol=1e-12)
    np.testing.assert_allclose(helix.k_g, 0.0, atol=1e-12)
    np.testing.assert_allclose(helix.sigma, speed, rtol=1e-14)
    # The paper's eq. 21: helix (R₁ cos u, R₁ sin u, h u), outward normal.
    for h in (0.012, -0.02):
        inv = method(cyl, ChartCurve([0.4, 0.1], [1.0, h], [0.0, 0.0]))
        q = a * a + h * h
        expected = np.array([[0, 0, -a / q], [0, 0, h / q], [a / q, -h / q, 0]])
        np.testing.assert_allclose(inv.darboux_matrix(), expected, atol=1e-12)


@pytest.mark.parametrize("method", METHODS, ids=METHOD_IDS)
def test_lines_of_curvature_have_zero_geodesic_torsion(method, rng):
    tri = Ellipsoid(AXES)
    B = 7
    t = rng.uniform(-1.2, 1.2, B)
    zero = np.zeros(B)
    # Principal sections of a triaxial ellipsoid (symmetry planes) are lines of curvature:
    # the equator z = 0 (u varies at v = 0) and the meridians in x–z and y–z (v varies).
    cases = [
        ChartCurve(np.stack([3 * t, zero], -1), [1.3, 0.0], [0.4, 0.0]),
        ChartCurve(np.stack([zero, t], -1), [0.0, 0.9], [0.0, -1.0]),
        ChartCurve(np.stack([zero + np.pi / 2, t], -1), [0.0, -0.5], [0.0, 0.2]),
        ChartCurve(np.stack([zero + np.pi, t], -1), [0.0, 1.1], [0.0, 0.0]),
    ]
    for curve in cases:
        np.testing.assert_allclose(method(tri, curve).tau_g, 0.0, atol=1e-10)
    # A latitude off the equator is not one (so this check can fail).
    u_off = np.array([0.8, 2.3, -0.7, -2.4])  # away from the symmetry planes u = kπ/2
    off = method(tri, ChartCurve(np.stack([u_off, 0 * u_off + 0.5], -1), [1.0, 0.0], [0, 0]))
    assert np.abs(off.tau_g).min() > 0.5
    # Meridians and parallels of a surface of revolution are lines of curvature.
    rev = Ellipsoid((0.04, 0.04, 0.025))
    uv = np.stack([rng.uniform(-3, 3, B), rng.uniform(-1.2, 1.2, B)], -1)
    for ad in ([0.0, 1.0], [1.0, 0.0]):
        np.testing.assert_allclose(
            method(rev, ChartCurve(uv, ad, [0.3, -0.2])).tau_g, 0.0, atol=1e-10
        )
    # And on the cylinder, the circles and the rulings.
    cyl = Cylinder(0.02)
    for ad in ([0.0, 1.0], [1.0, 0.0]):
        np.testing.assert_allclose(
            method(cyl, ChartCurve(uv, ad, [0.0, 0.0])).tau_g, 0.0, atol=1e-10
        )


@pytest.mark.parametrize("method", METHODS, ids=METHOD_IDS)
def test_euler_theorem_and_geodesic_torsion_in_principal_directions(method, rng):
    """k_n = −(κ₁cos²θ + κ₂sin²θ), τ_g = (κ₁ − κ₂) sin θ cos θ (outward normal; κᵢ of K)."""
    ell = Ellipsoid(AXES)
    B = 16
    uv = np.stack([rng.uniform(-3, 3, B), rng.uniform(-1.2, 1.2, B)], -1)
    g = ell.geometry(uv)
    kappa, P = np.linalg.eigh(g.curvature)
    p1 = P[:, :, 0]
    p2 = np.stack([-p1[:, 1], p1[:, 0]], -1)  # J p₁: a right-handed principal basis of [x, y]
    theta = rng.uniform(-np.pi, np.pi, B)
    t = np.cos(theta)[:, None] * p1 + np.sin(theta)[:, None] * p2
    speed = rng.uniform(0.01, 0.2, B)
    alpha_dot = np.linalg.solve(g.metric, (speed[:, None] * t)[..., None])[..., 0]
    inv = method(ell, ChartCurve(uv, alpha_dot, rng.normal(size=(B, 2))))
    c2, s2 = np.cos(theta) ** 2, np.sin(theta) ** 2
    np.testing.assert_allclose(inv.k_n, -(kappa[:, 0] * c2 + kappa[:, 1] * s2), rtol=1e-10)
    np.testing.assert_allclose(
        inv.tau_g, (kappa[:, 0] - kappa[:, 1]) * np.sin(theta) * np.cos(theta), atol=1e-9
    )
    np.testing.assert_allclose(inv.sigma, speed, rtol=1e-12)


SURFACES = [  # (id, surface, chart centre, spread and speed of α per coordinate)
    ("sphere", Sphere(0.04), (0.0, 0.0), (3.0, 1.0), (1.5, 1.5)),
    ("ellipsoid", Ellipsoid(AXES), (0.5, 0.2), (3.0, 1.0), (1.5, 1.5)),
    ("cylinder", Cylinder(0.03), (0.0, 0.0), (3.0, 0.02), (1.5, 0.04)),
    (
        "tilted-plane",
        Plane(e1=(0.6, 0.0, 0.8), e2=(0.0, 1.0, 0.0)),
        (0.0, 0.0),
        (0.05, 0.05),
        (0.05, 0.05),
    ),
]


@pytest.mark.parametrize("case", SURFACES, ids=lambda c: c[0])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_invariants_match_finite_differences_of_the_frame(case, sign, rng):
    """Independent derivation: build E(t) from chart points and normals, differentiate it."""
    _, surface, center, spread, speed = case
    B = 6
    curve = RandomCurve(rng, B, np.array(center), np.array(spread), np.array(speed))
    t0 = 0.3
    sigma, k_g, k_n, tau_g, A = _invariants_by_differences(surface, curve.alpha, t0, sign)
    tol = 1e-6 * max(1.0, np.abs(A).max())
    np.testing.assert_allclose(A, -np.swapaxes(A, 1, 2), atol=tol)  # skew: a check on the FD
    for method in METHODS:
        inv = method(surface, curve.chart_curve(t0), normal_sign=sign)
        np.testing.assert_allclose(inv.sigma, sigma, rtol=1e-9)
        np.testing.assert_allclose(inv.k_g, k_g, atol=tol)
        np.testing.assert_allclose(inv.k_n, k_n, atol=tol)
        np.testing.assert_allclose(inv.tau_g, tau_g, atol=tol)
    assert np.abs(k_g).max() > 1e-3 * np.abs(A).max()  # the curves do turn


def test_the_two_derivations_agree_on_many_random_curves(rng):
    for surface, center, spread, speed in [
        (Ellipsoid(AXES), (0.0, 0.0), (3.0, 1.3), 2.0),
        (Sphere(0.07, center=(0.1, -0.2, 0.3)), (0.0, 0.0), (3.0, 1.3), 2.0),
        (Cylinder(0.02), (0.0, 0.0), (3.0, 0.1), 0.1),
    ]:
        B = 200
        alpha = np.array(center) + rng.uniform(-1, 1, (B, 2)) * spread
        curve = ChartCurve(alpha, rng.normal(size=(B, 2)) * speed, rng.normal(size=(B, 2)))
        for sign in (1.0, -1.0):
            a = darboux_invariants(surface, curve, normal_sign=sign)
            b = darboux_invariants_from_forms(surface, curve, normal_sign=sign)
            scale = np.abs(np.stack([a.k_g, a.k_n, a.tau_g])).max(axis=0)
            for name in ("k_g", "k_n", "tau_g"):
                np.testing.assert_allclose(
                    getattr(a, name), getattr(b, name), atol=1e-10 * scale.max()
                )
            np.testing.assert_allclose(a.frame, b.frame, atol=1e-13)
            np.testing.assert_allclose(a.sigma, b.sigma, rtol=1e-13)
            np.testing.assert_allclose(
                a.frame @ np.swapaxes(a.frame, 1, 2),
                np.broadcast_to(np.eye(3), (B, 3, 3)),
                atol=1e-14,
            )
            np.testing.assert_allclose(np.linalg.det(a.frame), 1.0, atol=1e-14)


def test_reparametrization_and_reversal(rng):
    ell = Ellipsoid(AXES)
    curve = RandomCurve(rng, 8, np.zeros(2), 1.0, 1.5).chart_curve(0.2)
    base = darboux_invariants(ell, curve)
    fast = darboux_invariants(ell, curve.scaled(3.5))
    np.testing.assert_allclose(fast.sigma, 3.5 * base.sigma, rtol=1e-14)
    for name in ("k_g", "k_n", "tau_g", "frame"):
        np.testing.assert_allclose(getattr(fast, name), getattr(base, name), atol=1e-9)
    # Running backwards flips e₁ and e₂ (e₃ stays): k_g changes sign, k_n and τ_g do not.
    back = darboux_invariants(ell, curve.scaled(-1.0))
    np.testing.assert_allclose(back.k_g, -base.k_g, atol=1e-9)
    np.testing.assert_allclose(back.k_n, base.k_n, atol=1e-9)
    np.testing.assert_allclose(back.tau_g, base.tau_g, atol=1e-9)
    np.testing.assert_allclose(back.e1, -base.e1, atol=1e-15)


# -- the angular velocity formula --------------------------------------------------------------
def _moving_curve_matched(surface_o, beta, beta_d, beta_dd, sigma_fn, ts, phi0=0.0):
    """Run the chart curve β(φ) of the moving body at the fixed curve's speed σ(t).

    φ̇ = σ(t)/|c_α β′(φ)|, integrated to ~1e-13.  Returns α_o(t), α̇_o(t) and the curve at
    t = 0 (α̈ from β″ φ̇² alone: the dropped β′ φ̈ is tangential, it changes σ̇, not the frame).
    """

    def speed_o(phi):
        cu, cv = surface_o.partials(beta(phi))
        bd = beta_d(phi)
        return np.linalg.norm(cu * bd[..., :1] + cv * bd[..., 1:], axis=-1)

    sol = solve_ivp(
        lambda t, p: np.atleast_1d(sigma_fn(t) / speed_o(p)),
        (ts.min(), ts.max()),
        [phi0],
        method="DOP853",
        rtol=1e-13,
        atol=1e-15,
        dense_output=True,
    )
    phi = sol.sol(0.0)[0]
    phid = sigma_fn(0.0) / speed_o(phi)
    at_zero = ChartCurve(beta(phi), beta_d(phi) * phid, beta_dd(phi) * phid**2)
    return (
        lambda t: beta(sol.sol(t)[0]),
        lambda t: beta_d(sol.sol(t)[0]) * sigma_fn(t) / speed_o(sol.sol(t)[0]),
        at_zero,
    )


def _frames_along(surface, alpha_fn, alpha_dot_fn, t, sign):
    a, ad = alpha_fn(t), alpha_dot_fn(t)
    cu, cv = surface.partials(a)
    rd = cu * ad[..., :1] + cv * ad[..., 1:]
    e1 = rd / np.linalg.norm(rd)
    e3 = sign * surface.normal(a)
    return np.stack([e1, np.cross(e3, e1), e3], axis=-1), surface.point(a)


PAIRS = [
    # (id, fixed surface, fixed α(t) coefficients, moving surface, moving β(φ) coefficients)
    (
        "ellipsoid-on-ellipsoid",
        Ellipsoid((0.06, 0.05, 0.04)),
        ((0.3, 0.2), (0.8, 0.5), (0.3, -0.4)),
        Ellipsoid(PLATE_AXES),
        ((-0.5, 0.1), (0.6, -0.9), (-0.5, 0.3)),
    ),
    (
        "sphere-on-plane",
        Plane(),
        ((0.01, -0.02), (0.04, 0.03), (-0.05, 0.06)),
        Sphere(0.03),
        ((0.2, 0.3), (1.0, 0.4), (0.2, -0.6)),
    ),
    (
        "cylinder-on-sphere",
        Sphere(0.05),
        ((1.0, -0.2), (-0.7, 0.6), (0.4, 0.2)),
        Cylinder(0.02),
        ((0.3, 0.01), (1.0, 0.02), (-0.5, 0.01)),
    ),
    (
        "ellipsoid-on-cylinder",
        Cylinder(0.04),
        ((0.0, 0.0), (1.0, 0.01), (0.3, 0.02)),
        Ellipsoid(PLATE_AXES),
        ((0.4, 0.5), (0.7, 0.2), (0.1, 0.4)),
    ),
]


@pytest.mark.parametrize("pair", PAIRS, ids=lambda p: p[0])
def test_formula_equals_the_rotation_of_coinciding_frames(pair):
    """ω of eq. 16 against d/dt of R(t) = E(t) E′(t)ᵀ (both curves run at one speed)."""
    _, sf, (a0, a1, a2), so, (b0, b1, b2) = pair
    a0, a1, a2, b0, b1, b2 = map(np.asarray, (a0, a1, a2, b0, b1, b2))
    alpha_f = lambda t: a0 + a1 * t + a2 * t * t  # noqa: E731
    alpha_f_dot = lambda t: a1 + 2 * a2 * t  # noqa: E731
    cf = ChartCurve(alpha_f(0.0), alpha_f_dot(0.0), 2 * a2)
    fixed = darboux_invariants(sf, cf, normal_sign=1.0)

    def sigma_f(t):
        cu, cv = sf.partials(alpha_f(t))
        ad = alpha_f_dot(t)
        return float(np.linalg.norm(cu * ad[0] + cv * ad[1]))

    h = 2e-3
    ts = np.array([-2, -1, 0, 1, 2]) * h
    beta = lambda p: b0 + b1 * p + b2 * p * p  # noqa: E731
    beta_d = lambda p: b1 + 2 * b2 * p  # noqa: E731
    beta_dd = lambda p: 2 * b2 + 0 * p  # noqa: E731
    alpha_o, alpha_o_dot, co = _moving_curve_matched(so, beta, beta_d, beta_dd, sigma_f, ts)
    for method in METHODS:
        moving = method(so, co, normal_sign=-1.0)
        fixed_m = method(sf, cf, normal_sign=1.0)
        omega = rolling_angular_velocity(fixed_m, moving, rtol=1e-10)
        R_mid, p_mid = coinciding_pose(fixed_m, moving)
        Rs, ps = [], []
        for t in ts:
            E, r = _frames_along(sf, alpha_f, alpha_f_dot, t, 1.0)
            Eo, ro = _frames_along(so, alpha_o, alpha_o_dot, t, -1.0)
            Rs.append(E @ Eo.T)
            ps.append(r - E @ Eo.T @ ro)
        xi = np.stack([log_so3(R @ Rs[2].T) for R in Rs])
        omega_fd = _stencil1(xi, h)
        scale = np.linalg.norm(omega_fd)
        np.testing.assert_allclose(omega, omega_fd, atol=1e-8 * scale)
        np.testing.assert_allclose(R_mid, Rs[2], atol=1e-12)
        # No slip: the moving body's material point at the contact is at rest.
        c_o = so.point(co.alpha)
        vel = _stencil1(np.stack([p + R @ c_o for p, R in zip(ps, Rs, strict=True)]), h)
        np.testing.assert_allclose(vel, 0.0, atol=1e-8 * fixed.sigma)
        np.testing.assert_allclose(p_mid, ps[2], atol=1e-15)
    comps = fixed.frame.T @ omega
    if isinstance(so, Sphere) and isinstance(sf, Plane):
        # Plane and sphere are umbilic (τ_g = 0 on every curve): no turn about e₁.
        assert abs(comps[0]) < 1e-10 * np.abs(comps).max()
    else:
        # All three terms of the formula matter on this motion (so a wrong sign shows).
        assert np.all(np.abs(comps) > 1e-3 * np.abs(comps).max())


def test_swapping_the_bodies_reverses_omega(rng):
    """Body 1 relative to body 2 is −ω, seen in body 2's frame: −Rᵀω."""
    sf, so = Ellipsoid((0.06, 0.05, 0.04)), Sphere(0.02)
    B = 10
    cf = RandomCurve(rng, B, np.zeros(2), 1.0, 1.0).chart_curve(0.1)
    co = RandomCurve(rng, B, np.zeros(2), 1.0, 1.0).chart_curve(-0.3)
    f1 = darboux_invariants(sf, cf, normal_sign=1.0)
    m1 = darboux_invariants(so, co, normal_sign=-1.0)
    co = co.scaled(f1.sigma / m1.sigma)
    m1 = darboux_invariants(so, co, normal_sign=-1.0)
    omega = rolling_angular_velocity(f1, m1)
    R, _ = coinciding_pose(f1, m1)
    f2 = darboux_invariants(so, co, normal_sign=1.0)
    m2 = darboux_invariants(sf, cf, normal_sign=-1.0)
    back = rolling_angular_velocity(f2, m2)
    np.testing.assert_allclose(back, -np.einsum("bji,bj->bi", R, omega), atol=1e-10)
    assert np.abs(omega).max() > 1.0


# -- the paper's examples -------------------------------------------------------------------------
def test_example_1_and_3_upright_disk_on_a_plane():
    """Disk of radius a on the plane along a circle of curvature k (and a line): eqs. 17–19.

    Eq. 16 gives ω = σ(e₂/a + k e₃); the paper prints −k e₃ in eq. 19, but its own Remark 1
    (the textbook disk, heading θ, k = dθ/ds) has ω·e_z = θ̇ = +σk, which is checked here
    against the textbook orientation R = R_z(θ) R_y(φ), φ = s/a.
    """
    a = 0.05  # disk radius
    plane = Plane()
    sigma, sigma_dot, theta, phi = 0.12, 0.05, 0.7, 0.8
    for k in (1 / 0.3, -1 / 0.3):  # a left and a right turn
        # Heading θ(t) with θ̇ = kσ: p = (sin θ, −cos θ)/k, ṗ = σ(cos θ, sin θ).
        head = np.array([np.cos(theta), np.sin(theta)])
        left = np.array([-np.sin(theta), np.cos(theta)])
        L = darboux_invariants(
            plane, ChartCurve(-left / k, sigma * head, k * sigma**2 * left + sigma_dot * head)
        )
        rim = disk_rim(a, phi, sigma / a, sigma_dot / a)
        np.testing.assert_allclose(
            L.darboux_matrix(), [[0, k, 0], [-k, 0, 0], [0, 0, 0]], atol=1e-12
        )  # eq. 17
        np.testing.assert_allclose(
            rim.darboux_matrix(), [[0, 0, 1 / a], [0, 0, 0], [-1 / a, 0, 0]], atol=1e-12
        )  # eq. 18
        omega = rolling_angular_velocity(L, rim)
        np.testing.assert_allclose(omega, sigma * (L.e2 / a + k * L.e3), atol=1e-12)
        assert not np.allclose(omega, sigma * (L.e2 / a - k * L.e3))  # eq. 19 as printed
        # Textbook disk: heading θ, rolling angle φ about the axis, R = R_z(θ) R_y(φ).
        R, p = coinciding_pose(L, rim)
        np.testing.assert_allclose(R, _rot_z(theta) @ _rot_y(phi), atol=1e-12)
        np.testing.assert_allclose(p, L.point + np.array([0, 0, a]), atol=1e-14)  # the centre
        np.testing.assert_allclose(
            omega, k * sigma * np.array([0, 0, 1.0]) + (sigma / a) * _rot_z(theta)[:, 1], atol=1e-12
        )  # θ̇ e_z + φ̇ (axis)
        assert not is_pure_rolling(L, rim)
        np.testing.assert_allclose(spin_rate(L, rim), sigma * k, rtol=1e-12)
    # Example 3: pure rolling of the disk needs k = 0, a straight line.
    line = darboux_invariants(plane, ChartCurve([0.1, 0.2], [0.3, -0.4], [0.0, 0.0]))
    rim = disk_rim(a, 0.2, 0.5 / a)
    assert is_pure_rolling(line, rim)
    np.testing.assert_allclose(rolling_angular_velocity(line, rim), 0.5 / a * line.e2, atol=1e-12)


def test_example_2_ball_on_a_cylinder_along_a_helix():
    """Ball of radius R₂ on a cylinder of radius R₁; helix of reduced pitch h; eqs. 21–23."""
    R1, R2, h, delta = 0.02, 0.015, 0.008, 0.6  # δ: half cone angle of the ball's small circle
    cyl, ball = Cylinder(R1), Sphere(R2)
    q = R1 * R1 + h * h
    udot = 1.3  # along the helix u = t, v = h t (times udot)
    sigma = udot * np.sqrt(q)
    v0 = np.pi / 2 - delta  # the small circle at polar angle δ, traversed eastwards
    phid = sigma / (R2 * np.sin(delta))

    def helix(t):
        return ChartCurve([0.2 + udot * t, h * udot * t], [udot, h * udot], [0.0, 0.0])

    def circle(t):
        return ChartCurve([-0.5 + phid * t, v0], [phid, 0.0], [0.0, 0.0])

    for method in METHODS:
        L = method(cyl, helix(0.0), normal_sign=1.0)
        Lp = method(ball, circle(0.0), normal_sign=-1.0)
        np.testing.assert_allclose(
            L.darboux_matrix(), [[0, 0, -R1 / q], [0, 0, h / q], [R1 / q, -h / q, 0]], atol=1e-12
        )  # eq. 21
        cot = 1 / np.tan(delta)
        np.testing.assert_allclose(
            Lp.darboux_matrix(),
            [[0, -cot / R2, 1 / R2], [cot / R2, 0, 0], [-1 / R2, 0, 0]],
            atol=1e-10,
        )  # eq. 22
        omega = rolling_angular_velocity(L, Lp)
        expected = sigma * (h / q * L.e1 + (1 / R2 + R1 / q) * L.e2 + cot / R2 * L.e3)  # eq. 23
        np.testing.assert_allclose(omega, expected, atol=1e-10)
        # Independently: the rotation that keeps the frames together, differentiated.
        hh = 1e-3
        Rs = []
        for k in (-2, -1, 0, 1, 2):
            a = method(cyl, helix(k * hh), normal_sign=1.0)
            b = method(ball, circle(k * hh), normal_sign=-1.0)
            Rs.append(coinciding_pose(a, b)[0])
        omega_fd = _stencil1(np.stack([log_so3(R @ Rs[2].T) for R in Rs]), hh)
        np.testing.assert_allclose(omega, omega_fd, atol=1e-9 * np.linalg.norm(omega))


def test_example_4_sphere_on_a_plane_along_a_small_circle():
    """Pure rolling along the small circle at half cone angle δ needs k = −cot δ/R₂."""
    R2, delta = 0.03, 0.7
    ball, plane = Sphere(R2), Plane()
    phid = 2.0
    sigma = R2 * np.sin(delta) * phid
    Lp = darboux_invariants(
        ball, ChartCurve([0.3, np.pi / 2 - delta], [phid, 0], [0, 0]), normal_sign=-1.0
    )
    cot = 1 / np.tan(delta)
    for k in (-cot / R2, cot / R2, 0.0):
        # A plane circle of curvature k traversed at speed σ (k = 0: a line).
        acc = np.array([0.0, k * sigma * sigma])
        L = darboux_invariants(plane, ChartCurve([0.0, 0.0], [sigma, 0.0], acc))
        omega = rolling_angular_velocity(L, Lp)
        np.testing.assert_allclose(omega, sigma * (L.e2 / R2 + (cot / R2 + k) * L.e3), atol=1e-10)
        assert bool(is_pure_rolling(L, Lp, atol=1e-9)) == (k == -cot / R2)
        np.testing.assert_allclose(spin_rate(L, Lp), sigma * (k + cot / R2), atol=1e-10)


def test_example_5_upright_disk_on_a_surface_follows_lines_of_curvature():
    """ω = σ(τ_g e₁ + (1/a − k_n) e₂ + k_g e₃): no turn about e₁ iff τ_g = 0."""
    a = 0.04
    ell = Ellipsoid(AXES)
    for alpha, alpha_dot, on_line in [
        ([0.4, 0.0], [1.2, 0.0], True),  # the equator z = 0: a principal section
        ([0.0, 0.3], [0.0, -0.8], True),  # the meridian in the x–z plane
        ([0.4, 0.5], [1.0, 0.3], False),
    ]:
        L = darboux_invariants(ell, ChartCurve(alpha, alpha_dot, [0.2, -0.1]))
        rim = disk_rim(a, 0.3, L.sigma / a, 0.0)
        omega = rolling_angular_velocity(L, rim)
        np.testing.assert_allclose(
            omega, L.sigma * (L.tau_g * L.e1 + (1 / a - L.k_n) * L.e2 + L.k_g * L.e3), atol=1e-10
        )
        about_e1 = omega @ L.e1
        if on_line:
            assert abs(about_e1) < 1e-10
        else:
            assert abs(about_e1) > 1e-3


# -- the rolling models ---------------------------------------------------------------------------
def _random_montana_states(rng, model, B, T=25, dt=0.05):
    x = np.column_stack(
        [
            rng.uniform(-0.5, 0.5, (B, 2)),
            rng.uniform(-3, 3, B),
            rng.uniform(-0.5, 0.5, B),
            rng.uniform(-3, 3, B),
        ]
    )
    if isinstance(model.surface_f, Plane):
        x[:, :2] *= 0.05
    traj = model.rollout(x, 0.6 * rng.standard_normal((T, B, model.n_inputs)), dt)
    return traj[rng.integers(1, T + 1, B), np.arange(B)]


MONTANA = [
    ("plane-sphere", Plane(), Sphere(0.03), False),
    ("plane-ellipsoid", Plane(), Ellipsoid(PLATE_AXES), False),
    ("sphere-sphere", Sphere(0.05), Sphere(0.02), False),
    ("ellipsoid-sphere", Ellipsoid((0.06, 0.05, 0.045)), Sphere(0.02), False),
    ("sphere-ellipsoid", Sphere(0.05), Ellipsoid(PLATE_AXES), False),
    ("plane-ellipsoid-spin", Plane(), Ellipsoid(PLATE_AXES), True),
    ("sphere-sphere-spin", Sphere(0.05), Sphere(0.02), True),
]


@pytest.mark.parametrize("case", MONTANA, ids=lambda c: c[0])
def test_cui_dai_equals_montana_along_the_same_contact_curves(case, rng):
    """f fixed (L = α_f(t)), o moving (L′ = α_o(t)); Montana's ω is f relative to o in f's
    contact frame, so o turns relative to f with Ω = −F_f ω (checked against the pose too)."""
    _, f, o, spin = case
    model = MontanaContact(f, o, spin=spin)
    B = 12
    x = _random_montana_states(rng, model, B)
    u = rng.standard_normal((B, model.n_inputs))
    u_dot = rng.standard_normal((B, model.n_inputs))
    curves = montana_contact_curves(model, x, u, u_dot)
    Omega = montana_angular_velocity(model, x, u)
    # The conversion Ω = −F_f ω, checked on the pose that Montana's state implies.
    h = 1e-3
    xs = [
        model.step(model.step(x, -u, h), -u, h),
        model.step(x, -u, h),
        x,
        model.step(x, u, h),
        model.step(model.step(x, u, h), u, h),
    ]
    Rs = [model.pose(y)[0] for y in xs]
    Omega_fd = _stencil1(np.stack([log_so3(R @ np.swapaxes(Rs[2], 1, 2)) for R in Rs]), h)
    scale = np.linalg.norm(Omega, axis=1, keepdims=True)
    np.testing.assert_allclose(Omega_fd, Omega, atol=1e-8 * scale.max())
    R, p = model.pose(x)
    for method in ("curve", "forms"):
        fixed, moving = curves.invariants(method)
        np.testing.assert_allclose(fixed.sigma, moving.sigma, rtol=1e-12)
        omega = rolling_angular_velocity(fixed, moving, rtol=1e-10)
        _assert_rows_close(omega, Omega, 1e-8)
        R_cd, p_cd = coinciding_pose(fixed, moving)
        np.testing.assert_allclose(R_cd, R, atol=1e-12)
        np.testing.assert_allclose(p_cd, p, atol=1e-14)
        if spin:
            # Spin about the normal: ω·e₃ = Ω·n_f = −ω_z, and k_g ≠ k_g′.
            np.testing.assert_allclose(spin_rate(fixed, moving), -u[:, 2], atol=1e-8 * scale.max())
            assert not np.any(is_pure_rolling(fixed, moving))
        else:
            # Montana's rolling has no spin: the geodesic curvatures agree (Corollary 1), here
            # with a random u̇ changing both of them.
            assert np.all(
                is_pure_rolling(fixed, moving, atol=1e-7 * np.abs(fixed.k_n).max() + 1e-7)
            )
            ks = induced_invariants(fixed, moving)
            assert np.abs(ks.k_n).min() > 0 and np.abs(fixed.k_g).max() > 1e-3
    # With u̇ the curves change but ω does not.
    still = montana_contact_curves(model, x, u).angular_velocity()
    _assert_rows_close(still, Omega, 1e-8)
    # The moving body's e₃ must point into it: the outward normal there gives a wrong ω.
    fixed, moving = curves.invariants()
    wrong = darboux_invariants(o, curves.moving, normal_sign=1.0)
    err = np.linalg.norm(rolling_angular_velocity(fixed, wrong) - Omega, axis=1)
    assert np.all(err > 0.1 * scale[:, 0])


@pytest.mark.parametrize("moving_lower", [False, True], ids=["fixed-lower", "moving-lower"])
@pytest.mark.parametrize(
    "surface", [Ellipsoid(PLATE_AXES), Sphere(0.03)], ids=["ellipsoid", "sphere"]
)
def test_cui_dai_equals_the_plates_model_at_both_plates(surface, moving_lower, rng):
    """Lower (and upper) plate as the fixed body, the object as the moving one: ω = rates ω."""
    model = Plates(surface, moving_lower=moving_lower)
    B = 8
    x = model.initial_state(matrix_to_quat(random_rotations(B, rng)))
    for _ in range(10):  # roll a little to leave the initial layout
        x = model.step(x, rng.uniform(-0.05, 0.05, (B, model.n_inputs)), 0.05, substeps=4)
    u = rng.uniform(-0.05, 0.05, (B, model.n_inputs))
    rates = model.rates(x, u)
    omega = rates["omega"]
    scale = np.linalg.norm(omega, axis=1)
    for contact in ("bottom", "top"):
        curves = plates_contact_curves(model, x, u, contact=contact)
        fixed, moving = curves.invariants()
        np.testing.assert_allclose(
            rolling_angular_velocity(fixed, moving), omega, atol=1e-6 * scale.max()
        )
        np.testing.assert_allclose(curves.angular_velocity("forms"), omega, atol=1e-6 * scale.max())
        R, p = coinciding_pose(fixed, moving)
        np.testing.assert_allclose(R, model.rotation(x), atol=1e-6)
        # p: the object's origin relative to the plate's (the plate frames translate).
        origin = np.column_stack([x[:, 15:17], np.zeros(B)]) if contact == "bottom" else x[:, 12:15]
        np.testing.assert_allclose(p, x[:, 9:12] - origin, atol=1e-12)
        normal = np.array([0.0, 0.0, 1.0 if contact == "bottom" else -1.0])
        np.testing.assert_allclose(fixed.e3, np.broadcast_to(normal, (B, 3)), atol=1e-15)
        np.testing.assert_allclose(
            spin_rate(fixed, moving), omega @ normal, atol=1e-6 * scale.max()
        )
    if isinstance(surface, Ellipsoid):
        # The plates forbid spin about the contact axis d, not about the plate normal: the
        # lower contact spins, so the k_g* term of eq. 16 is exercised.
        assert np.abs(omega[:, 2]).max() > 0.05 * scale.max()
    else:
        np.testing.assert_allclose(omega[:, 2], 0.0, atol=1e-12)


@pytest.mark.parametrize("degrees_from_pole", [3.0, 0.5])
@pytest.mark.parametrize("contact", ["bottom", "top"])
def test_plates_contact_curves_near_a_pole_of_the_chart(degrees_from_pole, contact):
    """The support point a few degrees from a pole of the ellipsoid's azimuth–elevation chart.

    There u̇ ∝ 1/cos v, so five-point differences of the chart parameters miss the no-slip
    speed (2e-6 > rtol 1e-6 at 3°, the issue's case; 3e-4 relative in ω); differences of the
    contact point in space carry the curve's own truncation, (σ dt / ρ)⁴ ≈ 1e-10 at
    σ = 6 cm/s, dt = 2 ms, ρ ≥ 14 mm, whatever the chart.  1e-8 leaves a factor 100.
    """
    axes = np.array(PLATE_AXES)
    model = Plates(Ellipsoid(axes))
    az = np.array([0.4, 2.5, -1.2])
    v = -np.pi / 2 + np.radians(degrees_from_pole)
    d = np.column_stack([np.cos(v) * np.cos(az), np.cos(v) * np.sin(az), np.full(3, np.sin(v))])
    outward = d / axes  # the normal at the ellipsoid's point A d, not normalized
    down = np.array([[0.0, 0.0, -1.0]])
    R = np.stack([Rotation.align_vectors(down, m[None])[0].as_matrix() for m in outward])
    x = model.initial_state(matrix_to_quat(R))
    u = np.array([[0.05, 0.0], [0.0, 0.05], [0.035, -0.035]])
    omega = model.rates(x, u)["omega"]
    curves = plates_contact_curves(model, x, u, contact=contact)
    # The lower contact is the point near the south pole, the upper one its antipode.
    sign = 1.0 if contact == "bottom" else -1.0
    np.testing.assert_allclose(curves.moving.alpha[:, 1], sign * v, atol=1e-12)
    fixed, moving = curves.invariants()
    np.testing.assert_allclose(moving.sigma, fixed.sigma, rtol=1e-8)
    _assert_rows_close(rolling_angular_velocity(fixed, moving), omega, 1e-8)
    _assert_rows_close(curves.angular_velocity("forms"), omega, 1e-8)


def test_chart_curve_from_point_derivatives_inverts_the_chain_rule():
    """ṙ = c_α α̇, r̈ = c_α α̈ + c_αα[α̇, α̇] on a sphere and an ellipsoid, up to 0.01 rad from
    a pole: α̇ comes back to rounding times the condition of M (∝ 1/cos v) times |α̇|, α̈ to
    rounding times cond² times the size of what it is separated from (|α̈| + |α̇|², the
    c_αα[α̇, α̇] terms); 1e-13 ≈ 500 ε."""
    rng = np.random.default_rng(3)
    for surface in (Sphere(0.03), Ellipsoid(PLATE_AXES)):
        near_poles = [np.pi / 2 - 1e-2, np.radians(3.0) - np.pi / 2]
        v = np.concatenate([rng.uniform(-1.4, 1.4, 20), near_poles])
        alpha = np.column_stack([rng.uniform(-np.pi, np.pi, v.size), v])
        alpha_dot = rng.normal(size=alpha.shape) * np.array([1.0 / np.cos(v), np.ones_like(v)]).T
        alpha_ddot = rng.normal(size=alpha.shape)
        jet = surface.jet(alpha)
        ud, vd = alpha_dot[:, :1], alpha_dot[:, 1:]
        r_dot = jet.c_u * ud + jet.c_v * vd
        r_ddot = (jet.c_u * alpha_ddot[:, :1] + jet.c_v * alpha_ddot[:, 1:]
                  + jet.c_uu * ud**2 + 2 * jet.c_uv * ud * vd + jet.c_vv * vd**2)  # fmt: skip
        curve = ChartCurve.from_point_derivatives(surface, alpha, r_dot, r_ddot)
        cond = 1.0 / np.cos(v)[:, None]
        np.testing.assert_allclose(curve.alpha, alpha, rtol=0, atol=0)
        scale_dot = np.abs(alpha_dot).max(axis=1, keepdims=True)
        err_dot = np.abs(curve.alpha_dot - alpha_dot).max(axis=1, keepdims=True)
        np.testing.assert_array_less(err_dot, 1e-13 * cond * scale_dot)
        scale_ddot = np.abs(alpha_ddot).max(axis=1, keepdims=True) + scale_dot**2
        err_ddot = np.abs(curve.alpha_ddot - alpha_ddot).max(axis=1, keepdims=True)
        np.testing.assert_array_less(err_ddot, 1e-13 * cond**2 * scale_ddot)


# -- validation -----------------------------------------------------------------------------------
def test_invalid_inputs_raise_named_errors():
    sphere = Sphere(0.04)
    with pytest.raises(SingularConfigurationError, match="does not move"):
        darboux_invariants(
            sphere, ChartCurve([[0.1, 0.2], [0.3, 0.1]], [[1.0, 0.0], [0.0, 0.0]], [0.0, 0.0])
        )
    with pytest.raises(SingularConfigurationError, match="does not move"):
        darboux_invariants_from_forms(sphere, ChartCurve([0.1, 0.2], [0.0, 0.0], [1.0, 0.0]))
    with pytest.raises(InvalidInputError, match="non-finite"):
        ChartCurve([0.1, np.nan], [1.0, 0.0], [0.0, 0.0])
    with pytest.raises(InvalidInputError, match="shape"):
        ChartCurve([0.1, 0.2, 0.3], [1.0, 0.0], [0.0, 0.0])
    with pytest.raises(InvalidInputError, match="broadcast"):
        ChartCurve(np.zeros((3, 2)), np.ones((4, 2)), np.zeros(2))
    with pytest.raises(InvalidInputError, match="normal_sign"):
        darboux_invariants(sphere, ChartCurve([0.1, 0.2], [1.0, 0.0], [0, 0]), normal_sign=0.5)
    with pytest.raises(SingularConfigurationError, match="singular"):
        darboux_invariants(sphere, ChartCurve([0.1, np.pi / 2], [1.0, 0.0], [0, 0]))
    with pytest.raises(InvalidInputError, match="orthogonal"):
        strip_invariants([0, 0, 0], [1.0, 0, 0], [0, 0, 0], [0.6, 0.8, 0], [0, 0, 0])
    with pytest.raises(InvalidInputError, match="samples"):
        ChartCurve.from_samples(np.zeros((4, 2)), 0.1)
    L = darboux_invariants(Plane(), ChartCurve([0, 0], [0.1, 0.0], [0.0, 0.0]))
    rim = disk_rim(0.05, 0.0, 2.5)  # σ′ = 0.125 ≠ 0.1: the curves would slip
    with pytest.raises(InvalidInputError, match="same speed"):
        rolling_angular_velocity(L, rim)
    with pytest.raises(InvalidInputError, match="contact"):
        plates_contact_curves(
            Plates(Sphere(0.03)), Plates(Sphere(0.03)).initial_state(), [0.01, 0.0], contact="side"
        )
