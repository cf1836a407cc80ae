"""The pose correction's filter in the env (issue 19, item 3; docs/results.md, *Pose correction*).

Checks of :func:`~rollrl.sensing.correct_pose`'s gate statistic, of the env's prior between
updates (transport by the step's rotation, linear growth) and of the map the diagnosis uses.
In the env (issue 19's claim, with a known map): on a body where the integration alone drifts,
the correction against an accurate map brings the estimate closer to the true rotation.  With
the env's own degree-4 reconstruction it does not yet (docs/results.md;
benchmarks/diagnose_pose_correction.py).
"""

from __future__ import annotations

import numpy as np
import pytest

from rollrl.envs import AnalyticPhysics, RollingCore, SensingConfig
from rollrl.envs.objects import object_set
from rollrl.envs.sensing_estimate import drift_envelope
from rollrl.envs.task import TaskConfig
from rollrl.errors import InvalidInputError
from rollrl.geometry import Ellipsoid
from rollrl.geometry.so3 import exp_so3, matrix_to_quat, random_rotations, rotation_angle_between
from rollrl.kinematics.plates import Plates
from rollrl.sensing import noise_model
from rollrl.sensing.correction import contact_residual, correct_pose

DT = 0.15
CIGAR = (0.0125, 0.015, 0.045)


def _core(obj, n, rate, steps, **sensing):
    physics = AnalyticPhysics(n, [obj])
    cfg = SensingConfig(sensor_rate=rate, **sensing)
    core = RollingCore(TaskConfig(dt=DT, max_steps=steps + 1), physics, objects_named=True,
                       privileged=False, sensing=cfg, shape_degree=4,
                       sensor_noise=noise_model("nano17"))
    core.seed(np.arange(n), 100 + np.arange(n))
    core.reset(np.arange(n))
    return core


def test_placed_ellipsoid_map_is_the_body(placed_ellipsoid):
    """The test's map: the placed ellipsoid's ρ at degree 12 puts the contacts of the true pose
    on the surface with normals ±e_z (residual 1.7e-4 / 3.7e-4 m median in
    benchmarks/diagnose_pose_correction.py, part A; a wrong R0 or sign of the shift fails)."""
    rng = np.random.default_rng(3)
    R0 = random_rotations(1, rng)[0]
    shift = np.array([1e-3, -2e-3, 0.5e-3])
    f = placed_ellipsoid(CIGAR, R0, shift, 12)
    plates = Plates(Ellipsoid(CIGAR))
    x = plates.initial_state(matrix_to_quat(random_rotations(32, rng)))
    R, o = plates.rotation(x), x[:, 9:12]
    c1, c2 = plates.contacts(x)
    # The map's frame: x_map = R0 x_body + shift, so its pose is (R R0ᵀ, o − R R0ᵀ shift).
    Rm = R @ R0.T
    om = o - np.einsum("nij,j->ni", Rm, shift)
    r = np.abs(contact_residual(np.tile(f, (32, 1)), Rm, om, c1, c2))
    assert np.median(r) < 1e-3
    wrong = np.abs(contact_residual(np.tile(f, (32, 1)), R, om, c1, c2))
    assert np.median(wrong) > 3 * np.median(r)


def test_innovation_statistic_is_the_mahalanobis_norm(star_prior):
    """nis = r₀ᵀ S₀⁻¹ r₀, S₀ = J P Jᵀ + σ² I with J by central differences here (the filter
    uses forward ones): equal to the differences' error, ~1e-6 relative.  Per-row σ works as
    σ row by row."""
    n = 6
    star = star_prior(n, 4, drift_sd=(0.02, 5e-4), prior_sd=(0.03, 1e-3))
    f, Rp, op, P, c1, c2 = star.f, star.Rp, star.op, star.P, star.c1, star.c2
    sigma = np.array([1e-4, 2e-4, 5e-4, 1e-3, 2e-3, 1e-2])
    res = correct_pose(f, Rp, op, P, c1, c2, sigma)
    h = 1e-6
    J = np.zeros((n, 8, 6))
    for j in range(6):
        dp = np.zeros((n, 6))
        dp[:, j] = h if j < 3 else h * 0.03
        rp = contact_residual(f, exp_so3(dp[:, :3]) @ Rp, op + dp[:, 3:], c1, c2)
        rm = contact_residual(f, exp_so3(-dp[:, :3]) @ Rp, op - dp[:, 3:], c1, c2)
        J[:, :, j] = (rp - rm) / (2 * dp[:, j:j + 1])
    r0 = contact_residual(f, Rp, op, c1, c2)
    S = J @ P @ np.swapaxes(J, 1, 2) + (sigma**2)[:, None, None] * np.eye(8)
    nis = np.einsum("ni,ni->n", r0, np.linalg.solve(S, r0[..., None])[..., 0])
    np.testing.assert_allclose(res.nis, nis, rtol=1e-3)
    one = correct_pose(f[2:3], Rp[2:3], op[2:3], P[2:3], c1[2:3], c2[2:3], sigma[2])
    np.testing.assert_allclose(one.R, res.R[2:3], atol=1e-12)
    with pytest.raises(InvalidInputError, match="sigma"):
        correct_pose(f, Rp, op, P, c1, c2, sigma[:3])
    with pytest.raises(InvalidInputError, match="sigma"):
        correct_pose(f, Rp, op, P, c1, c2, -1.0)


