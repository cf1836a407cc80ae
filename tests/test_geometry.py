"""Geometry: chart derivatives, Montana's M, K, T, support maps, spherical harmonics.

Finite-difference tolerances: a central difference with step h has truncation error
h²/6·|f'''| (first derivatives) or h²/12·|f''''| (second) and rounding error ε|f|/h or
ε|f|/h² (ε = 2.2e-16).  Steps, the worst errors measured over all the surfaces here (unit
size L), and the tolerances used:

- c_u, c_v, h = 1e-5: ~1e-10·L (rounding 2e-11, truncation ≲ 1e-10); tolerance 1e-9·L.
- c_uu, c_uv, c_vv from the point, h = 1e-4: ~4e-8·L, 1e-7·L for the random star (rounding
  ε/h² = 2e-8 dominates); tolerance 3e-7·L.
- K and T from the normal and the x-axis, h = 1e-6: ~2e-10 relative; tolerance 3e-9.

A sign or factor error in any term is O(1), many orders above these.
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from scipy.special import roots_legendre, sph_harm_y

from rollrl.errors import (
    ConvergenceError,
    InvalidInputError,
    NonConvexSurfaceError,
)
from rollrl.geometry import (
    Ellipsoid,
    Plane,
    ProfileJet,
    Sphere,
    StarSurface,
    Surface,
    SurfaceOfRevolution,
    ellipsoid_radius,
    n_coefficients,
    real_sph_harm,
)
from rollrl.geometry.charts import angle_between
from rollrl.geometry.harmonics import (
    degree_from_count,
    harmonic_indices,
    harmonic_series,
    sphere_quadrature,
)
from rollrl.geometry.planar_curves import rot, rot90, wrap_angle
from rollrl.geometry.so3 import random_rotations

AXES = np.array([1.0, 0.6, 0.4])


def ellipsoid_rho(axes):
    """ρ(u, v) of the ellipsoid x²/a² + y²/b² + z²/c² = 1 about its centre."""

    def rho(u, v):
        d = np.stack([np.cos(v) * np.cos(u), np.cos(v) * np.sin(u), np.sin(v)], axis=-1)
        return ellipsoid_radius(axes, d)

    return rho


def test_ellipsoid_radius_lands_on_the_placed_ellipsoid():
    """ρ(d)·d satisfies the quadric (y − c)ᵀ R A⁻² Rᵀ (y − c) = 1 (placed and not), the unplaced
    closed form equals the placed formula at R = I, c = 0, and an origin outside raises."""
    axes = np.array([0.0125, 0.015, 0.045])
    d = np.concatenate([random_directions(200, 31), pole_directions()])
    R = random_rotations(1, np.random.default_rng(32))[0]
    c = R @ np.array([0.003, -0.004, 0.03])  # cᵀMc = 0.573: the origin inside, off centre
    for rotation, center in ((None, None), (R, c), (np.eye(3), np.zeros(3))):
        rho = ellipsoid_radius(axes, d, rotation, center)
        Rm = np.eye(3) if rotation is None else rotation
        x = (rho[:, None] * d - (0 if center is None else center)) @ Rm  # body frame
        # A few roundings of O(1) terms: the larger root has no cancellation (cᵀMc − 1 < 0).
        np.testing.assert_allclose(np.sum((x / axes) ** 2, axis=1), 1.0, rtol=1e-13)
        assert np.all(rho > 0)
    np.testing.assert_allclose(ellipsoid_radius(axes, d, np.eye(3), np.zeros(3)),
                               ellipsoid_radius(axes, d), rtol=1e-14)
    with pytest.raises(InvalidInputError, match="center: the origin must lie inside"):
        ellipsoid_radius(axes, d, R, np.array([0.0, 0.0, 0.05]))


def custom_revolution():
    """Profile by callables, t not an elevation: r = a sin t, z = −c cos t + e sin² t."""
    a, c, e = 0.8, 0.5, 0.1

    def profile(t):
        st, ct = np.sin(t), np.cos(t)
        return ProfileJet(
            r=a * st,
            z=-c * ct + e * st**2,
            r_t=a * ct,
            z_t=c * st + 2 * e * st * ct,
            r_tt=-a * st,
            z_tt=c * ct + 2 * e * np.cos(2 * t),
        )

    return SurfaceOfRevolution(profile, (0.0, np.pi), name="custom")


def samples_revolution():
    t = np.linspace(-np.pi / 2, np.pi / 2, 41)
    return SurfaceOfRevolution.from_samples(0.9 * np.cos(t), 0.5 * np.sin(t) + 0.1)


SURFACES = {
    "plane": lambda: Plane((0.1, 0.2, 0.3), (0.6, 0.8, 0.0), (0.0, 0.0, 1.0)),
    "sphere": lambda: Sphere(0.7, center=(0.1, -0.2, 0.3)),
    "ellipsoid": lambda: Ellipsoid(AXES, center=(0.1, -0.2, 0.3)),
    "spheroid": lambda: SurfaceOfRevolution.spheroid(1.0, 0.6),
    "egg": lambda: SurfaceOfRevolution.egg(1.0, 0.3),
    "revolution_custom": custom_revolution,
    "revolution_samples": samples_revolution,
    "star_sphere": lambda: StarSurface.sphere(0.8, degree=3),
    "star_random": lambda: StarSurface.random(6, seed=0, radius=1.0),
}


def chart_points(surface, rng, k=20):
    """Chart points away from the chart's singular set."""
    u = rng.uniform(-np.pi, np.pi, k)
    if isinstance(surface, Plane):
        return np.stack([rng.uniform(-1, 1, k), rng.uniform(-1, 1, k)], axis=-1)
    if isinstance(surface, SurfaceOfRevolution):
        t0, t1 = surface.t_range
        pad = 0.1 * (t1 - t0)
        return np.stack([u, rng.uniform(t0 + pad, t1 - pad, k)], axis=-1)
    return np.stack([u, rng.uniform(-1.3, 1.3, k)], axis=-1)


