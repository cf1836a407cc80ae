"""The rolling envs (rollrl.envs): every registered env checked the same way, the vector envs,
the object sets, the physics backend and its singularity rule, PPO and the in-env planner."""

from __future__ import annotations

import os
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import rollrl  # noqa: F401  (registers the envs)
from rollrl.envs import (
    ENV_IDS,
    AnalyticPhysics,
    GripperPhysics,
    RollingCore,
    RollingObject,
    env_class,
    make_vec_env,
    make_vector_env,
    object_set,
    planner_policy,
)
from rollrl.envs.objects import MIN_CONVEXITY, SPLITS
from rollrl.envs.task import TaskConfig
from rollrl.envs.vector import ENV_CLASSES
from rollrl.errors import InvalidInputError
from rollrl.geometry import Ellipsoid, ShapeBatch
from rollrl.geometry.so3 import geodesic_angle, matrix_to_quat, random_rotations
from rollrl.kinematics.plates import Plates

# The plate envs, in the variants whose observation or reward differ.
CASES = [
    ("rollrl/PlateBall-v0", {}),
    ("rollrl/PlateBall-v0", {"position_goal": True, "goal_max_angle": 1.0}),
    ("rollrl/PlateBall-v0", {"clock_periods": [8, 20], "reward": {"cost_to_go": 5.0}}),
    ("rollrl/PlateRoll-v0", {}),
    ("rollrl/PlateRoll-v0", {"privileged": True, "object_set": "star"}),
    ("rollrl/PlateRoll-v0", {"shape_degree": 0}),
    ("rollrl/PlateRoll-v0", {"world_shape": True, "critic_state": True, "object_set": "wide"}),
    ("rollrl/PlateRoll-v0", {"sensor_noise": {"force_std": 0.02, "torque_std": 2e-4},
                             "position_goal": True}),
    ("rollrl/PlateRollMuJoCo-v0", {"object_set": "ellipsoids"}),
]
# Every registered env: the plate envs and PolyRoll's variants (test_contract_covers_...).
CONTRACT = [*CASES,
            ("rollrl/PolyRoll-v0", {}),
            ("rollrl/PolyRoll-v0", {"object_set": "regular", "goal_rolls": [1, 3]}),
            ("rollrl/PolyRoll-v0", {"object_set": "random", "split": "test"})]


def _ids(cases) -> list[str]:
    return [f"{e.split('/')[1]}{'-' + '-'.join(k) if k else ''}" for e, k in cases]


IDS, CONTRACT_IDS = _ids(CASES), _ids(CONTRACT)
_PLATE_INFO = {"orientation", "goal_orientation", "orientation_error", "is_success",
               "plate_travel", "object_position", "contact_position", "steps", "singular",
               "reward_progress", "reward_action", "reward_success", "reward_singular"}
INFO_KEYS = {
    "rollrl/PlateBall-v0": _PLATE_INFO,
    "rollrl/PlateRoll-v0": _PLATE_INFO,
    "rollrl/PlateRollMuJoCo-v0": _PLATE_INFO,
    "rollrl/PolyRoll-v0": {"final_error", "position_error", "orientation_error", "is_success",
                           "plate_travel", "configuration", "goal", "object", "object_name",
                           "rolls", "steps", "invalid_action", "reward_progress",
                           "reward_success", "reward_invalid", "reward_step"},
}
"""The info entries every step of an env gives."""


def random_action(space, rng: np.random.Generator):
    """A random action: any of a Discrete space's, or a Box's beyond its bounds by 20 %."""
    if isinstance(space, gym.spaces.Discrete):
        return int(rng.integers(space.n))
    return rng.uniform(1.2 * space.low, 1.2 * space.high).astype(space.dtype)


def rollout(env, seed: int, steps: int, action_seed: int = 0):
    """(observations, rewards, terminations, infos) of a random-action rollout with resets."""
    rng = np.random.default_rng(action_seed)
    obs, info = env.reset(seed=seed)
    out = [(obs, 0.0, False, info)]
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(random_action(env.action_space, rng))
        out.append((obs, r, term, info))
        if term or trunc:
            obs, info = env.reset()
            out.append((obs, 0.0, False, info))
    return out


def same_rollouts(a, b) -> None:
    assert len(a) == len(b)
    for (o1, r1, t1, i1), (o2, r2, t2, i2) in zip(a, b, strict=True):
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2 and t1 == t2
        np.testing.assert_equal(i1, i2)


def test_registered():
    for env_id in ENV_IDS:
        assert env_id in gym.registry
        spec = gym.registry[env_id]
        assert isinstance(spec.entry_point, str)
        assert isinstance(spec.vector_entry_point, str) == (env_id in ENV_CLASSES)
    with pytest.raises(InvalidInputError, match="no batched vector env"):
        make_vec_env("rollrl/PlateRollMuJoCo-v0", 2)


@pytest.mark.parametrize("family", ["ellipsoids", "star"])
def test_mujoco_env_agrees_with_the_analytic_env(family):
    """The same actions in both physics: orientations agree to what MuJoCo's soft contacts
    allow (penetration ≈ 50 µm shortens the lever arm by ~0.2 %, plus servo transients)."""
    kw = {"object_set": family, "privileged": True, "max_steps": 30}
    mj, an = gym.make("rollrl/PlateRollMuJoCo-v0", **kw), gym.make("rollrl/PlateRoll-v0", **kw)
    options = {"object": 1, "initial_orientation": [0.9, 0.1, -0.3, 0.2]}
    mj.reset(seed=0, options=options)
    an.reset(seed=0, options=options)
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(20):
        a = rng.uniform(-1, 1, 2).astype(np.float32)
        *_, i1 = mj.step(a)
        *_, i2 = an.step(a)
        worst = max(worst, float(geodesic_angle(i1["orientation"], i2["orientation"])))
        assert not (i1["singular"] or i2["singular"])
    assert worst < 0.02, worst


