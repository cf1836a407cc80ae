"""Reconstruction: spherical-harmonic fit (GCV), streaming statistics, quadric RLS, metrics.

Known answers: band-limited radii recovered to rounding, GCV against a λ sweep, the spectral
formulas against the explicit influence matrix, streaming against batch, degree 20 against an
extended-precision reference, a rotated shifted ellipsoid recovered by RLS, closed-form
metrics of concentric spheres; plus the plates kinematics on a reconstruction and every
bad-input path.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from rollrl.errors import InvalidInputError, NonConvexSurfaceError
from rollrl.geometry import Ellipsoid, Sphere, StarSurface, ellipsoid_radius
from rollrl.geometry.harmonics import (
    harmonic_indices,
    n_coefficients,
    real_sph_harm,
    sphere_quadrature,
)
from rollrl.geometry.so3 import random_rotations
from rollrl.kinematics.plates import Plates
from rollrl.reconstruction import (
    FittedEllipsoid,
    ReconstructedSurface,
    ReconstructionWarning,
    RecursiveQuadricFit,
    SHStatistics,
    check_convexity,
    design_matrix,
    export_mesh,
    fit_harmonics,
    fit_quadric,
    fit_star_surface,
    penalty_weights,
    shape_errors,
    write_stl,
)
from rollrl.reconstruction.harmonic_fit import spectrum_from_design, spectrum_from_statistics
from rollrl.reconstruction.samples import check_star_shaped, to_spherical

AXES = np.array([0.05, 0.04, 0.03])


# -- helpers --------------------------------------------------------------------------------------
def unit(rng, n, squash=1.0):
    d = rng.normal(size=(n, 3))
    d[:, 2] *= squash
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def angles(d):
    return np.arctan2(d[:, 1], d[:, 0]), np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1]))


def ellipsoid_rho(d, axes=AXES):
    return ellipsoid_radius(axes, d)


def radial_rms(fit_radius, truth_rho, n_grid=48):
    """RMS over the sphere of directions of ρ̂ − ρ (Gauss quadrature), relative to mean ρ."""
    q = sphere_quadrature(n_grid)
    cv = np.cos(q.v)
    d = np.stack([cv * np.cos(q.u), cv * np.sin(q.u), np.sin(q.v)], axis=1)
    rho = truth_rho(d)
    err = fit_radius(q.u, q.v) - rho
    return np.sqrt(np.sum(q.weight * err**2) / (4 * np.pi)) / (np.sum(q.weight * rho) / (4 * np.pi))


# -- harmonics and the exact fit ------------------------------------------------------------------
@pytest.mark.parametrize("degree", [0, 1, 7, 16])
def test_design_matrix_matches_the_chart_harmonics(degree):
    rng = np.random.default_rng(degree)
    d = np.concatenate([unit(rng, 200), [[0, 0, 1.0], [0, 0, -1.0], [1.0, 0, 0]]])
    u, v = angles(d)
    np.testing.assert_allclose(
        design_matrix(degree, d), real_sph_harm(degree, u, v).value, rtol=0, atol=1e-13
    )


def test_penalty_weights_leave_the_mean_radius_free():
    l, _ = harmonic_indices(4)
    np.testing.assert_array_equal(penalty_weights(4, m=2), (l * (l + 1.0)) ** 2)
    assert penalty_weights(4, m=1.5)[0] == 0.0 and penalty_weights(4, m=1.5)[1] == 2**1.5


def test_band_limited_radius_is_recovered_to_rounding_with_lambda_zero():
    star = StarSurface.random(6, seed=1, radius=0.05)
    d = unit(np.random.default_rng(2), 300)
    u, v = angles(d)
    rho = star.radius(u, v)
    fit = fit_harmonics(rho, u, v, 6, lam=0.0)
    # f ~ 0.18 m; rounding of a 300 × 49 least-squares solve with cond(X) ≈ 3.
    np.testing.assert_allclose(fit.coefficients, star.coefficients, rtol=0, atol=1e-15)
    assert fit.residual_rms < 1e-16 and fit.lam_method == "given" and fit.dof == pytest.approx(49)
    # A higher degree than the data: the extra coefficients come out zero.
    surf = fit_star_surface(rho[:, None] * d, 8, lam=0.0)
    np.testing.assert_allclose(surf.coefficients[:49], star.coefficients, rtol=0, atol=1e-14)
    np.testing.assert_allclose(surf.coefficients[49:], 0.0, atol=1e-14)
    assert isinstance(surf, StarSurface) and surf.is_convex


def test_gcv_picks_a_lambda_near_the_oracle_best():
    rng = np.random.default_rng(3)
    d = np.concatenate(
        [unit(rng, 900), unit(rng, 600, squash=0.25)]
    )  # uniform + an equatorial band
    u, v = angles(d)
    rho = ellipsoid_rho(d) * (1 + 0.01 * rng.normal(size=d.shape[0]))
    lams = np.logspace(-9, -2, 22)
    sweep = [
        radial_rms(fit_harmonics(rho, u, v, 10, lam=lam).radius, ellipsoid_rho) for lam in lams
    ]
    best = int(np.argmin(sweep))
    gcv = fit_harmonics(rho, u, v, 10)
    err = radial_rms(gcv.radius, ellipsoid_rho)
    # The sweep is U-shaped: too little smoothing keeps noise, too much rounds the ellipsoid.
    assert sweep[0] > 1.15 * sweep[best] and sweep[-1] > 10 * sweep[best]
    assert err <= 1.1 * sweep[best]  # GCV within 10 % of the oracle error ...
    assert abs(np.log10(gcv.lam / lams[best])) < 1.0  # ... and within a decade of its λ
    assert gcv.lam_method == "gcv" and err < 0.004  # 1 % noise, 1500 samples: 0.3 % RMS
    # The reported noise estimate is the 1 % radial noise (≈ 0.38 mm at ρ̄ ≈ 38 mm).
    assert gcv.noise_estimate == pytest.approx(0.01 * gcv.mean_radius, rel=0.1)
    assert gcv.curve is not None and np.argmin(gcv.curve.score) not in (0, len(gcv.curve.lam) - 1)


def test_spectral_gcv_equals_the_explicit_influence_matrix():
    rng = np.random.default_rng(4)
    d = unit(rng, 120)
    rho = ellipsoid_rho(d) * (1 + 0.02 * rng.normal(size=120))
    X = design_matrix(4, d)
    delta = penalty_weights(4)
    n = rho.size
    spec_svd = spectrum_from_design(X, rho, delta)
    spec_eig = spectrum_from_statistics(
        (X.T @ X)[None], (X.T @ rho)[None], np.array([rho @ rho]), np.array([n]), delta
    )
    u, v = angles(d)
    for lam in (1e-6, 1e-3, 1e-1):
        A = X @ np.linalg.solve(X.T @ X + n * lam * np.diag(delta), X.T)
        r = rho - A @ rho
        trace, rss = np.trace(A), r @ r
        V = n * rss / (n - trace) ** 2
        t = np.array([[n * lam]])
        for spec in (spec_svd, spec_eig):
            assert spec.dof(t)[0, 0] == pytest.approx(trace, rel=1e-12)
            assert spec.rss(t)[0, 0] == pytest.approx(rss, rel=1e-10)
            assert spec.gcv(t)[0, 0] == pytest.approx(V, rel=1e-10)
        fit = fit_harmonics(rho, u, v, 4, lam=lam)  # the Cholesky path
        assert (fit.dof, fit.rss, fit.gcv) == pytest.approx((trace, rss, V), rel=1e-10)


def test_degree_20_solve_is_accurate_against_an_extended_precision_reference():
    rng = np.random.default_rng(7)
    n, N = 2500, 20
    d = unit(rng, n, squash=0.35)  # clustered towards the equator: cond(X) ≈ 190
    u, v = angles(d)
    rho = ellipsoid_rho(d) * (1 + 0.01 * rng.normal(size=n))
    X = design_matrix(N, d)
    delta = penalty_weights(N)

    def reference(t):
        # Normal equations refined with residuals in extended precision (80-bit long double).
        cho = scipy.linalg.cho_factor(X.T @ X + t * np.diag(delta))
        Xl, yl, dl = (a.astype(np.longdouble) for a in (X, rho, delta))
        f = scipy.linalg.cho_solve(cho, X.T @ rho).astype(np.longdouble)
        for _ in range(5):
            r = Xl.T @ (yl - Xl @ f) - np.longdouble(t) * dl * f
            f = f + scipy.linalg.cho_solve(cho, r.astype(np.float64)).astype(np.longdouble)
        return f.astype(np.float64)

    def rel(f, ref):
        return np.linalg.norm(f - ref) / np.linalg.norm(ref)

    ref0 = reference(0.0)
    naive = np.linalg.solve(X.T @ X, X.T @ rho)  # squares cond(X): 9e-12 here
    assert rel(naive, ref0) > 1e-12
    assert rel(fit_harmonics(rho, u, v, N, lam=0.0).coefficients, ref0) < 5e-14  # 3e-15 seen
    gcv = fit_harmonics(rho, u, v, N)  # the SVD path
    assert rel(gcv.coefficients, reference(n * gcv.lam)) < 5e-15  # 4e-16 seen
    lam = 1e-8
    assert rel(fit_harmonics(rho, u, v, N, lam=lam).coefficients, reference(n * lam)) < 5e-15


# -- streaming ------------------------------------------------------------------------------------
def test_streaming_statistics_equal_the_batch_fit_in_any_order():
    rng = np.random.default_rng(5)
    B, N = 3, 6
    data = []
    for b in range(B):
        d = unit(rng, 150 + 40 * b)
        noise = 1 + 0.01 * rng.normal(size=(d.shape[0], 1))
        data.append(ellipsoid_rho(d, AXES * (1 + 0.1 * b))[:, None] * d * noise)
    stats = SHStatistics(B, N)
    # Feed in random slot batches (k = 4) with masks; masked slots hold NaN.
    order = [rng.permutation(p.shape[0]) for p in data]
    pos = [0] * B
    while any(pos[b] < data[b].shape[0] for b in range(B)):
        pts = np.full((B, 4, 3), np.nan)
        mask = np.zeros((B, 4), dtype=bool)
        for b in range(B):
            take = order[b][pos[b] : pos[b] + int(rng.integers(0, 5))]
            pos[b] += take.size
            slots = rng.choice(4, size=take.size, replace=False)
            pts[b, slots], mask[b, slots] = data[b][take], True
        stats.add(pts, mask)
    np.testing.assert_array_equal(stats.counts, [p.shape[0] for p in data])
    for lam in (0.0, 1e-5):
        sol = stats.solve(lam)
        for b in range(B):
            s = to_spherical(data[b])
            ref = fit_harmonics(s.rho, s.u, s.v, N, lam=lam)
            np.testing.assert_allclose(sol.coefficients[b], ref.coefficients, rtol=0, atol=1e-14)
            assert (sol.dof[b], sol.rss[b], sol.gcv[b]) == pytest.approx(
                (ref.dof, ref.rss, ref.gcv), rel=1e-8
            )
    np.testing.assert_allclose(stats.coefficients(1e-5), stats.solve(1e-5).coefficients, atol=1e-14)
    sol = stats.solve("gcv")
    for b in range(B):
        s = to_spherical(data[b])
        ref = fit_harmonics(s.rho, s.u, s.v, N)
        X = design_matrix(N, s.directions)
        np.testing.assert_allclose(stats.gram([b])[0], X.T @ X, rtol=0, atol=1e-12 * len(s.rho))
        assert sol.lam[b] == pytest.approx(ref.lam, rel=1e-4)  # same GCV minimum
        assert sol.gcv[b] == pytest.approx(ref.gcv, rel=1e-9)
        np.testing.assert_allclose(sol.coefficients[b], ref.coefficients, rtol=0, atol=1e-9)
    # Reset one env and refill it; save/restore; merge doubles the statistics.
    saved = stats.state_dict()
    stats.reset([True, False, False])
    assert stats.counts[0] == 0 and not stats.solve(1e-5).valid[0]
    refill = np.repeat(data[0][None, :100], B, axis=0)
    stats.add(refill, np.repeat([[True], [False], [False]], 100, axis=1))
    assert stats.counts.tolist() == [100, data[1].shape[0], data[2].shape[0]]
    stats.load_state_dict(saved)
    twice = SHStatistics(B, N)
    twice.load_state_dict(saved)
    twice.merge(stats)
    np.testing.assert_allclose(
        twice.solve(1e-5).coefficients, stats.solve(1e-5).coefficients, rtol=0, atol=1e-14
    )
    assert twice.counts.tolist() == [2 * c for c in stats.counts]


def test_streaming_surface_and_bad_samples():
    rng = np.random.default_rng(6)
    stats = SHStatistics(2, 4)
    d = unit(rng, 60)
    pts = (ellipsoid_rho(d)[:, None] * d).reshape(2, 30, 3)
    stats.add(pts)
    with pytest.raises(InvalidInputError, match=r"env 0: a degree-5 fit .* at least 36"):
        SHStatistics(1, 5).fit(0)
    surf = stats.to_surface(1, lam=1e-4)
    assert isinstance(surf, ReconstructedSurface) and surf.fit.n_samples == 30
    rho1 = ellipsoid_rho(d[30:])
    assert surf.fit.radius_range == pytest.approx((rho1.min(), rho1.max()), rel=1e-12)
    bad = pts[:, :2].copy()
    bad[1, 1] = np.nan
    with pytest.raises(InvalidInputError, match=r"points\[1, 1\].*not finite"):
        stats.add(bad)
    stats.add(bad, np.array([[True, True], [True, False]]))  # NaN under a false mask: ignored
    assert stats.counts.tolist() == [32, 31]
    bad[0, 0] = 0.0
    with pytest.raises(InvalidInputError, match=r"points\[0, 0\].*body origin"):
        stats.add(bad, np.array([[True, True], [True, False]]))
    with pytest.raises(InvalidInputError, match=r"\[B = 2, k, 3\]"):
        stats.add(np.zeros((3, 1, 3)))
    few = SHStatistics(1, 4)
    few.add(pts[:1, :10])
    with pytest.raises(InvalidInputError, match="needs at least 25 samples, got 10"):
        few.to_surface(0)
    assert np.isnan(few.coefficients(1e-3)).all()


# -- the quadric ----------------------------------------------------------------------------------
def test_quadric_rls_recovers_a_rotated_shifted_ellipsoid():
    rng = np.random.default_rng(8)
    R = random_rotations(1, rng)[0]
    c = np.array([0.004, -0.003, 0.002])
    a = np.array([0.05, 0.035, 0.025])
    pts = (unit(rng, 300) * a) @ R.T + c
    batch = fit_quadric(pts)
    assert batch.is_ellipsoid
    np.testing.assert_allclose(batch.semi_axes, a, rtol=1e-12)
    np.testing.assert_allclose(batch.center, c, atol=1e-15)
    np.testing.assert_allclose(np.abs(np.sum(batch.axes * R, axis=0)), 1.0, atol=1e-12)
    rls = RecursiveQuadricFit()
    for chunk in np.array_split(pts, 37):  # the first chunks alone do not determine β
        rls.add(chunk)
    np.testing.assert_allclose(rls.estimate().beta, batch.beta, rtol=1e-11)
    # The exact surface: zero error against the truth placed by the same pose.
    surf = rls.surface()
    assert isinstance(surf, FittedEllipsoid)
    err = shape_errors(surf, Ellipsoid(a), truth_pose=(R, c), subdivisions=3)
    assert err.rms_radial < 1e-15 and err.chamfer < 1e-15 and err.rms_curvature_rel < 1e-11
    star = batch.to_star_surface(16)
    assert radial_rms(star.radius, batch.radius_along) < 2e-5
    # Noisy contacts (0.5 % of the radius): semi-axes within 1 %.
    noisy = pts * (1 + 0.005 * rng.normal(size=(300, 1)))
    np.testing.assert_allclose(fit_quadric(noisy).semi_axes, a, rtol=0.01)
    # The kinematics roll the fitted ellipsoid: bottom contact on the plane, gap = width.
    plates = Plates(surf)
    x = plates.initial_state(batch=1)
    for _ in range(5):
        x = plates.step(x, [0.01, 0.004], 0.05)
    c_top, c_bot = plates.contacts(x)
    assert abs(c_bot[0, 2]) < 1e-12 and abs(x[0, 14] - c_top[0, 2]) < 1e-12


def test_quadric_bad_inputs():
    rng = np.random.default_rng(9)
    hyp = rng.normal(size=(200, 3))
    hyp[:, 2] = np.sqrt(hyp[:, 0] ** 2 + hyp[:, 1] ** 2 + 0.5) * np.sign(rng.normal(size=200))
    with pytest.raises(NonConvexSurfaceError, match=r"not an ellipsoid.*hyperboloid"):
        fit_quadric(0.01 * hyp).surface()
    flat = unit(rng, 50)
    flat[:, 2] = 0.0
    flat /= np.linalg.norm(flat, axis=1, keepdims=True)
    with pytest.raises(InvalidInputError, match="do not determine a quadric"):
        fit_quadric(0.03 * flat)
    with pytest.raises(InvalidInputError, match="at least 9 points, got 5"):
        fit_quadric(0.03 * unit(rng, 5))
    rls = RecursiveQuadricFit()
    rls.add(0.03 * unit(rng, 4))
    with pytest.raises(InvalidInputError, match="at least 9 points, got 4"):
        rls.estimate()


# -- metrics --------------------------------------------------------------------------------------
def test_metrics_of_concentric_spheres_are_the_closed_forms():
    r, eps = 0.03, 0.02
    e = shape_errors(StarSurface.sphere(r * (1 + eps)), Sphere(r), subdivisions=3)
    assert e.mean_radius == pytest.approx(r, rel=1e-12)
    for val in (e.rms_radial, e.max_radial, e.chamfer, e.hausdorff, e.rms_support):
        assert val == pytest.approx(r * eps, rel=1e-9)
    assert e.rms_radial_rel == pytest.approx(eps, rel=1e-9)
    assert e.rms_curvature_rel == pytest.approx(eps / (1 + eps), rel=1e-9)  # κ̂ = 1/(r(1 + ε))
    assert e.max_curvature_rel == pytest.approx(eps / (1 + eps), rel=1e-9)
    assert e.rms_contact_curvature_rel == pytest.approx(eps / (1 + eps), rel=1e-9)
    assert e.rms_shape_operator_rel == pytest.approx(eps / (1 + eps), rel=1e-9)
    assert e.volume_rel == pytest.approx((1 + eps) ** 3 - 1, rel=1e-9)
    assert e.max_normal_angle < 1e-7


def test_metrics_follow_the_truth_pose():
    # A sphere of radius r centred at c (inside): ρ(d) = d·c + √((d·c)² + r² − |c|²).
    r, c = 0.03, np.array([0.006, -0.004, 0.003])
    est = StarSurface.sphere(r, degree=2)
    e = shape_errors(
        est, Sphere(r), truth_pose=(random_rotations(1, np.random.default_rng(1))[0], c)
    )
    q = sphere_quadrature(64)
    cv = np.cos(q.v)
    d = np.stack([cv * np.cos(q.u), cv * np.sin(q.u), np.sin(q.v)], axis=1)
    dc = d @ c
    rho = dc + np.sqrt(dc**2 + r**2 - c @ c)
    rms = np.sqrt(np.sum(q.weight * (r - rho) ** 2) / (4 * np.pi))
    assert e.rms_radial == pytest.approx(rms, rel=2e-3)  # mesh quadrature (10,242 vertices)
    assert e.max_radial == pytest.approx(np.abs(r - rho).max(), rel=1e-3)
    # Distance between the shifted spheres along d: |√(r² − 2r d·c + |c|²) − r| ≈ |d·c|.
    chamfer = np.sum(q.weight * np.abs(np.sqrt(r**2 - 2 * r * dc + c @ c) - r)) / (4 * np.pi)
    assert e.chamfer == pytest.approx(chamfer, rel=1e-3)
    assert e.hausdorff == pytest.approx(np.linalg.norm(c), rel=1e-3)
    assert e.rms_support == pytest.approx(np.linalg.norm(c) / np.sqrt(3), rel=0.02)
    # Identical shapes under a rotation and shift: every error vanishes.
    R = random_rotations(1, np.random.default_rng(2))[0]
    same = shape_errors(
        FittedEllipsoid(c, AXES, R), Ellipsoid(AXES), truth_pose=(R, c), subdivisions=3
    )
    assert same.rms_radial < 1e-15 and same.chamfer < 1e-15 and same.rms_shape_operator_rel < 1e-10


# -- the reconstruction in use --------------------------------------------------------------------
def test_reconstruction_drives_the_plates_kinematics():
    rng = np.random.default_rng(10)
    d = unit(rng, 1500)
    pts = (ellipsoid_rho(d) * (1 + 0.01 * rng.normal(size=1500)))[:, None] * d
    surf = fit_star_surface(pts, 8)
    assert surf.is_convex and surf.fit.coverage.max_gap < 0.25
    err = shape_errors(surf, Ellipsoid(AXES), subdivisions=3)
    assert err.rms_radial_rel < 0.005 and err.rms_curvature_rel < 0.15
    model, truth = Plates(surf), Plates(Ellipsoid(AXES))
    q0 = np.array([[1.0, 0.0, 0.0, 0.0], [np.cos(0.4), np.sin(0.4), 0.0, 0.0]])
    x, xt = model.initial_state(q0), truth.initial_state(q0)
    u = np.array([[0.01, 0.004], [-0.008, 0.006]])
    for _ in range(8):
        x, xt = model.step(x, u, 0.05), truth.step(xt, u, 0.05)
    _, c_bot = model.contacts(x)
    np.testing.assert_allclose(c_bot[:, 2], 0.0, atol=1e-10)  # bottom contact on the plate
    np.testing.assert_allclose(x[:, 14], model.width(model.rotation(x)), atol=1e-10)
    rot_err = np.linalg.norm(model.difference(x, xt)[:, :3], axis=1)
    assert np.all(rot_err < 0.02)  # 0.4 s of rolling: orientation within ~1° of the truth


def test_mesh_export_round_trips(tmp_path):
    surf = StarSurface.random(4, seed=3, radius=0.05)
    obj = export_mesh(surf, tmp_path / "shape.obj", subdivisions=2)
    lines = (tmp_path / "shape.obj").read_text().splitlines()
    assert sum(ln.startswith("v ") for ln in lines) == obj.vertices.shape[0] == 162
    faces = np.array(
        [[int(t.split("//")[0]) for t in ln.split()[1:]] for ln in lines if ln[:2] == "f "]
    )
    np.testing.assert_array_equal(faces - 1, obj.faces)
    mesh = export_mesh(surf, tmp_path / "shape.stl", subdivisions=3)
    raw = (tmp_path / "shape.stl").read_bytes()
    count = int(np.frombuffer(raw[80:84], "<u4")[0])
    rec = np.frombuffer(raw[84:], dtype=[("n", "<f4", (3,)), ("v", "<f4", (3, 3)), ("a", "<u2")])
    assert count == rec.size == mesh.faces.shape[0] == 1280 and len(raw) == 84 + 50 * count
    tri = rec["v"].astype(np.float64)
    vol = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6
    assert vol == pytest.approx(mesh.volume(), rel=1e-6) and vol > 0  # outward winding
    write_stl(mesh, tmp_path / "ascii.stl", binary=False)
    assert (tmp_path / "ascii.stl").read_text().count("facet normal") == 1280
    with pytest.raises(InvalidInputError, match=r"\.obj or \.stl"):
        export_mesh(surf, tmp_path / "shape.ply")


def test_exported_mesh_loads_in_mujoco(tmp_path):
    mujoco = pytest.importorskip("mujoco")
    surf = StarSurface.random(4, seed=3, radius=0.05)
    mesh = export_mesh(surf, tmp_path / "object.stl", subdivisions=3)
    xml = f"""<mujoco><asset><mesh name="obj" file="{tmp_path / "object.stl"}"/></asset>
      <worldbody><body><freejoint/><geom type="mesh" mesh="obj" density="1000"/></body></worldbody>
    </mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    # MuJoCo's mass from the mesh volume (ρ = 1000 kg/m³), vertices in metres.
    assert model.body_mass[1] == pytest.approx(1000 * mesh.volume(), rel=1e-4)


