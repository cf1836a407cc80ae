"""Configs, training runs (reproducible, resumable), checkpoints and the head-to-head evaluation."""

import dataclasses
import json
import pathlib

import numpy as np
import pytest
import torch

from rollrl.envs.objects import object_set
from rollrl.errors import InvalidInputError
from rollrl.training import ConfigError, RunError, load_agent, load_config, train

CONFIGS = pathlib.Path(__file__).resolve().parents[1] / "configs"


@pytest.fixture
def tiny_config(tiny_path):
    return load_config(tiny_path)


def _write(tmp_path, text, name="c.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_every_shipped_config_loads(monkeypatch):
    monkeypatch.chdir(CONFIGS.parent)  # train.init_from paths are relative to the repo root
    paths = sorted(CONFIGS.glob("*.yaml"))
    assert len(paths) >= 5
    for path in paths:
        cfg = load_config(path)
        assert cfg.env.id.startswith("rollrl/")


def _resolved(path):
    """A config as it runs: the ExperimentConfig with env.kwargs as the env's typed config."""
    from rollrl.envs import env_class

    cfg = load_config(path, check_env=False)
    typed = env_class(cfg.env.id).make_config(**cfg.env.kwargs)
    return dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, kwargs={})), typed


# Keys that restate a default on purpose: they name what the experiment is.
_NAMING_KEYS = {("plateball.yaml", ("env", "id")), ("plateball.yaml", ("eval", "suite"))}


def test_no_shipped_config_restates_a_default(tmp_path):
    """Each line of a config changes what it resolves to (each default exists once, in the
    code), except base.yaml's deliberate pins and the keys that name the experiment."""
    import shutil

    import yaml

    shutil.copytree(CONFIGS, tmp_path / "configs")
    restated = []
    for path in sorted(CONFIGS.glob("*.yaml")):
        if path.name == "base.yaml":
            continue
        data = yaml.safe_load(path.read_text())
        want = _resolved(path)
        leaves = [(k,) for k, v in data.items() if not isinstance(v, dict)]
        leaves += [(k, sub) for k, v in data.items() if isinstance(v, dict) for sub in v
                   if sub != "kwargs"]
        leaves += [("env", "kwargs", sub) for sub in data.get("env", {}).get("kwargs", {})]
        for leaf in leaves:
            if leaf in (("inherit",), ("name",)) or (path.name, leaf) in _NAMING_KEYS:
                continue
            trimmed = yaml.safe_load(path.read_text())
            holder = trimmed
            for k in leaf[:-1]:
                holder = holder[k]
            del holder[leaf[-1]]
            copy = tmp_path / "configs" / path.name
            copy.write_text(yaml.safe_dump(trimmed))
            try:
                same = _resolved(copy) == want
            except (ConfigError, InvalidInputError):  # needed (e.g. env.id): not a restatement
                same = False
            if same:
                restated.append(f"{path.name}: {'.'.join(leaf)}")
            copy.write_text(path.read_text())
    assert restated == []


def test_config_errors_name_the_key_and_the_file(tmp_path):
    cases = {
        "train:\n  totl_timesteps: 5\n": "unknown key train.totl_timesteps",
        "ppo:\n  gamma: 1.5\n": "ppo.gamma must be in (0, 1]",
        "train:\n  n_envs: many\n": "train.n_envs must be an integer",
        "env:\n  id: rollrl/Nope-v0\n": "is not registered",
        "env:\n  id: rollrl/PlateBall-v0\n  kwargs: {radios: 0.03}\n": "env.kwargs.radios",
        "inherit: missing.yaml\n": "does not exist",
    }
    for text, message in cases.items():
        path = _write(tmp_path, text)
        with pytest.raises(ConfigError) as exc:
            load_config(path)
        assert message in str(exc.value) and str(path.name) in str(exc.value)


