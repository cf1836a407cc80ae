"""Differential surface models (seed 001 eqs. 24–31) and sequential least squares (eqs. 32–34)."""

import numpy as np
import pytest

from rollrl.dynamics import (
    ConicModel,
    ContactController,
    ContactSensors,
    CurvatureFilter,
    DifferentialSurfaceModel,
    DiskEffector,
    Ellipse,
    GraphModel,
    PlanarContactDynamics,
    PolynomialCurve,
    SequentialSurfaceEstimator,
    SineBump,
    TactileNoise,
    ThreeLinkArm,
)
from rollrl.errors import InvalidInputError, NonConvexSurfaceError
from rollrl.reconstruction import RecursiveLeastSquares

ARM = ThreeLinkArm(base=(0.0, 0.6))
EFF = DiskEffector(0.05)
NOISE = TactileNoise(q_std=1e-4, qd_std=1e-3, force_std=0.02, normal_std=0.01)
"""Encoders 0.1 mrad and 1 mrad/s, force 0.02 N per component, tactile normal 0.01 rad."""
POINT_STD = 1.5e-4
"""σ of a contact point along the normal (m): encoder noise times a ~1 m lever."""


def _explore(curve, mode, t0, duration, noise=None, seed=0, speed=-0.15, dt=2e-3):
    dyn = PlanarContactDynamics(ARM, curve, EFF, mode, mu=0.5)
    q0, qd0 = dyn.place(t0, 0.0, speed=speed)
    dsm = DifferentialSurfaceModel(ARM, EFF)
    ctrl = ContactController(ARM, EFF, mode, speed, 2.0, curvature=CurvatureFilter(dsm, 0.05))
    sim = dyn.simulate(q0, qd0, ctrl, duration, dt=dt, sensors=ContactSensors(noise, seed=seed))
    assert sim.ok, sim.reason
    return sim, dsm


# -- the shared sequential least squares ----------------------------------------------------------
def test_recursive_least_squares_is_the_weighted_batch_solution():
    rng = np.random.default_rng(0)
    M = rng.normal(size=(60, 4))
    beta = np.array([1.0, -2.0, 0.5, 3.0])
    N = M @ beta + 0.01 * rng.normal(size=60)
    w = rng.uniform(0.5, 2.0, size=60)
    rls = RecursiveLeastSquares(4)
    for k in range(0, 60, 7):  # the first batches alone do not determine β
        rls.add(M[k : k + 7], N[k : k + 7], w[k : k + 7])
    assert rls.recursive
    sw = np.sqrt(w)
    ref, *_ = np.linalg.lstsq(M * sw[:, None], N * sw, rcond=None)
    np.testing.assert_allclose(rls.solution(), ref, rtol=1e-11)
    np.testing.assert_allclose(rls.rss(), np.sum(w * (N - M @ ref) ** 2), rtol=1e-8)
    np.testing.assert_allclose(rls.covariance(), np.linalg.inv((M.T * w) @ M), rtol=1e-9)
    few = RecursiveLeastSquares(3)
    few.add([[1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 1.0, 0.0]], [1.0, 2.0, 3.0])
    with pytest.raises(InvalidInputError, match="do not determine"):
        few.solution()
    with pytest.raises(InvalidInputError, match="weights"):
        few.add([[1.0, 0.0, 0.0]], [1.0], [-1.0])


# -- the rows of eq. 33 are exact -----------------------------------------------------------------
@pytest.mark.parametrize("rows", ["point", "point+normal", "point+curvature", "all"])
def test_estimator_rows_are_exact_on_exact_samples(rows):
    cases = [
        (PolynomialCurve([0.02, -0.1, 1.2, 0.8]), GraphModel.polynomial(3), [0.02, -0.1, 1.2, 0.8],
         np.linspace(-0.3, 0.3, 9)),
        (SineBump(0.03, 0.4, 0.01, 0.7), GraphModel.sine(2 * np.pi / 0.4),
         SineBump(0.03, 0.4, 0.01, 0.7).params, np.linspace(-0.2, 0.2, 7)),
        (Ellipse(0.3, 0.2, (0.03, -0.02), 0.4), ConicModel(),
         Ellipse(0.3, 0.2, (0.03, -0.02), 0.4).conic_parameters(), np.linspace(0.5, 2.5, 9)),
    ]
    for curve, model, truth, t in cases:
        fr = curve.frame(t)
        est = SequentialSurfaceEstimator(
            model, 1e-3, 0.01 if "normal" in rows or rows == "all" else None,
            0.1 if "curvature" in rows or rows == "all" else None,
        )  # fmt: skip
        est.add(fr.point, fr.normal, fr.curvature)
        np.testing.assert_allclose(est.estimate(), truth, rtol=1e-9, atol=1e-11)
        # The fitted curve has the true curvature.
        fit = est.curve()
        np.testing.assert_allclose(fit.curvature(fit.closest_parameter(fr.point)), fr.curvature,
                                   rtol=1e-7)