# -- bad input ------------------------------------------------------------------------------------
def test_bad_inputs_say_what_to_change():
    rng = np.random.default_rng(11)
    d = unit(rng, 400)
    pts = ellipsoid_rho(d)[:, None] * d
    with pytest.raises(InvalidInputError, match=r"needs at least 81 samples, got 40.*degree ≤ 5"):
        fit_star_surface(pts[:40], 8)
    with_origin = pts.copy()
    with_origin[7] = 0.0
    with pytest.raises(InvalidInputError, match=r"points\[7\].*body origin"):
        fit_star_surface(with_origin, 4)
    with_nan = pts.copy()
    with_nan[3, 1] = np.nan
    with pytest.raises(InvalidInputError, match=r"non-finite value at index \(3, 1\)"):
        fit_star_surface(with_nan, 4)
    with pytest.raises(InvalidInputError, match=r"\(n, 3\) array.*\(400, 2\)"):
        fit_star_surface(pts[:, :2], 4)
    with pytest.raises(InvalidInputError, match=r"\(n, 3\) array"):
        fit_star_surface(pts[0], 4)
    with pytest.raises(InvalidInputError, match="lam must be"):
        fit_star_surface(pts, 4, lam="auto")
    with pytest.raises(InvalidInputError, match="lam must be"):
        fit_star_surface(pts, 4, lam=-1.0)
    with pytest.raises(InvalidInputError, match="penalty order"):
        fit_star_surface(pts, 4, m=0)
    band = unit(rng, 400, squash=0.0)  # all on the equator: nothing fixes the poles
    with pytest.raises(InvalidInputError, match="do not determine the degree-4 fit"):
        fit_star_surface(0.03 * band, 4, lam=0.0, star_check="off")


