"""Shape fits from contacts and their normals: the ellipsoid's support map and support harmonics."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rollrl  # noqa: F401  (registers the envs)
from rollrl.errors import InvalidInputError
from rollrl.geometry.charts import direction_parameters
from rollrl.geometry.harmonics import harmonic_series
from rollrl.geometry.so3 import random_rotations
from rollrl.reconstruction.ellipsoid_fit import fit_ellipsoid
from rollrl.reconstruction.quadric import FittedEllipsoid
from rollrl.reconstruction.support_fit import SupportStatistics, fit_support


def _unit(rng, shape):
    n = rng.normal(size=(*shape, 3))
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def _ellipsoid_contacts(rng, B, K):
    """Exact contacts of B random ellipsoids: (x, n, W, m)."""
    a = rng.uniform(0.01, 0.05, size=(B, 3))
    R = random_rotations(B, rng)
    W = R @ (a[:, :, None] ** 2 * np.swapaxes(R, 1, 2))
    m = rng.normal(scale=0.004, size=(B, 3))
    n = _unit(rng, (B, K))
    Wn = np.einsum("bij,bkj->bki", W, n)
    x = m[:, None] + Wn / np.sqrt(np.einsum("bki,bki->bk", n, Wn))[..., None]
    return x, n, W, m


def test_the_ellipsoid_fit_recovers_an_ellipsoid_from_its_contacts():
    rng = np.random.default_rng(0)
    x, n, W, m = _ellipsoid_contacts(rng, 5, 30)
    fit = fit_ellipsoid(x, n, prior_weight=1e-8)
    # A weak prior (1e-8 of a contact per parameter) biases the fit by ~1e-8 relative.
    scale = np.abs(W).max(axis=(1, 2))
    assert np.all(np.abs(fit.shape - W).max(axis=(1, 2)) < 1e-6 * scale)
    np.testing.assert_allclose(fit.center, m, atol=1e-8)
    assert np.all(fit.rms < 1e-8)
    # The FittedEllipsoid's own closed-form support map puts the fitted contacts back.
    for b in range(5):
        s = fit.surface(b)
        assert isinstance(s, FittedEllipsoid)
        np.testing.assert_allclose(s.support_point(n[b]), x[b], atol=1e-8)


def test_one_grasp_of_a_tilted_long_body_gives_its_tilt():
    """The two contacts of a single grasp of a tilted long ellipsoid are not opposite each
    other; the fit reproduces their offset (the friction ratio's cause), a sphere cannot."""
    a = np.array([0.05, 0.02, 0.02])
    t = 0.5  # the long axis 0.5 rad from the horizontal, in the x–z plane
    R = np.array([[np.cos(t), 0, -np.sin(t)], [0, 1, 0], [np.sin(t), 0, np.cos(t)]])
    W = R @ np.diag(a**2) @ R.T
    n = np.array([[[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]])
    x = np.einsum("ij,bkj->bki", W, n) / np.sqrt(W[2, 2])
    offset = x[0, 0] - x[0, 1]  # the contact line
    ratio = np.hypot(offset[0], offset[1]) / offset[2]
    assert ratio > 0.5
    # The prior's pull moves the optimum by about w·r₀ (the prior's gradient over the data's
    # stiffness): 3e-8 m at w = 1e-6.
    fit = fit_ellipsoid(x, n, prior_weight=1e-6)
    s = fit.surface(0).support_point(n[0])
    np.testing.assert_allclose(s, x[0], atol=1e-6)
    d = s[0] - s[1]
    assert abs(np.hypot(d[0], d[1]) / d[2] - ratio) < 1e-3
    # With the default prior it still tilts the right way, by most of the ratio.
    d = np.subtract(*fit_ellipsoid(x, n).surface(0).support_point(n[0]))
    assert d[0] * offset[0] > 0 and np.hypot(d[0], d[1]) / d[2] > 0.5 * ratio


def test_the_ellipsoid_fit_ignores_masked_contacts_and_names_bad_input():
    rng = np.random.default_rng(1)
    x, n, _, _ = _ellipsoid_contacts(rng, 2, 12)
    mask = np.ones((2, 12), dtype=bool)
    mask[:, 8:] = False
    xx, nn = x.copy(), n.copy()
    xx[:, 8:] = np.nan
    nn[:, 8:] = 0.0
    a = fit_ellipsoid(xx, nn, mask)
    b = fit_ellipsoid(x[:, :8], n[:, :8])
    np.testing.assert_array_equal(a.params, b.params)
    empty = fit_ellipsoid(x, n, np.zeros((2, 12), dtype=bool), min_radius=0.01)
    np.testing.assert_allclose(empty.shape, np.broadcast_to(1e-4 * np.eye(3), (2, 3, 3)))
    with pytest.raises(InvalidInputError, match=r"contact \[0, 8\]"):
        fit_ellipsoid(xx, nn)
    with pytest.raises(InvalidInputError, match="prior_weight"):
        fit_ellipsoid(x, n, prior_weight=0.0)
    with pytest.raises(InvalidInputError, match="points and normals"):
        fit_ellipsoid(x[0], n[0])
    with pytest.raises(InvalidInputError, match="mask"):
        fit_ellipsoid(x, n, mask[:, :5])


def _support_point_by_differences(g, n, step=1e-5):
    """s(n) = ∇H(n) for H(x) = |x| h(x/|x|), the 1-homogeneous extension of h, by central
    differences in R³ (independent of the chart's tangent frame)."""

    def H(x):
        r = np.linalg.norm(x, axis=-1)
        d = x / r[..., None]
        uv = direction_parameters(d)
        return r * harmonic_series(g, uv[..., 0], uv[..., 1])[0]

    out = np.empty_like(n)
    for i in range(3):
        e = np.zeros(3)
        e[i] = step
        out[..., i] = (H(n + e) - H(n - e)) / (2 * step)
    return out


def _convex_support_coefficients(rng, degree=3):
    g = np.zeros((degree + 1) ** 2)
    g[0] = 0.03 * np.sqrt(4 * np.pi)
    g[1:] = rng.normal(scale=4e-4, size=g.size - 1)
    return g


def test_the_support_fit_recovers_a_support_function_from_contacts_and_normals():
    rng = np.random.default_rng(2)
    g = _convex_support_coefficients(rng)
    n = _unit(rng, (40,))
    x = _support_point_by_differences(g, n)
    # Central differences of step 1e-5 on a 3 cm body: errors ~1e-12 m; the fit's
    # conditioning over 40 random contacts is O(10), so 1e-9 holds with a wide margin.
    np.testing.assert_allclose(fit_support(x, n, 3, 0.0), g, atol=1e-9)
    # Heights alone need more contacts than unknowns; with the gradients 6 contacts give 18
    # equations for 16 coefficients.
    np.testing.assert_allclose(fit_support(x[:6], n[:6], 3, 0.0), g, atol=1e-8)
    with pytest.raises(InvalidInputError, match="do not determine"):
        fit_support(x[:6], n[:6], 3, 0.0, tangent_weight=0.0)
    # At the poles of the chart (the first reading's normals) the rows stay finite.
    poles = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])
    q = fit_support(_support_point_by_differences(g, poles), poles, 3, 1e-3)
    assert np.all(np.isfinite(q))


