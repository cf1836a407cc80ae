"""Issue 13: the shape in the world frame, the wide object families, the asymmetric critic."""

import pathlib

import numpy as np
import pytest
import torch

from rollrl.envs.core import CRITIC_STATE_SIZE, WORLD_DIRECTIONS
from rollrl.envs.objects import (
    HARD_ASPECT,
    HARD_SIZE,
    WIDE_FAMILIES,
    WIDE_LONG_AXIS,
    WIDE_MAX_ASPECT,
    WIDE_MIN_AXIS,
    aspect_ratio,
    is_hard,
    min_radius,
    object_set,
)
from rollrl.envs.plate_roll import PlateRollEnv
from rollrl.evaluation.suites import SUITES
from rollrl.geometry import StarSurface
from rollrl.geometry.charts import direction_parameters
from rollrl.geometry.harmonics import real_sph_harm, sphere_quadrature
from rollrl.geometry.radial import harmonic_radius, shape_operator
from rollrl.geometry.so3 import quat_to_matrix

ELL = 0.03  # the env's length scale ℓ
CONFIGS = pathlib.Path(__file__).resolve().parents[1] / "configs"


# -- geometry --------------------------------------------------------------------------------------
def _ellipsoid_curvatures(a, x):
    """Closed-form Gaussian and mean curvature of the ellipsoid Σ x²/a² = 1 at points x."""
    q = np.sum(x**2 / a**4, axis=-1)
    K = 1.0 / (np.prod(a) ** 2 * q**2)
    H = (np.sum(a**2) - np.sum(x**2, axis=-1)) / (2 * np.prod(a) ** 2 * q**1.5)
    return K, H


def test_shape_operator_matches_the_ellipsoid_in_closed_form_poles_included():
    a = np.array([0.02, 0.03, 0.045])
    rng = np.random.default_rng(0)
    d = np.vstack([rng.normal(size=(40, 3)), np.eye(3), -np.eye(3)])  # body axes = chart poles
    c, S = shape_operator(lambda p: 1 / np.sqrt(np.sum((p / a) ** 2, axis=-1)), d)
    np.testing.assert_allclose(np.sum(c**2 / a**2, axis=-1), 1.0, atol=1e-12)  # on the surface
    K, H = _ellipsoid_curvatures(a, c)
    ev = np.linalg.eigvalsh(S)
    # Central differences of step h: O(h²) relative truncation, h = 5e-4 → ≲ 1e-6 on this body
    # (ρ's derivatives are within (a_max/a_min)² ≈ 5 of ρ); a wrong factor 2 or sign is O(1).
    np.testing.assert_allclose(ev[:, 1] * ev[:, 2], K, rtol=2e-5)
    np.testing.assert_allclose(0.5 * (ev[:, 1] + ev[:, 2]), H, rtol=2e-5)
    n = c / a**2
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    np.testing.assert_allclose(np.einsum("kij,kj->ki", S, n), 0.0, atol=1e-6 * H.max())
    # At the z vertex the principal directions are the x and y axes: c/a², c/b².
    np.testing.assert_allclose(np.diag(S[42]), [a[2] / a[0] ** 2, a[2] / a[1] ** 2, 0.0],
                               rtol=2e-5, atol=1e-6)


def test_shape_operator_agrees_with_the_star_surface_chart():
    rng = np.random.default_rng(1)
    f = np.zeros(25)
    f[0] = 0.03 * np.sqrt(4 * np.pi)
    f[1:] = 0.002 * rng.normal(size=24)
    s = StarSurface(f, 4)
    uv = np.stack([rng.uniform(-np.pi, np.pi, 30), rng.uniform(-1.2, 1.2, 30)], axis=1)
    g = s.geometry(uv)  # the exact jet of the azimuth–elevation chart
    F2 = g.frame[..., :2]
    S_chart = F2 @ g.curvature @ np.swapaxes(F2, 1, 2)
    d = g.point / np.linalg.norm(g.point, axis=1, keepdims=True)
    c, S = shape_operator(lambda p: harmonic_radius(np.tile(f, (30, 1)), p), d)
    np.testing.assert_allclose(c, g.point, atol=1e-15)
    np.testing.assert_allclose(S, S_chart, atol=2e-5 * np.abs(S_chart).max())


