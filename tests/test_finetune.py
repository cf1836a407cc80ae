"""Fine-tuning: a run started from another run's policy (``train.init_from``), and training in
an env without a batched form (``rollrl/PlateRollMuJoCo-v0``, single envs in worker processes)."""

import dataclasses
import hashlib
import json
import pathlib

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

import rollrl  # noqa: F401  (registers the envs)
from rollrl.envs import make_vec_env
from rollrl.evaluation.suites import get_suite
from rollrl.training import ConfigError, load_config, train
from rollrl.training.checkpoint import load_agent
from rollrl.training.config import validate_config

CONFIGS = pathlib.Path(__file__).resolve().parents[1] / "configs"
MUJOCO = "rollrl/PlateRollMuJoCo-v0"


@pytest.fixture
def tiny_config(tiny_path):
    return load_config(tiny_path)


def _init(cfg, source, **ppo):
    train_cfg = dataclasses.replace(cfg.train, init_from=str(source))
    return cfg.replace(train=train_cfg, ppo=dataclasses.replace(cfg.ppo, **ppo))


def _weights(run):
    return torch.load(run / "policy.pt", map_location="cpu", weights_only=True)


def test_a_run_starts_from_the_policy_and_statistics_of_init_from(tiny_config, tmp_path):
    source = train(tiny_config, tmp_path / "a", progress=False)
    # A learning rate that moves Adam's weights by ~1e-12 a step: what the run ends with is
    # what it started from.
    slow = dict(learning_rate=1e-12)
    tuned = train(_init(tiny_config, source, **slow), tmp_path / "b", progress=False)
    fresh = train(tiny_config.replace(ppo=dataclasses.replace(tiny_config.ppo, **slow)),
                  tmp_path / "c", progress=False)
    a, b, c = _weights(source), _weights(tuned), _weights(fresh)
    assert a.keys() == b.keys()
    gap = max(float((a[k] - b[k]).abs().max()) for k in a)
    assert gap < 1e-8  # the source's policy, log_std included
    # The fresh run (same seed) ends where the source started: the source trained 1e-2 away
    # from there, so the fine-tuned run is the source's network, not the seed's.
    assert max(float((a[k] - c[k]).abs().max()) for k in a) > 1e-3
    meta = json.loads((tuned / "metadata.json").read_text())
    assert meta["init_from"] == {
        "run": str(source),
        "policy_sha256": hashlib.sha256((source / "policy.pt").read_bytes()).hexdigest(),
    }
    # The observation statistics went on from the source's: its count plus what a fresh run
    # counts (VecNormalize starts at 1e-4).
    na, nb, nc = (np.load(r / "normalization.npz") for r in (source, tuned, fresh))
    assert float(nb["count"]) == pytest.approx(float(na["count"]) + float(nc["count"]) - 1e-4)
    # A fine-tuned agent still evaluates as any run folder does.
    assert load_agent(tuned).config.train.init_from == str(source)


def test_init_from_is_checked_before_a_run_folder_exists(tiny_config, tmp_path):
    with pytest.raises(ConfigError, match=r"train.init_from .*nowhere.*config.yaml does not exist"):
        validate_config(_init(tiny_config, tmp_path / "nowhere"))
    source = train(tiny_config, tmp_path / "a", progress=False)
    wider = tiny_config.replace(policy=dataclasses.replace(tiny_config.policy,
                                                           net_arch=[32, 32]))
    with pytest.raises(ConfigError, match=r"train.init_from .*its policy .*16, 16.* is not "
                                          r"this config's .*32, 32"):
        validate_config(_init(wider, source))
    roll = load_config(CONFIGS / "plateroll.yaml", check_env=False)
    small = roll.replace(policy=tiny_config.policy)
    with pytest.raises(ConfigError, match=r"its observation space has shape \(8,\), "
                                          r"rollrl/PlateRoll-v0 with env.kwargs has \(\d+,\)"):
        validate_config(_init(small, source))
    path = tmp_path / "bad.yaml"
    path.write_text(f"inherit: {CONFIGS / 'plateball.yaml'}\ntrain:\n  init_from: 3\n")
    with pytest.raises(ConfigError, match=r"train\.init_from must be a string, got 3"):
        load_config(path)
    assert not (tmp_path / "runs").exists()


