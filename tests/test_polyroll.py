"""``rollrl/PolyRoll-v0``: its action and observation semantics, the tipping planner, the
vector-env fallback, training and the evaluation path (the env contract: tests/test_envs.py)."""

from __future__ import annotations

import json
import pathlib

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

import rollrl  # noqa: F401  (registers the envs)
from rollrl.envs import PolyRollEnv, TippingPolicy, make_vec_env, poly_object_set
from rollrl.envs.vector import RollingVecEnv
from rollrl.errors import InvalidInputError
from rollrl.polyhedra import (
    Configuration,
    UnreachableTargetError,
    lattice_structure,
    plan_rolls,
    reachable_set_is_dense,
)

ID = "rollrl/PolyRoll-v0"
CONFIGS = pathlib.Path(__file__).resolve().parents[1] / "configs"


# The env contract (checkers, determinism, pickling, reward terms) is tests/test_envs.py's, over
# every registered env.


# -- semantics ------------------------------------------------------------------------------------
def test_action_features_predict_the_roll():
    """Each valid action's observed step and progress are what the roll then does; the
    actions are the bottom edges counter-clockwise from +x."""
    env = PolyRollEnv()
    ell = env.task.size
    for seed in range(6):
        obs, info = env.reset(seed=seed)
        for _ in range(8):
            feats = obs[10:].reshape(env.n_actions, 5)
            n_valid = int(feats[:, 0].sum())
            assert n_valid == env.rolling.n_edges[env.configuration.face]
            assert np.all(feats[n_valid:] == 0)
            angles = np.arctan2(feats[:n_valid, 2], feats[:n_valid, 1]) % (2 * np.pi)
            assert np.all(np.diff(angles) > 0)  # counter-clockwise from +x
            k = int(np.random.default_rng(seed).integers(n_valid))
            before = env.configuration
            D_before = info["final_error"]
            obs, _r, term, trunc, info = env.step(k)
            moved = (env.configuration.position - before.position) / ell
            np.testing.assert_allclose(moved, feats[k, 1:3], atol=1e-6)
            assert (D_before - info["final_error"]) / ell == pytest.approx(float(feats[k, 4]),
                                                                          abs=1e-5)
            assert info["reward_progress"] == pytest.approx(feats[k, 4], abs=1e-5)
            if term or trunc:
                break


def test_invalid_action_is_a_penalized_no_op_and_bad_actions_raise():
    env = PolyRollEnv(object_set="regular")
    env.reset(seed=0, options={"object": "tetrahedron"})
    assert env.n_actions == 4 and env.rolling.n_edges[env.configuration.face] == 3
    before = env.configuration
    _obs, r, _term, _trunc, info = env.step(3)
    assert info["invalid_action"] and env.configuration == before and info["rolls"] == 0
    assert info["reward_invalid"] == -env.task.reward.invalid and info["steps"] == 1
    assert r == pytest.approx(-env.task.reward.invalid - env.task.reward.step)
    for bad in (4, -1, 1.5, "a", [0, 1]):
        with pytest.raises(InvalidInputError, match="action must be"):
            env.step(bad)
    env.step(np.int64(0))
    env.step(np.array([1]))


def test_goals_are_reachable_success_terminates_and_the_time_limit_truncates():
    env = PolyRollEnv(max_steps=5)
    for seed in range(10):
        env.reset(seed=seed)
        rp = env.rolling
        plan = plan_rolls(rp, env.configuration, env.goal, 1e-9, max_depth=8)
        assert len(plan) <= 8 and plan.error < 1e-9
    env = PolyRollEnv(max_steps=40)
    env.reset(seed=4)
    plan = plan_rolls(env.rolling, env.configuration, env.goal, 1e-9)
    for i, edge in enumerate(plan.edges):
        _, _r, term, trunc, info = env.step(env.action_of_edge(edge))
        assert term == (i == len(plan) - 1) and not trunc
    assert info["is_success"] and info["final_error"] < 1e-12
    assert info["reward_success"] == env.task.reward.success
    assert info["plate_travel"] == pytest.approx(
        sum(env.rolling.arc_length[c.face, k] for c, k in zip(plan.configurations, plan.edges,
                                                                strict=False)))
    env = PolyRollEnv(object_set="regular", max_steps=3)
    env.reset(seed=0, options={"object": "tetrahedron"})
    flags = [env.step(3)[2:4] for _ in range(3)]  # no-ops on a triangle: never a success
    assert flags == [(False, False), (False, False), (False, True)]


