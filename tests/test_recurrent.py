"""Recurrent (LSTM) agents: trained, resumed, loaded and evaluated with their memory."""

import json
import pathlib

import numpy as np
import pytest

from rollrl.training import load_agent, load_config, train

CONFIGS = pathlib.Path(__file__).resolve().parents[1] / "configs"

TINY = """
inherit: {base}
name: tinylstm
policy: {{net_arch: [16], recurrent: true, lstm_hidden_size: 8}}
ppo: {{n_steps: 16, batch_size: 64, n_epochs: 2}}
train: {{total_timesteps: 512, n_envs: 8, eval_every: 256, eval_episodes: 4,
        checkpoint_every: 256}}
eval: {{episodes: 2, compare: [random]}}
"""


@pytest.fixture
def run(tmp_path):
    pytest.importorskip("sb3_contrib")
    path = tmp_path / "tiny.yaml"
    path.write_text(TINY.format(base=CONFIGS / "plateball.yaml"))
    return train(load_config(path), tmp_path / "runs", progress=False)


def test_recurrent_agent_keeps_and_resets_its_memory(run):
    from sb3_contrib import RecurrentPPO

    agent = load_agent(run)
    assert agent.recurrent and isinstance(agent.model, RecurrentPPO)
    obs = np.random.default_rng(0).normal(size=(3, *agent.model.observation_space.shape))
    obs = obs.astype(np.float32)
    start = np.ones(3, dtype=bool)
    a0, s0 = agent.predict(obs, state=None, episode_start=start)
    a1, s1 = agent.predict(obs, state=s0, episode_start=~start)  # same input, with memory
    assert s0[0].shape == (1, 3, 8) and not np.allclose(s0[0], s1[0])
    assert not np.allclose(a0, a1)  # the memory changes the action
    a2, _ = agent.predict(obs, state=s1, episode_start=start)  # a new episode forgets
    np.testing.assert_allclose(a2, a0, atol=1e-6)


def test_recurrent_run_resumes_and_evaluates(run, tmp_path):
    import yaml

    from rollrl.evaluation import evaluate

    data = yaml.safe_load((run / "config.yaml").read_text())
    data["train"]["total_timesteps"] = 1024
    (run / "config.yaml").write_text(yaml.safe_dump(data))
    partial = run.with_name(run.name + ".partial")
    run.rename(partial)
    done = train(None, resume=partial, progress=False)
    assert json.loads((done / "metadata.json").read_text())["timesteps"] >= 1024
    results, _ = evaluate(checkpoint=done, episodes=2, compare=["random"],
                          out=tmp_path / "ev", progress=False)
    assert results["contenders"]["agent"]["episodes"] == 2