def test_harmonic_radius_is_the_series_row_by_row():
    rng = np.random.default_rng(2)
    F = 0.002 * rng.normal(size=(3, 16))
    F[:, 0] = 0.03 * np.sqrt(4 * np.pi)
    d = rng.normal(size=(3, 5, 3))
    uv = direction_parameters(d / np.linalg.norm(d, axis=-1, keepdims=True))
    want = [StarSurface(F[k], 3).radius(uv[k, :, 0], uv[k, :, 1]) for k in range(3)]
    np.testing.assert_allclose(harmonic_radius(F, d), np.array(want), rtol=1e-13)


# -- the observation fields ------------------------------------------------------------------------
def _rolled(privileged, object_set="star", steps=40, seed=0, **kw):
    core = PlateRollEnv.build_core(4, object_set=object_set, privileged=privileged,
                                   world_shape=True, critic_state=True, **kw)
    core.seed(np.arange(4), seed + np.arange(4))
    core.reset(np.arange(4))
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        core.step(rng.uniform(-1, 1, (4, 2)))
    return core


def _true_radius_world(core, degree=None):
    """ρ of each sub-env's true body along Rᵀd_k (true rotation), from its own coefficients."""
    R = core.physics.rotation()
    out = []
    for b in range(core.num_envs):
        o = core.objects[core.physics.object_index[b]]
        f = o.coefficients if degree is None else o.coefficients[: (degree + 1) ** 2]
        dirs = WORLD_DIRECTIONS @ R[b]  # rows Rᵀd_k
        uv = direction_parameters(dirs)
        N = int(np.sqrt(f.shape[0])) - 1
        out.append(real_sph_harm(N, uv[:, 0], uv[:, 1]).value @ f)
    return np.array(out)


def test_privileged_world_shape_is_the_true_body_after_the_true_rotation():
    core = _rolled(True)
    obs = core.observe().astype(np.float64)
    L = core.layout
    got = obs[:, L.slices["shape_world"]] * ELL
    # float32 observations: 6e-8 relative.
    np.testing.assert_allclose(got, _true_radius_world(core, degree=4), rtol=3e-7)
    # The critic's copy is the full-degree body (degree 4: the same here).
    n = len(WORLD_DIRECTIONS)
    crit = obs[:, L.slices["critic_state"]]
    np.testing.assert_allclose(crit[:, 13:13 + n] * ELL, _true_radius_world(core), rtol=3e-7)


def test_privileged_contact_curvature_is_the_true_shape_operator_in_the_plate_plane():
    core = _rolled(True)
    obs = core.observe().astype(np.float64)
    got = obs[:, core.layout.slices["contact_curvature"]].reshape(4, 2, 3)
    R = core.physics.rotation()
    o = core.physics.position()
    for b, contact in enumerate(zip(*core.physics.contacts(), strict=True)):
        body = core.objects[core.physics.object_index[b]]
        for i, c in enumerate(contact):
            x = R[b].T @ (c - o[b])
            g = body.surface.geometry(direction_parameters(x)[None])  # exact chart jet
            np.testing.assert_allclose(g.point[0], x, atol=1e-9)  # the contact is on the body
            # The plates touch where the normal is ±e_z: the plane of the field is tangent.
            assert abs(abs((R[b] @ g.normal[0])[2]) - 1.0) < 1e-6
            F2 = g.frame[0][:, :2]
            S = R[b] @ F2 @ g.curvature[0] @ F2.T @ R[b].T
            want = ELL * np.array([S[0, 0], S[0, 1], S[1, 1]])
            np.testing.assert_allclose(got[b, i], want, atol=2e-5 * np.abs(want).max())


