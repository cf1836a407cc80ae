"""Force/torque sensing, pose integration from sensing, exploration (docs/design.md §3.6)."""

import numpy as np
import pytest

from rollrl.errors import InvalidInputError
from rollrl.geometry import Ellipsoid
from rollrl.geometry.so3 import matrix_to_quat, random_rotations
from rollrl.kinematics.plates import Plates
from rollrl.sensing import (
    DirectionCoverage,
    ForceTorqueSensor,
    PoseIntegrator,
    SensorNoise,
    angular_velocity_from_contacts,
    explore,
    squeeze_force,
)

AXES = (0.035, 0.03, 0.022)


@pytest.fixture
def rng():
    return np.random.default_rng(21)


def _configs(rng, n=20):
    sys = Plates(Ellipsoid(AXES))
    x = sys.initial_state(matrix_to_quat(random_rotations(n, rng)))
    # Move the plate away from the contact so the sensor origin is not at the contact.
    x[:, 12:14] += rng.uniform(-0.03, 0.03, (n, 2))
    return sys, x


def test_squeeze_force_is_along_the_contact_axis_with_the_grasp_force(rng):
    sys, x = _configs(rng)
    c_top, c_bot = sys.contacts(x)
    F = squeeze_force(c_top, c_bot, 5.0)
    np.testing.assert_allclose(F[:, 2], 5.0)
    d = c_top - c_bot
    np.testing.assert_allclose(np.cross(F, d), 0.0, atol=1e-14)


def test_wrench_axis_recovers_both_contacts_exactly_without_noise(rng):
    sys, x = _configs(rng)
    c_top, c_bot = sys.contacts(x)
    sensor = ForceTorqueSensor()
    origin = np.concatenate([x[:, 12:14], x[:, 14:15]], axis=1)
    w = sensor.measure(origin, c_top, squeeze_force(c_top, c_bot, 5.0))
    # The torque is about the sensor origin, which is not the contact: non-trivial.
    assert np.abs(w.torque).max() > 1e-3
    est = sensor.locate_contacts(w, origin, x[:, 14])
    assert est.valid.all()
    np.testing.assert_allclose(est.upper, c_top, atol=1e-14)
    np.testing.assert_allclose(est.lower, c_bot, atol=1e-14)


def test_no_contact_is_a_flag_not_a_point(rng):
    sys, x = _configs(rng, 3)
    c_top, c_bot = sys.contacts(x)
    sensor = ForceTorqueSensor(threshold=0.1)
    origin = np.concatenate([x[:, 12:14], x[:, 14:15]], axis=1)
    F = squeeze_force(c_top, c_bot, 5.0)
    F[0] = 0.0
    F[1] *= 0.01  # 0.05 N: below the threshold
    est = sensor.locate_contacts(sensor.measure(origin, c_top, F), origin, x[:, 14])
    assert est.valid.tolist() == [False, False, True]
    assert np.isnan(est.upper[:2]).all() and np.isfinite(est.upper[2]).all()


def test_noise_model_bias_quantization_and_seed(rng):
    sys, x = _configs(rng, 200)
    c_top, c_bot = sys.contacts(x)
    origin = np.concatenate([x[:, 12:14], x[:, 14:15]], axis=1)
    F = squeeze_force(c_top, c_bot, 5.0)
    noise = SensorNoise(
        force_std=0.02, torque_std=1e-4, force_bias=(0.1, 0, 0), force_resolution=0.01
    )
    a = ForceTorqueSensor(noise, seed=3).measure(origin, c_top, F)
    b = ForceTorqueSensor(noise, seed=3).measure(origin, c_top, F)
    np.testing.assert_array_equal(a.force, b.force)
    np.testing.assert_allclose(np.round(a.force / 0.01) * 0.01, a.force, atol=1e-12)
    err = a.force - F
    assert abs(err[:, 0].mean() - 0.1) < 0.01
    assert 0.015 < err[:, 1].std() < 0.025
    with pytest.raises(InvalidInputError, match="force_std"):
        SensorNoise(force_std=-1.0)


def test_sensing_angular_velocity_equals_the_plates_model(rng):
    """Seed 000's ω from contacts and plate velocities against the plates model's ω."""
    sys, x = _configs(rng)
    u = rng.uniform(-0.05, 0.05, (20, 2))
    r = sys.rates(x, u)
    v_up = np.concatenate([u, r["gdot"][:, None]], axis=1)
    w = angular_velocity_from_contacts(r["c_top"], r["c_bot"], v_up, np.zeros((20, 3)))
    np.testing.assert_allclose(w, r["omega"], atol=1e-13)