def test_inheritance_overrides_only_what_it_names(tmp_path):
    _write(tmp_path, "name: a\nppo:\n  learning_rate: 1e-3\n  n_epochs: 3\n", "a.yaml")
    cfg = load_config(_write(tmp_path, "inherit: a.yaml\nppo:\n  n_epochs: 7\n"), check_env=False)
    assert cfg.ppo.learning_rate == 1e-3 and cfg.ppo.n_epochs == 7 and cfg.name == "a"


def test_same_seed_same_learning_curve_and_run_folder_contents(tiny_config, tmp_path):
    a = train(tiny_config, tmp_path / "a", progress=False)
    b = train(tiny_config, tmp_path / "b", progress=False)
    assert a.name == "tiny-seed0" and not a.with_name("tiny-seed0.partial").exists()
    for name in (
        "config.yaml",
        "command.txt",
        "metadata.json",
        "policy.pt",
        "metrics.csv",
        "normalization.npz",
        "best_policy.pt",
    ):
        assert (a / name).exists(), name
    assert (a / "tb").is_dir() and (a / "checkpoints" / "step_2048" / "model.pt").is_file()
    meta = json.loads((a / "metadata.json").read_text())
    assert meta["status"] == "complete" and meta["seed"] == 0 and "torch" in meta["versions"]
    assert (a / "metrics.csv").read_text() == (b / "metrics.csv").read_text()
    wa = torch.load(a / "policy.pt", weights_only=True)
    wb = torch.load(b / "policy.pt", weights_only=True)
    assert all(torch.equal(wa[k], wb[k]) for k in wa)
    c = train(
        tiny_config.replace(train=dataclasses.replace(tiny_config.train, seed=1)),
        tmp_path / "a",
        progress=False,
    )
    assert (c / "metrics.csv").read_text() != (a / "metrics.csv").read_text()


def test_resume_trains_a_finished_run_longer(tiny_config, tmp_path):
    short = tiny_config.replace(train=dataclasses.replace(tiny_config.train, total_timesteps=1024))
    run = train(short, tmp_path, progress=False)
    done = train(None, resume=run, total_timesteps=2048, progress=False)
    assert done == run and done.exists() and not run.with_name(run.name + ".partial").exists()
    meta = json.loads((done / "metadata.json").read_text())
    assert meta["timesteps"] == 2048 and meta["resumed_from"] == "checkpoints/step_1024"
    assert (done / "best_policy.pt").is_file()  # the best model as of 1024 was put back
    assert load_config(done / "config.yaml").train.total_timesteps == 2048
    # Checkpoints keep their schedule (every 1024 steps) across the resume.
    steps = sorted(int(p.name.removeprefix("step_")) for p in (done / "checkpoints").iterdir())
    assert steps == [1024, 2048], steps
    (tmp_path / "nothing").mkdir()
    with pytest.raises(RunError, match=r"no config\.yaml"):
        train(None, resume=tmp_path / "nothing", progress=False)


def test_a_training_checkpoint_loads_as_the_policy_of_its_step(tiny_config, tmp_path):
    run = train(tiny_config, tmp_path, progress=False)  # checkpoints at 1024 and 2048 steps
    final, last = load_agent(run), load_agent(run / "checkpoints" / "step_2048")
    early = load_agent(run / "checkpoints" / "step_1024")
    obs = np.random.default_rng(0).normal(size=(32, *final.model.observation_space.shape))
    obs = obs.astype(np.float32)
    np.testing.assert_array_equal(last.predict(obs)[0], final.predict(obs)[0])
    assert not np.array_equal(early.predict(obs)[0], final.predict(obs)[0])
    # the step's normalization
    np.testing.assert_array_equal(last.normalization.mean, final.normalization.mean)
    assert not np.array_equal(early.normalization.mean, final.normalization.mean)
    with pytest.raises(RunError, match="--best is for a finished run"):
        load_agent(run / "checkpoints" / "step_1024", best=True)
    from rollrl.errors import InvalidInputError
    from rollrl.evaluation import evaluate

    with pytest.raises(InvalidInputError, match="give --out"):
        evaluate(checkpoint=run / "checkpoints" / "step_1024", episodes=1, progress=False)
    assert sorted(p.name for p in (run / "checkpoints" / "step_1024").iterdir()) == sorted(
        ["model.pt", "state.json", "normalization.npz", "best_policy.pt",
         "best_normalization.npz"])


