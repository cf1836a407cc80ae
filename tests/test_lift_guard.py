"""The carriage guard (``max_lift_change``): the plate's lift rate, the limited action, the env."""

import gymnasium as gym
import numpy as np
import pytest
from scipy.optimize import minimize

import rollrl  # noqa: F401  (registers the envs)
from rollrl.dynamics import limit_lift_change
from rollrl.errors import InvalidInputError
from rollrl.evaluation import evaluate
from rollrl.evaluation.suites import get_suite
from rollrl.geometry import Ellipsoid
from rollrl.geometry.so3 import matrix_to_quat, random_rotations
from rollrl.kinematics.plates import Plates

AXES = np.array([0.045, 0.025, 0.015])
SPEED = 0.1


def _width(R):
    """The ellipsoid's width along e_z by hand: support function 2·√(nᵀ diag(a²) n), n = Rᵀe_z."""
    n = np.einsum("bji,j->bi", R, [0.0, 0.0, 1.0])
    return 2.0 * np.sqrt(np.einsum("bi,i,bi->b", n, AXES**2, n))


def test_the_guards_lift_rate_is_the_plates_models_gap_rate_by_finite_differences():
    """v_z = −max_speed·a·u, u = d_xy/d_z (what the guard limits) against a central difference
    of the gap along the plates model's own rollout (a driftless system: −v runs it back)."""
    rng = np.random.default_rng(4)
    plates = Plates(Ellipsoid(AXES))
    q = matrix_to_quat(random_rotations(20, rng))
    x = np.concatenate([plates.initial_state(orientation=qi) for qi in q])
    a = rng.uniform(-1, 1, (20, 2))
    top, bot = plates.contacts(x)
    d = top - bot
    keep = d[:, 2] > 0.3 * np.linalg.norm(d, axis=1)  # away from the singular axes
    x, a, d = x[keep], a[keep], d[keep]
    u = d[:, :2] / d[:, 2:]
    lift = -SPEED * np.einsum("bi,bi->b", a, u)
    h = 1e-5
    g_plus = _width(plates.step(x, SPEED * a, h)[:, :9].reshape(-1, 3, 3))
    g_minus = _width(plates.step(x, -SPEED * a, h)[:, :9].reshape(-1, 3, 3))
    fd = (g_plus - g_minus) / (2 * h)
    # central difference: O(h²·g''') ≈ 1e-10 m/s; round-off ≈ ε·g/h ≈ 1e-12 m/s
    np.testing.assert_allclose(fd, lift, rtol=0, atol=1e-8)
    assert np.abs(lift).max() > 0.01  # the test has tilted axes, not only upright ones
    np.testing.assert_allclose(plates.rates(x, SPEED * a)["gdot"], lift, rtol=1e-12, atol=1e-15)


def _nearest_by_slsqp(a, prev, u, limit):
    res = minimize(lambda z: np.sum((z - a) ** 2), x0=prev, jac=lambda z: 2 * (z - a),
                   bounds=[(-1, 1), (-1, 1)], method="SLSQP", options={"ftol": 1e-14},
                   constraints=[{"type": "ineq", "fun": lambda z: limit - z @ u,
                                 "jac": lambda z: -u}])
    assert res.success
    return res.x