def test_reset_options_and_their_errors():
    env = PolyRollEnv(object_set="regular")
    start, goal = Configuration(0, 0.0, 0.0, 0.0), (0, 0.06, 0.0, 0.0)  # cube: 2ℓ east
    obs, info = env.reset(seed=0, options={"object": "cube", "initial": start, "goal": goal})
    assert info["object_name"] == "cube" and env.configuration == start
    assert info["final_error"] == pytest.approx(0.06)
    np.testing.assert_allclose(obs[:3], [2.0, 0.0, 2.0], atol=1e-6)
    assert obs[8] == 1.0  # the goal face is down
    for options, match in [
        ({"goal_orientation": [1, 0, 0, 0]}, r"unknown reset option\(s\) \['goal_orientation'\]"),
        ({"object": 7}, "object must be an index in 0..2"),
        ({"object": "dodecahedron"}, "not in this split"),
        ({"initial": (9, 0, 0, 0)}, "initial.face must be a face index in 0..5"),
        ({"goal": "north"}, "goal must be a Configuration"),
        ({"initial": (0, np.nan, 0, 0)}, "non-finite"),
    ]:
        with pytest.raises(InvalidInputError, match=match):
            env.reset(seed=0, options={"object": 0, **options})
    # Off the cube's lattice (one edge east with the same heading): named nearest config.
    with pytest.raises(UnreachableTargetError, match=r"nearest reachable configuration is "
                       r"\(face 0, .*\) at distance 0\.03 m"):
        env.reset(seed=0, options={"object": "cube", "initial": start, "goal": (0, 0.03, 0, 0)})
    with pytest.raises(InvalidInputError, match="render_mode"):
        PolyRollEnv(render_mode="ascii")
    for kwargs, match in [({"goal_rolls": [3, 1]}, "goal_rolls"), ({"split": "val"}, "split"),
                          ({"object_set": "gears"}, "object_set"), ({"max_steps": 0}, "max_steps"),
                          ({"reward": {"sucess": 1}}, "unknown weight"),
                          ({"size": -1}, "size")]:
        with pytest.raises(InvalidInputError, match=match):
            PolyRollEnv(**kwargs)


def test_object_sets_splits_and_spaces():
    train, test = poly_object_set("mixed", "train"), poly_object_set("mixed", "test")
    assert not {o.name for o in train} & {o.name for o in test}
    for o in train + test:
        assert o.rolling.polyhedron.length_scale == pytest.approx(0.03)
        dense = reachable_set_is_dense(o.rolling.polyhedron)
        assert dense == o.name.startswith("random"), o.name
    cube = next(o for o in train if o.name == "cube")
    assert lattice_structure(cube.rolling).translation_mesh == pytest.approx(0.03 * np.sqrt(2))
    a, b = PolyRollEnv(split="train"), PolyRollEnv(split="test")
    assert a.observation_space == b.observation_space and a.action_space == b.action_space
    assert poly_object_set("mixed", "train") is train  # cached


# -- planner, vector envs, training and evaluation -----------------------------------------------
def test_tipping_policy_solves_held_out_parts_and_beats_random():
    env = gym.make(ID, split="test")
    policy = TippingPolicy(env)
    rng = np.random.default_rng(0)
    wins = {"tipping": 0, "random": 0}
    for seed in range(15):
        for name in wins:
            obs, _ = env.reset(seed=seed)
            done = False
            while not done:
                a = policy.predict(obs)[0] if name == "tipping" else int(rng.integers(4))
                obs, _, term, trunc, info = env.step(a)
                done = term or trunc
            wins[name] += info["is_success"]
    assert wins["tipping"] == 15 and policy.failures == 0
    assert wins["random"] < 10
    with pytest.raises(InvalidInputError, match="drives rollrl/PolyRoll-v0"):
        TippingPolicy(gym.make("rollrl/PlateBall-v0"))


