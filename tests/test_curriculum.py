"""Training curricula: a linear schedule of a task setting, applied to the training envs."""

import pathlib

import numpy as np
import pytest
from stable_baselines3.common.callbacks import BaseCallback

from rollrl.envs import make_vec_env
from rollrl.errors import InvalidInputError
from rollrl.training import ConfigError, load_config, train
from rollrl.training.config import CurriculumConfig

CONFIGS = pathlib.Path(__file__).resolve().parents[1] / "configs"


def test_schedule_values_and_validation(tmp_path):
    c = CurriculumConfig(field="goal_max_angle", start=0.5, end=2.5, steps=1000)
    assert c.value(0, None) == 0.5
    assert c.value(500, None) == pytest.approx(1.5)
    assert c.value(999, None) == pytest.approx(2.498)
    assert c.value(1000, None) is None  # the configured task takes over
    path = tmp_path / "c.yaml"
    path.write_text(f"inherit: {CONFIGS / 'plateball.yaml'}\ncurriculum:\n  field: radius\n"
                    "  start: 1\n  end: 2\n  steps: 5\n")
    with pytest.raises(ConfigError, match=r"curriculum\.field must be one of"):
        load_config(path)
    path.write_text(f"inherit: {CONFIGS / 'plateball.yaml'}\ncurriculum:\n"
                    "  field: goal_max_angle\n  start: 0.5\n  end: 3\n  steps: 0\n")
    with pytest.raises(ConfigError, match=r"curriculum\.steps must be ≥ 1"):
        load_config(path)


def test_set_task_changes_the_reset_distribution():
    venv = make_vec_env("rollrl/PlateBall-v0", n_envs=64, seed=0)
    venv.set_task(goal_max_angle=0.3)
    venv.reset()
    core = venv.core
    rel = core.R_goal @ np.swapaxes(core.R_start, 1, 2)
    angle = np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1, 1))
    assert angle.max() <= 0.3 + 1e-9 and angle.max() > 0.2
    venv.set_task(goal_max_angle=None)
    venv.reset()
    rel = core.R_goal @ np.swapaxes(core.R_start, 1, 2)
    angle = np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1, 1))
    assert angle.max() > 1.5  # uniform on SO(3) again
    with pytest.raises(InvalidInputError, match="max_steps"):
        venv.set_task(max_steps=3)
    with pytest.raises(InvalidInputError, match="goal_max_angle"):
        venv.set_task(goal_max_angle=4.0)


class _Record(BaseCallback):
    def __init__(self):
        super().__init__()
        self.seen = []

    def _on_rollout_start(self):
        core = self.training_env.unwrapped.core
        self.seen.append((self.num_timesteps, core.task.goal_max_angle))

    def _on_step(self):
        return True


def test_training_follows_the_schedule(tmp_path, monkeypatch):
    path = tmp_path / "c.yaml"
    path.write_text(
        f"inherit: {CONFIGS / 'plateball.yaml'}\nname: cur\npolicy: {{net_arch: [8]}}\n"
        "ppo: {n_steps: 16, batch_size: 128, n_epochs: 1}\n"
        "train: {total_timesteps: 1024, n_envs: 16, eval_every: 0, eval_episodes: 4,\n"
        "        checkpoint_every: 0}\n"
        "curriculum: {field: goal_max_angle, start: 0.5, end: 2.5, steps: 512}\n"
    )
    cfg = load_config(path)
    import rollrl.training.runner as runner

    record = _Record()
    original = runner.CallbackList

    def with_record(callbacks):  # observe the training envs beside the runner's callbacks
        return original([*callbacks, record])

    monkeypatch.setattr(runner, "CallbackList", with_record)
    run = train(cfg, tmp_path / "runs", progress=False)
    steps = [s for s, _ in record.seen]
    expected = [cfg.curriculum.value(s, None) for s in steps]
    assert steps[0] == 0 and len(steps) == 4
    for (s, got), want in zip(record.seen, expected, strict=True):
        assert got == (None if want is None else pytest.approx(want)), s
    assert record.seen[-1][1] is None and record.seen[1][1] == pytest.approx(0.5 + 2.0 * 256 / 512)
    assert (run / "policy.pt").exists()