def test_checkpoint_errors_are_clear(tiny_config, tmp_path):
    with pytest.raises(RunError, match="does not exist"):
        load_agent(tmp_path / "missing")
    (tmp_path / "x.partial").mkdir()
    with pytest.raises(RunError, match="incomplete run"):
        load_agent(tmp_path / "x.partial")
    run = train(tiny_config, tmp_path / "r", progress=False)
    agent = load_agent(run)
    action, _ = agent.predict(np.zeros(agent.model.observation_space.shape, np.float32))
    assert action.shape == (2,)
    (run / "policy.pt").write_bytes(b"not a torch file")
    with pytest.raises(RunError, match="corrupt"):
        load_agent(run)
    (run / "policy.pt").unlink()
    with pytest.raises(RunError, match=r"policy\.pt is missing"):
        load_agent(run)


def test_head_to_head_writes_the_results(tiny_config, tmp_path, monkeypatch):
    from rollrl.envs import PlateBallConfig
    from rollrl.evaluation import evaluate
    from rollrl.evaluation.suites import SUITES, Suite

    run = train(tiny_config, tmp_path / "r", progress=False)
    _, out = evaluate(
        checkpoint=run,
        episodes=3,
        compare=["continuation", "random"],
        out=tmp_path / "ev",
        rerun=tmp_path / "ev.rrd",
        progress=False,
    )
    for name in ("results.json", "results.md", "results.png", "episodes.json"):
        assert (out / name).exists()
    data = json.loads((out / "results.json").read_text())
    assert set(data["contenders"]) == {"agent", "continuation", "random"}
    for r in data["contenders"].values():
        for key in (
            "success_rate",
            "final_error_median",
            "plate_travel_median",
            "decision_time_ms_median",
            "episodes",
        ):
            assert key in r
        assert r["episodes"] == 3
    # The planner solves the sphere; random does not.
    assert data["contenders"]["continuation"]["success_rate"] == 1.0
    assert data["contenders"]["random"]["success_rate"] < 1.0
    from rollrl.viz import read_recording_entities

    assert any("continuation" in e for e in read_recording_entities(tmp_path / "ev.rrd"))
    # Same suite, same tasks: a second run gives the same table for deterministic contenders.
    again, _ = evaluate(
        checkpoint=run, episodes=3, compare=["continuation"], out=tmp_path / "ev2", progress=False
    )
    assert (
        again["contenders"]["agent"]["final_error_median"]
        == data["contenders"]["agent"]["final_error_median"]
    )
    # The config's eval.episodes (3) are for its own suite; another suite runs its own number.
    two = Suite("two", "rollrl/PlateBall-v0", PlateBallConfig(), (), 2, 7, "two")
    monkeypatch.setitem(SUITES, "two", two)
    other, _ = evaluate(checkpoint=run, suite="two", compare=[], out=tmp_path / "two",
                        progress=False)
    assert other["episodes"] == 2 and data["episodes"] == 3
    # Sampled actions (--stochastic): reproducible with the seed, and not the mean action.
    sampled = [
        evaluate(checkpoint=run, episodes=3, compare=[], out=tmp_path / f"st{i}", seed=5,
                 stochastic=True, progress=False)
        for i in range(2)
    ]
    assert sampled[0][0]["deterministic"] is False and data["deterministic"] is True
    runs = [json.loads((out_ / "episodes.json").read_text())["agent"] for _, out_ in sampled]
    keys = ("success", "final_error", "plate_travel", "steps", "errors")
    assert [[e[k] for k in keys] for e in runs[0]] == [[e[k] for k in keys] for e in runs[1]]
    assert sampled[0][0]["contenders"]["agent"]["final_error_median"] != data["contenders"][
        "agent"]["final_error_median"]
    assert "sampled from its policy (seed 5)" in (sampled[0][1] / "results.md").read_text()
    with pytest.raises(InvalidInputError, match="unknown suite"):
        evaluate(compare=["random"], suite="nope", progress=False)
    with pytest.raises(InvalidInputError, match=r"trained on rollrl/PlateBall-v0"):
        evaluate(checkpoint=run, suite="plateroll-test", progress=False)
    with pytest.raises(InvalidInputError, match="unknown contender"):
        evaluate(compare=["oracle"], progress=False)