def test_make_vec_env_falls_back_to_single_envs_seeded_seed_plus_b():
    venv = make_vec_env(ID, 3, seed=10, object_set="regular")
    assert isinstance(venv, DummyVecEnv)
    obs = venv.reset()
    for b in range(3):
        single, _ = PolyRollEnv(object_set="regular").reset(seed=10 + b)
        np.testing.assert_array_equal(obs[b], single)
    obs, _rewards, _dones, infos = venv.step(np.array([0, 1, 2]))
    assert obs.shape == (3, 30) and "final_error" in infos[0]
    assert isinstance(make_vec_env("rollrl/PlateBall-v0", 2), RollingVecEnv)
    with pytest.raises(InvalidInputError, match="no batched vector env"):
        make_vec_env("rollrl/PlateRollMuJoCo-v0", 2)
    with pytest.raises(InvalidInputError, match="n_envs"):
        make_vec_env(ID, 0)
    vec = gym.make_vec(ID, num_envs=2)
    assert vec.reset(seed=0)[0].shape == (2, 30)


def test_training_and_head_to_head_on_polyroll(tmp_path):
    from rollrl.evaluation import evaluate
    from rollrl.training import load_agent, load_config, train

    path = tmp_path / "tiny.yaml"
    path.write_text(
        f"inherit: {CONFIGS / 'polyroll.yaml'}\nname: tinypoly\npolicy: {{net_arch: [16, 16]}}\n"
        "ppo: {n_steps: 16, batch_size: 64, n_epochs: 2}\n"
        "train: {total_timesteps: 512, n_envs: 4, eval_every: 256, eval_episodes: 4,"
        " checkpoint_every: 256}\n"
    )
    cfg = load_config(path)
    assert cfg.env.id == ID and cfg.eval.suite == "polyroll-test"
    run = train(cfg, tmp_path / "runs", progress=False)
    agent = load_agent(run)
    obs, _ = gym.make(ID).reset(seed=0)
    action, _ = agent.predict(obs)
    assert int(action) in range(4)
    _results, out = evaluate(checkpoint=run, episodes=3, out=tmp_path / "ev", progress=False)
    data = json.loads((out / "results.json").read_text())
    assert set(data["contenders"]) == {"agent", "tipping", "random"}
    assert data["error_unit"] == "m" and data["success_threshold"] == pytest.approx(0.0075)
    for r in data["contenders"].values():
        for key in ("success_rate", "final_error_median", "plate_travel_median",
                    "decision_time_ms_median", "episodes"):
            assert key in r
        assert r["episodes"] == 3
    assert data["contenders"]["tipping"]["success_rate"] == 1.0
    assert "final error median (m)" in (out / "results.md").read_text()
    # Planners only, and the same tasks again give the same numbers.
    again, _ = evaluate(suite="polyroll-test", compare=["tipping", "random"], episodes=3,
                        out=tmp_path / "ev2", progress=False)
    for name in ("tipping", "random"):
        assert again["contenders"][name]["final_error_median"] == \
            data["contenders"][name]["final_error_median"]
    with pytest.raises(InvalidInputError, match="plans plate motions"):
        evaluate(suite="polyroll-test", compare=["continuation"], episodes=1, progress=False)
    with pytest.raises(InvalidInputError, match="drives rollrl/PolyRoll-v0"):
        evaluate(suite="plateball-test", compare=["tipping"], episodes=1, progress=False)
    with pytest.raises(InvalidInputError, match="cannot be recorded"):
        evaluate(suite="polyroll-test", compare=["random"], episodes=1,
                 rerun=tmp_path / "x.rrd", progress=False)
    with pytest.raises(InvalidInputError, match="trained on rollrl/PolyRoll-v0"):
        evaluate(checkpoint=run, suite="plateball-test", progress=False)


CHECKPOINT = pathlib.Path(__file__).resolve().parents[1] / "checkpoints" / "polyroll-seed0"


def test_committed_checkpoint_fits_the_env():
    """The shipped agent loads against today's env (an observation change would break it)."""
    from rollrl.training import load_agent

    agent = load_agent(CHECKPOINT)
    assert agent.config.env.id == ID and agent.config.eval.suite == "polyroll-test"
    env = gym.make(ID, split="test")
    obs, _ = env.reset(seed=0)
    action, _ = agent.predict(obs)
    assert env.action_space.contains(int(action))


def test_committed_checkpoint_beats_random_on_the_held_out_suite(tmp_path):
    from rollrl.evaluation import evaluate

    results, _ = evaluate(checkpoint=CHECKPOINT, compare=["random"], episodes=60,
                          out=tmp_path / "ev", progress=False)
    agent, rand = results["contenders"]["agent"], results["contenders"]["random"]
    assert agent["success_rate"] > rand["success_rate"] + 0.3