def test_sensing_world_shape_is_the_truth_within_the_fit_and_pose_error():
    core = _rolled(False, steps=60, shape_every=5)
    obs = core.observe().astype(np.float64)
    L = core.layout
    got = obs[:, L.slices["shape_world"]] * ELL
    want = _true_radius_world(core)
    s = core.sensing
    q = sphere_quadrature(24)
    Y = real_sph_harm(4, q.u, q.v).value
    dirs = np.stack([np.cos(q.v) * np.cos(q.u), np.cos(q.v) * np.sin(q.u), np.sin(q.v)], -1)
    misses = 0
    for b in range(4):
        body = core.objects[core.physics.object_index[b]]
        R0 = core.R_start[b]
        # Fit error: the reconstruction against the true body in the estimate's frame (R₀ body).
        fit = Y @ s.coefficients[b]
        uvb = direction_parameters(dirs @ R0)  # R₀ᵀ d
        true_est = real_sph_harm(4, uvb[:, 0], uvb[:, 1]).value @ body.coefficients
        e_fit = np.abs(fit - true_est).max()
        # Pose error: θ of R̂ R₀ Rᵀ moves a direction by ≤ θ; ρ changes by ≤ |∇ρ|_max θ.
        theta = np.linalg.norm(obs[b, L.slices["critic_state"]][10:13])
        g = body.surface.geometry(np.stack([q.u, q.v], -1))
        grad = np.linalg.norm(g.point, axis=-1) * np.tan(np.arccos(np.clip(np.sum(
            g.normal * g.point / np.linalg.norm(g.point, axis=-1, keepdims=True), -1), -1, 1)))
        tol = 1.05 * (e_fit + grad.max() * theta) + 1e-6 * body.max_radius
        assert np.abs(got[b] - want[b]).max() <= tol, (b, np.abs(got[b] - want[b]).max(), tol)
        # Not vacuous: the reconstruction left in the estimate's frame (ρ̂(d_k), the frame the
        # ``shape`` field has) is outside the bound.
        uvw = direction_parameters(WORLD_DIRECTIONS)
        unrotated = real_sph_harm(4, uvw[:, 0], uvw[:, 1]).value @ s.coefficients[b]
        misses += np.abs(unrotated - want[b]).max() > tol
    assert misses >= 2


def test_critic_state_holds_the_truth_and_the_estimate_error():
    core = _rolled(False, object_set="ellipsoids", steps=20)
    obs = core.observe().astype(np.float64)
    crit = obs[:, core.layout.slices["critic_state"]]
    assert crit.shape[1] == CRITIC_STATE_SIZE
    np.testing.assert_allclose(np.linalg.norm(crit[:, :3], axis=1), core.error, rtol=1e-6)
    q = crit[:, 3:7]
    R_goal_Rt = core.R_goal @ np.swapaxes(core.physics.rotation(), 1, 2)
    np.testing.assert_allclose(quat_to_matrix(q / np.linalg.norm(q, axis=1, keepdims=True)),
                               R_goal_Rt, atol=1e-6)
    c_top, c_bot = core.physics.contacts()
    np.testing.assert_allclose(crit[:, 7:10], (c_top - c_bot) / ELL, rtol=1e-6, atol=1e-6)
    # The estimate's error angle: R̂ R₀ Rᵀ.
    E = core.sensing.pose.R @ core.R_start @ np.swapaxes(core.physics.rotation(), 1, 2)
    theta = np.arccos(np.clip((np.trace(E, axis1=1, axis2=2) - 1) / 2, -1, 1))
    np.testing.assert_allclose(np.linalg.norm(crit[:, 10:13], axis=1), theta, atol=1e-6)
    assert core.actor_size == core.layout.size - CRITIC_STATE_SIZE


def test_world_fields_need_a_body():
    from rollrl.envs.core import RollingCore
    from rollrl.envs.plate_ball import PlateBallEnv
    from rollrl.errors import InvalidInputError

    ball = PlateBallEnv.build_core(1)
    with pytest.raises(InvalidInputError, match="world_shape and critic_state"):
        RollingCore(ball.task, ball.physics, objects_named=False, privileged=False,
                    sensing=None, shape_degree=None, world_shape=True)



@pytest.mark.parametrize("privileged", [False, True])
def test_observed_degree_keeps_the_leading_coefficients_of_the_same_fit(privileged):
    # Degree 4 fitted, degree 0 observed: the same rollout (the observation does not act on the
    # physics or the fit), the same world fields, and ``shape`` the fit's first coefficient.
    full = _rolled(privileged, shape_degree=4)
    size = _rolled(privileged, shape_degree=4, shape_observed_degree=0)
    Lf, Ls = full.layout, size.layout
    assert Ls.slices["shape"].stop - Ls.slices["shape"].start == 1
    assert Lf.size - Ls.size == 24
    np.testing.assert_array_equal(size.physics.rotation(), full.physics.rotation())
    of, os_ = full.observe(), size.observe()
    for name in ("orientation_error", "contact_axis", "coverage", "shape_world",
                 "contact_curvature", "critic_state"):
        np.testing.assert_array_equal(os_[:, Ls.slices[name]], of[:, Lf.slices[name]])
    np.testing.assert_array_equal(os_[:, Ls.slices["shape"]], of[:, Lf.slices["shape"]][:, :1])
    # Not the degree-0 fit: a sensing fit at degree 4 is the regularized least squares of
    # all 25, whose constant term differs from the 1-coefficient fit's mean radius.
    if not privileged:
        zero = _rolled(False, shape_degree=0)
        assert not np.array_equal(zero.sensing.coefficients[:, 0],
                                  size.sensing.coefficients[:, 0])