def shift(uv, i, h):
    out = uv.copy()
    out[..., i] += h
    return out


def scale_of(surface):
    if isinstance(surface, Plane):
        return 1.0
    return float(np.max(np.abs(surface.point(chart_points(surface, np.random.default_rng(9))))))


@pytest.fixture(params=sorted(SURFACES))
def surface(request):
    return SURFACES[request.param]()


# -- chart derivatives ---------------------------------------------------------------------------
def test_first_derivatives_match_finite_differences(surface):
    uv = chart_points(surface, np.random.default_rng(1))
    j = surface.jet(uv)
    h = 1e-5
    L = scale_of(surface)
    for i, analytic in enumerate([j.c_u, j.c_v]):
        fd = (surface.point(shift(uv, i, h)) - surface.point(shift(uv, i, -h))) / (2 * h)
        np.testing.assert_allclose(analytic, fd, atol=1e-9 * L, rtol=0)


def test_second_derivatives_match_finite_differences_of_the_point(surface):
    uv = chart_points(surface, np.random.default_rng(2))
    j = surface.jet(uv)
    h = 1e-4
    L = scale_of(surface)
    c = surface.point
    c_uu = (c(shift(uv, 0, h)) - 2 * c(uv) + c(shift(uv, 0, -h))) / h**2
    c_vv = (c(shift(uv, 1, h)) - 2 * c(uv) + c(shift(uv, 1, -h))) / h**2
    pp, pm = shift(shift(uv, 0, h), 1, h), shift(shift(uv, 0, h), 1, -h)
    mp, mm = shift(shift(uv, 0, -h), 1, h), shift(shift(uv, 0, -h), 1, -h)
    c_uv = (c(pp) - c(pm) - c(mp) + c(mm)) / (4 * h**2)
    # Rounding of a second difference: ε·L/h² ≈ 2e-8·L; truncation h²/12·|c''''| ≲ 1e-8·L.
    for analytic, fd in [(j.c_uu, c_uu), (j.c_uv, c_uv), (j.c_vv, c_vv)]:
        np.testing.assert_allclose(analytic, fd, atol=3e-7 * L, rtol=0)


def test_curvature_form_matches_finite_differences_of_the_normal(surface):
    uv = chart_points(surface, np.random.default_rng(3))
    g = surface.geometry(uv)
    h = 1e-6
    n_u = (surface.normal(shift(uv, 0, h)) - surface.normal(shift(uv, 0, -h))) / (2 * h)
    n_v = (surface.normal(shift(uv, 1, h)) - surface.normal(shift(uv, 1, -h))) / (2 * h)
    xy = g.frame[..., :, :2]
    K_fd = np.swapaxes(xy, -1, -2) @ np.stack([n_u, n_v], axis=-1) @ np.linalg.inv(g.metric)
    size = max(1.0, float(np.abs(g.curvature).max()))
    np.testing.assert_allclose(g.curvature, K_fd, atol=3e-9 * size, rtol=0)
    np.testing.assert_allclose(g.curvature, np.swapaxes(g.curvature, -1, -2), atol=1e-12 * size)


def test_torsion_form_matches_finite_differences_of_the_x_axis(surface):
    uv = chart_points(surface, np.random.default_rng(4))
    g = surface.geometry(uv)
    h = 1e-6

    def x_axis(p):
        return surface.gauss_frame(p)[..., :, 0]

    x_u = (x_axis(shift(uv, 0, h)) - x_axis(shift(uv, 0, -h))) / (2 * h)
    x_v = (x_axis(shift(uv, 1, h)) - x_axis(shift(uv, 1, -h))) / (2 * h)
    y = g.frame[..., :, 1]
    raw = np.stack([np.sum(y * x_u, -1), np.sum(y * x_v, -1)], axis=-1)
    T_fd = np.einsum("...i,...ij->...j", raw, np.linalg.inv(g.metric))
    size = max(1.0, float(np.abs(g.torsion).max()))
    np.testing.assert_allclose(g.torsion, T_fd, atol=3e-9 * size, rtol=0)


