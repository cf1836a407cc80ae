"""Imitation of the in-env planner before PPO: demonstrations, cloning, config validation."""

import dataclasses
import pathlib

import numpy as np
import pytest
import torch

from rollrl.training import ConfigError, load_config
from rollrl.training.config import ImitationConfig
from rollrl.training.imitation import collect_demonstrations, discounted_returns, pretrain
from rollrl.training.runner import build_model, make_training_env

CONFIGS = pathlib.Path(__file__).resolve().parents[1] / "configs"


def test_discounted_returns_restart_at_episode_ends():
    r = np.array([[1.0, 2.0], [1.0, 0.0], [1.0, 4.0], [1.0, 1.0]])
    d = np.array([[False, False], [True, False], [False, True], [False, False]])
    g = discounted_returns(r, d, 0.9)
    np.testing.assert_allclose(g[:, 0], [1 + 0.9, 1, 1 + 0.9, 1])
    np.testing.assert_allclose(g[:, 1], [2 + 0.9 * 0 + 0.81 * 4, 0 + 0.9 * 4, 4, 1])


@pytest.fixture
def small(tmp_path):
    cfg = load_config(CONFIGS / "plateball.yaml")
    cfg = cfg.replace(
        env=dataclasses.replace(cfg.env, kwargs={**cfg.env.kwargs, "goal_max_angle": 1.0}),
        train=dataclasses.replace(cfg.train, n_envs=8, eval_episodes=8),
        ppo=dataclasses.replace(cfg.ppo, batch_size=512),
        imitation=ImitationConfig(demo_steps=160, n_envs=8, epochs=30, batch_size=32,
                                  planner={"method": "continuation", "replan_every": 5}),
    )
    return cfg


def test_demonstrations_are_the_planners_actions_on_training_observations(small):
    demos = collect_demonstrations(small, seed=0)
    venv = make_training_env(small, seed=0)
    assert demos["obs"].shape == (160, venv.observation_space.shape[0])
    assert demos["actions"].shape == (160, 2)
    assert np.all(np.abs(demos["actions"]) <= 1) and np.abs(demos["actions"]).max() > 0.1
    assert demos["episodes"] > 0 and demos["successes"] == demos["episodes"]
    # The first observation of sub-env 0 is the plain env's first observation (same seed
    # stream, same task): the planner's action was stripped, nothing else.
    from rollrl.envs import make_vec_env
    from rollrl.training.imitation import DEMO_SEED_OFFSET

    plain = make_vec_env(small.env.id, 8, seed=DEMO_SEED_OFFSET, **small.env.kwargs).reset()
    np.testing.assert_allclose(demos["obs"][:8], plain, atol=1e-6)


def test_cloning_fits_the_planner_and_its_returns(small):
    venv = make_training_env(small, seed=0)
    model = build_model(small, venv, None)
    demos = collect_demonstrations(small, seed=0)
    log_std = model.policy.log_std.detach().clone()

    def errors():
        obs = torch.as_tensor(venv.normalize_obs(demos["obs"]))
        with torch.no_grad():
            mean = model.policy.get_distribution(obs).distribution.mean.numpy()
            value = model.policy.predict_values(obs).numpy()[:, 0]
        return (np.mean(np.sum((mean - demos["actions"]) ** 2, axis=1)),
                np.mean((value - demos["returns"]) ** 2))

    venv.obs_rms.update(demos["obs"])  # what pretrain does first, so "before" is comparable
    before = errors()
    info = pretrain(model, small, seed=0)
    after = errors()
    assert after[0] < 0.25 * before[0] and after[1] < 0.25 * before[1]
    assert info["demo_steps"] == 160 and info["demo_success_rate"] == 1.0
    assert torch.equal(model.policy.log_std.detach(), log_std)  # exploration left to PPO


def test_imitation_config_is_validated(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text(f"inherit: {CONFIGS / 'plateball.yaml'}\n"
                    "imitation: {demo_steps: 10, planner: {method: rrt}}\n")
    with pytest.raises(ConfigError, match=r"imitation\.planner"):
        load_config(path)
    path.write_text(f"inherit: {CONFIGS / 'plateball.yaml'}\nimitation: {{demo_steps: -1}}\n")
    with pytest.raises(ConfigError, match=r"imitation\.demo_steps must be ≥ 0"):
        load_config(path)


def test_demonstrations_are_drawn_with_the_imitation_env_arguments(small):
    from rollrl.envs import make_vec_env
    from rollrl.training.imitation import DEMO_SEED_OFFSET

    cfg = small.replace(imitation=dataclasses.replace(small.imitation, demo_steps=8,
                                                      env={"goal_max_angle": 0.3}))
    demos = collect_demonstrations(cfg, seed=0)
    first = {angle: make_vec_env(small.env.id, 8, seed=DEMO_SEED_OFFSET,
                                 **{**small.env.kwargs, "goal_max_angle": angle}).reset()
             for angle in (0.3, 1.0)}
    np.testing.assert_allclose(demos["obs"], first[0.3], atol=1e-6)
    assert np.abs(demos["obs"] - first[1.0]).max() > 0.1  # the training env's would differ


def test_imitation_env_is_validated(tmp_path):
    path = tmp_path / "c.yaml"
    base = f"inherit: {CONFIGS / 'plateball.yaml'}\n"
    for env, message in (("{planner: shooting}", r"imitation\.env\.planner: set by"),
                         ("{clock_periods: [8]}", r"imitation\.env .* changes the observation"),
                         ("{goal_max_angel: 1}", r"imitation\.env / imitation\.planner .*"
                                                 r"goal_max_angel")):
        path.write_text(base + f"imitation: {{demo_steps: 10, env: {env}}}\n")
        with pytest.raises(ConfigError, match=message):
            load_config(path)
    path.write_text(base + "imitation: {demo_steps: 10, env: {goal_max_angle: 0.5}}\n")
    assert load_config(path).imitation.env == {"goal_max_angle": 0.5}