def test_cli_entry_points(tmp_path, capsys):
    import eval as eval_cli
    import train as train_cli

    assert train_cli.main(["--config", str(_write(tmp_path, "ppo:\n  gamma: 7\n"))]) == 2
    assert "ppo.gamma" in capsys.readouterr().err
    assert (
        eval_cli.main(
            [
                "--compare",
                "random",
                "--episodes",
                "2",
                "--out",
                str(tmp_path / "o"),
                "--no-progress",
            ]
        )
        == 0
    )
    assert "| random |" in capsys.readouterr().out
    assert eval_cli.main(["--checkpoint", str(tmp_path / "none")]) == 2


def test_periodic_evaluation_counts_a_fixed_set_of_episodes():
    """Short successful episodes must not crowd out long failures (the first-to-finish bias)."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    from rollrl.training import evaluate_policy_batched

    class Scripted(gym.Env):  # episodes of a fixed length, success iff short
        observation_space = gym.spaces.Box(-1, 1, (1,))
        action_space = gym.spaces.Box(-1, 1, (1,))

        def __init__(self, length):
            self.length, self.t = length, 0

        def reset(self, seed=None, options=None):
            self.t = 0
            return np.zeros(1, np.float32), {}

        def step(self, action):
            self.t += 1
            done = self.t >= self.length
            info = {"is_success": self.length < 5, "orientation_error": float(self.length)}
            return np.zeros(1, np.float32), 1.0, done, False, info

    venv = DummyVecEnv([lambda: Scripted(2), lambda: Scripted(20)])
    res = evaluate_policy_batched(
        lambda obs, state, start: (np.zeros((2, 1), np.float32), state), venv, episodes=6
    )
    # 3 episodes of each sub-env: half succeed (the first six to finish would all be short).
    assert res["episodes"] == 6 and res["success_rate"] == 0.5
    assert res["return_mean"] == pytest.approx((3 * 2 + 3 * 20) / 6)


CHECKPOINTS = pathlib.Path(__file__).resolve().parents[1] / "checkpoints"


@pytest.mark.parametrize(
    "run",
    sorted(p.parent for p in CHECKPOINTS.rglob("policy.pt")),
    ids=lambda p: str(p.relative_to(CHECKPOINTS)),
)
def test_committed_checkpoints_load_and_run_their_suite(run, tmp_path):
    """Every committed agent still loads, fits its env's spaces and runs its saved suite."""
    from rollrl.evaluation import evaluate

    agent = load_agent(run)
    space = agent.model.observation_space
    action, _ = agent.predict(np.zeros(space.shape, space.dtype))
    actions = agent.model.action_space
    assert actions.contains(np.asarray(action).astype(actions.dtype))
    saved = sorted(run.glob("eval-*/results.json"))
    assert saved, f"{run} has no saved evaluation"
    data = json.loads(saved[0].read_text())
    again, out = evaluate(checkpoint=run, episodes=3, compare=[], suite=data["suite"],
                          out=tmp_path / "ev", progress=False)
    assert out == tmp_path / "ev"  # never over the committed results
    res = again["contenders"]["agent"]
    assert res["episodes"] == 3 and np.isfinite(res["final_error_median"])