def test_frame_is_orthonormal_and_closed_surfaces_have_outward_normals(surface):
    uv = chart_points(surface, np.random.default_rng(5))
    g = surface.geometry(uv)
    F = g.frame
    np.testing.assert_allclose(
        np.swapaxes(F, -1, -2) @ F, np.broadcast_to(np.eye(3), F.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(F), 1.0, atol=1e-12)
    if isinstance(surface, Plane):
        np.testing.assert_allclose(
            g.normal, np.broadcast_to(np.cross(surface.e1, surface.e2), g.normal.shape), atol=1e-15
        )
        return
    inside = getattr(surface, "center", np.zeros(3))
    if isinstance(surface, SurfaceOfRevolution):
        p = surface.profile(np.linspace(*surface.t_range, 101))
        inside = np.array([0.0, 0.0, 0.5 * (p.z.min() + p.z.max())])
    assert np.all(np.sum((g.point - inside) * g.normal, axis=-1) > 0)


@pytest.mark.parametrize("name", sorted(set(SURFACES) - {"revolution_custom"}))
def test_surfaces_pickle(name):
    surf = SURFACES[name]()
    copy = pickle.loads(pickle.dumps(surf))
    uv = chart_points(surf, np.random.default_rng(27), 5)
    np.testing.assert_array_equal(copy.jet(uv).c_uv, surf.jet(uv).c_uv)
    assert copy.is_convex == surf.is_convex


# -- closed forms --------------------------------------------------------------------------------
def test_sphere_curvature_and_torsion_closed_form():
    r = 0.7
    s = Sphere(r, center=(0.3, 0.1, -0.2))
    uv = chart_points(s, np.random.default_rng(6))
    g = s.geometry(uv)
    np.testing.assert_allclose(
        g.curvature, np.broadcast_to(np.eye(2) / r, g.curvature.shape), atol=1e-13
    )
    T = np.stack([np.tan(uv[:, 1]) / r, np.zeros(len(uv))], axis=-1)
    np.testing.assert_allclose(g.torsion, T, atol=1e-12)
    np.testing.assert_allclose(g.metric[:, 0, 0], r * np.cos(uv[:, 1]), atol=1e-14)
    np.testing.assert_allclose(g.metric[:, 1, 1], r, atol=1e-14)


def test_ellipsoid_principal_curvatures_at_the_axis_tips():
    a, b, c = AXES
    e = Ellipsoid(AXES)
    kappa = e.principal_curvatures(np.array([[0.0, 0.0], [np.pi / 2, 0.0], [np.pi, 0.0]]))
    np.testing.assert_allclose(kappa[0], sorted([a / b**2, a / c**2]), rtol=1e-13)
    np.testing.assert_allclose(kappa[1], sorted([b / a**2, b / c**2]), rtol=1e-13)
    np.testing.assert_allclose(kappa[2], sorted([a / b**2, a / c**2]), rtol=1e-13)


def test_ellipsoid_gauss_curvature_closed_form():
    a, b, c = AXES
    e = Ellipsoid(AXES)
    uv = chart_points(e, np.random.default_rng(7), 50)
    x, y, z = e.point(uv).T
    K_G = 1.0 / (a * b * c * (x**2 / a**4 + y**2 / b**4 + z**2 / c**4)) ** 2
    np.testing.assert_allclose(np.linalg.det(e.curvature_form(uv)), K_G, rtol=1e-11)


def test_spheroid_of_revolution_equals_the_ellipsoid_chart():
    rev = SurfaceOfRevolution.spheroid(1.0, 0.6)
    ell = Ellipsoid((1.0, 1.0, 0.6))
    uv = chart_points(rev, np.random.default_rng(8))
    g1, g2 = rev.geometry(uv), ell.geometry(uv)
    for f in ("point", "frame", "metric", "curvature", "torsion"):
        np.testing.assert_allclose(getattr(g1, f), getattr(g2, f), atol=1e-13, err_msg=f)
    # Trapezoid rule on 512 intervals: relative error ~ (π/512)²/12 ≈ 3e-6.
    np.testing.assert_allclose(rev.volume, 4 / 3 * np.pi * 1.0**2 * 0.6, rtol=2e-5)


def test_revolution_principal_curvatures_closed_form():
    surf = SurfaceOfRevolution.egg(0.05, 0.3)
    t = np.linspace(-1.4, 1.4, 30)
    p = surf.profile(t)
    speed = np.hypot(p.r_t, p.z_t)
    k_m = (p.r_t * p.z_tt - p.z_t * p.r_tt) / speed**3
    k_p = p.z_t / (p.r * speed)
    uv = np.stack([np.full_like(t, 0.4), t], axis=-1)
    K = surf.curvature_form(uv)
    np.testing.assert_allclose(K[:, 0, 0], k_p, rtol=1e-12)  # x = c_u/|c_u| runs along the parallel
    np.testing.assert_allclose(K[:, 1, 1], k_m, rtol=1e-12)
    np.testing.assert_allclose(K[:, 0, 1], 0.0, atol=1e-9)
    assert surf.volume > 0


# -- support map ---------------------------------------------------------------------------------
def pole_directions():
    return np.array(
        [
            [0, 0, 1.0],
            [0, 0, -1.0],
            [1e-9, 0, 1],
            [0, -3e-9, -1],
            [1e-5, 2e-5, 1],
            [-2e-4, 1e-4, -1],
            [0.05, -0.02, 1],
        ]
    )


def random_directions(k, seed):
    n = np.random.default_rng(seed).normal(size=(k, 3))
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def test_generic_newton_matches_the_ellipsoid_closed_form_including_poles():
    e = Ellipsoid(AXES, center=(0.1, 0.0, -0.1))
    n = np.concatenate([random_directions(100, 10), pole_directions()])
    uv = Surface.support_parameters(e, n)  # the generic solve, not the closed-form override
    np.testing.assert_allclose(e.point(uv), e.support_point(n), atol=1e-11)
    # The closed-form parameters themselves are exact near the poles (atan2, not arcsin).
    np.testing.assert_allclose(e.point(e.support_parameters(n)), e.support_point(n), atol=1e-14)


def test_generic_newton_from_arbitrary_warm_starts():
    e = Ellipsoid((1.0, 0.2, 0.1))
    rng = np.random.default_rng(11)
    n = np.concatenate([random_directions(150, 12), pole_directions()])
    uv0 = np.stack([rng.uniform(-4, 4, len(n)), rng.uniform(-2, 2, len(n))], axis=-1)
    uv0[::4, 1] = np.pi / 2  # warm starts exactly on a pole
    uv = Surface.support_parameters(e, n, uv0)
    np.testing.assert_allclose(e.point(uv), e.support_point(n), atol=1e-11)


def test_generic_newton_turns_through_large_angles_quickly():
    # Warm starts near the antipode of the answer: aiming the step at the whole angle θ (not
    # sin θ) converges in ≤ 10 iterations here; stepping by sin θ needs about 20.
    e = Ellipsoid((1.0, 0.5, 0.3))
    rng = np.random.default_rng(23)
    n = random_directions(300, 24)
    d = e.support_point(n) / e.semi_axes
    uv0 = e.support_parameters(-n)  # chart point whose normal is −n
    uv0 = uv0 + 0.01 * rng.normal(size=uv0.shape)
    assert np.all(np.sum(d * (e.point(uv0) / e.semi_axes), axis=-1) < -0.9)
    uv = Surface.support_parameters(e, n, uv0, max_iter=10)
    np.testing.assert_allclose(e.point(uv), e.support_point(n), atol=1e-11)


def test_support_function_closed_forms():
    center = np.array([0.1, -0.2, 0.3])
    n = np.concatenate([random_directions(50, 13), pole_directions()])
    u = n / np.linalg.norm(n, axis=-1, keepdims=True)
    s = Sphere(0.7, center=center)
    np.testing.assert_allclose(s.support_function(n), 0.7 + u @ center, atol=1e-14)
    e = Ellipsoid(AXES, center=center)
    h = np.sqrt(np.sum((AXES * u) ** 2, axis=-1)) + u @ center
    np.testing.assert_allclose(e.support_function(n), h, atol=1e-14)
    # The same through the generic solve and through the symmetric 1-D solve of a spheroid.
    uv = Surface.support_parameters(e, n)
    np.testing.assert_allclose(np.sum(e.point(uv) * u, axis=-1), h, atol=1e-12)
    rev = SurfaceOfRevolution.spheroid(1.0, 0.6)
    h_rev = np.sqrt(np.sum((np.array([1.0, 1.0, 0.6]) * u) ** 2, axis=-1))
    np.testing.assert_allclose(rev.support_function(n), h_rev, atol=1e-12)


def test_revolution_support_matches_generic_newton_and_keeps_u_on_the_axis():
    for surf in (SurfaceOfRevolution.egg(0.05, 0.3), samples_revolution()):
        n = np.concatenate([random_directions(60, 14), pole_directions()])
        uv = surf.support_parameters(n)
        np.testing.assert_allclose(surf.normal(uv[:60]), n[:60], atol=1e-11)
        uv_g = Surface.support_parameters(surf, n)
        np.testing.assert_allclose(surf.point(uv), surf.point(uv_g), atol=1e-12)
    surf = custom_revolution()
    uv = surf.support_parameters(np.array([[0, 0, 1.0], [0, 0, -1.0]]), uv0=np.array([0.7, 1.0]))
    np.testing.assert_allclose(uv, [[0.7, np.pi], [0.7, 0.0]], atol=1e-12)
    np.testing.assert_allclose(
        surf.initial_parameters(np.array([1.0, 0, 0]))[1], np.pi / 2, atol=1e-2
    )


def test_from_samples_approximates_the_sampled_spheroid():
    e = Ellipsoid((0.9, 0.9, 0.5), center=(0.0, 0.0, 0.1))
    n = np.concatenate([random_directions(300, 26), pole_directions()])
    # 41 samples pole to pole: cubic-spline error ~h⁴, measured 8e-7 in h(n).
    np.testing.assert_allclose(
        samples_revolution().support_function(n), e.support_function(n), atol=3e-6
    )
    # Top to bottom and without the poles (the mirror fills them in): measured 1.1e-5.
    t = np.linspace(-np.pi / 2, np.pi / 2, 41)[-2:0:-1]
    surf = SurfaceOfRevolution.from_samples(0.9 * np.cos(t), 0.5 * np.sin(t) + 0.1)
    assert surf.is_convex
    np.testing.assert_allclose(surf.support_function(n), e.support_function(n), atol=5e-5)


def test_star_support_at_and_near_the_poles():
    star = StarSurface.random(8, seed=3, radius=0.05)
    n = np.concatenate([random_directions(200, 15), pole_directions()])
    uv = star.support_parameters(n)
    u = n / np.linalg.norm(n, axis=-1, keepdims=True)
    normals = star.geometry(uv[:200]).normal  # geometry is regular off the poles
    np.testing.assert_allclose(normals, u[:200], atol=1e-11)
    # s(n) maximizes ⟨x, n⟩: no point of a dense grid lies further out.
    q = sphere_quadrature(120)
    grid = star.point(np.stack([q.u, q.v], axis=-1))
    h = np.sum(star.point(uv) * u, axis=-1)
    assert np.all(h >= (u @ grid.T).max(axis=1) - 1e-15)
    # Warm starts exactly at a pole (K is garbage there for a non-symmetric star: without the
    # offset off the pole some of these fail with a spurious NonConvexSurfaceError).
    rng = np.random.default_rng(25)
    uv0 = np.stack(
        [rng.uniform(-np.pi, np.pi, len(n)), np.pi / 2 * rng.choice([-1, 1], len(n))], -1
    )
    np.testing.assert_allclose(
        star.point(star.support_parameters(n, uv0)), star.point(uv), atol=1e-12
    )


def test_star_sphere_support_is_exact_at_the_poles():
    star = StarSurface.sphere(0.8, degree=2)
    n = pole_directions()
    u = n / np.linalg.norm(n, axis=-1, keepdims=True)
    np.testing.assert_allclose(star.support_point(n), 0.8 * u, atol=1e-13)


def test_warm_start_is_used():
    star = StarSurface.random(6, seed=4, radius=0.05)
    n = random_directions(20, 16)
    uv = star.support_parameters(n)
    np.testing.assert_array_equal(star.support_parameters(n, uv, max_iter=0), uv)
    with pytest.raises(ConvergenceError, match="did not converge for"):
        star.support_parameters(n, max_iter=0)


# -- star surfaces -------------------------------------------------------------------------------
def test_pure_y00_star_is_a_sphere():
    f00 = 2.0
    star = StarSurface(np.array([f00]))
    r = f00 * 0.5 / np.sqrt(np.pi)  # f_00 · Y_00
    sphere = Sphere(r)
    uv = chart_points(sphere, np.random.default_rng(17), 40)
    g1, g2 = star.geometry(uv), sphere.geometry(uv)
    for f in ("point", "frame", "metric", "curvature", "torsion"):
        np.testing.assert_allclose(getattr(g1, f), getattr(g2, f), atol=1e-14, err_msg=f)
    np.testing.assert_allclose(star.radius(uv[:, 0], uv[:, 1]), r, rtol=1e-15)
    report = star.convexity
    assert report.is_convex
    np.testing.assert_allclose([report.min_curvature, report.max_curvature], 1 / r, rtol=1e-12)


def test_from_function_recovers_band_limited_coefficients_exactly():
    star = StarSurface.random(5, seed=5, radius=0.05)
    fit = StarSurface.from_function(star.radius, 5)
    np.testing.assert_allclose(fit.coefficients, star.coefficients, atol=1e-15)
    fit7 = StarSurface.from_function(star.radius, 7, n_quad=8)
    np.testing.assert_allclose(
        fit7.coefficients[: star.coefficients.size], star.coefficients, atol=1e-15
    )
    np.testing.assert_allclose(fit7.coefficients[star.coefficients.size :], 0.0, atol=1e-15)


def test_from_function_reproduces_an_ellipsoid():
    axes = np.array([1.0, 0.85, 0.7])
    rho = ellipsoid_rho(axes)
    star = StarSurface.from_function(rho, 16)
    rng = np.random.default_rng(18)
    u, v = rng.uniform(-np.pi, np.pi, 500), rng.uniform(-np.pi / 2, np.pi / 2, 500)
    # Spectral convergence: max error 6e-8 at degree 16 (2e-6 at 12, 2e-9 at 20) for these axes.
    np.testing.assert_allclose(star.radius(u, v), rho(u, v), atol=2e-7)
    a, _, c = axes
    assert star.is_convex
    # Grid extremes sit next to the tips, where κ reaches c/a² and a/c².
    assert 0 <= star.convexity.min_curvature - c / a**2 < 1e-3
    assert 0 <= a / c**2 - star.convexity.max_curvature < 1e-3
    n = np.concatenate([random_directions(100, 19), pole_directions()])
    np.testing.assert_allclose(
        star.support_function(n), Ellipsoid(axes).support_function(n), atol=2e-7
    )


def test_too_few_harmonics_ring_and_are_flagged_non_convex():
    rho = ellipsoid_rho(AXES)  # axis ratio 2.5
    assert not StarSurface.from_function(rho, 12).is_convex  # Gibbs ringing dents the ends
    assert StarSurface.from_function(rho, 20).is_convex


def test_convexity_check_detects_a_dent():
    f = np.zeros(n_coefficients(4))
    f[0] = np.sqrt(4 * np.pi)
    f[20] = 0.5  # l = 4, m = 0: a strong waist
    star = StarSurface(f)
    assert not star.is_convex
    assert star.convexity.min_curvature < 0
    with pytest.raises(NonConvexSurfaceError, match="not convex"):
        star.support_point(np.array([0.0, 0.0, 1.0]))
    report = StarSurface.random(6, seed=0, radius=0.05).convexity_check(40)
    assert report.is_convex and report.n_points == 40 * 80


# -- spherical harmonics -------------------------------------------------------------------------
def test_harmonic_indices_and_counts():
    l, m = harmonic_indices(3)
    assert len(l) == n_coefficients(3) == 16
    np.testing.assert_array_equal(l * (l + 1) + m, np.arange(16))
    assert degree_from_count(441) == 20
    with pytest.raises(InvalidInputError, match="do not form a full set"):
        degree_from_count(10)


def test_harmonics_are_orthonormal_by_gauss_legendre_quadrature():
    N = 20
    x, w = roots_legendre(N + 1)  # exact in sin v up to degree 2N + 1
    n_u = 2 * N + 2
    V, U = np.meshgrid(np.arcsin(x), 2 * np.pi * np.arange(n_u) / n_u, indexing="ij")
    W = (w[:, None] * np.full(n_u, 2 * np.pi / n_u)).reshape(-1)
    Y = real_sph_harm(N, U.reshape(-1), V.reshape(-1)).value
    G = Y.T @ (W[:, None] * Y)
    np.testing.assert_allclose(G, np.eye(n_coefficients(N)), atol=1e-12)


def test_real_harmonics_match_scipy_complex_harmonics_with_derivatives():
    N = 20
    rng = np.random.default_rng(20)
    u = rng.uniform(-np.pi, np.pi, 40)
    v = np.concatenate(
        [rng.uniform(-np.pi / 2, np.pi / 2, 36), [np.pi / 2, -np.pi / 2, 1.5, -1.5707]]
    )
    l, m = harmonic_indices(N)
    am = np.abs(m)
    y, dy, d2y = sph_harm_y(l, am, (np.pi / 2 - v)[:, None], u[:, None], diff_n=2)

    def real(z):
        s = np.sqrt(2.0) * (-1.0) ** am
        return np.where(m > 0, s * z.real, np.where(m < 0, s * z.imag, z.real))

    J = real_sph_harm(N, u, v, derivatives=2)
    # scipy's derivatives are in (θ, φ) = (π/2 − v, u): ∂/∂v = −∂/∂θ.
    pairs = [
        (J.value, real(y)),
        (J.d_u, real(dy[..., 1])),
        (J.d_v, -real(dy[..., 0])),
        (J.d_uu, real(d2y[..., 1, 1])),
        (J.d_uv, -real(d2y[..., 0, 1])),
        (J.d_vv, real(d2y[..., 0, 0])),
    ]
    for ours, ref in pairs:
        scale = max(1.0, float(np.abs(ref).max()))
        np.testing.assert_allclose(ours, ref, atol=1e-12 * scale)


def test_harmonic_derivatives_match_finite_differences():
    N = 8
    rng = np.random.default_rng(21)
    u, v = rng.uniform(-np.pi, np.pi, 30), rng.uniform(-1.4, 1.4, 30)
    J = real_sph_harm(N, u, v, derivatives=2)
    h = 1e-5

    def Y(a, b):
        return real_sph_harm(N, a, b).value

    # |Y'''| ≲ N³·max|Y| ≈ 500·1: truncation h²/6·500 ≈ 1e-8, rounding ε/h ≈ 2e-11.
    np.testing.assert_allclose(J.d_u, (Y(u + h, v) - Y(u - h, v)) / (2 * h), atol=3e-8)
    np.testing.assert_allclose(J.d_v, (Y(u, v + h) - Y(u, v - h)) / (2 * h), atol=3e-8)

    def partial(field, du, dv):
        return getattr(real_sph_harm(N, u + du, v + dv, derivatives=1), field)

    np.testing.assert_allclose(
        J.d_uu, (partial("d_u", h, 0) - partial("d_u", -h, 0)) / (2 * h), atol=3e-7
    )
    np.testing.assert_allclose(
        J.d_uv, (partial("d_u", 0, h) - partial("d_u", 0, -h)) / (2 * h), atol=3e-7
    )
    np.testing.assert_allclose(
        J.d_vv, (partial("d_v", 0, h) - partial("d_v", 0, -h)) / (2 * h), atol=3e-7
    )


def test_harmonics_at_and_through_the_poles():
    N = 20
    u = np.linspace(-3, 3, 7)
    for pole in (np.pi / 2, -np.pi / 2):
        J = real_sph_harm(N, u, np.full_like(u, pole), derivatives=2)
        for a in (J.value, J.d_u, J.d_v, J.d_uu, J.d_uv, J.d_vv):
            assert np.all(np.isfinite(a))
        np.testing.assert_allclose(J.d_u, 0.0, atol=1e-13)
        np.testing.assert_allclose(J.d_uu, 0.0, atol=1e-12)
        # At the pole only m = 0 survives, and it does not depend on u.
        _, m = harmonic_indices(N)
        np.testing.assert_allclose(J.value[:, m != 0], 0.0, atol=1e-14)
        np.testing.assert_allclose(J.value, np.broadcast_to(J.value[0], J.value.shape), atol=1e-14)
    # Beyond a pole the chart point (u, v) is the direction (u + π, π − v).
    v = np.array([1.7, -1.9, 2.5])
    a = real_sph_harm(N, u[:3], v).value
    b = real_sph_harm(N, u[:3] + np.pi, np.sign(v) * np.pi - v).value
    np.testing.assert_allclose(a, b, atol=1e-12)


def test_degree_one_harmonics_are_the_direction_components():
    u, v = np.array([0.3, -2.0]), np.array([0.5, -1.1])
    Y = real_sph_harm(1, u, v).value
    d = np.stack([np.cos(v) * np.cos(u), np.cos(v) * np.sin(u), np.sin(v)], axis=-1)
    kappa = np.sqrt(3 / (4 * np.pi))
    np.testing.assert_allclose(Y[:, 1:], kappa * d[:, [1, 2, 0]], atol=1e-15)


def test_series_equals_design_matrix_times_coefficients():
    f = StarSurface.random(10, seed=6, radius=0.05).coefficients
    rng = np.random.default_rng(22)
    u, v = rng.uniform(-4, 4, (3, 17)), rng.uniform(-2, 2, (3, 17))
    J = real_sph_harm(10, u, v, derivatives=2)
    series = harmonic_series(f, u, v, derivatives=2)
    for a, b in zip(series, [J.value, J.d_u, J.d_v, J.d_uu, J.d_uv, J.d_vv], strict=True):
        assert a.shape == (3, 17)
        np.testing.assert_allclose(a, b @ f, atol=1e-14)


# -- bad input -----------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["ellipsoid", "egg", "star_random", "revolution_custom"])
def test_bad_chart_points_raise(name):
    surf = SURFACES[name]()
    with pytest.raises(InvalidInputError, match="non-finite"):
        surf.geometry(np.array([0.1, np.nan]))
    with pytest.raises(InvalidInputError, match=r"shape \(\.\.\., 2\)"):
        surf.point(np.zeros((4, 3)))
    with pytest.raises(InvalidInputError, match="non-finite"):
        surf.support_point(np.array([np.inf, 0.0, 1.0]))


def test_random_star_is_seeded_and_follows_its_documented_law():
    """f_00 = radius·√(4π); f_lm = amplitude·f_00/(l + 1)³ times the seed's standard normals."""
    star = StarSurface.random(6, seed=11, radius=0.04, amplitude=0.2)
    again = StarSurface.random(6, seed=11, radius=0.04, amplitude=0.2)
    np.testing.assert_array_equal(star.coefficients, again.coefficients)
    assert not np.array_equal(
        star.coefficients, StarSurface.random(6, seed=12, radius=0.04, amplitude=0.2).coefficients
    )
    f00 = 0.04 * np.sqrt(4 * np.pi)
    assert star.coefficients[0] == f00
    l, _ = harmonic_indices(6)
    z = star.coefficients[1:] * (l[1:] + 1.0) ** 3 / (0.2 * f00)
    np.testing.assert_allclose(z, np.random.default_rng(11).normal(size=z.size), rtol=1e-13)
    # A Generator is drawn from in place; amplitude 0 is the sphere of the mean radius.
    np.testing.assert_array_equal(
        StarSurface.random(6, seed=np.random.default_rng(11), radius=0.04, amplitude=0.2)
        .coefficients, star.coefficients,
    )  # fmt: skip
    sphere = StarSurface.random(3, seed=5, radius=0.025, amplitude=0.0)
    assert sphere.min_radius == pytest.approx(0.025, rel=1e-14)
    assert sphere.max_radius == pytest.approx(0.025, rel=1e-14)
    assert star.is_convex and "seed=11" in star.name
    for kwargs, match in [
        ({"degree": -1}, "degree must be an integer"),
        ({"degree": 2.5}, "degree must be an integer"),
        ({"radius": 0.0}, "radius must be a positive"),
        ({"amplitude": -0.1}, "amplitude must be a finite number ≥ 0, got -0.1"),
        ({"amplitude": "big"}, "amplitude must be a number"),
    ]:
        with pytest.raises(InvalidInputError, match=match):
            StarSurface.random(**kwargs)


def test_bad_star_input_raises():
    with pytest.raises(InvalidInputError, match=r"minimum .* is ρ = -"):
        StarSurface(np.array([-1.0, 0, 0, 0]))
    f = np.zeros(4)
    f[0], f[2] = 1.0, 2.0  # ρ = 0.28 + 0.98 sin v: negative near the south pole
    with pytest.raises(InvalidInputError, match="must be > 0 over the whole sphere"):
        StarSurface(f)
    with pytest.raises(InvalidInputError, match="do not form a full set"):
        StarSurface(np.ones(5))
    with pytest.raises(InvalidInputError, match="degree 2 needs 9 coefficients, got 4"):
        StarSurface(np.array([1.0, 0, 0, 0]), degree=2)
    with pytest.raises(InvalidInputError, match="1-D"):
        StarSurface(np.ones((2, 2)))
    with pytest.raises(InvalidInputError, match="positive"):
        StarSurface.sphere(-1.0)
    with pytest.raises(InvalidInputError, match="one radius per point"):
        StarSurface.from_function(lambda u, v: np.ones(3), 2)
    with pytest.raises(InvalidInputError, match="cannot resolve degree 6"):
        StarSurface.from_function(ellipsoid_rho(AXES), 6, n_quad=5)
    with pytest.raises(InvalidInputError, match="derivatives must be 0, 1 or 2"):
        real_sph_harm(3, 0.0, 0.0, derivatives=3)
    with pytest.raises(InvalidInputError, match="degree must be in"):
        real_sph_harm(-1, 0.0, 0.0)
    with pytest.raises(InvalidInputError, match="broadcast"):
        real_sph_harm(2, np.zeros(3), np.zeros(4))


def test_bad_revolution_input_raises():
    def open_profile(t):
        return ProfileJet(1 + 0 * t, t, 0 * t, 1 + 0 * t, 0 * t, 0 * t)

    with pytest.raises(InvalidInputError, match="not a closed body"):
        SurfaceOfRevolution(open_profile, (0.0, 1.0))

    def reversed_profile(t):  # top pole to bottom pole: inward normal
        ct, st = np.cos(t), np.sin(t)
        return ProfileJet(ct, -st, -st, -ct, -ct, st)

    with pytest.raises(InvalidInputError, match="reverse t"):
        SurfaceOfRevolution(reversed_profile, (-np.pi / 2, np.pi / 2))
    with pytest.raises(InvalidInputError, match="increasing"):
        SurfaceOfRevolution(reversed_profile, (1.0, 0.0))
    dented = SurfaceOfRevolution.egg(1.0, 0.6)
    assert not dented.is_convex and dented.convexity.min_curvature < 0
    with pytest.raises(NonConvexSurfaceError, match="not convex"):
        dented.support_point(np.array([1.0, 0.0, 0.0]))
    with pytest.raises(InvalidInputError, match="strictly monotone"):
        SurfaceOfRevolution.from_samples([0.0, 1.0, 0.5, 0.2, 0.0], [-1.0, 0.0, -0.2, 0.5, 1.0])
    with pytest.raises(InvalidInputError, match="r must be ≥ 0"):
        SurfaceOfRevolution.from_samples([0.0, -1.0, 1.0, 0.0], [-1.0, -0.3, 0.3, 1.0])


def test_non_convex_and_open_surfaces_refuse_the_support_map():
    with pytest.raises(NonConvexSurfaceError, match="not a closed strictly convex surface"):
        Plane().support_point(np.array([0.0, 0.0, 1.0]))


def test_angle_between_is_accurate_at_zero_and_pi_and_ignores_lengths():
    t = np.array([1e-12, 1e-6, 0.3, 2.0, np.pi - 1e-6, np.pi - 1e-12])
    a = np.array([2.0, 0.0, 0.0])
    b = 0.5 * np.column_stack([np.cos(t), np.sin(t), np.zeros_like(t)])
    # sin t and cos t carry relative rounding ε, so the angle comes back to a few ε of t
    # (of π − t near π, where t itself is only known to ε·π).
    np.testing.assert_allclose(angle_between(a, b), t, rtol=4e-16, atol=0)
    np.testing.assert_allclose(angle_between(b, a), t, rtol=4e-16, atol=0)
    e = np.eye(3)
    np.testing.assert_array_equal(angle_between(e, np.roll(e, 1, axis=0)), np.full(3, np.pi / 2))


def test_planar_rotations_and_the_angle_wrap():
    rng = np.random.default_rng(8)
    v = rng.normal(size=(5, 2))
    theta = rng.uniform(-10, 10, 5)
    np.testing.assert_array_equal(rot90(v), np.column_stack([-v[:, 1], v[:, 0]]))
    np.testing.assert_allclose(np.einsum("ij,nj->ni", rot(np.pi / 2), v), rot90(v), atol=1e-15)
    R = rot(theta)
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(2), R.shape),
                               atol=1e-15)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, rtol=1e-15)
    np.testing.assert_allclose(R[:, :, 0], np.column_stack([np.cos(theta), np.sin(theta)]))
    # (−π, π]: π stays π, −π becomes π; the wrapped angle differs from θ by whole turns.
    w = wrap_angle(theta)
    assert np.all((w > -np.pi) & (w <= np.pi))
    turns = (theta - w) / (2 * np.pi)
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-12)
    np.testing.assert_array_equal(wrap_angle([np.pi, -np.pi, 0.0]), [np.pi, np.pi, 0.0])
    np.testing.assert_allclose(wrap_angle(1.5 * np.pi), -0.5 * np.pi, rtol=1e-15)