def test_pose_integration_is_second_order_and_drifts_little_without_noise():
    drifts = []
    for dt in (0.04, 0.02):
        res = explore(
            Ellipsoid(AXES), duration=20.0, dt=dt, seed=1, orientation=(0.9, 0.2, -0.3, 0.1)
        )
        drifts.append(res.orientation_drift[-1])
        np.testing.assert_allclose(res.points, res.true_points, atol=1e-5)
    assert drifts[1] < 1e-4
    assert 2.5 < drifts[0] / drifts[1] < 6.0, drifts  # trapezoidal rule: second order


def test_exploration_covers_the_sphere_and_noise_degrades_gracefully():
    res = explore(
        Ellipsoid(AXES), duration=60.0, dt=0.02, seed=2, noise=SensorNoise(force_rel_std=0.01)
    )
    assert res.valid_fraction == 1.0
    assert np.all(np.diff(res.coverage) >= 0)
    assert res.coverage[-1] > 0.6
    assert res.points.shape == (2 * 3000, 3)
    rms = np.sqrt(np.mean(np.sum((res.points - res.true_points) ** 2, axis=1)))
    assert rms < 1e-3  # 1 % force noise → sub-millimetre contact samples on a ~30 mm body
    assert res.orientation_drift.max() < 0.05


def test_pose_is_held_through_lost_contact():
    integ = PoseIntegrator(2)
    c1 = np.array([[0.0, 0.0, 0.05], [0.0, 0.0, 0.05]])
    c2 = np.zeros((2, 3))
    integ.reset([True, True], c1, c2)
    v = np.array([[0.01, 0.0, 0.0], [0.01, 0.0, 0.0]])
    nan = np.full((2, 3), np.nan)
    integ.update(
        np.where([[True], [False]], c1, nan),
        np.where([[True], [False]], c2, nan),
        np.array([True, False]),
        v,
        np.zeros((2, 3)),
        0.1,
    )
    assert not np.allclose(integ.R[0], np.eye(3))
    np.testing.assert_allclose(integ.R[1], np.eye(3))
    assert np.all(np.isfinite(integ.R)) and np.all(np.isfinite(integ.o))


def test_coverage_counts_directions():
    cov = DirectionCoverage(2, subdivisions=2, radius=np.deg2rad(5))
    p = np.array([[[0, 0, 1.0], [0, 0, -1.0]], [[1.0, 0, 0], [np.nan, 0, 0]]])
    cov.add(p, np.array([[True, True], [True, False]]))
    k = cov.directions.shape[0]
    np.testing.assert_allclose(cov.fraction, [2 / k, 1 / k])
    cov.reset([True, False])
    assert cov.fraction[0] == 0.0


def test_named_noise_models_and_bad_values_name_themselves():
    from rollrl.sensing import NANO17, noise_model

    # ATI Nano17 SI-12-0.12: resolution 1/320 N and 1/64 N·mm, one step as σ per channel.
    assert noise_model("nano17") is NANO17
    assert NANO17.force_std == 1 / 320 and NANO17.torque_std == 1 / 64 * 1e-3
    free = noise_model("noise-free")
    assert free.force_std == free.torque_std == free.force_rel_std == 0.0
    assert noise_model(None) == free
    assert noise_model({"force_std": 0.1}).force_std == 0.1
    with pytest.raises(InvalidInputError, match=r"sensor_noise.*'nano-17'"):
        noise_model("nano-17")
    with pytest.raises(InvalidInputError, match=r"sensor_noise.*3"):
        noise_model(3)
    with pytest.raises(InvalidInputError, match=r"sensor_noise.*sigma"):
        noise_model({"sigma": 0.1})