def test_non_star_shaped_samples_are_caught_and_noisy_star_samples_pass():
    rng = np.random.default_rng(12)
    d = unit(rng, 2000)
    pts = ellipsoid_rho(d)[:, None] * d
    for noise in (0.0, 0.02):
        noisy = pts * (1 + noise * rng.normal(size=(2000, 1)))
        assert check_star_shaped(to_spherical(noisy)).is_star_shaped
    outside = pts + np.array([0.06, 0.0, 0.0])  # origin outside the body: rays meet it twice
    with pytest.raises(InvalidInputError, match="not star-shaped about the body origin"):
        fit_star_surface(outside, 4)
    # Only warned about, the fit of such samples is no surface at all: still an error.
    with (
        pytest.warns(ReconstructionWarning, match="not star-shaped"),
        pytest.raises(InvalidInputError, match=r"ρ must be > 0.*not a star-shaped surface"),
    ):
        fit_star_surface(outside, 4, star_check="warn")
    # A dumbbell (the surface of two overlapping balls) seen from the centre of one ball:
    # rays through the waist meet the far ball after leaving the near one.
    c = np.array([0.035, 0.0, 0.0])
    balls = np.concatenate([c + 0.03 * unit(rng, 3000), -c + 0.03 * unit(rng, 3000)])
    inside_other = (
        np.concatenate(
            [np.linalg.norm(balls[:3000] + c, axis=1), np.linalg.norm(balls[3000:] - c, axis=1)]
        )
        < 0.03
    )
    report = check_star_shaped(to_spherical(balls[~inside_other] - c))
    assert not report.is_star_shaped and report.fraction > 0.05