def test_generic_support_solve_shrinks_its_batch_and_keeps_the_last_jets_point():
    # Directions whose warm start is already their solution leave the batch at once; the rest
    # iterate alone.  The result per direction is the one of solving it alone (rows are
    # independent), and support_point's c(α) (taken from the last jet) is point(α).
    star = StarSurface.random(6, seed=3)
    n = random_directions(40, 11)
    uv_exact = star.support_parameters(n)
    uv0 = star.initial_parameters(n)
    uv0[:30] = uv_exact[:30]
    rows = []
    jet = star.jet

    def counting_jet(uv):
        rows.append(uv.reshape(-1, 2).shape[0])
        return jet(uv)

    star.jet = counting_jet
    uv = star.support_parameters(n, uv0)
    assert rows[0] == 40 and max(rows[1:]) <= 10  # after the first jets only 10 iterate
    alone = np.stack([star.support_parameters(n[i], uv0[i]) for i in range(30, 40)])
    np.testing.assert_allclose(uv[30:], alone, rtol=0, atol=1e-14)
    np.testing.assert_array_equal(uv[:30], uv_exact[:30])
    del star.jet
    # The same c(α) up to the rounding of a 49-term sum evaluated in another batch (≈ 49 ε ρ).
    np.testing.assert_allclose(star.support_point(n, uv0), star.point(uv), rtol=0, atol=1e-15)