def test_an_env_without_a_batched_form_steps_single_envs_in_worker_processes():
    kwargs = {"object_set": "mixed"}
    with pytest.raises(Exception, match="no batched vector env"):
        make_vec_env(MUJOCO, 2, **kwargs)  # not without asking
    one = make_vec_env(MUJOCO, 1, seed=7, processes=True, **kwargs)
    assert isinstance(one, DummyVecEnv)
    one.close()
    venv = make_vec_env(MUJOCO, 2, seed=7, processes=True, **kwargs)
    try:
        assert isinstance(venv, SubprocVecEnv) and venv.num_envs == 2
        obs = venv.reset()
        actions = np.array([[0.5, -0.2], [-0.3, 0.8]], np.float32)
        stepped, rewards, _, _ = venv.step(actions)
    finally:
        venv.close()
    for b in range(2):  # sub-env b is the single env seeded 7 + b, step for step
        single = gym.make(MUJOCO, **kwargs)
        first, _ = single.reset(seed=7 + b)
        np.testing.assert_array_equal(obs[b], first)
        nxt, r, *_ = single.step(actions[b])
        np.testing.assert_array_equal(stepped[b], nxt)
        assert rewards[b] == r
        single.close()
    assert not np.array_equal(obs[0], obs[1])


def test_a_mujoco_training_config_bounds_its_worker_processes(tmp_path):
    path = tmp_path / "m.yaml"
    path.write_text(f"inherit: {CONFIGS / 'plateroll.yaml'}\nenv:\n  id: {MUJOCO}\n")
    with pytest.raises(ConfigError, match=r"train.n_envs must be ≤ 64 for "
                                          r"rollrl/PlateRollMuJoCo-v0.*worker process.*128"):
        load_config(path)


def test_the_analytic_suites_run_a_mujoco_agent_on_the_analytic_backend():
    from rollrl.envs.plate_roll import PlateRollMuJoCoEnv

    mujoco = PlateRollMuJoCoEnv.make_config(object_set="wide", shape_degree=0)
    for name in ("plateroll-test", "plateroll-test-wide", "plateroll-test-hard"):
        cfg = get_suite(name).env_config(mujoco)
        assert cfg.physics.backend == "analytic", name
        assert cfg.sensing.shape_degree == 0  # the agent's own observation is kept
    assert get_suite("plateroll-mujoco-test").env_config(None).physics.backend == "mujoco"


def test_fine_tuning_in_mujoco_runs_end_to_end(tmp_path):
    """A tiny PlateRoll agent, fine-tuned in MuJoCo in two worker processes."""
    base = tmp_path / "base.yaml"
    base.write_text(f"""inherit: {CONFIGS / 'plateroll.yaml'}
name: tinyroll
policy: {{net_arch: [16, 16]}}
ppo: {{n_steps: 16, batch_size: 64, n_epochs: 2}}
train: {{total_timesteps: 64, n_envs: 4, eval_every: 0, eval_episodes: 2, checkpoint_every: 0}}
eval: {{episodes: 2, compare: []}}
""")
    source = train(load_config(base), tmp_path / "runs", progress=False)
    tune = tmp_path / "tune.yaml"
    tune.write_text(f"""inherit: {base}
name: tinyroll-mujoco
env: {{id: {MUJOCO}}}
ppo: {{batch_size: 32}}
train: {{init_from: {source}, total_timesteps: 32, n_envs: 2, eval_every: 32}}
eval: {{suite: plateroll-mujoco-test}}
""")
    run = train(load_config(tune), tmp_path / "runs", progress=False)
    meta = json.loads((run / "metadata.json").read_text())
    assert meta["status"] == "complete" and meta["timesteps"] == 32
    assert meta["init_from"]["run"] == str(source)
    rows = (run / "metrics.csv").read_text().splitlines()
    assert rows[0].startswith("timesteps,success_rate") and rows[1].startswith("32,")