# -- every env the same way ------------------------------------------------------------------------
def test_contract_covers_every_registered_env():
    assert {e for e, _ in CONTRACT} == set(ENV_IDS) == set(INFO_KEYS)


@pytest.mark.parametrize(("env_id", "kwargs"), CONTRACT, ids=CONTRACT_IDS)
def test_env_checkers(env_id, kwargs):
    env = gym.make(env_id, **kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a checker warning is a failure, not noise
        gym_check_env(env.unwrapped)
        sb3_check_env(env.unwrapped, warn=True)


@pytest.mark.parametrize(("env_id", "kwargs"), CONTRACT, ids=CONTRACT_IDS)
def test_same_seed_determinism(env_id, kwargs):
    kw = {**kwargs, "max_steps": 12}
    a = rollout(gym.make(env_id, **kw), seed=7, steps=30)
    b = rollout(gym.make(env_id, **kw), seed=7, steps=30)
    same_rollouts(a, b)
    c = rollout(gym.make(env_id, **kw), seed=8, steps=3)
    assert not np.array_equal(a[0][0], c[0][0])


@pytest.mark.parametrize(("env_id", "kwargs"), CONTRACT, ids=CONTRACT_IDS)
def test_pickle_continues_identically(env_id, kwargs):
    env = gym.make(env_id, **kwargs).unwrapped
    env.reset(seed=3)
    rng = np.random.default_rng(1)
    for _ in range(4):
        env.step(random_action(env.action_space, rng))
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(5):
        a = random_action(env.action_space, rng)
        o1, r1, *_ = env.step(a)
        o2, r2, *_ = clone.step(a)
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2


@pytest.mark.parametrize(("env_id", "kwargs"), CONTRACT, ids=CONTRACT_IDS)
def test_observations_finite_in_space_and_reward_terms_sum(env_id, kwargs):
    env = gym.make(env_id, **{**kwargs, "max_steps": 15})
    space = env.observation_space
    for obs, reward, _, info in rollout(env, seed=11, steps=40):
        assert obs.dtype == np.float32 and np.all(np.isfinite(obs)) and obs in space
        assert INFO_KEYS[env_id] <= set(info)
        terms = [v for k, v in info.items() if k.startswith("reward_")]
        assert reward == pytest.approx(sum(terms), abs=1e-12)
        assert np.isfinite(info["orientation_error"]) and 0 <= info["orientation_error"] <= np.pi
        assert info["plate_travel"] >= 0.0
        if "goal_orientation" in info:  # the plate envs: θ is the geodesic angle to the goal
            q, g = info["orientation"], info["goal_orientation"]
            assert geodesic_angle(q, g) == pytest.approx(info["orientation_error"], abs=1e-9)


@pytest.mark.parametrize(("env_id", "kwargs"), CASES, ids=IDS)
def test_reset_options_are_honored(env_id, kwargs):
    env = gym.make(env_id, **kwargs)
    rng = np.random.default_rng(5)
    q0, qg = matrix_to_quat(random_rotations(2, rng))
    options = {"initial_orientation": q0, "goal_orientation": -qg,
               "initial_position": [0.01, -0.02]}
    if kwargs.get("position_goal"):
        options["goal_position"] = [0.02, 0.0]
    takes_bodies = "object_set" in env_class(env_id).argument_names()  # PlateRoll's sets
    if takes_bodies:
        options["object"] = 3
    obs, info = env.reset(seed=0, options=options)
    # MuJoCo settles the grasp at reset: the object turns by ≲ 1e-4 rad, contacts sink ~50 µm.
    tol = 1e-3 if "MuJoCo" in env_id else 1e-9
    assert geodesic_angle(info["orientation"], q0) < tol
    assert geodesic_angle(info["goal_orientation"], qg) < 1e-9
    assert info["orientation_error"] == pytest.approx(float(geodesic_angle(q0, qg)), abs=tol)
    np.testing.assert_allclose(info["contact_position"], [0.01, -0.02], atol=tol)
    # The observed error is E = R_g R₀ᵀ at the start, whatever the estimator's frame.
    fields = env.unwrapped.observation_fields
    assert np.linalg.norm(obs[fields["orientation_error"]]) == pytest.approx(
        info["orientation_error"], abs=max(tol, 1e-5))
    if kwargs.get("position_goal"):
        np.testing.assert_allclose(info["goal_position"], [0.02, 0.0])
        assert info["position_error"] == pytest.approx(np.hypot(0.01, 0.02), abs=tol)
    if takes_bodies:
        assert info["object"] == 3
        name = env.unwrapped.core.objects[5].name
        assert env.reset(options={"object": name})[1]["object"] == 5


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"initial_orientaton": [1, 0, 0, 0]}, "initial_orientaton"),
        ({"goal_orientation": [1, 0, 0]}, "goal_orientation"),
        ({"goal_orientation": [0, 0, 0, 0]}, "goal_orientation"),
        ({"initial_orientation": [np.nan, 0, 0, 1]}, "initial_orientation"),
        ({"initial_position": "here"}, "initial_position"),
        ({"goal_position": [0.0, 0.0]}, "position_goal"),
        ({"object": 2}, "object"),
    ],
)
def test_invalid_reset_options(options, match):
    env = gym.make("rollrl/PlateBall-v0")
    with pytest.raises(InvalidInputError, match=match):
        env.reset(seed=0, options=options)


