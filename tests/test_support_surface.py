"""SupportHarmonicSurface: a convex body given by its support function h = Σ g_k Y_k.

The chart c(u, v) = h d + h_u sec² v d_u + h_v d_v (rollrl.geometry.support_harmonics) is the
inverse Gauss map, so its jet, its normal, its support map and its curvature all have closed
forms to check against: a translated sphere exactly, a random convex body by finite
differences and by the radii-of-curvature tensor, an ellipsoid by its analytic support point and
curvatures, and the plates model by the same rollout on rollrl's own Sphere and Ellipsoid.
"""

import numpy as np
import pytest

from rollrl.errors import InvalidInputError, NonConvexSurfaceError
from rollrl.geometry import Ellipsoid, Sphere, StarSurface, SupportHarmonicSurface, Surface
from rollrl.geometry.charts import direction_jet, direction_parameters
from rollrl.geometry.harmonics import (
    harmonic_indices,
    harmonic_series,
    n_coefficients,
    real_sph_harm,
    sphere_quadrature,
)
from rollrl.geometry.so3 import matrix_to_quat, random_rotations
from rollrl.geometry.support_harmonics import radii_of_curvature, support_is_convex
from rollrl.kinematics.plates import Plates

R = 0.03
T = np.array([0.004, -0.002, 0.006])
AXES = (0.04, 0.03, 0.02)
KAPPA = np.sqrt(3 / (4 * np.pi))  # Y_1,−1 = κ n_y, Y_1,0 = κ n_z, Y_1,1 = κ n_x


@pytest.fixture
def rng():
    return np.random.default_rng(7)


def random_uv(rng, k, v_max=1.2):
    """k chart points away from the poles, [k, 2]."""
    return np.stack([rng.uniform(-np.pi, np.pi, k), rng.uniform(-v_max, v_max, k)], axis=-1)


def translated_sphere_coefficients(r=R, t=T):
    """h = r + ⟨t, n⟩ by hand: g_00 Y_00 = r with Y_00 = 1/√(4π); columns k = l(l + 1) + m."""
    l, m = harmonic_indices(1)
    assert l.tolist() == [0, 1, 1, 1] and m.tolist() == [0, -1, 0, 1]
    return np.array([r * np.sqrt(4 * np.pi), t[1] / KAPPA, t[2] / KAPPA, t[0] / KAPPA])


def perturbed_sphere(seed=3, degree=4, amplitude=0.15):
    """A sphere plus a small random perturbation of degree ≤ 4, odd degrees and a translation
    included (so neither centrally symmetric nor centred); checked convex."""
    rng = np.random.default_rng(seed)
    l, _ = harmonic_indices(degree)
    g = np.zeros(n_coefficients(degree))
    g[0] = R * np.sqrt(4 * np.pi)
    g[1:] = rng.normal(size=g.size - 1) * amplitude * g[0] / (l[1:] + 1.0) ** 3
    assert support_is_convex(g)
    return SupportHarmonicSurface(g)


def rotated_ellipsoid(degree=10):
    rot = random_rotations(1, np.random.default_rng(5))[0]
    return SupportHarmonicSurface.ellipsoid(AXES, degree, rotation=rot, center=T)


BODIES = {"perturbed sphere": perturbed_sphere, "rotated ellipsoid": rotated_ellipsoid}