def _readings_run(k: int, steps: int, magnus: bool, seed: int = 4):
    """Estimate vs truth over ``steps`` control steps of 0.15 s with k readings each."""
    sys = Plates(Ellipsoid((0.0125, 0.015, 0.045)))  # aspect 3.6: the contacts move fast
    rng = np.random.default_rng(seed)
    B = 6
    x = sys.initial_state(matrix_to_quat(random_rotations(B, rng)))
    R0 = sys.rotation(x).copy()
    c1, c2 = sys.contacts(x)
    est = PoseIntegrator(B)
    est.reset(np.ones(B, bool), c1, c2)
    h = 0.15 / k
    for _ in range(steps):
        u = rng.uniform(-0.1, 0.1, (B, 2))
        ups, lows, vus = [], [], []
        for _ in range(k):
            g0 = x[:, 14].copy()
            x = sys.step(x, u, h, max(1, 128 // k))  # the truth: 128 CF4 steps per step
            c1, c2 = sys.contacts(x)
            vu = np.concatenate([u, ((x[:, 14] - g0) / h)[:, None]], axis=1)
            if not magnus:
                est.update(c1, c2, np.ones(B, bool), vu, np.zeros((B, 3)), h)
            ups.append(c1)
            lows.append(c2)
            vus.append(vu)
        if magnus:
            vu = np.stack(vus, axis=1)
            est.update_readings(np.stack(ups, 1), np.stack(lows, 1), np.ones((B, k), bool), vu,
                                np.zeros_like(vu), h)
    from rollrl.geometry.so3 import rotation_angle_between

    err = rotation_angle_between(est.R, sys.rotation(x) @ np.swapaxes(R0, 1, 2))
    return float(np.sqrt(np.mean(err**2)))


def test_readings_integration_is_fourth_order_and_the_trapezoid_second():
    """Error against a fine truth as the sensor rate doubles: ×16 (Magnus-4), ×4 (trapezoid).

    Observed order log(e_k / e_k′)/log(k′/k) for k′ ≈ 2k, even and odd k (odd: the last
    period's three-node quadrature).

    The rates are in the asymptotic range (k ≥ 16 readings per step for Magnus-4 on this body:
    at k = 4–8 its observed order is 4.5–5.5, pre-asymptotic).  Bounds: the observed order
    log₂(e_k / e_2k) of the finest doubling within ±0.5 of the integrator's order, the coarser
    within ±1 (a third-order rule — e.g. a wrong sign of the commutator term — or a dropped
    Simpson weight fails the first).  The truth takes 128 CF4 steps per control step whatever k,
    so its own error (≈ 1e-12 rad) is the same in every run and far below e.
    """
    cases = ((True, 4, (16, 32, 64)), (True, 4, (15, 31, 63)), (False, 2, (8, 16, 32)))
    for magnus, order, ks in cases:  # odd k: the last period's three-node quadrature
        e = [_readings_run(k, 4, magnus) for k in ks]
        observed = np.log(np.array(e[:-1]) / np.array(e[1:])) / np.log(np.diff(ks) / ks[:-1] + 1)
        assert abs(observed[-1] - order) < 0.5, (magnus, e, observed)
        assert abs(observed[0] - order) < 1.0, (magnus, e, observed)
    # At the same 8 readings per step, fourth order is more than 10× closer (measured: 17×).
    assert _readings_run(8, 4, True) < 0.1 * _readings_run(8, 4, False)


def test_readings_without_contact_are_held_whatever_they_hold():
    """A reading without contact (NaN, as MuJoCo reports a lost contact) is not used.

    The same readings with the lost one's values NaN or arbitrary give the same pose (a leak of
    the invalid values into the integration changes it); the other rows are those of a call
    without the loss; a NaN in a *valid* reading is an error that names the argument.
    """
    sys = Plates(Ellipsoid((0.0125, 0.015, 0.045)))
    rng = np.random.default_rng(2)
    B, k, h = 3, 6, 0.025
    x = sys.initial_state(matrix_to_quat(random_rotations(B, rng)))
    c1, c2 = sys.contacts(x)
    ups, lows, vus = [], [], []
    u = rng.uniform(-0.1, 0.1, (B, 2))
    for _ in range(k):
        g0 = x[:, 14].copy()
        x = sys.step(x, u, h, 8)
        a, b = sys.contacts(x)
        ups.append(a)
        lows.append(b)
        vus.append(np.concatenate([u, ((x[:, 14] - g0) / h)[:, None]], axis=1))
    up, low, vu = np.stack(ups, 1), np.stack(lows, 1), np.stack(vus, 1)
    valid = np.ones((B, k), bool)
    valid[1, 2] = False  # row 1 loses its contact at reading 2

    def run(up_lost, low_lost):
        est = PoseIntegrator(B)
        est.reset(np.ones(B, bool), c1, c2)
        U, L = up.copy(), low.copy()
        U[1, 2], L[1, 2] = up_lost, low_lost
        est.update_readings(U, L, valid, vu, np.zeros_like(vu), h)
        return est.R.copy(), est.o.copy()

    R_nan, o_nan = run(np.nan, np.nan)
    R_junk, o_junk = run([1.0, -2.0, 3.0], [0.5, 0.5, -0.5])
    assert np.all(np.isfinite(R_nan)) and np.all(np.isfinite(o_nan))
    assert np.array_equal(R_nan, R_junk) and np.array_equal(o_nan, o_junk)
    full = PoseIntegrator(B)
    full.reset(np.ones(B, bool), c1, c2)
    full.update_readings(up, low, np.ones((B, k), bool), vu, np.zeros_like(vu), h)
    keep = [0, 2]
    np.testing.assert_allclose(R_nan[keep], full.R[keep], rtol=0, atol=1e-15)
    # Row 1 held its pose over the lost period: not the uninterrupted integration.
    assert np.abs(R_nan[1] - full.R[1]).max() > 1e-8
    bad = up.copy()
    bad[0, 1] = np.nan
    est = PoseIntegrator(B)
    est.reset(np.ones(B, bool), c1, c2)
    with pytest.raises(InvalidInputError, match="c_upper contains a non-finite value"):
        est.update_readings(bad, low, valid, vu, np.zeros_like(vu), h)


def test_pose_correction_recovers_a_drifted_pose_on_an_exact_map(star_prior):
    """The iterated EKF update against the truth, with the true shape as the map.

    A star body (degree 4, so its coefficients are the exact map) between the plates: at the true
    pose the residual vanishes (to the support solve, ~1e-11 m); from a pose drifted by ~0.03 rad
    and ~1 mm with a prior that covers it, one update brings the pose closer to the truth (a sign
    error in the Jacobian or the gain would push it away) and shrinks the covariance.  On a
    sphere the contacts do not see the rotation: it and its variance stay as they were.
    """
    from rollrl.geometry import Sphere, StarSurface
    from rollrl.geometry.so3 import exp_so3, rotation_angle_between
    from rollrl.sensing.correction import contact_residual, correct_pose

    n, s_th, s_o = 16, 0.03, 1e-3
    star = star_prior(n, 8, drift_sd=(s_th / np.sqrt(3), s_o / np.sqrt(3)), prior_sd=(s_th, s_o))
    R, o, c1, c2, f = star.R, star.o, star.c1, star.c2, star.f
    Rp, op, P, rng = star.Rp, star.op, star.P, star.rng
    assert np.abs(contact_residual(f, R, o, c1, c2)).max() < 1e-9
    res = correct_pose(f, Rp, op, P, c1, c2, sigma=1e-5)
    before = rotation_angle_between(Rp, R)
    after = rotation_angle_between(res.R, R)
    assert np.median(after) < 0.5 * np.median(before), (before, after)
    assert np.median(np.linalg.norm(res.o - o, axis=1)) < 0.1 * np.median(
        np.linalg.norm(op - o, axis=1))
    assert np.all(res.residual_after < res.residual_before)
    assert np.all(np.trace(res.P, axis1=1, axis2=2) < np.trace(P, axis1=1, axis2=2))
    # The sphere: rotation unobservable, position observable.
    ball = Plates(Sphere(0.03))
    xb = ball.initial_state(matrix_to_quat(random_rotations(n, rng)))
    Rb, ob = ball.rotation(xb), xb[:, 9:12]
    up = np.array([0.0, 0.0, 0.03])
    cb1, cb2 = ob + up, ob - up
    fb = np.tile(StarSurface.sphere(0.03).coefficients, (n, 1))
    Rbp = exp_so3(rng.normal(0, 0.02, (n, 3))) @ Rb
    rb = correct_pose(fb, Rbp, ob + 1e-3, P, cb1, cb2, sigma=1e-5)
    np.testing.assert_allclose(rb.R, Rbp, atol=1e-6)
    # J_θ is zero up to the rounding of the finite differences, ρ̄·ε·ρ/(h_normal·h_J) ≈ 1e-6
    # m/rad, which moves P_θ by ≲ P²J²/σ² ≈ 1e-8 rad² (of 9e-4): relative 1e-4.
    np.testing.assert_allclose(rb.P[:, :3, :3], P[:, :3, :3], rtol=0, atol=1e-4 * s_th**2)
    assert np.abs(rb.o - ob).max() < 1e-4
