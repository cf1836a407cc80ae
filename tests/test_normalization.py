"""One save/load of a run's observation statistics (rollrl.training.normalization)."""

from pathlib import Path

import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from rollrl.training import RunError, load_agent
from rollrl.training.normalization import load_normalization, save_normalization

RUN = Path(__file__).resolve().parents[1] / "checkpoints" / "plateball-seed0"


def _normalized_env(rng):
    import gymnasium as gym

    venv = VecNormalize(DummyVecEnv([lambda: gym.make("Pendulum-v1")]), clip_obs=2.5,
                        epsilon=1e-6)
    venv.obs_rms.update(rng.normal(3.0, 4.0, size=(500, 3)))
    return venv


def test_saved_statistics_load_back_and_normalize_as_vecnormalize(tmp_path):
    rng = np.random.default_rng(0)
    venv = _normalized_env(rng)
    save_normalization(venv, tmp_path / "n.npz")
    norm = load_normalization(tmp_path / "n.npz", shape=(3,))
    np.testing.assert_array_equal(norm.mean, venv.obs_rms.mean)
    np.testing.assert_array_equal(norm.var, venv.obs_rms.var)
    assert (norm.count, norm.clip_obs, norm.epsilon) == (venv.obs_rms.count, 2.5, 1e-6)
    obs = rng.normal(3.0, 20.0, size=(64, 3)).astype(np.float32)  # some beyond the clip
    # VecNormalize hands float32 on; the agent's float64 becomes float32 in the policy
    np.testing.assert_array_equal(norm.normalize(obs).astype(np.float32), venv.normalize_obs(obs))
    assert np.any(np.abs(norm.normalize(obs)) == 2.5)


def test_an_env_without_normalization_saves_nothing(tmp_path):
    import gymnasium as gym

    save_normalization(DummyVecEnv([lambda: gym.make("Pendulum-v1")]), tmp_path / "n.npz")
    assert not (tmp_path / "n.npz").exists()
    assert load_normalization(tmp_path / "n.npz", missing_ok=True) is None
    with pytest.raises(RunError, match=r"n\.npz: no observation statistics there"):
        load_normalization(tmp_path / "n.npz")


def test_a_shape_other_than_the_envs_is_named(tmp_path):
    save_normalization(_normalized_env(np.random.default_rng(1)), tmp_path / "n.npz")
    with pytest.raises(RunError, match=r"n\.npz: statistics for observations of shape \(3,\), "
                                       r"but the env observes \(4,\)"):
        load_normalization(tmp_path / "n.npz", shape=(4,))


@pytest.mark.parametrize("drop", ["count", "clip_obs"])
def test_every_key_is_needed(tmp_path, drop):
    arrays = {"mean": np.zeros(3), "var": np.ones(3), "count": 5.0, "clip_obs": 10.0,
              "epsilon": 1e-8}
    del arrays[drop]
    np.savez(tmp_path / "n.npz", **arrays)
    with pytest.raises(RunError, match=rf"n\.npz: not readable .*lacks \['{drop}'\]"):
        load_normalization(tmp_path / "n.npz")


def test_a_normalizing_run_without_its_statistics_is_refused(tmp_path):
    import shutil

    run = Path(shutil.copytree(RUN, tmp_path / "plateball-seed0"))
    assert load_agent(run).normalization is not None
    (run / "normalization.npz").unlink()  # the old loader silently used raw observations
    with pytest.raises(RunError, match=r"plateball-seed0/normalization\.npz: no observation "
                                       "statistics there"):
        load_agent(run)