# -- harmonics to third order ----------------------------------------------------------------------
def test_third_derivatives_of_harmonic_series_against_finite_differences(rng):
    """h_uuu, h_uuv, h_uvv, h_vvv against central differences (step 1e-5) of the second ones.

    The difference quotient errs by e²/6·|∂⁵h| + ε|∂²h|/e ≈ 1e-10 + 1e-11 of the scale of the
    third derivatives at degree 6 (≤ 5e-10 seen); asserted 1e-7 of that scale, while a wrong
    sign or power of m is off by O(1).  Both mixed partials are checked from both sides (h_uuv
    from ∂_v h_uu and from ∂_u h_uv).  Orders 0–2 are bit for bit those of derivatives=2.
    """
    g = rng.normal(size=n_coefficients(6))
    u, v = random_uv(rng, 60).T
    full = harmonic_series(g, u, v, derivatives=3)
    assert len(full) == 10
    for a, b in zip(full[:6], harmonic_series(g, u, v, derivatives=2), strict=True):
        np.testing.assert_array_equal(a, b)  # orders 0–2 unchanged
    e = 1e-5
    up, um = harmonic_series(g, u + e, v, 2), harmonic_series(g, u - e, v, 2)
    vp, vm = harmonic_series(g, u, v + e, 2), harmonic_series(g, u, v - e, 2)

    def fd(i, p, m):
        return (p[i] - m[i]) / (2 * e)

    scale = max(np.abs(x).max() for x in full[6:])
    h_uuu, h_uuv, h_uvv, h_vvv = full[6:]
    for got, ref in [(h_uuu, fd(3, up, um)), (h_uuv, fd(3, vp, vm)), (h_uuv, fd(4, up, um)),
                     (h_uvv, fd(4, vp, vm)), (h_uvv, fd(5, up, um)), (h_vvv, fd(5, vp, vm))]:
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-7 * scale)
    with pytest.raises(InvalidInputError, match="derivatives must be 0, 1, 2 or 3, got 4"):
        harmonic_series(g, u, v, derivatives=4)
    # The design matrix stops at second order (tests/test_geometry.py holds it to that).
    with pytest.raises(InvalidInputError, match="derivatives must be 0, 1 or 2, got 3"):
        real_sph_harm(6, u, v, derivatives=3)


# -- a translated sphere: everything in closed form ------------------------------------------------
def test_translated_sphere_is_exact(rng):
    surf = SupportHarmonicSurface(translated_sphere_coefficients())
    np.testing.assert_allclose(surf.coefficients, SupportHarmonicSurface.sphere(R, T).coefficients,
                               rtol=1e-15)
    assert surf.degree == 1 and surf.centrally_symmetric and surf.is_convex
    uv = random_uv(rng, 50)
    jet, d = surf.jet(uv), direction_jet(uv)
    np.testing.assert_allclose(jet.c, R * d.c + T, rtol=0, atol=1e-12)
    for name in ("c_u", "c_v", "c_uu", "c_uv", "c_vv"):
        np.testing.assert_allclose(getattr(jet, name), R * getattr(d, name), rtol=0, atol=1e-12)
    geo, star = surf.geometry(uv), StarSurface.sphere(R).geometry(uv)
    np.testing.assert_allclose(geo.curvature, np.broadcast_to(np.eye(2) / R, (50, 2, 2)),
                               rtol=0, atol=1e-12 / R)
    np.testing.assert_allclose(geo.metric, star.metric, rtol=0, atol=1e-12)
    np.testing.assert_allclose(geo.torsion, star.torsion, rtol=0, atol=1e-12)
    np.testing.assert_allclose(geo.normal, d.c, rtol=0, atol=1e-13)
    # The support map in closed form, poles included (h_u / cos² v keeps its digits there).
    n = np.concatenate([rng.normal(size=(40, 3)), np.eye(3), -np.eye(3)])
    unit = n / np.linalg.norm(n, axis=-1, keepdims=True)
    np.testing.assert_allclose(surf.support_point(n), R * unit + T, rtol=0, atol=1e-15)
    np.testing.assert_allclose(surf.support_function(n), R + unit @ T, rtol=0, atol=1e-15)
    np.testing.assert_allclose(surf.width(n), 2 * R, rtol=1e-14)
    np.testing.assert_array_equal(surf.support_parameters(n), direction_parameters(n))