def test_fitted_ellipse_parameters_and_bad_fits():
    e = Ellipse(0.3, 0.2, (0.03, -0.02), 0.4)
    c, a, b, ang = ConicModel().ellipse_parameters(e.conic_parameters())
    np.testing.assert_allclose(c, [0.03, -0.02], atol=1e-14)
    np.testing.assert_allclose([a, b, ang], [0.3, 0.2, 0.4], rtol=1e-12)
    with pytest.raises(NonConvexSurfaceError, match="not an ellipse"):
        ConicModel().ellipse_parameters([1.0, -1.0, 0.0, 0.0, 0.0])  # a hyperbola
    with pytest.raises(InvalidInputError, match="point_std"):
        SequentialSurfaceEstimator(ConicModel(), point_std=0.0)
    est = SequentialSurfaceEstimator(ConicModel())
    est.add(e.point(np.array([0.1, 0.2])))  # two points cannot pin five parameters
    with pytest.raises(InvalidInputError):
        est.estimate()


# -- differential surface models on simulated exploration ------------------------------------------
@pytest.mark.parametrize("mode", ["roll", "glide"])
def test_differential_models_give_the_surface_gradient_and_curvature(mode):
    curve = Ellipse(0.3, 0.2, angle=0.1)
    sim, dsm = _explore(curve, mode, 2.2, 1.5)
    d = dsm.from_measurements(sim.measurements)
    true = curve.frame(curve.closest_parameter(d.point))
    assert d.valid[20:].all()
    # Eq. 28: the Hessian along T from states, torques and forces.
    np.testing.assert_allclose(d.curvature[20:], true.curvature[20:], rtol=1e-4)
    assert true.curvature.max() - true.curvature.min() > 0.5  # a curvature that varies
    # Eq. 25 without a tactile sensor: the gradient ⊥ the velocity, signed by the force.
    d0 = dsm.from_measurements(sim.measurements, use_normal=False)
    np.testing.assert_allclose(d0.normal[20:], true.normal[20:], atol=1e-7)
    np.testing.assert_allclose(d0.point[20:], true.point[20:], atol=1e-8)
    # Eq. 31: rolling has no tangential acceleration of the contact point; gliding does slide.
    if mode == "roll":
        assert np.abs(d.residual[20:]).max() < 1e-6
    else:
        assert np.abs(d.residual[20:]).max() > 1e-3


def test_sequential_estimator_recovers_a_quadratic_from_noisy_rolling():
    # y = c₀ + c₁x + c₂x², rolled over x ∈ [−0.25, 0.17] with the noise of NOISE.  Measured over
    # seeds 0–5 (point + normal rows weighted by 1/σ²): |Δc₀| ≤ 3.3e-6 m, |Δc₁| ≤ 4.3e-5,
    # |Δc₂| ≤ 2.6e-4 1/m; the bounds below are about 5× that.
    c = np.array([-0.05, 0.1, 1.5])
    curve = PolynomialCurve(c, x_range=(-0.5, 0.5))
    sim, dsm = _explore(curve, "roll", -0.25, 3.0, NOISE, seed=1, dt=4e-3)
    d = dsm.from_measurements(sim.measurements)
    est = SequentialSurfaceEstimator(GraphModel.polynomial(2), POINT_STD, NOISE.normal_std)
    for k in range(0, len(sim.measurements), 50):  # streamed in batches as it explores
        est.add(d.point[k : k + 50], d.normal[k : k + 50])
    err = np.abs(est.estimate() - c)
    assert err[0] < 2e-5 and err[1] < 2e-4 and err[2] < 1.5e-3, err
    # The curvature from the dynamics (eq. 28) is noisier but unbiased: its mean error over the
    # run is small against its spread (measured: mean 0.07, spread 0.88 1/m).
    k_err = (d.curvature - sim.curvature)[d.valid]
    assert abs(k_err.mean()) < 0.2 < k_err.std() < 2.0


def test_sequential_estimator_recovers_an_ellipse_from_noisy_gliding():
    # The upper half of an ellipse explored by gliding, fitted as a conic.  Measured over seeds
    # 0–5: semi-axes within 0.1 %, centre within 0.2 mm; asserted: 0.5 % and 1 mm.
    curve = Ellipse(0.3, 0.2, angle=0.0)
    sim, dsm = _explore(curve, "glide", 2.9, 4.5, NOISE, seed=2, dt=4e-3)
    assert sim.contact[:, 0].min() < -0.28 and sim.contact[:, 0].max() > 0.28  # a long arc
    d = dsm.from_measurements(sim.measurements)
    est = SequentialSurfaceEstimator(ConicModel(), POINT_STD, NOISE.normal_std)
    est.add(d.point, d.normal)
    c, a, b, angle = ConicModel().ellipse_parameters(est.estimate())
    assert abs(a - 0.3) < 0.005 * 0.3 and abs(b - 0.2) < 0.005 * 0.2, (a, b)
    assert np.linalg.norm(c) < 1e-3 and abs(angle) < 0.01