def test_observed_degree_above_the_fit_is_an_error_naming_it():
    from rollrl.errors import InvalidInputError

    with pytest.raises(InvalidInputError, match=r"shape_observed_degree.*at most shape_degree"):
        PlateRollEnv(shape_degree=2, shape_observed_degree=3)
    with pytest.raises(InvalidInputError, match="shape_observed_degree"):
        PlateRollEnv(shape_observed_degree=-1)


# -- the object families ---------------------------------------------------------------------------
def test_wide_families_ranges_and_disjoint_splits():
    train, test = object_set("wide", "train"), object_set("wide", "test")
    assert len(train) == 6 * 32 and len(test) == 6 * 8
    names = {o.name for o in train}
    assert not names & {o.name for o in test}
    train_f = {o.coefficients.tobytes() for o in train}
    assert not train_f & {o.coefficients.tobytes() for o in test}  # no body in both
    # The mixed set is the first part of "wide" family by family (its bodies are unchanged).
    mixed = {o.name for o in object_set("mixed", "train")}
    assert mixed <= names
    for o in (*train, *test):
        if o.family not in WIDE_FAMILIES:
            continue
        assert aspect_ratio(o) <= WIDE_MAX_ASPECT * 1.0001
        if o.family == "ellipsoids-wide":
            assert min(o.semi_axes) >= WIDE_MIN_AXIS
            assert WIDE_LONG_AXIS[0] <= max(o.semi_axes) <= WIDE_LONG_AXIS[1]
        else:  # projected bodies: ρ within the axes' range up to the projection's ripple
            assert min_radius(o) >= 0.9 * WIDE_MIN_AXIS
            assert o.max_radius <= 1.05 * WIDE_LONG_AXIS[1]
    asp = [aspect_ratio(o) for o in train if o.family == "ellipsoids-wide"]
    assert max(asp) > 3.0  # the family does reach elongated bodies


def test_hard_set_and_suite():
    hard = object_set("hard", "test", 64)
    wide = object_set("wide", "test", 64)
    assert [o.name for o in hard] == [o.name for o in wide if is_hard(o)]
    for o in hard:
        assert (aspect_ratio(o) >= HARD_ASPECT or min_radius(o) < HARD_SIZE[0]
                or o.max_radius > HARD_SIZE[1])
    assert sum(aspect_ratio(o) >= HARD_ASPECT for o in hard) >= 20
    suite = SUITES["plateroll-test-hard"]
    assert suite.episodes >= 200 and suite.config.objects.object_set == "hard"
    assert suite.config.objects.split == "test"


# -- the asymmetric actor–critic -------------------------------------------------------------------
def test_asymmetric_actor_ignores_the_critic_state_and_the_critic_uses_it(tmp_path):
    from stable_baselines3 import PPO

    from rollrl.envs import make_vec_env
    from rollrl.training.policies import AsymmetricActorCriticPolicy

    venv = make_vec_env("rollrl/PlateRoll-v0", 2, seed=0, object_set="ellipsoids",
                        world_shape=True, critic_state=True)
    n = venv.core.actor_size
    model = PPO(AsymmetricActorCriticPolicy, venv, n_steps=8, batch_size=16,
                policy_kwargs={"actor_size": n, "net_arch": [16, 16]}, seed=0, device="cpu")
    obs = torch.as_tensor(venv.reset())
    other = obs.clone()
    other[:, n:] += torch.randn_like(other[:, n:])
    pol = model.policy
    with torch.no_grad():
        for a, b in ((obs, other),):
            da, db = pol.get_distribution(a), pol.get_distribution(b)
            torch.testing.assert_close(da.distribution.mean, db.distribution.mean, rtol=0, atol=0)
            assert not torch.allclose(pol.predict_values(a), pol.predict_values(b))
        changed = obs.clone()
        changed[:, :n] += 0.5  # the actor does see its own columns
        assert not torch.allclose(pol.get_distribution(changed).distribution.mean,
                                  pol.get_distribution(obs).distribution.mean)
    # Training keeps it so: no gradient reaches the actor from the critic columns.
    model.learn(32)
    with torch.no_grad():
        torch.testing.assert_close(pol.get_distribution(obs).distribution.mean,
                                   pol.get_distribution(other).distribution.mean, rtol=0, atol=0)
    venv.close()


