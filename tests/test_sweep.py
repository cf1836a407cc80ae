"""Ray Tune sweeps (multi-seed, grids): trials equal plain runs, mean ± std is right."""

import json

import numpy as np
import pytest

from rollrl.training import ConfigError, load_config, train
from rollrl.training.sweep import apply_overrides, parse_override


def test_overrides_are_validated_and_name_the_key(tiny_path):
    cfg = load_config(tiny_path)
    assert parse_override("ppo.gamma=0.9") == ("ppo.gamma", [0.9])
    assert parse_override("policy.net_arch=[[8],[8,8]]") == ("policy.net_arch", [[8], [8, 8]])
    out = apply_overrides(cfg, {"ppo.gamma": 0.9, "env.kwargs.max_steps": 40})
    assert out.ppo.gamma == 0.9 and out.env.kwargs["max_steps"] == 40
    assert out.ppo.learning_rate == cfg.ppo.learning_rate
    with pytest.raises(ConfigError, match=r"unknown key ppo\.gama"):
        apply_overrides(cfg, {"ppo.gama": 0.9})
    with pytest.raises(ConfigError, match=r"unknown key trian"):
        apply_overrides(cfg, {"trian.seed": 1})
    with pytest.raises(ConfigError, match=r"ppo\.gamma must be in \(0, 1\]"):
        apply_overrides(cfg, {"ppo.gamma": 3.0})
    with pytest.raises(ConfigError, match=r"env\.kwargs\.radios"):
        apply_overrides(cfg, {"env.kwargs.radios": 0.1})
    with pytest.raises(ConfigError, match="KEY=VALUE"):
        parse_override("ppo.gamma")


def test_multi_seed_sweep_matches_plain_runs_and_aggregates(tiny_path, tmp_path, capsys):
    pytest.importorskip("ray.tune")
    import train as train_cli

    rc = train_cli.main([
        "--config", str(tiny_path), "--seeds", "0", "1", "--set", "ppo.n_epochs=[3]",
        "--out", str(tmp_path / "sw"), "--cpus-per-trial", "1",
    ])
    assert rc == 0
    assert "| n_epochs=3 | 2 |" in capsys.readouterr().out
    folder = tmp_path / "sw" / "tiny-sweep"
    assert folder.is_dir() and not folder.with_name("tiny-sweep.partial").exists()
    for name in ("sweep.json", "sweep.md", "sweep.png", "base_config.yaml"):
        assert (folder / name).exists(), name
    data = json.loads((folder / "sweep.json").read_text())
    assert [t["seed"] for t in data["trials"]] == [0, 1]
    # A trial is exactly train() of its config and seed: the same learning curve.
    cfg = apply_overrides(load_config(tiny_path), {"ppo.n_epochs": 3, "train.seed": 1})
    plain = train(cfg, tmp_path / "plain", progress=False)
    trial = folder / data["trials"][1]["run"]
    assert (trial / "metrics.csv").read_text() == (plain / "metrics.csv").read_text()
    # Mean ± std over seeds of each trial's final evaluation (its metrics.csv's last row).
    finals = []
    for t in data["trials"]:
        rows = (folder / t["run"] / "metrics.csv").read_text().strip().splitlines()
        header, last = rows[0].split(","), rows[-1].split(",")
        finals.append(float(last[header.index("final_error_median")]))
        assert t["final"]["final_error_median"] == pytest.approx(finals[-1], rel=1e-12)
    (group,) = data["groups"]
    assert group["point"] == {"ppo.n_epochs": 3} and group["seeds"] == [0, 1]
    assert group["mean"]["final_error_median"] == pytest.approx(np.mean(finals), rel=1e-12)
    assert group["std"]["final_error_median"] == pytest.approx(np.std(finals, ddof=1), rel=1e-12)
    assert finals[0] != finals[1]  # the seeds differ, so the std is not trivially 0
    # Bad input: a sweep folder that exists already; a bad grid key.
    assert train_cli.main(["--config", str(tiny_path), "--seeds", "0",
                           "--out", str(tmp_path / "sw")]) == 2
    assert "exists already" in capsys.readouterr().err
    assert train_cli.main(["--config", str(tiny_path), "--set", "ppo.gama=[1]"]) == 2
    assert "ppo.gama" in capsys.readouterr().err