def test_streaming_support_statistics_equal_the_batch_fit():
    rng = np.random.default_rng(3)
    g = _convex_support_coefficients(rng)
    n = _unit(rng, (2, 30))
    x = _support_point_by_differences(g, n)
    mask = rng.random((2, 30)) < 0.8
    stats = SupportStatistics(2, 3, tangent_weight=0.5)
    for sl in (slice(0, 10), slice(10, 25), slice(25, 30)):
        xs = np.where(mask[:, sl, None], x[:, sl], np.nan)
        stats.add(xs, n[:, sl], mask[:, sl])
    got = stats.solve(1e-4)
    for b in range(2):
        want = fit_support(x[b][mask[b]], n[b][mask[b]], 3, 1e-4, tangent_weight=0.5)
        np.testing.assert_allclose(got[b], want, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(stats.solve(0.0), np.stack([g, g]), atol=1e-8)
    assert np.all(stats.residual(stats.solve(0.0)) < 1e-9)
    stats.reset([0])
    assert stats.count[0] == 0 and np.all(stats.solve(1e-4)[0] == 0)
    with pytest.raises(InvalidInputError, match="not finite"):
        stats.add(np.full((2, 1, 3), np.nan), n[:, :1])
    with pytest.raises(InvalidInputError, match="lam"):
        stats.solve(-1.0)


def test_a_sensing_env_plans_on_the_ellipsoid_of_its_contacts():
    """planner_shape="ellipsoid": the planner's body is the ellipsoid fitted to the located
    contacts, in the estimate's frame (the world's at the episode start): after some rolling
    its width along every plate normal it has touched is the true body's, turned by the start's
    true orientation, and so is its longest semi-axis."""
    env = gym.make("rollrl/PlateRoll-v0", object_set="ellipsoids", planner_shape="ellipsoid")
    core = env.unwrapped.core
    rng = np.random.default_rng(4)
    for seed in range(20):  # find a long body
        env.reset(seed=seed)
        body = core.objects[core.physics.object_index[0]]
        if max(body.semi_axes) / min(body.semi_axes) > 2.0:
            break
    R0 = core.physics.rotation()[0].copy()
    W = R0 @ np.diag(np.asarray(body.semi_axes) ** 2) @ R0.T  # in the estimate's frame
    first = env.unwrapped.planner_model().surface
    assert isinstance(first, FittedEllipsoid)
    normals = []
    for _ in range(30):
        normals.append(core.sensing.pose.R[0, 2].copy())  # the world's z in the body frame
        _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, size=2))
        if term or trunc:
            break
    fitted = env.unwrapped.planner_model().surface
    assert isinstance(fitted, FittedEllipsoid)
    n = np.array(normals)
    width = np.sum((fitted.support_point(n) - fitted.support_point(-n)) * n, axis=1)
    true = 2 * np.sqrt(np.einsum("ki,ij,kj->k", n, W, n))
    # The pose estimate drifts by < 1 % per radian and the located contacts carry the F/T
    # noise (~0.1 mm on ~40 mm widths): 2 % is several times both; a sphere of the mean width
    # is off by > 10 % on this body.
    np.testing.assert_allclose(width, true, rtol=0.02)
    assert np.ptp(true) / true.mean() > 0.1
    np.testing.assert_allclose(fitted.semi_axes.max(), max(body.semi_axes), rtol=0.05)
    with pytest.raises(InvalidInputError, match="planner_shape"):
        gym.make("rollrl/PlateRoll-v0", planner_shape="mesh")


