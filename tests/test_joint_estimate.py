"""The joint pose–shape estimate (issue 19, item 3; rollrl/reconstruction/joint.py).

Checked: bad arguments name themselves; the re-location spreads an update over the steps since
the last one in proportion to the angle rolled and turns each share into that step's world frame
(against the formula evaluated here, on rotations about changing axes so that a missing or
transposed turn fails), and the samples are re-placed with the new poses; the filter part
(transported, linearly growing prior, gate) against a known degree-12 map of the cigar beats
dead reckoning at one reading per step.  With its *own* map the joint estimate does not
(docs/results.md, *Pose correction*; benchmarks/diagnose_map_error.py part 4): no test claims
it.
"""

from __future__ import annotations

import numpy as np
import pytest

from rollrl.envs import AnalyticPhysics, RollingCore, RollingObject, SensingConfig
from rollrl.envs.task import TaskConfig
from rollrl.errors import InvalidInputError
from rollrl.geometry import Ellipsoid
from rollrl.geometry.harmonics import real_sph_harm
from rollrl.geometry.so3 import exp_so3, rotation_angle_between
from rollrl.reconstruction.joint import RollingSLAM, hermite_design
from rollrl.sensing import noise_model
from rollrl.sensing.correction import surface_residual_and_normal

DT = 0.15
CIGAR = (0.0125, 0.015, 0.045)


@pytest.mark.parametrize("kw, name", [
    ({"degree": -1}, "degree"), ({"lam": 0.0}, "lam"), ({"every": 0}, "every"),
    ({"drift": float("nan")}, "drift"), ({"min_sigma": -1e-3}, "min_sigma"),
    ({"revisit": 1.5}, "revisit"), ({"horizon": 0}, "horizon"),
])
def test_bad_arguments_name_themselves(kw, name):
    args = {"n_envs": 2, "horizon": 10} | kw
    with pytest.raises(InvalidInputError, match=name):
        RollingSLAM(**args)


def test_update_checks_shapes_and_horizon():
    e = RollingSLAM(2, 1)
    e.reset(np.ones(2, dtype=bool), np.tile(np.eye(3), (2, 1, 1)), np.zeros((2, 3)))
    with pytest.raises(InvalidInputError, match="R_dr"):
        e.update(np.eye(3), np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)), [True, True])
    e.update(np.tile(np.eye(3), (2, 1, 1)), np.zeros((2, 3)), np.ones((2, 3)), np.zeros((2, 3)),
             [True, True])
    with pytest.raises(InvalidInputError, match="horizon"):
        e.update(np.tile(np.eye(3), (2, 1, 1)), np.zeros((2, 3)), np.ones((2, 3)),
                 np.zeros((2, 3)), [True, True])


def test_relocation_spreads_the_update_by_angle_rolled_in_each_steps_frame():
    """δ_τ += w_τ G_{τ←t} Δ (both blocks), w_τ = a_τ/a_t since no earlier update, G_{τ←t} =
    R̂_τ R̂_tᵀ, and p_τ = R̃_τᵀ(c_τ − õ_τ) re-placed; steps after t untouched.  The steps turn
    about different axes by different angles, so a transposed G, a w linear in τ instead of in
    the angle, or a missing re-placement each fail."""
    rng = np.random.default_rng(0)
    T, t = 7, 4
    e = RollingSLAM(1, T, every=10**6)
    R = np.eye(3)
    e.reset(np.ones(1, dtype=bool), R[None], np.zeros((1, 3)))
    Rs, os_, cs = [], [], []
    for k in range(T - 1):
        R = exp_so3(rng.normal(0, 0.05 * (k + 1), 3)) @ R  # growing, turning steps
        o = rng.normal(0, 1e-3, 3)
        c = rng.normal(0, 0.02, (2, 3))
        e.update(R[None], o[None], c[None, 0], c[None, 1], [True])
        Rs.append(R), os_.append(o), cs.append(c)
    assert e.corrections[0] == 0 and not e.has_map[0]
    np.testing.assert_allclose(e.offset[0], 0.0)
    a = np.cumsum([rotation_angle_between(Rs[0][None], np.eye(3)[None])[0]] + [
        rotation_angle_between(Rs[k][None], Rs[k - 1][None])[0] for k in range(1, T - 1)])
    change = np.array([0.02, -0.01, 0.03, 1e-3, -2e-3, 5e-4])
    points_before = e.points.copy()
    e._spread(np.array([0]), np.array([t]), change[None])
    for tau in range(T - 1):
        if tau > t:
            np.testing.assert_array_equal(e.offset[0, tau], 0.0)
            np.testing.assert_array_equal(e.points[0, tau], points_before[0, tau])
            continue
        G = Rs[tau] @ Rs[t].T
        w = a[tau] / a[t]
        want = w * np.concatenate([G @ change[:3], G @ change[3:]])
        np.testing.assert_allclose(e.offset[0, tau], want, atol=1e-15)
        Rt = exp_so3(want[:3][None])[0] @ Rs[tau]
        ot = os_[tau] + want[3:]
        np.testing.assert_allclose(e.points[0, tau], (cs[tau] - ot) @ Rt, atol=1e-15)
    assert not np.allclose(a / a[t], np.arange(1, T) / (t + 1))  # w is not linear in τ here