def test_initial_action_noise_is_configurable(tiny_config):
    from rollrl.training.runner import build_model, make_training_env

    venv = make_training_env(tiny_config, seed=0)
    default = build_model(tiny_config, venv, None)
    assert torch.all(default.policy.log_std == 0.0)
    small = tiny_config.replace(policy=dataclasses.replace(tiny_config.policy, log_std_init=-2.0))
    model = build_model(small, venv, None)
    assert torch.allclose(model.policy.log_std, torch.full((2,), -2.0))


def _env_for(suite, contender: str, env_kwargs: dict):
    """The env a contender runs the suite in, for a checkpoint trained on ``env_kwargs`` (read
    as eval.py reads a checkpoint's config: ``ExperimentConfig.env.config``)."""
    import gymnasium as gym

    from rollrl.evaluation.headtohead import contender_config
    from rollrl.training.config import EnvConfig

    own = EnvConfig(suite.env_id, env_kwargs).config
    return gym.make(suite.env_id, config=contender_config(suite, contender, own))


def test_planner_contenders_do_not_inherit_a_residual_agents_planner():
    from rollrl.evaluation.suites import get_suite

    kwargs = {"planner": "continuation", "residual": True}
    suite = get_suite("plateball-tight-test")
    agent_env = _env_for(suite, "agent", kwargs)
    planner_env = _env_for(suite, "continuation-replan", kwargs)
    assert agent_env.unwrapped.core.residual and agent_env.unwrapped.core.planner is not None
    assert not planner_env.unwrapped.core.residual and planner_env.unwrapped.core.planner is None


def test_planner_contenders_plan_on_the_reconstructors_degree_not_the_agents_observation():
    from rollrl.envs.sensing_estimate import SensingConfig
    from rollrl.evaluation.suites import get_suite

    suite = get_suite("plateroll-test")
    size_only = {"shape_degree": 0}  # the headline agent observes the size only
    agent = _env_for(suite, "agent", size_only).unwrapped.core
    planner = _env_for(suite, "continuation-replan", size_only).unwrapped.core
    assert agent.shape_degree == 0 and agent.sensing.config.shape_degree == 0
    default = SensingConfig.shape_degree
    assert default > 0 and planner.sensing.config.shape_degree == default
    # The planner's model is a fit of that degree: (N + 1)² coefficients, not a sphere's one.
    assert planner.sensing.p == (default + 1) ** 2


def test_plate_suites_fix_the_task_whatever_the_agent_trained_on():
    from rollrl.evaluation.suites import get_suite

    trained_on = {"objects_per_family": 40, "shape_degree": 0, "max_steps": 300,
                  "goal_max_angle": 0.5, "success_threshold": 0.3}
    test = _env_for(get_suite("plateroll-test"), "agent", trained_on).unwrapped.core
    train = _env_for(get_suite("plateroll-train"), "agent", trained_on).unwrapped.core
    assert [o.name for o in test.objects] == [o.name for o in object_set("mixed", "test")]
    assert [o.name for o in train.objects] == [o.name for o in object_set("mixed", "train")]
    assert test.shape_degree == 0  # the agent's own observation settings are kept
    wide = _env_for(get_suite("plateroll-test-wide"), "agent", trained_on).unwrapped.core
    assert len(wide.objects) == 384 and not {o.name for o in wide.objects} & {
        o.name for o in object_set("mixed", "train", 128)}
    assert [o.name for o in wide.objects[:24]] == [o.name for o in test.objects]
    assert (test.task.max_steps, test.task.goal_max_angle, test.task.success_threshold) == (
        100, None, 0.1)
    for name, steps, tol in (("plateball-test", 80, 0.1), ("plateball-tight-test", 120, 0.02)):
        env = _env_for(get_suite(name), "agent", {"max_steps": 300, "success_threshold": 0.3})
        task = env.unwrapped.core.task
        assert (task.max_steps, task.success_threshold, task.goal_max_angle) == (steps, tol, None)