def test_non_convex_and_extrapolating_fits_are_flagged():
    # A waisted body: star-shaped, not convex.
    f = np.zeros(n_coefficients(4))
    f[0] = 0.04 * np.sqrt(4 * np.pi)
    f[20] = 0.02  # l = 4, m = 0
    waisted = StarSurface(f)
    assert not waisted.is_convex
    d = unit(np.random.default_rng(13), 600)
    u, v = angles(d)
    pts = waisted.radius(u, v)[:, None] * d
    with pytest.warns(ReconstructionWarning, match="not convex"):
        surf = fit_star_surface(pts, 4)
    with pytest.raises(NonConvexSurfaceError, match="not convex"):
        fit_star_surface(pts, 4, convexity="raise")
    with pytest.raises(NonConvexSurfaceError, match="not convex"):
        check_convexity(surf, action="raise")
    assert check_convexity(surf, action="off").min_curvature < 0
    # Samples on three narrow bands (contact traces) leave gaps that a tiny λ cannot bridge:
    # the degree-10 fit swings 78 % of the mean radius beyond the sampled radii there.
    rng = np.random.default_rng(14)
    normals = unit(rng, 3)
    k = rng.integers(0, 3, 1500)
    a = np.cross(normals[k], [0.3, 0.5, 0.8])
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b = np.cross(normals[k], a)
    t, off = rng.uniform(0, 2 * np.pi, 1500)[:, None], 0.05 * rng.normal(size=(1500, 1))
    trace = np.cos(off) * (np.cos(t) * a + np.sin(t) * b) + np.sin(off) * normals[k]
    tpts = ellipsoid_rho(trace)[:, None] * trace * (1 + 0.005 * rng.normal(size=(1500, 1)))
    with pytest.raises(InvalidInputError, match="swings out in directions the samples do not"):
        fit_star_surface(tpts, 10, lam=1e-10, extrapolation="raise", convexity="off")
    with pytest.warns(ReconstructionWarning, match="largest gap between sample directions 4"):
        fit_star_surface(tpts, 10, lam=1e-10, convexity="off")
    gcv = fit_star_surface(tpts, 10, convexity="off")  # white noise: GCV smooths enough here
    assert gcv.extrapolation_excess < 0.05