def test_the_limited_action_is_the_nearest_one_that_obeys_the_limit():
    rng = np.random.default_rng(7)
    B = 300
    a = rng.uniform(-1, 1, (B, 2))
    prev = rng.uniform(-1, 1, (B, 2))
    d = np.concatenate([rng.normal(0, 0.03, (B, 2)), rng.uniform(0.01, 0.06, (B, 1))], axis=1)
    delta = 0.02
    out = limit_lift_change(a, prev, d, SPEED, delta)
    u = d[:, :2] / d[:, 2:]
    limit = np.einsum("bi,bi->b", prev, u) + delta / SPEED
    assert np.all(np.abs(out) <= 1.0)
    # the limit holds (to the round-off of a·u, |u| up to ~20)
    assert np.all(np.einsum("bi,bi->b", out, u) <= limit + 1e-12 * (1 + np.abs(limit)))
    obeys = np.einsum("bi,bi->b", a, u) <= limit
    assert 30 < obeys.sum() < B - 30  # both kinds are tested
    np.testing.assert_array_equal(out[obeys], a[obeys])
    for i in np.flatnonzero(~obeys):
        ref = _nearest_by_slsqp(a[i], prev[i], u[i], limit[i])
        # the QP's optimum is unique (strictly convex): SLSQP reaches it to ~1e-7
        assert np.linalg.norm(out[i] - a[i]) <= np.linalg.norm(ref - a[i]) + 1e-9
        np.testing.assert_allclose(out[i], ref, atol=1e-6)


def test_the_limit_on_the_plate_speed_and_its_edge_cases():
    # an upright axis (a sphere, or a body standing straight) is never limited
    a = np.array([[1.0, -1.0]])
    np.testing.assert_array_equal(
        limit_lift_change(a, np.zeros((1, 2)), [[0.0, 0.0, 0.05]], SPEED, 1e-4), a)
    # a lost contact (d_z ≤ 0) leaves the action alone
    np.testing.assert_array_equal(
        limit_lift_change(a, np.zeros((1, 2)), [[0.02, 0.0, -0.01]], SPEED, 1e-4), a)
    # d_xy/d_z = 0.5 along x: from rest a turn down (a·u > 0) by at most 0.01 m/s: a_x ≤ 0.2
    out = limit_lift_change([[1.0, 1.0]], [[0.0, 0.0]], [[0.02, 0.0, 0.04]], SPEED, 0.01)
    np.testing.assert_allclose(out, [[0.2, 1.0]], atol=1e-15)
    # rising at 0.05 m/s (a_prev·u = −0.5): stopping at once is a 0.05 m/s turn down
    out = limit_lift_change([[0.0, 0.0]], [[-1.0, 0.0]], [[0.02, 0.0, 0.04]], SPEED, 0.01)
    np.testing.assert_allclose(out, [[-0.8, 0.0]], atol=1e-15)
    for kw, says in (({"max_change": 0.0}, "max_change"), ({"max_speed": -1.0}, "max_speed")):
        args = {"max_speed": SPEED, "max_change": 0.01, **kw}
        with pytest.raises(InvalidInputError, match=says):
            limit_lift_change(a, np.zeros((1, 2)), [[0.0, 0.0, 0.05]], **args)
    with pytest.raises(InvalidInputError, match="previous"):
        limit_lift_change(a, np.zeros((2, 2)), [[0.0, 0.0, 0.05]], SPEED, 0.01)
    with pytest.raises(InvalidInputError, match="action"):
        limit_lift_change([[np.nan, 0.0]], np.zeros((1, 2)), [[0.0, 0.0, 0.05]], SPEED, 0.01)


@pytest.mark.parametrize("privileged", [False, True])
def test_the_env_executes_the_limited_action_at_the_axis_the_gripper_knows(privileged):
    delta = 0.01
    kw = {"object_set": "ellipsoids", "split": "test", "privileged": privileged}
    env = gym.make("rollrl/PlateRoll-v0", max_lift_change=delta, **kw)
    ref = gym.make("rollrl/PlateRoll-v0", **kw)
    core = env.unwrapped.core
    rng = np.random.default_rng(2)
    _, info = env.reset(seed=5)
    ref.reset(seed=5)
    prev = np.zeros(2)
    limited = 0
    for _ in range(25):
        raw = rng.uniform(-1, 1, 2)
        d = core.contact_axis()[0].copy()
        if privileged:
            c_top, c_bot = core.physics.contacts()
            np.testing.assert_array_equal(d, (c_top - c_bot)[0])
        else:  # the located axis, not the truth
            np.testing.assert_array_equal(d, core.sensing.upper[0] - core.sensing.lower[0])
        want = limit_lift_change(raw[None], prev[None], d[None], SPEED, delta)[0]
        *_, terminated, truncated, info = env.step(raw)
        np.testing.assert_array_equal(info["action"], want)
        u = d[:2] / d[2]
        assert -SPEED * want @ u >= -SPEED * prev @ u - delta - 1e-12
        limited += not np.array_equal(want, raw)
        # the same executed action in the unguarded env gives the same step
        *_, info_ref = ref.step(want)
        np.testing.assert_array_equal(info["orientation"], info_ref["orientation"])
        prev = want
        if terminated or truncated:
            break
    assert limited >= 3  # random actions on ellipsoids do ask for sudden turns
    assert "action" not in info_ref