def test_hermite_rows_hold_on_a_band_limited_body_and_recover_it():
    """On a random degree-3 star body the radius and normal rows (hermite_design) hold at its
    surface points with the normal by central differences of F = |x| − ρ(x̂) (an independent
    derivation; its error ≈ 1e-12 m here), and least squares on 12 points' rows recovers the 16
    coefficients (36 equations; radii alone would need 16 well-spread points).  A flipped sign
    or a missing 1/cos v in the derivative rows is off by ~1e-3 m."""
    rng = np.random.default_rng(1)
    f = np.concatenate([[0.03 * np.sqrt(4 * np.pi)], rng.normal(0, 1.5e-3, 15)])
    d = rng.normal(size=(12, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    rho = real_sph_harm(3, np.arctan2(d[:, 1], d[:, 0]), np.arcsin(d[:, 2])).value @ f
    x = rho[:, None] * d
    _, N = surface_residual_and_normal(f[None], x[None])
    X, y = hermite_design(x, N[0], 3)
    assert np.abs(y[:, 1:]).max() > 5e-4  # the derivative rows are not trivially zero
    np.testing.assert_allclose(np.einsum("mkp,p->mk", X, f), y, rtol=0, atol=1e-9)
    sol = np.linalg.lstsq(X.reshape(-1, 16), y.reshape(-1), rcond=None)[0]
    np.testing.assert_allclose(sol, f, rtol=0, atol=1e-8)


def test_known_map_beats_dead_reckoning_against_the_true_pose(placed_ellipsoid):
    """The cigar at one reading per step (dead reckoning drifts 0.35 rad mean at 100 steps),
    Nano17, 8 seeded episodes × 100 random steps, the joint estimate with its map fixed to the
    body's degree-12 fit in the estimate's frame (σ ≥ 1 mm), fed the env's dead reckoning.

    Measured (benchmarks/diagnose_map_error.py part 4): dead reckoning 0.348 mean, the joint
    estimate 0.133.  Asserted: mean and median below 0.6× dead reckoning's — no update
    (ratio 1), or one with its gain's sign flipped (it moves away from the map), fails."""
    n, steps = 8, 100
    f6 = placed_ellipsoid(CIGAR, np.eye(3), np.zeros(3), 6)
    obj = RollingObject("cigar", "ellipsoids", Ellipsoid(CIGAR), CIGAR, f6, max(CIGAR), True)
    physics = AnalyticPhysics(n, [obj])
    core = RollingCore(TaskConfig(dt=DT, max_steps=steps + 1), physics, objects_named=True,
                       privileged=False, sensing=SensingConfig(sensor_rate=1 / DT),
                       shape_degree=4, sensor_noise=noise_model("nano17"))
    rows = np.arange(n)
    core.seed(rows, rows)
    core.reset(rows)
    s = core.sensing
    R0 = physics.rotation().copy()
    shift = physics.position() - s.pose.o
    e = RollingSLAM(n, steps, revisit=1, every=10**6)
    e.reset(np.ones(n, dtype=bool), s.pose.R, s.pose.o)
    e.f[:] = [placed_ellipsoid(CIGAR, R0[b], shift[b], 12) for b in rows]
    e.has_map[:] = True
    rng = np.random.default_rng(0)
    for _ in range(steps):
        count = s.stats.count.copy()
        core.step(rng.uniform(-1, 1, (n, 2)))
        e.update(s.pose.R, s.pose.o, s.upper, s.lower, s.stats.count > count)
    assert not physics.singular().any()
    Rt = physics.rotation() @ np.swapaxes(R0, 1, 2)
    alone = rotation_angle_between(s.pose.R, Rt)
    joint = rotation_angle_between(e.R, Rt)
    assert alone.mean() > 0.1, alone  # dead reckoning does drift here
    assert np.all(e.corrections > steps // 2), e.corrections
    assert joint.mean() < 0.6 * alone.mean(), (joint, alone)
    assert np.median(joint) < 0.6 * np.median(alone), (joint, alone)