def test_sensing_only_exploration_is_reconstructed_within_one_percent():
    from rollrl.sensing import SensorNoise, explore

    truth = Ellipsoid(AXES)
    ex = explore(truth, duration=60.0, noise=SensorNoise(force_rel_std=0.01), seed=0)
    surf = fit_star_surface(ex.points, 6)  # body-frame samples from the F/T sensor alone
    err = shape_errors(
        surf, truth, truth_pose=(ex.reference_rotation, ex.reference_offset), subdivisions=3
    )
    assert surf.is_convex and err.rms_radial_rel < 0.01  # 0.59 % seen (6000 contacts, 1 %)


def correlated_traces(rng, n_traces=8, per_trace=250, drift=0.006):
    """Samples along rolling-like traces, in time order, with an error that drifts smoothly
    along each trace (as pose-integration drift does) plus a little white noise."""
    pts = []
    for _ in range(n_traces):
        normal = unit(rng, 1)[0]
        a = np.cross(normal, rng.normal(size=3))
        a /= np.linalg.norm(a)
        b = np.cross(normal, a)
        t = np.linspace(0, 2 * np.pi, per_trace, endpoint=False) + rng.uniform(0, 6)
        off = 0.03 * np.sin(2 * t + rng.uniform(0, 6))
        d = np.cos(off)[:, None] * (np.cos(t)[:, None] * a + np.sin(t)[:, None] * b)
        d += np.sin(off)[:, None] * normal
        err = drift * np.sin(1.5 * t + rng.uniform(0, 6)) + 0.001 * rng.normal(size=t.size)
        pts.append((ellipsoid_rho(d) * (1 + err))[:, None] * d)
    return np.concatenate(pts)