def test_an_explorations_normals_are_the_bodys_at_its_samples():
    """ExplorationResult.normals: the plate normals in the estimate's frame, so the true body's
    support point of each (mapped into that frame) is the sample's true contact, to the pose
    estimate's drift times the body's largest radius of curvature; and the ellipsoid fitted to
    the samples with their normals is the body."""
    from rollrl.geometry import Ellipsoid
    from rollrl.sensing import explore

    a = np.array([0.035, 0.03, 0.022])
    res = explore(Ellipsoid(a), duration=4.0, dt=0.02, seed=3)
    assert res.normals.shape == res.points.shape
    R0, off = res.reference_rotation, res.reference_offset
    s = Ellipsoid(a).support_point(res.normals @ R0) @ R0.T + off  # n in the true body frame
    tol = (a.max() ** 2 / a.min()) * res.orientation_drift.max() + 1e-9
    assert np.abs(s - res.true_points).max() <= tol
    fit = fit_ellipsoid(res.points[None], res.normals[None], prior_weight=1e-3).surface(0)
    # Noise-free sensing: the samples are off by the drift (≤ 1e-5 rad here, so ~1e-5 of a
    # semi-axis) and the prior of 1e-3 pulls by ~1e-5 (seen: 5e-6); 2e-4 is ten times both.
    assert res.orientation_drift.max() < 1e-5
    np.testing.assert_allclose(np.sort(fit.semi_axes), np.sort(a), rtol=2e-4)


def test_the_replanning_friction_contender_plans_in_the_cone_of_the_fitted_ellipsoid():
    """``continuation-replan-friction`` in a sensing env with ``planner_shape: ellipsoid``: its
    planner re-plans (mode replan), keeps inside μ = FRICTION_MU, and its body is the fitted
    ellipsoid, whose mass the friction check takes from that body (not the true one)."""
    from rollrl.evaluation.contenders import FRICTION_MU, make_contender

    env = gym.make("rollrl/PlateRoll-v0", object_set="ellipsoids", goal_max_angle=1.0,
                   planner_shape="ellipsoid")
    policy = make_contender("continuation-replan-friction", env, horizon_steps=20)
    obs, _ = env.reset(seed=2)
    policy.predict(obs)
    planner = policy.policy.planner
    body = planner.emap.system.surface
    assert policy.policy.mode == "replan"
    assert isinstance(body, FittedEllipsoid)
    g = planner.grasp
    assert g.mu == FRICTION_MU and g.enforce
    assert g.mass == pytest.approx(1000.0 * 4.0 / 3.0 * np.pi * np.prod(body.semi_axes),
                                   rel=0.01)  # the mesh's chord error, ≈ 0.3 %