def test_invalid_object_options():
    env = gym.make("rollrl/PlateRoll-v0", privileged=True)
    n = len(object_set("mixed", "train"))
    for bad, match in ((n, r"\[0, 96\)"), (-1, "object"), ("no/such/object", "no object named"),
                       (1.5, "index or a name")):
        with pytest.raises(InvalidInputError, match=match):
            env.reset(seed=0, options={"object": bad})


def test_bad_actions():
    env = gym.make("rollrl/PlateBall-v0").unwrapped
    env.reset(seed=0)
    for bad in (np.zeros(3), np.zeros((1, 2)), 0.5):
        with pytest.raises(InvalidInputError, match="action must have shape"):
            env.step(bad)
    with pytest.raises(InvalidInputError, match="non-finite"):
        env.step(np.array([np.nan, 0.0]))
    # Out of range is clipped: the same step as the clipped action.
    a, b = (gym.make("rollrl/PlateBall-v0").unwrapped for _ in range(2))
    a.reset(seed=1)
    b.reset(seed=1)
    oa, ra, *_ = a.step(np.array([3.0, -7.0]))
    ob, rb, *_ = b.step(np.array([1.0, -1.0]))
    np.testing.assert_array_equal(oa, ob)
    assert ra == rb
    venv = make_vec_env("rollrl/PlateBall-v0", 3)
    venv.reset()
    with pytest.raises(InvalidInputError, match=r"\(3, 2\)"):
        venv.step(np.zeros((2, 2)))


@pytest.mark.parametrize(
    ("env_id", "kwargs", "match"),
    [
        ("rollrl/PlateRoll-v0", {"object_set": "cubes"}, "unknown set 'cubes'"),
        ("rollrl/PlateRoll-v0", {"split": "validation"}, "unknown split"),
        ("rollrl/PlateBall-v0", {"dt": -0.1}, "dt"),
        ("rollrl/PlateBall-v0", {"max_steps": 0}, "max_steps"),
        ("rollrl/PlateBall-v0", {"radius": 0.0}, "radius"),
        ("rollrl/PlateBall-v0", {"reward": {"sucess": 1.0}}, "sucess"),
        ("rollrl/PlateBall-v0", {"residual": True}, "residual"),
        ("rollrl/PlateBall-v0", {"planner": "rrt"}, "planner"),
        ("rollrl/PlateBall-v0", {"render_mode": "ascii"}, "render_mode"),
        ("rollrl/PlateRoll-v0", {"sensor_noise": {"force": 1.0}}, "sensor_noise"),
        ("rollrl/PlateRoll-v0", {"sensor_noise": "nano25"}, "sensor_noise.*'nano25'"),
        ("rollrl/PlateRoll-v0", {"sensor_noise": {"torque_std": -1.0}}, "torque_std.*-1.0"),
        ("rollrl/PlateRoll-v0", {"sensor_rate": 0.0}, "sensor_rate.*0.0"),
        ("rollrl/PlateRoll-v0", {"sensor_rate": float("nan")}, "sensor_rate.*nan"),
        ("rollrl/PlateRoll-v0", {"sensor_rate": "fast"}, "sensor_rate.*'fast'"),
        ("rollrl/PlateRoll-v0", {"sensor_rate": 3.0}, r"sensor_rate = 3.0 Hz gives k = .* 0"),
        ("rollrl/PlateRoll-v0", {"shape_degree": 11}, r"shape_degree must be in \[0, 10\]"),
    ],
)
@pytest.mark.filterwarnings("ignore:.*render_mode.*:UserWarning")
def test_bad_constructor_arguments(env_id, kwargs, match):
    with pytest.raises(InvalidInputError, match=match):
        gym.make(env_id, **kwargs)


# -- vector envs ----------------------------------------------------------------------------------
VEC_CASES = [CASES[0], CASES[1], CASES[2], CASES[4]]  # the batched (analytic) envs