# -- a general convex body -------------------------------------------------------------------------
@pytest.mark.parametrize("make", BODIES.values(), ids=BODIES.keys())
def test_jet_against_finite_differences(make, rng):
    """c_u, c_v from central differences of c; c_uu, c_uv, c_vv from those of c_u, c_v.

    Step 1e-6: the quotients err by e²/6·|∂³c| + ε|c|/e ≈ 1e-10 of |c| (the rounding term
    dominates); asserted 1e-7·max|c|, while a wrong sign or a missing sec² v in a is off by
    far more (the perturbation and the translation make h_u a few % of h).
    """
    surf = make()
    uv = random_uv(rng, 40)
    jet = surf.jet(uv)
    e = 1e-6
    du, dv = np.array([e, 0.0]), np.array([0.0, e])
    jp_u, jm_u, jp_v, jm_v = (surf.jet(uv + s) for s in (du, -du, dv, -dv))
    atol = 1e-7 * np.abs(jet.c).max()
    for got, p, m in [(jet.c_u, jp_u.c, jm_u.c), (jet.c_v, jp_v.c, jm_v.c),
                      (jet.c_uu, jp_u.c_u, jm_u.c_u), (jet.c_uv, jp_v.c_u, jm_v.c_u),
                      (jet.c_uv, jp_u.c_v, jm_u.c_v), (jet.c_vv, jp_v.c_v, jm_v.c_v)]:
        np.testing.assert_allclose(got, (p - m) / (2 * e), rtol=0, atol=atol)


@pytest.mark.parametrize("make", BODIES.values(), ids=BODIES.keys())
def test_chart_is_the_inverse_gauss_map(make, rng):
    """Normal = d(α); ⟨c, d⟩ = h(d); c(α) maximizes ⟨x, d(α)⟩ over the surface; K = R⁻¹."""
    surf = make()
    uv = random_uv(rng, 50)
    d = direction_jet(uv).c
    geo = surf.geometry(uv)
    np.testing.assert_allclose(geo.normal, d, rtol=0, atol=1e-10)
    h = harmonic_series(surf.coefficients, uv[:, 0], uv[:, 1])[0]
    np.testing.assert_allclose(np.einsum("ki,ki->k", geo.point, d), h, rtol=1e-14)
    # Support property over a dense sample (a 160 × 320 grid of the surface itself).
    q = sphere_quadrature(160)
    cloud = surf.point(np.stack([q.u, q.v], axis=-1))
    best = (cloud @ d.T).max(axis=0)
    assert np.all(best <= h * (1 + 1e-12))
    assert np.all(best >= h * (1 - 1e-3))  # the sample is dense: it comes close
    # Principal curvatures are the reciprocal principal radii of R = ∇²h + h·g.
    kappa = np.linalg.eigvalsh(geo.curvature)
    radii = np.linalg.eigvalsh(radii_of_curvature(surf.coefficients, uv[:, 0], uv[:, 1]))
    np.testing.assert_allclose(kappa, 1.0 / radii[:, ::-1], rtol=1e-9)
    # The support map agrees with the point of the chart, and with the base class's generic
    # Newton solve on this jet (cold-started from direction_parameters: converged at once).
    n = rng.normal(size=(30, 3))
    s = surf.support_point(n)
    np.testing.assert_array_equal(s, surf.point(surf.support_parameters(n)))
    _, s_generic = Surface._support_solve(surf, n, None, 1e-12, 50)
    np.testing.assert_allclose(s_generic, s, rtol=0, atol=1e-15)
    unit = n / np.linalg.norm(n, axis=-1, keepdims=True)
    np.testing.assert_allclose(surf.support_function(n), np.einsum("ki,ki->k", s, unit),
                               rtol=0, atol=1e-15)
    np.testing.assert_array_equal(surf.width(n), surf.support_function(n)
                                  + surf.support_function(-n))