def test_radii_of_curvature_of_harmonic_support_functions():
    """R = ∇²h + h·g of a support function in harmonics, against closed forms.

    A sphere of radius r translated by t has h = r + ⟨t, n⟩: R = r·I everywhere (a translation
    adds a linear function, which ∇² + g annihilates).  An ellipsoid diag(a, b, c) has principal
    radii of curvature a²/c, b²/c at its pole n = e_z and b²/a, c²/a at n = e_x; its h =
    √(nᵀ diag(a², b², c²) n), projected at degree 18 on a Gauss grid, gives them to the
    projection's error (seen ≤ 2.5e-4 relative, asserted 1e-3; a wrong sign of a Christoffel
    term or a missing h·g term is off by 10 % or more).  A body with a dent (h = r − k d_z²,
    k > r/2: h + h_vv < 0 on the equator) is not convex; one with a small k is.
    """
    from rollrl.geometry.harmonics import sphere_quadrature
    from rollrl.geometry.support_harmonics import radii_of_curvature, support_is_convex
    from rollrl.reconstruction.harmonic_fit import design_matrix

    q = sphere_quadrature(40)
    d = np.stack([np.cos(q.v) * np.cos(q.u), np.cos(q.v) * np.sin(q.u), np.sin(q.v)], axis=-1)

    def project(h, degree):
        X = design_matrix(degree, d)
        return np.linalg.solve(X.T @ (q.weight[:, None] * X), X.T @ (q.weight * h))

    r, t = 0.03, np.array([0.004, -0.002, 0.006])
    g = project(r + d @ t, 1)
    R = radii_of_curvature(g, q.u, q.v)
    np.testing.assert_allclose(R, np.broadcast_to(r * np.eye(2), R.shape), atol=1e-12)
    a, b, c = 0.04, 0.03, 0.02
    g = project(np.sqrt((d * [a, b, c]) ** 2 @ np.ones(3)), 18)
    pole = np.linalg.eigvalsh(radii_of_curvature(g, 0.3, np.pi / 2 - 1e-6))
    np.testing.assert_allclose(np.sort(pole), sorted([a * a / c, b * b / c]), rtol=1e-3)
    equator = np.linalg.eigvalsh(radii_of_curvature(g, 0.0, 0.0))
    np.testing.assert_allclose(np.sort(equator), sorted([b * b / a, c * c / a]), rtol=1e-3)
    assert support_is_convex(g)
    assert not support_is_convex(project(r - 0.02 * d[:, 2] ** 2, 4))  # k = 0.02 > r/2
    assert support_is_convex(project(r - 0.005 * d[:, 2] ** 2, 4))
    with pytest.raises(InvalidInputError, match="poles"):
        radii_of_curvature(g, 0.0, np.pi / 2)
    with pytest.raises(InvalidInputError, match="full set"):
        radii_of_curvature(np.ones(5), 0.0, 0.0)