def test_prior_turns_with_the_body_and_grows_linearly():
    """Between updates P ← G P Gᵀ (blockwise, G the estimate's step rotation) and σ grows by
    c·Δθ̂ in standard deviation up to ``correction_max_sigma`` (0.1 rad; × ρ̄ for σ_o),
    c = drift_envelope(k) by default: checked against these rules
    applied here step by step (no update happens: coverage 1 is never reached).  Without the
    transport the anisotropic start P would stay in the world axes and fail; with growth in
    variance (the old random walk) σ would be √(Σ(cΔθ)²), far smaller."""
    obj = object_set("ellipsoids", "test")[5]
    n = 3
    core = _core(obj, n, 1 / DT, 12, pose_correction=True, correction_coverage=1.0)
    s = core.sensing
    P0 = np.zeros((n, 6, 6))
    P0[:, 0, 0], P0[:, 4, 4] = 0.05**2, 1e-3**2
    s.P[:] = P0
    P = P0.copy()
    rng = np.random.default_rng(5)
    c = drift_envelope(1)
    for _ in range(12):
        R_before = s.pose.R.copy()
        radius = np.maximum(s.coefficients[:, 0] / np.sqrt(4 * np.pi), 1e-3)
        core.step(rng.uniform(-1, 1, (n, 2)))
        G = s.pose.R @ np.swapaxes(R_before, 1, 2)
        rolled = rotation_angle_between(s.pose.R, R_before)
        for blk, scale in ((slice(0, 3), 1.0), (slice(3, 6), radius)):
            Pb = G @ P[:, blk, blk] @ np.swapaxes(G, 1, 2)
            sd = np.sqrt(np.trace(Pb, axis1=1, axis2=2) / 3)
            grow = np.maximum(np.minimum(sd + c * scale * rolled, 0.1 * scale) ** 2 - sd**2, 0)
            P[:, blk, blk] = Pb + grow[:, None, None] * np.eye(3)
        P[:, :3, 3:] = G @ P[:, :3, 3:] @ np.swapaxes(G, 1, 2)
        P[:, 3:, :3] = np.swapaxes(P[:, :3, 3:], 1, 2)
        np.testing.assert_allclose(s.P, P, rtol=1e-10, atol=1e-18)
    assert s.corrections.sum() == 0
    assert drift_envelope(1) == pytest.approx(0.06) and drift_envelope(10) < 2e-4



def test_correction_on_a_known_map_reduces_the_drift_against_the_true_pose(placed_ellipsoid):
    """The 12.5/15/45 mm cigar at one reading per step (the integration drifts 3.8 %/rad median
    there), Nano17 noise, 100 random-action steps, 8 seeded episodes run twice in one batch:
    rows 0–7 corrected against the body's degree-12 fit in the estimate's frame
    (:meth:`use_map`, σ = 1 mm ≥ 2.7× its residual at the truth, part A of the diagnosis),
    rows 8–15 the same episodes (same seeds: same truth) with no map, so never updated.

    Measured: the uncorrected end errors 0.13–0.50 rad (mean 0.35), the corrected mean 0.11
    (0.19 with another seed set, against 0.45).  Asserted: the corrected mean and median below
    half the uncorrected ones — an update disabled (ratio 1) or with its gain flipped fails.
    """
    n, steps = 8, 100
    f6 = placed_ellipsoid(CIGAR, np.eye(3), np.zeros(3), 6)
    from rollrl.envs import RollingObject

    cigar = RollingObject("cigar", "ellipsoids", Ellipsoid(CIGAR), CIGAR, f6, max(CIGAR), True)
    core = _core(cigar, 2 * n, 1 / DT, steps, pose_correction=True)
    rows = np.arange(2 * n)
    core.seed(rows, rows % n)
    core.reset(rows)
    s, physics = core.sensing, core.physics
    R0 = physics.rotation().copy()
    np.testing.assert_allclose(R0[:n], R0[n:], atol=0)
    shift = physics.position() - s.pose.o  # x_est = R0 x_body + (o0 − ô0)
    s.use_map(np.arange(n), [placed_ellipsoid(CIGAR, R0[b], shift[b], 12) for b in range(n)],
              1e-3)
    rng = np.random.default_rng(0)
    for _ in range(steps):
        a = rng.uniform(-1, 1, (n, 2))
        core.step(np.concatenate([a, a]))
    assert not physics.singular().any()
    np.testing.assert_allclose(physics.rotation()[:n], physics.rotation()[n:], atol=1e-12)
    err = rotation_angle_between(s.pose.R, physics.rotation() @ np.swapaxes(R0, 1, 2))
    corrected, alone = err[:n], err[n:]
    assert np.all(s.corrections[n:] == 0) and np.all(s.corrections[:n] > steps // 2)
    assert alone.mean() > 0.1, alone  # the integration alone does drift here
    assert corrected.mean() < 0.5 * alone.mean(), (corrected, alone)
    assert np.median(corrected) < 0.5 * np.median(alone), (corrected, alone)