def test_asymmetric_config_needs_the_critic_state(tmp_path):
    from rollrl.training import ConfigError, load_config

    base = CONFIGS / "plateroll_wide_world_asym.yaml"
    ok = load_config(base)
    assert ok.policy.asymmetric and ok.env.kwargs["critic_state"]
    bad = tmp_path / "bad.yaml"
    bad.write_text(f"inherit: {base}\nenv:\n  kwargs:\n    critic_state: false\n")
    with pytest.raises(ConfigError, match="critic_state: true"):
        load_config(bad)
    rec = tmp_path / "rec.yaml"
    rec.write_text(f"inherit: {base}\npolicy:\n  recurrent: true\n")
    with pytest.raises(ConfigError, match="asymmetric"):
        load_config(rec)


def test_results_tables_per_family_and_per_body():
    from rollrl.evaluation.headtohead import PER_BODY_ROWS, markdown_table

    def row(per_body):
        return {"success_rate": 0.5, "final_error_median": 0.1, "final_error_p90": 0.2,
                "plate_travel_median": 0.1, "steps_median": 10, "decision_time_ms_median": 1,
                "decision_time_ms_max_median": 1, "episode_time_s_median": 1,
                "per_body": per_body}

    bodies = {"eggs/test/0": {"success_rate": 1.0, "final_error_median": 0.05, "episodes": 3},
              "eggs/test/1": {"success_rate": 0.0, "final_error_median": 0.5, "episodes": 1},
              "star/test/0": {"success_rate": 0.5, "final_error_median": 0.1, "episodes": 2}}
    results = {"suite": "s", "episodes": 6, "description": "d",
               "contenders": {"agent": row(bodies)}}
    md = markdown_table(results)
    assert "| eggs | 2 | 0.750 |" in md  # (3·1 + 1·0)/4 episodes
    assert "| star | 1 | 0.500 |" in md
    assert "| eggs/test/1 | 0.00 / 0.5 |" in md
    many = {f"star/test/{i}": bodies["star/test/0"] for i in range(PER_BODY_ROWS + 1)}
    md = markdown_table({**results, "contenders": {"agent": row({**many, **bodies})}})
    assert "Per family" in md and "Per body" not in md


def test_world_shape_truth_is_the_true_body_while_the_rest_is_sensing():
    core = _rolled(False, steps=30, world_shape_truth=True)
    obs = core.observe().astype(np.float64)
    L = core.layout
    n = len(WORLD_DIRECTIONS)
    # The true body at its full degree after the true rotation (float32 observations).
    np.testing.assert_allclose(obs[:, L.slices["shape_world"]] * ELL, _true_radius_world(core),
                               rtol=3e-7)
    # The curvature at the true contacts: the critic's copy of the same truth, bit for bit.
    crit = obs[:, L.slices["critic_state"]]
    np.testing.assert_array_equal(obs[:, L.slices["contact_curvature"]], crit[:, 13 + n:])
    # The rest is still sensing: the contact axis is the located one, not the true one.
    c_top, c_bot = core.physics.contacts()
    s = core.sensing
    np.testing.assert_allclose(obs[:, L.slices["contact_axis"]],
                               (s.upper - s.lower) / ELL, rtol=1e-6, atol=1e-6)
    assert np.abs(obs[:, L.slices["contact_axis"]] - (c_top - c_bot) / ELL).max() > 1e-5
    # Without the flag the same rollout observes the reconstruction, which is not the truth.
    plain = _rolled(False, steps=30).observe().astype(np.float64)
    assert np.abs(plain[:, L.slices["shape_world"]] * ELL - _true_radius_world(core)).max() \
        > 1e-4


def test_world_shape_truth_needs_world_shape():
    from rollrl.envs.plate_roll import PlateRollConfig
    from rollrl.errors import InvalidInputError

    with pytest.raises(InvalidInputError, match=r"world_shape_truth=True .*world_shape=False"):
        PlateRollConfig.from_kwargs(world_shape_truth=True)