def test_a_ball_is_never_limited():
    env = gym.make("rollrl/PlateBall-v0", max_lift_change=1e-6)
    env.reset(seed=0)
    for a in ([1.0, -1.0], [-1.0, 1.0], [0.3, 0.9]):
        *_, info = env.step(np.array(a, dtype=np.float32))
        np.testing.assert_allclose(info["action"], a, atol=1e-7)


def test_eval_takes_env_arguments_but_not_the_suites_task(tmp_path):
    results, _ = evaluate(compare=["random"], suite="plateroll-test", episodes=1,
                          env={"max_lift_change": 0.03}, out=tmp_path / "ev", progress=False)
    assert results["env_overrides"] == {"max_lift_change": 0.03}
    suite = get_suite("plateroll-test")
    assert suite.override(None, {"max_lift_change": 0.03}).task.max_lift_change == 0.03
    with pytest.raises(InvalidInputError, match="'max_steps' is pinned by suite"):
        evaluate(compare=["random"], suite="plateroll-test", episodes=1,
                 env={"max_steps": 5}, out=tmp_path / "ev2", progress=False)
    with pytest.raises(InvalidInputError, match="unknown argument 'max_lift'"):
        suite.override(None, {"max_lift": 0.03})
    with pytest.raises(InvalidInputError, match="max_lift_change must be None or a finite"):
        suite.override(None, {"max_lift_change": "fast"})
    assert not (tmp_path / "ev2").exists()


def _mujoco_task(task: int, friction: float, **env):
    """The former headline agent on plateroll-mujoco-test's task, MuJoCo's μ = ``friction``."""
    import dataclasses
    from pathlib import Path

    from rollrl.envs.mujoco_config import MuJoCoGripperConfig
    from rollrl.training import load_agent

    run = Path(__file__).resolve().parents[1] / "checkpoints/ablations/plateroll-short-seed0"
    agent = load_agent(run)
    suite = get_suite("plateroll-mujoco-test")
    own = suite.override(agent.config.env.config, env)
    e = gym.make(suite.env_id, config=suite.env_config(own))
    physics = e.unwrapped.core.physics
    base = MuJoCoGripperConfig()
    physics.config = dataclasses.replace(base, friction=(friction, *base.friction[1:]))
    seed, options = suite.episode(task, len(e.unwrapped.core.objects))
    obs, info = e.reset(seed=seed, options=options)
    steps = 0
    while True:
        a, _ = agent.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = e.step(a)
        steps += 1
        if terminated or truncated:
            return info, steps


def test_in_mujoco_the_guard_keeps_the_contact_that_a_sudden_turn_down_loses():
    """Task 3 at twice the friction (so the cone is not what fails): the former headline agent's
    second action turns the rising plate down; the 0.5 kg carriage under 5 N cannot follow and
    the tilted body falls away (docs/results.md, *In MuJoCo physics*).  With the carriage
    guard the same agent completes the task."""
    info, steps = _mujoco_task(3, 2.0)
    assert info["singular"] and not info["is_success"] and steps <= 3
    info, steps = _mujoco_task(3, 2.0, max_lift_change=0.03)
    assert info["is_success"] and not info["singular"]