def test_centrally_symmetric_reads_odd_degrees_from_three():
    g = translated_sphere_coefficients()
    assert SupportHarmonicSurface(g).centrally_symmetric  # degree 1: a translation
    g4 = np.zeros(n_coefficients(4))
    g4[:4] = g
    g4[5] = 1e-4  # degree 2
    g4[16 + 3] = 1e-4  # degree 4
    assert SupportHarmonicSurface(g4).centrally_symmetric
    g4[9 + 2] = 1e-4  # degree 3
    assert not SupportHarmonicSurface(g4).centrally_symmetric
    assert not perturbed_sphere().centrally_symmetric


# -- an ellipsoid ----------------------------------------------------------------------------------
def test_ellipsoid_support_and_curvature_converge(rng):
    """The projection at degree 16 against the analytic ellipsoid.

    Seen on 200 random directions (axes 0.04, 0.03, 0.02): the support point errs by 2.3e-3,
    2.2e-4, 1.9e-5, 1.8e-6 of a at degrees 8, 12, 16, 20 (≈10× per 4 degrees) and the
    principal curvatures by 4.2e-2, 5.1e-3, 5.8e-4, 7.5e-5 relative.  Asserted at degree 16:
    1e-4·a and 3e-3 relative (5× margin; degree 12 would fail the curvature bound).  The
    rotated and translated one is checked against R A² Rᵀ n / √(nᵀ R A² Rᵀ n) + m.
    """
    a = max(AXES)
    n = rng.normal(size=(200, 3))
    unit = n / np.linalg.norm(n, axis=-1, keepdims=True)
    surf = SupportHarmonicSurface.ellipsoid(AXES, 16)
    ell = Ellipsoid(AXES)
    A2n = np.asarray(AXES) ** 2 * unit
    exact = A2n / np.sqrt(np.sum(unit * A2n, axis=-1, keepdims=True))
    np.testing.assert_allclose(ell.support_point(n), exact, rtol=0, atol=1e-15)
    np.testing.assert_allclose(surf.support_point(n), exact, rtol=0, atol=1e-4 * a)
    kappa = np.linalg.eigvalsh(surf.geometry(surf.support_parameters(n)).curvature)
    kappa_ell = np.linalg.eigvalsh(ell.geometry(ell.support_parameters(n)).curvature)
    np.testing.assert_allclose(kappa, kappa_ell, rtol=3e-3)

    rot = random_rotations(1, rng)[0]
    placed = SupportHarmonicSurface.ellipsoid(AXES, 16, rotation=rot, center=T)
    Q = rot @ np.diag(np.asarray(AXES) ** 2) @ rot.T
    Qn = unit @ Q
    exact = Qn / np.sqrt(np.sum(unit * Qn, axis=-1, keepdims=True)) + T
    np.testing.assert_allclose(placed.support_point(n), exact, rtol=0, atol=1e-4 * a)
    assert placed.centrally_symmetric  # odd degrees ≥ 3 exactly zero, the centre exact
    np.testing.assert_allclose(placed.coefficients[1:4], [T[1] / KAPPA, T[2] / KAPPA,
                                                          T[0] / KAPPA], rtol=1e-15)


def test_from_function_recovers_band_limited_support_functions():
    surf = perturbed_sphere()
    g = surf.coefficients

    def h_fn(n):
        uv = direction_parameters(n)
        return harmonic_series(g, uv[..., 0], uv[..., 1])[0]

    back = SupportHarmonicSurface.from_function(h_fn, 4)
    np.testing.assert_allclose(back.coefficients, g, rtol=0, atol=1e-14)
    # Padded to a higher degree, the extra coefficients vanish.
    np.testing.assert_allclose(SupportHarmonicSurface.from_function(h_fn, 6).coefficients[25:],
                               0.0, atol=1e-14)
    with pytest.raises(InvalidInputError, match="n_v"):
        SupportHarmonicSurface.from_function(h_fn, 4, n_v=3)
    with pytest.raises(InvalidInputError, match="one value per direction"):
        SupportHarmonicSurface.from_function(lambda n: n, 4)


