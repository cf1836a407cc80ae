"""The one episode loop of periodic evaluation and the head-to-head (rollrl.evaluation.episodes)."""

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

from rollrl.evaluation.episodes import episode_error, run_episodes
from rollrl.evaluation.headtohead import SuiteEpisodes, run_contender
from rollrl.evaluation.suites import SUITES, Suite, get_suite


class Scripted(gym.Env):
    """Episodes of a fixed length ending in a time-out, or terminated early when ``singular``."""

    observation_space = gym.spaces.Box(-1, 1, (1,))
    action_space = gym.spaces.Box(-1, 1, (1,))

    def __init__(self, length, singular=False, reward=1.0):
        self.length, self.singular, self.reward, self.t = length, singular, reward, 0

    def reset(self, seed=None, options=None):
        self.t = 0
        return np.zeros(1, np.float32), {"orientation_error": 10.0}

    def step(self, action):
        self.t += 1
        info = {"is_success": False, "orientation_error": 10.0 - self.t,
                "plate_travel": 0.01 * self.t, "singular": self.singular}
        end = self.t >= self.length
        return np.zeros(1, np.float32), self.reward, end and self.singular, \
            end and not self.singular, info


def test_records_of_a_vector_env():
    venv = DummyVecEnv([lambda: Scripted(3), lambda: Scripted(5, singular=True, reward=2.0)])
    records = run_episodes(lambda obs, state, start: (np.zeros((2, 1)), state), venv, 4)
    assert [r.steps for r in records] == [3, 5, 3, 5]  # 2 per sub-env, in the order they end
    assert [r.end for r in records] == ["time-out", "singular"] * 2
    assert [r.episode_return for r in records] == [3.0, 10.0] * 2
    assert records[1].errors == [10.0, 9.0, 8.0, 7.0, 6.0, 5.0]  # the reset info, then steps
    assert records[1].final_error == 5.0 and records[1].plate_travel == pytest.approx(0.05)


def test_a_suite_env_runs_the_suites_episodes_in_order():
    suite = get_suite("plateball-test")
    env = gym.make(suite.env_id, config=suite.config)
    source = SuiteEpisodes(env, suite, 3, None)
    obs = source.reset()
    seed, options = suite.episode(0)
    ref = gym.make(suite.env_id, config=suite.config)
    np.testing.assert_array_equal(obs[0], ref.reset(seed=seed, options=options)[0])
    records = run_episodes(lambda o, s, start: ([np.zeros(2, np.float32)], s), source, 3)
    for i, r in enumerate(records):  # episode i is the suite's episode i
        seed, options = suite.episode(i)
        _, info = ref.reset(seed=seed, options=options)
        np.testing.assert_allclose(r.initial_orientation, options["initial_orientation"],
                                   atol=1e-12)
        assert r.errors[0] == info["orientation_error"]
        assert r.steps == suite.config.task.max_steps and r.end == "time-out"
    assert source.i == 3  # no fourth episode was started


def test_run_contender_equals_the_loop_on_the_suite(tmp_path):
    """The head-to-head's records are the loop's over the suite's episodes (random: seeded)."""
    suite = get_suite("plateball-test")
    records = run_contender("random", suite, 2, seed=3, progress=False)
    from rollrl.evaluation.contenders import RandomPolicy

    env = gym.make(suite.env_id, config=suite.config)
    policy = RandomPolicy(env, 3)
    again = run_episodes(lambda o, s, start: ([policy.predict(o[0])[0]], s),
                         SuiteEpisodes(env, suite, 2, None), 2)
    for a, b in zip(records, again, strict=True):
        assert (a.success, a.final_error, a.steps, a.errors) == \
            (b.success, b.final_error, b.steps, b.errors)


@pytest.mark.parametrize("name", ["plateball-test", "polyroll-test"])
def test_a_suites_error_key_is_the_loops_error(name):
    """The suite's error_key (its tables' label) names what episode_error reads (the plate
    suites share PlateBall's info keys: one RollingCore)."""
    suite = SUITES[name]
    env = gym.make(suite.env_id, config=suite.config)
    _, info = env.reset(seed=0)
    assert episode_error(info) == info[suite.error_key]
    env.close()


def test_the_suites_error_keys_are_the_two_the_loop_knows():
    assert {s.error_key for s in SUITES.values()} == {Suite.error_key, "final_error"}