def test_block_cv_criterion_is_the_held_out_error_of_the_block_fits():
    rng = np.random.default_rng(15)
    pts = correlated_traces(rng, n_traces=4, per_trace=60)
    s = to_spherical(pts)
    fit = fit_harmonics(s.rho, s.u, s.v, 4, lam="blockcv", cv_folds=5)
    assert fit.lam_method == "blockcv" and fit.curve.criterion == "blockcv"
    X, y, delta = design_matrix(4, s.directions), s.rho, penalty_weights(4)
    blocks = np.array_split(np.arange(y.size), 5)

    def held_out(lam):  # refit without each block, by brute force
        cv = 0.0
        for blk in blocks:
            train = np.setdiff1d(np.arange(y.size), blk)
            Xt, yt = X[train], y[train]
            f = np.linalg.solve(Xt.T @ Xt + train.size * lam * np.diag(delta), Xt.T @ yt)
            cv += np.sum((y[blk] - X[blk] @ f) ** 2)
        return cv / y.size

    for i in (10, 30, 50):
        assert fit.curve.score[i] == pytest.approx(held_out(fit.curve.lam[i]), rel=1e-8)
    assert held_out(fit.lam) <= fit.curve.score.min() * (1 + 1e-9)  # the refined minimum


def test_block_cv_bridges_the_gaps_that_gcv_leaves_on_correlated_traces():
    pts = correlated_traces(np.random.default_rng(3))
    # GCV reads the drift along the traces as shape: at degree 10 its fit is no surface.
    with pytest.raises(InvalidInputError, match="ρ must be > 0"):
        fit_star_surface(pts, 10, convexity="off")
    surf = fit_star_surface(pts, 10, lam="blockcv")
    err = shape_errors(surf, Ellipsoid(AXES), subdivisions=3)
    assert err.rms_radial_rel < 0.006 and surf.extrapolation_excess < 0.05  # 0.44 % seen
    s = to_spherical(pts)
    assert surf.fit.lam > 1e3 * fit_harmonics(s.rho, s.u, s.v, 10).lam
    with pytest.raises(InvalidInputError, match=r"cv_folds must be in \[2, n"):
        fit_star_surface(pts, 4, lam="blockcv", cv_folds=1)
    with pytest.raises(InvalidInputError, match='lam must be "gcv" or a number'):
        SHStatistics(1, 2).solve("blockcv")