# -- the plates model ------------------------------------------------------------------------------
def test_plates_rollout_matches_sphere_and_ellipsoid(rng):
    """The same rollout on the support-function body and on rollrl's Sphere / Ellipsoid.

    The sphere's h = r is exact (g_00 and three zero degree-1 coefficients), its support point
    exact to rounding: 20 steps of 0.05 s (the ball turns by ~0.7 rad) agree to ~1e-15
    (asserted 1e-12; rollrl's Sphere runs on the compiled kernel, this body on the numpy
    path).  The ellipsoid
    projected at degree 32 has its support point right to ~2e-9 of a (see the convergence
    test); seen 2e-10 in the state difference, asserted 1e-8.
    """
    q = matrix_to_quat(random_rotations(4, rng))
    steps = rng.standard_normal((20, 4, 2)) * 0.015
    us = np.clip(np.cumsum(steps, axis=0), -0.05, 0.05)

    for mine, ref, tol in [(SupportHarmonicSurface.sphere(R), Sphere(R), 1e-12),
                           (SupportHarmonicSurface.ellipsoid(AXES, 32), Ellipsoid(AXES), 1e-8)]:
        assert mine.centrally_symmetric
        a, b = Plates(mine), Plates(ref)
        assert a.config_dim == b.config_dim
        xa, xb = a.initial_state(q), b.initial_state(q)
        np.testing.assert_allclose(xa, xb, rtol=0, atol=tol)
        np.testing.assert_allclose(a.width(a.rotation(xa)), b.width(b.rotation(xb)), atol=tol)
        for u in us:
            xa = a.step(xa, u, 0.05, substeps=2)
            xb = b.step(xb, u, 0.05, substeps=2)
        assert np.abs(a.difference(xa, xb)).max() < tol


# -- bad input -------------------------------------------------------------------------------------
def test_bad_coefficients_are_refused():
    g = translated_sphere_coefficients()
    with pytest.raises(InvalidInputError, match=r"coefficients.*full set"):
        SupportHarmonicSurface(np.ones(5))
    with pytest.raises(InvalidInputError, match=r"coefficients.*1-D"):
        SupportHarmonicSurface(g[None])
    bad = g.copy()
    bad[2] = np.nan
    with pytest.raises(InvalidInputError, match="coefficients contains a non-finite"):
        SupportHarmonicSurface(bad)
    with pytest.raises(InvalidInputError, match=r"coefficients.*width"):
        SupportHarmonicSurface(np.zeros(4))
    with pytest.raises(InvalidInputError, match=r"coefficients.*width"):
        SupportHarmonicSurface(-g)
    # A sphere with a large degree-3 term: R loses definiteness (h + h_vv < 0 somewhere).
    dented = np.zeros(n_coefficients(3))
    dented[0] = g[0]
    dented[9 + 3] = 0.5 * g[0]
    with pytest.raises(NonConvexSurfaceError, match=r"coefficients.*not the support function of a "
                                                    r"strictly convex body.*smallest eigenvalue"):
        SupportHarmonicSurface(dented)
    assert SupportHarmonicSurface(dented, check_convex=False).degree == 3
    with pytest.raises(InvalidInputError, match="n must be a non-zero direction"):
        SupportHarmonicSurface(g).support_point(np.zeros(3))
    with pytest.raises(InvalidInputError, match="semi_axes"):
        SupportHarmonicSurface.ellipsoid((0.04, -0.03, 0.02), 8)
    with pytest.raises(InvalidInputError, match="rotation"):
        SupportHarmonicSurface.ellipsoid(AXES, 8, rotation=2 * np.eye(3))
    with pytest.raises(NonConvexSurfaceError):
        SupportHarmonicSurface.ellipsoid((0.1, 0.01, 0.01), 4)  # too long for degree 4