@pytest.mark.parametrize(("env_id", "kwargs"), VEC_CASES, ids=[IDS[i] for i in (0, 1, 2, 4)])
def test_vec_env_matches_single_envs(env_id, kwargs):
    kw = {**kwargs, "max_steps": 6}  # several auto-resets within the run
    n, seed = 3, 21
    venv = make_vec_env(env_id, n, seed=seed, **kw)
    singles = [gym.make(env_id, **kw) for _ in range(n)]
    obs_v = venv.reset()
    obs_s = [e.reset(seed=seed + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_array_equal(obs_v, np.stack(obs_s))
    rng = np.random.default_rng(2)
    resets = 0
    for _ in range(20):
        actions = rng.uniform(-1.1, 1.1, (n, 2)).astype(np.float32)
        obs_v, rew_v, done_v, infos = venv.step(actions)
        for i, e in enumerate(singles):
            o, r, term, trunc, info = e.step(actions[i])
            assert rew_v[i] == np.float32(r)
            assert done_v[i] == (term or trunc)
            assert infos[i]["orientation_error"] == info["orientation_error"]
            if term or trunc:
                resets += 1
                np.testing.assert_array_equal(infos[i]["terminal_observation"], o)
                assert infos[i]["TimeLimit.truncated"] == (trunc and not term)
                o, _ = e.reset()
            np.testing.assert_array_equal(obs_v[i], o)
    assert resets >= n


def test_gymnasium_vector_form_matches_single_envs():
    n, seed = 4, 3
    venv = gym.make_vec("rollrl/PlateBall-v0", num_envs=n, max_steps=5)
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP
    singles = [gym.make("rollrl/PlateBall-v0", max_steps=5) for _ in range(n)]
    obs_v, info_v = venv.reset(seed=seed)
    for i, e in enumerate(singles):
        np.testing.assert_array_equal(obs_v[i], e.reset(seed=seed + i)[0])
    assert info_v["_orientation"].all()
    rng = np.random.default_rng(0)
    for _ in range(12):
        actions = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
        assert actions in venv.action_space
        obs_v, rew_v, term_v, trunc_v, info_v = venv.step(actions)
        assert obs_v in venv.observation_space
        for i, e in enumerate(singles):
            o, r, term, trunc, _ = e.step(actions[i])
            assert (rew_v[i], term_v[i], trunc_v[i]) == (r, term, trunc)
            if term or trunc:
                np.testing.assert_array_equal(info_v["final_obs"][i], o)
                assert info_v["_final_info"][i]
                o, _ = e.reset()
            np.testing.assert_array_equal(obs_v[i], o)
    # The same form straight from the package, and partial resets.
    v2 = make_vector_env("rollrl/PlateBall-v0", 3)
    obs, _ = v2.reset(seed=0)
    before = obs.copy()
    v2.step(np.ones((3, 2), dtype=np.float32))
    obs, _ = v2.reset(options={"reset_mask": np.array([True, False, False])})
    assert not np.array_equal(obs[0], before[0])  # episode 1 of sub-env 0: a new draw


def test_vec_env_seeding_and_batched_resets():
    a = make_vec_env("rollrl/PlateRoll-v0", 8, seed=4, max_steps=3)
    b = make_vec_env("rollrl/PlateRoll-v0", 8, seed=4, max_steps=3)
    c = make_vec_env("rollrl/PlateRoll-v0", 8, seed=5, max_steps=3)
    oa, ob, oc = a.reset(), b.reset(), c.reset()
    np.testing.assert_array_equal(oa, ob)
    assert not np.array_equal(oa, oc)
    rng = np.random.default_rng(0)
    for _ in range(7):
        act = rng.uniform(-1, 1, (8, 2)).astype(np.float32)
        ra, rb = a.step(act), b.step(act)
        np.testing.assert_array_equal(ra[0], rb[0])
        np.testing.assert_array_equal(ra[1], rb[1])
    assert a.get_attr("max_steps") == [3] * 8
    assert len(a.env_method("estimated_state", indices=[0, 2])) == 2
    with pytest.raises(AttributeError):
        a.set_attr("dt", 0.1)
    info = ra[3][0]
    assert _PLATE_INFO <= set(info) and isinstance(info.copy(), dict)
    info["extra"] = 1
    assert info["extra"] == 1
    assert pickle.loads(pickle.dumps(info))["extra"] == 1


def test_ppo_trains_on_vec_env():
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    for env_id, kw, steps in (("rollrl/PlateBall-v0", {}, 4096),
                              ("rollrl/PlateRoll-v0", {"max_steps": 20}, 1024)):
        venv = VecMonitor(make_vec_env(env_id, 32, seed=0, **kw))
        model = PPO("MlpPolicy", venv, n_steps=32, batch_size=256, n_epochs=2, seed=0,
                    policy_kwargs={"net_arch": [16, 16]}, device="cpu")
        model.learn(steps)
        assert model.num_timesteps >= steps
        action, _ = model.predict(venv.reset(), deterministic=True)
        assert action.shape == (32, 2) and np.all(np.isfinite(action))


# -- the in-env planner ---------------------------------------------------------------------------
def test_planner_policy_reaches_the_goal():
    env = gym.make("rollrl/PlateBall-v0", max_steps=80)
    policy = planner_policy(env, horizon_steps=20)
    successes = 0
    for seed in (0, 1):
        obs, info = env.reset(seed=seed)
        assert info["orientation_error"] > 0.5
        for _ in range(80):
            action, _ = policy.predict(obs)
            obs, _, term, trunc, info = env.step(action)
            if term or trunc:
                break
        successes += info["is_success"]
        assert info["orientation_error"] < 0.1 or not term
    assert successes == 2


def test_the_replanner_plans_on_the_reconstruction_as_it_is_refitted():
    """``mode="replan"`` in a sensing env: each re-plan plans on the body the env offers then.

    At the start the env offers a sphere (no fit yet); once the streaming fit exists its
    re-plans use that ReconstructedSurface (its coefficients equal the env's at that re-plan),
    not the sphere of the episode's start.  In a privileged env the body never changes, so the
    planner is never rebuilt.
    """
    import warnings

    from rollrl.reconstruction.harmonic_fit import ReconstructedSurface, ReconstructionWarning

    env = gym.make("rollrl/PlateRoll-v0", object_set="ellipsoids", goal_max_angle=1.5,
                   max_steps=60)
    policy = planner_policy(env, mode="replan", horizon_steps=20, replan_every=5)
    obs, _ = env.reset(seed=3)
    seen = []
    for k in range(40):
        action, _ = policy.predict(obs)
        body = policy.policy.planner.emap.system.surface
        if k % 5 == 0:  # just re-planned: on what the env offered at this step
            with warnings.catch_warnings():  # the fit's own warnings (the re-plans hide them)
                warnings.simplefilter("ignore", ReconstructionWarning)
                offered = env.unwrapped.planner_model().surface
            seen.append(type(body).__name__)
            if isinstance(offered, ReconstructedSurface):
                assert isinstance(body, ReconstructedSurface)
                np.testing.assert_array_equal(body.coefficients, offered.coefficients)
        obs, _, term, trunc, _ = env.step(action)
        if term or trunc:
            break
    assert seen[0] == "Sphere" and "ReconstructedSurface" in seen, seen
    # The env's own planner (``planner=``, the expert of imitation and residual agents) too.
    expert_env = gym.make("rollrl/PlateRoll-v0", object_set="ellipsoids", goal_max_angle=1.5,
                          max_steps=60,
                          planner={"mode": "replan", "horizon_steps": 20, "replan_every": 5})
    obs, _ = expert_env.reset(seed=3)
    fields = expert_env.unwrapped.observation_fields
    kinds = set()
    for _ in range(40):
        obs, _, term, trunc, _ = expert_env.step(obs[fields["planner_action"]])
        kinds.add(type(expert_env.unwrapped.core.planner.policies[0].planner.emap.system
                       .surface).__name__)
        if term or trunc:
            break
    assert "ReconstructedSurface" in kinds, kinds
    oracle_env = gym.make("rollrl/PlateRoll-v0", object_set="ellipsoids", goal_max_angle=1.5,
                          privileged=True)
    oracle = planner_policy(oracle_env, mode="replan", horizon_steps=20, replan_every=5)
    obs, _ = oracle_env.reset(seed=3)
    oracle.predict(obs)
    first = oracle.policy.planner
    for _ in range(12):
        obs, *_ = oracle_env.step(oracle.predict(obs)[0])
    assert oracle.policy.planner is first and len(oracle.policy.plans) >= 2


def test_planner_option_expert_and_residual():
    env = gym.make("rollrl/PlateBall-v0", planner="continuation", goal_max_angle=1.5)
    obs, info = env.reset(seed=4)
    fields = env.unwrapped.observation_fields
    np.testing.assert_allclose(obs[fields["planner_action"]], info["planner_action"], atol=1e-6)
    for _ in range(80):  # follow the expert actions shown in the observation
        obs, _, term, trunc, info = env.step(obs[fields["planner_action"]])
        if term or trunc:
            break
    assert info["is_success"]
    res = gym.make("rollrl/PlateBall-v0", planner="continuation", residual=True,
                   goal_max_angle=1.5)
    res.reset(seed=4)
    for _ in range(80):  # a zero residual follows the planner
        _, _, term, trunc, info = res.step(np.zeros(2, dtype=np.float32))
        if term or trunc:
            break
    assert info["is_success"]


def test_planner_in_plate_roll_privileged():
    env = gym.make("rollrl/PlateRoll-v0", privileged=True, object_set="ellipsoids",
                   goal_max_angle=1.0)
    policy = planner_policy(env, horizon_steps=20)
    obs, info = env.reset(seed=2)
    start = info["orientation_error"]
    for _ in range(100):
        obs, _, term, trunc, info = env.step(policy.predict(obs)[0])
        if term or trunc:
            break
    assert info["is_success"], (start, info["orientation_error"])


def test_planner_friction_keeps_plans_inside_the_cone_with_the_weight():
    """``PlannerConfig.friction``: the planner checks (and enforces) the cone of μ with the
    body's weight at ``density``, the env's grasp force, and its mesh's centre of mass."""
    from rollrl.envs.planner import PlannerConfig, _build_policy, _grasp
    from rollrl.kinematics.plates import PlateBall
    from rollrl.planning import OrientationGoal

    axes = np.array([0.04, 0.03, 0.02])
    plates = Plates(Ellipsoid(axes))
    g = _grasp(plates, PlannerConfig(friction=0.7, density=1200.0), 4.0)
    volume = 4.0 / 3.0 * np.pi * np.prod(axes)
    # the mesh's volume: inscribed, below the ellipsoid's by its chord error (≈ 0.3 % here)
    assert g.mu == 0.7 and g.enforce and g.grasp_force == 4.0
    assert 0.995 * 1200.0 * volume < g.mass < 1200.0 * volume
    np.testing.assert_allclose(g.com, 0.0, atol=1e-9)  # centrally symmetric mesh
    ball = _grasp(PlateBall(0.03), PlannerConfig(friction=0.5, density=800.0), 5.0)
    assert ball.mass == pytest.approx(800.0 * 4.0 / 3.0 * np.pi * 0.03 ** 3, rel=1e-14)
    assert _grasp(plates, PlannerConfig(), 5.0) is None
    # Through the config: a cone no rolling of this body fits is refused with the reason; a
    # wide one plans, with the ratio along the plan (weight included) inside it.
    x0 = plates.initial_state()
    goal = OrientationGoal(np.array(  # 0.6 rad about y
        [[np.cos(0.6), 0.0, np.sin(0.6)], [0.0, 1.0, 0.0], [-np.sin(0.6), 0.0, np.cos(0.6)]]))
    for mu, ok in ((0.02, False), (1.0, True)):
        policy = _build_policy(plates, PlannerConfig(friction=mu, horizon_steps=20), 0.05, 0.1,
                               1e-4, 5.0)
        assert policy.planner.grasp.mu == mu and policy.planner.grasp.mass > 0
        # the repair is on, within the env's plate speed (0.1 m/s here); off on request
        assert policy.planner.config.friction_iters > 0
        assert policy.planner.config.max_speed == 0.1
        off = _build_policy(plates, PlannerConfig(friction=mu, friction_repair=False), 0.05,
                            0.1, 1e-4, 5.0)
        assert off.planner.config.friction_iters == 0
        plan = policy.planner.plan(x0, goal)
        assert plan.success == ok, plan.reason
        if ok:
            assert plan.diagnostics["friction_ratio_max"] <= mu
        else:
            assert "friction cone violated" in plan.reason
    for bad, match in (({"friction": 0.0}, "friction must be None or a finite μ > 0"),
                       ({"friction": float("nan")}, "friction must be None"),
                       ({"friction": "0.5"}, "friction must be None"),
                       ({"friction": True}, "friction must be None"),
                       ({"density": 0.0}, "density must be a finite number > 0"),
                       ({"friction_repair": 1}, "friction_repair must be true or false"),
                       ({"friction": 0.5, "method": "shooting"}, "needs method 'continuation'")):
        with pytest.raises(InvalidInputError, match=match):
            PlannerConfig(**bad)


def test_the_friction_contender_plans_in_the_cone_of_the_true_body():
    from rollrl.evaluation.contenders import FRICTION_MU, make_contender

    env = gym.make("rollrl/PlateRoll-v0", privileged=True, object_set="ellipsoids",
                   goal_max_angle=1.0)
    policy = make_contender("continuation-friction", env, horizon_steps=20)
    obs, _ = env.reset(seed=2)
    policy.predict(obs)
    core = env.unwrapped.core
    body = core.objects[int(core.physics.object_index[0])].surface
    g = policy.policy.planner.grasp
    assert g.mu == FRICTION_MU == 0.9 and g.enforce
    assert g.grasp_force == core.physics.grasp_force
    assert g.mass == pytest.approx(1000.0 * 4.0 / 3.0 * np.pi * np.prod(body.semi_axes),
                                   rel=0.01)  # the mesh's chord error, ≈ 0.3 %
    plain = make_contender("continuation", env, horizon_steps=20)
    plain.predict(obs)
    assert plain.policy.planner.grasp is None


def test_planner_truth_is_the_oracle_planner_inside_a_sensing_env():
    """``planner={"truth": True}``: a privileged teacher in the env the student observes.

    Its plans are the oracle's (a privileged env's planner, from the same true start, goal and
    body), not the plans on the estimate and reconstruction that the same env makes without it,
    and the observation is the sensing one but for the planner's action.
    """
    kw = dict(object_set="ellipsoids", goal_max_angle=1.0)
    plan = {"mode": "open_loop", "horizon_steps": 20}
    teacher = make_vec_env("rollrl/PlateRoll-v0", 2, seed=3, planner={**plan, "truth": True},
                           **kw)
    oracle = make_vec_env("rollrl/PlateRoll-v0", 2, seed=3, planner=plan, privileged=True, **kw)
    sensing = make_vec_env("rollrl/PlateRoll-v0", 2, seed=3, planner=plan, **kw)
    obs_t, _, obs_s = teacher.reset(), oracle.reset(), sensing.reset()
    np.testing.assert_array_equal(teacher.core.physics.state(), oracle.core.physics.state())
    a_t = teacher.core.planner.action.copy()
    np.testing.assert_allclose(a_t, oracle.core.planner.action, rtol=0, atol=1e-12)
    assert np.abs(a_t - sensing.core.planner.action).max() > 1e-3  # the estimate's plan differs
    np.testing.assert_array_equal(obs_t[:, :-2], obs_s[:, :-2])
    np.testing.assert_allclose(obs_t[:, -2:], a_t, atol=1e-6)
    done = np.zeros(2, bool)
    for _ in range(60):  # executed, the teacher's plans solve both episodes
        obs_t, _, dones, infos = teacher.step(obs_t[:, -2:].copy())
        for i in np.flatnonzero(dones & ~done):
            assert infos[i]["is_success"], infos[i]["orientation_error"]
        done |= dones
        if done.all():
            break
    assert done.all()
    with pytest.raises(InvalidInputError, match="planner truth"):
        make_vec_env("rollrl/PlateRoll-v0", 1, planner={"truth": "yes"})


def test_clock_features_are_the_phase_of_the_step():
    env = gym.make("rollrl/PlateRoll-v0", clock_periods=[8, 20])
    sl = env.unwrapped.core.layout.slices["clock"]
    obs, _ = env.reset(seed=0)
    assert np.allclose(obs[sl], [0, 0, 1, 1])
    for t in range(1, 11):
        obs, *_ = env.step(np.zeros(2, np.float32))
        phase = 2 * np.pi * t / np.array([8, 20])
        assert np.allclose(obs[sl], np.r_[np.sin(phase), np.cos(phase)], atol=1e-6)
    assert gym.make("rollrl/PlateBall-v0").unwrapped.core.layout.size == 8  # off by default
    for bad in ([1], "8", [2.5], [True], None):
        with pytest.raises(InvalidInputError, match="clock_periods"):
            gym.make("rollrl/PlateBall-v0", clock_periods=bad)


# -- object sets ----------------------------------------------------------------------------------
def test_object_sets_fixed_disjoint_and_well_convex():
    for family in ("ellipsoids", "superellipsoids", "star"):
        train, test = (object_set(family, s) for s in SPLITS)
        assert len(train) == 32 and len(test) == 8
        assert object_set(family, "train") is train  # cached
        tr = {tuple(np.round(o.coefficients, 12)) for o in train}
        assert not tr & {tuple(np.round(o.coefficients, 12)) for o in test}
        for o in (*train, *test):
            if o.family != "ellipsoids":
                conv = o.surface.convexity
                assert conv.is_convex and conv.min_curvature * o.max_radius >= MIN_CONVEXITY
    mixed = object_set("mixed", "test")
    assert len(mixed) == 24 and {o.family for o in mixed} == {"ellipsoids", "superellipsoids",
                                                              "star"}
    with pytest.raises(InvalidInputError, match="unknown set"):
        object_set("blobs")


def test_object_set_count_extends_the_default_set():
    base, more = object_set("mixed", "train"), object_set("mixed", "train", count=34)
    assert len(more) == 3 * 34
    # The default set is a prefix (same bodies, same order), the extra bodies are new ones.
    for a, b in zip(base.objects, more.objects[: len(base)], strict=True):
        assert a.name == b.name and np.array_equal(a.coefficients, b.coefficients)
    extra = {tuple(np.round(o.coefficients, 12)) for o in more.objects[len(base):]}
    assert len(extra) == 6
    assert not extra & {tuple(np.round(o.coefficients, 12)) for o in base}
    assert not extra & {tuple(np.round(o.coefficients, 12)) for o in object_set("mixed", "test")}
    for bad in (0, -1, 2.5, True, 10001):
        with pytest.raises(InvalidInputError, match="count"):
            object_set("star", "train", count=bad)
    env = gym.make("rollrl/PlateRoll-v0", objects_per_family=34)
    assert len(env.unwrapped.core.objects) == 3 * 34
    with pytest.raises(InvalidInputError, match="objects_per_family"):
        gym.make("rollrl/PlateRoll-v0", objects_per_family="many")


def test_shape_batch_support_matches_each_surface():
    objs = object_set("mixed", "train").objects
    rng = np.random.default_rng(0)
    B = 64
    assign = rng.integers(0, len(objs), B)
    batch = ShapeBatch(objs, assign)
    for _ in range(3):  # cold, then warm-started queries
        n = rng.standard_normal((B, 3))
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        s = batch.support_point(n)
        ref = np.stack([objs[a].surface.support_point(n[i : i + 1])[0]
                        for i, a in enumerate(assign)])
        # The solve stops at a normal error of 1e-7 rad: the point is within a few nm.
        np.testing.assert_allclose(s, ref, atol=2e-8)
        np.testing.assert_array_equal(batch.support_point(n), s)  # memoized exactly
        np.testing.assert_allclose(batch.support_point(-n), np.stack(
            [objs[a].surface.support_point(-n[i : i + 1])[0] for i, a in enumerate(assign)]),
            atol=2e-8)
    with pytest.raises(InvalidInputError, match="support queries must be"):
        batch.support_point(np.ones((3, 3)))


# -- physics --------------------------------------------------------------------------------------
def test_analytic_physics_matches_the_plates_model():
    objs = object_set("mixed", "test").objects
    rng = np.random.default_rng(1)
    B = 12
    # Fixed steps on both sides: this compares the batched backend with the per-object model
    # under one integrator (the step-controlled truth is checked in tests/test_truth.py).
    phys = AnalyticPhysics(B, objs, step_tolerance=None)
    assert isinstance(phys, GripperPhysics)
    q = matrix_to_quat(random_rotations(B, rng))
    idx = rng.integers(0, len(objs), B)
    phys.reset(np.arange(B), q, rng.uniform(-0.01, 0.01, (B, 2)), idx)
    x0 = phys.state()
    us = rng.uniform(-0.1, 0.1, (5, B, 2))
    for u in us:
        phys.step(u, 0.1)
    for i in range(B):
        model = Plates(objs[idx[i]].surface)
        x = x0[i : i + 1]
        for u in us:
            x = model.step(x, u[i : i + 1], 0.1)
        np.testing.assert_allclose(phys.state()[i], x[0], atol=1e-9)
    assert not phys.singular().any()
    F, M = phys.wrench()
    c_top, _ = phys.contacts()
    assert np.all(F[:, 2] > 0) and np.allclose(np.sum(M * F, axis=1), 0.0, atol=1e-15)
    np.testing.assert_allclose(np.cross(c_top - phys.plate_position(), F), M, atol=1e-15)


def _coin() -> RollingObject:
    """A 60:1 disk: lying nearly flat, its contacts sit on opposite rims (d_z/|d| ≈ 2c/a)."""
    axes = (0.06, 0.06, 0.001)
    return RollingObject("coin", "ellipsoids", Ellipsoid(axes), axes, np.zeros(49), 0.06, True)


def test_singularity_rule_holds_state_and_ends_the_episode():
    """Rolling a coin towards flat drives d_z/|d| below singular_ratio: flagged, held, no NaN."""
    physics = AnalyticPhysics(2, [_coin()], singular_ratio=0.05)
    core = RollingCore(TaskConfig(max_steps=200), physics, objects_named=False, privileged=True,
                       sensing=None, shape_degree=4)
    c, s = np.cos(0.5), np.sin(0.5)
    tilt = matrix_to_quat(np.array([[1, 0, 0], [0, c, -s], [0, s, c]]))
    core.reset(np.arange(2), [{"initial_orientation": tilt}] * 2)
    assert not core.physics.singular().any()
    ended = np.zeros(2, dtype=bool)
    for _ in range(40):  # the two rows roll the coin in opposite senses
        reward, term, _, info = core.step(np.array([[0.0, 0.3], [0.0, -0.3]]))
        obs = core.observe()
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(core.physics.state()))
        assert np.all(np.isfinite(reward))
        newly = term & info["singular"] & ~ended
        assert np.all(info["reward_singular"][newly] == -1.0)
        ended |= term & info["singular"]
        if ended.any():
            break
    assert ended.any()
    i = int(np.flatnonzero(ended)[0])
    c_top, c_bot = core.physics.contacts()
    d = c_top[i] - c_bot[i]
    assert d[2] < 0.05 * np.linalg.norm(d) or core.physics.singular()[i]
    held = core.physics.state()[i].copy()
    core.step(np.ones((2, 2)))
    np.testing.assert_array_equal(core.physics.state()[i], held)


@pytest.mark.parametrize("compiled_path", [True, False])
def test_support_failure_rule(monkeypatch, compiled_path):
    """Rows whose support solve fails even alone are flagged and get a finite grid point.

    On both paths (``rollrl.geometry.compiled`` and the numpy reference): no fast Newton
    iterations and a generic solve that always diverges.
    """
    import rollrl.geometry.support as support_module
    from rollrl.geometry import compiled

    monkeypatch.setattr(compiled, "ENABLED", compiled_path and compiled.ENABLED)
    objs = object_set("star", "train").objects[:4]
    batch = ShapeBatch(objs, np.arange(4))
    n = np.tile([0.3, -0.2, 1.0], (4, 1))

    def diverge(self, *args, **kwargs):
        raise support_module.ConvergenceError("forced")

    monkeypatch.setattr(support_module, "_FAST_MAX_ITER", 0)
    monkeypatch.setattr(support_module._RowHarmonics, "support_parameters", diverge)
    s = batch.support_point(n)
    assert np.all(np.isfinite(s))
    assert batch.take_failures().all()
    assert not batch.take_failures().any()


# -- the soak test --------------------------------------------------------------------------------
SOAK_STEPS = int(os.environ.get("ROLLRL_SOAK_STEPS", "2000000"))


@pytest.mark.slow
@pytest.mark.timeout(7200)  # 10⁷ steps take ~10 minutes on one core
def test_soak_random_actions():
    """SOAK_STEPS env-steps (``ROLLRL_SOAK_STEPS``; the issue asks 10⁷) of random actions across
    the envs and object sets, batched: zero NaN/inf, zero uncaught exceptions."""
    cases = [("rollrl/PlateBall-v0", {}, 1024)] + [
        ("rollrl/PlateRoll-v0", {"object_set": s, "split": sp, "max_steps": 60}, 1024)
        for s in ("ellipsoids", "superellipsoids", "star", "mixed") for sp in SPLITS
    ]
    per_case = SOAK_STEPS // len(cases)
    singular = done = 0
    for env_id, kw, n in cases:
        venv = make_vec_env(env_id, n, seed=17, **kw)
        venv.reset()
        rng = np.random.default_rng(0)
        for _ in range(max(1, per_case // n)):
            obs, rew, _, _ = venv.step(rng.uniform(-1.5, 1.5, (n, 2)))
            assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rew))
            assert np.all(np.isfinite(venv.core.physics.state()))
            singular += int(venv.last_infos["singular"].sum())
        done += max(1, per_case // n) * n
        print(f"soak {env_id} {kw}: {max(1, per_case // n) * n} steps", flush=True)
    print(f"soak: {done} env-steps, 0 non-finite, {singular} singular-flag env-steps")


def test_streaming_shape_refit_matches_the_reconstruction():
    """The env's direct fixed-λ refit gives SHStatistics.solve's coefficients."""
    venv = make_vec_env("rollrl/PlateRoll-v0", 6, seed=1, shape_every=1)
    venv.reset()
    rng = np.random.default_rng(3)
    for _ in range(25):
        venv.step(rng.uniform(-1, 1, (6, 2)))
    sensing = venv.core.sensing
    lam = sensing.config.shape_lambda
    stats = sensing.stats
    ref = stats.solve(lam).coefficients
    assert stats.counts.min() >= stats.p
    # Two backward-stable solves of the same system A f = b (direct LU vs the spectral route)
    # differ by at most ~c·κ(A)·ε·|f| (normwise), with a growth constant c = O(p) for p
    # unknowns; we take c = p.  κ(A) is ~1e5 here (measured differences ≈ 0.1–1 κε), so the
    # bound stays many orders below a real mismatch (asserted below).
    n = stats.counts.astype(float)
    A = stats.gram() + (n * lam)[:, None, None] * np.diag(stats.delta)
    kappa = np.linalg.cond(A)
    err = np.linalg.norm(sensing.coefficients - ref, axis=1)
    bound = stats.p * kappa * np.finfo(float).eps * np.linalg.norm(ref, axis=1)
    assert np.all(err <= bound), (err, bound, kappa)
    # A wrong regularization (λ off by 2×) must be far outside that bound.
    wrong = np.linalg.solve(
        stats.gram() + (2 * n * lam)[:, None, None] * np.diag(stats.delta),
        stats.rho_moments[..., None])[..., 0]
    assert np.all(np.linalg.norm(wrong - ref, axis=1) > 1000 * bound)


def test_pose_correction_option_observes_its_residual_and_is_reproducible():
    """``pose_correction`` with ``observe_pose_residual``: the field after ``coverage``, inside
    its bounds, updates that happen (a loop closed on a star body), same seeds → same rollout."""
    from rollrl.envs import SensingConfig

    def run():
        objects = object_set("star", "test").objects[:2]
        physics = AnalyticPhysics(4, objects)
        sensing = SensingConfig(pose_correction=True, observe_pose_residual=True,
                                correction_coverage=0.2, sensor_rate=1 / 0.15,
                                correction_drift=1e-3)
        core = RollingCore(TaskConfig(dt=0.15, max_steps=200), physics, objects_named=True,
                           privileged=False, sensing=sensing, shape_degree=4)
        core.seed(np.arange(4), [5, 6, 7, 8])
        core.reset(np.arange(4))
        rng = np.random.default_rng(0)
        obs = []
        for _ in range(60):
            core.step(rng.uniform(-1, 1, (4, 2)))
            obs.append(core.observe())
        return core, np.array(obs)

    core, a = run()
    _, b = run()
    np.testing.assert_array_equal(a, b)
    L = core.layout
    assert L.names[-1] == "pose_residual" and L.slices["pose_residual"].stop - L.slices[
        "pose_residual"].start == 2
    field = a[:, :, L.slices["pose_residual"]]
    assert np.all(np.isfinite(field)) and field.min() >= 0.0 and field.max() <= 10.0
    assert core.sensing.corrections.sum() > 0
