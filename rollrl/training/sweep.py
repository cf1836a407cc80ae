"""Multi-seed and hyperparameter sweeps with Ray Tune (the optional ``sweep`` extra).

A sweep is a base :class:`ExperimentConfig`, a grid of overrides (dotted config keys, e.g.
``ppo.learning_rate`` or ``env.kwargs.shape_degree``, each with a list of values) and a list of
seeds; every grid point × seed is one trial, which is exactly ``train(cfg)`` for that config and
seed (the same run folder, the same learning curve as ``train.py`` on CPU).  Ray Tune schedules
the trials: locally by default (one trial per ``cpus_per_trial`` cores), or on a running Ray
cluster when given its address.  Each periodic evaluation is reported to Tune as it happens.

The sweep folder ``OUT/NAME-sweep`` (``….partial`` until every trial is done) holds

- ``trials/<point>/<name>-seed<S>/``: each trial's run folder (on a cluster the workers write
  them; give an ``out`` on a shared file system to collect them, the metrics reach the driver
  through Tune either way),
- ``sweep.json``: the grid, the seeds, every trial's final and best evaluation and its learning
  curve, and per grid point the mean ± std over seeds (sample standard deviation, ddof = 1;
  0 for a single seed),
- ``sweep.md`` (the table) and ``sweep.png`` (success rate vs steps, mean ± std per point),
- ``ray/``: Tune's own experiment state.

Example (a multi-seed run of a config)::

    python train.py --config configs/plateball.yaml --seeds 0 1 2
    python train.py --config configs/plateroll.yaml --seeds 0 1 --set ppo.learning_rate=[1e-4,3e-4]
"""

from __future__ import annotations

import copy
import itertools
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from rollrl.training.config import (
    ConfigError,
    ExperimentConfig,
    _check_env_kwargs,
    _Invalid,
    parse_assignment,
    validate_config,
)
from rollrl.training.config import config_from_dict as _config_from_dict
from rollrl.training.runner import RunError

__all__ = ["METRICS", "SweepResult", "apply_overrides", "parse_override", "sweep"]

METRICS = ("success_rate", "final_error_median", "plate_travel_median", "return_mean")
"""Evaluation metrics aggregated over seeds."""


def parse_override(text: str) -> tuple[str, list[Any]]:
    """Parse ``KEY=VALUES`` of ``train.py --set``: a dotted key and a YAML value or list.

    A YAML list is the grid of values (``ppo.learning_rate=[1e-4,3e-4]``); anything else is a
    single value (``ppo.gamma=0.99``, ``policy.net_arch=[[64,64]]`` for a list-valued key).

    Raises:
        ConfigError: no ``=``, an empty key, or a value that is not valid YAML.

    Example:
        >>> parse_override("ppo.learning_rate=[1.0e-4, 3.0e-4]")
        ('ppo.learning_rate', [0.0001, 0.0003])
        >>> parse_override("env.kwargs.shape_degree=2")
        ('env.kwargs.shape_degree', [2])
    """
    key, value = parse_assignment(text, "--set", "KEY=VALUE or KEY=[V1,V2,...]")
    values = value if isinstance(value, list) else [value]
    if not values:
        raise ConfigError(f"--set {text!r}: an empty list of values")
    return key, values


def apply_overrides(cfg: ExperimentConfig, overrides: dict[str, Any]) -> ExperimentConfig:
    """``cfg`` with dotted keys set (``{"ppo.gamma": 0.99}``), validated like a config file.

    Raises:
        ConfigError: an unknown key (naming it) or an invalid value.
    """
    data = copy.deepcopy(cfg.to_dict())
    for key, value in overrides.items():
        parts = key.split(".")
        node = data
        for i, part in enumerate(parts[:-1]):
            if not isinstance(node.get(part), dict):
                raise ConfigError(f"--set {key}: unknown key {'.'.join(parts[: i + 1])}")
            node = node[part]
        in_kwargs = parts[:-1] == ["env", "kwargs"]
        if parts[-1] not in node and not in_kwargs:
            raise ConfigError(f"--set {key}: unknown key {key}")
        node[parts[-1]] = value
    out = _config_from_dict(data, source="--set")
    try:
        _check_env_kwargs(out.env)
    except _Invalid as exc:
        raise ConfigError(f"--set: {exc}") from None
    return out


def _point_name(point: dict[str, Any]) -> str:
    if not point:
        return "base"
    return ",".join(f"{k.split('.')[-1]}={v}" for k, v in point.items()).replace("/", "_")


def _trial(spec: dict) -> None:
    """One Tune trial: train the config of one grid point and seed, reporting evaluations."""
    from ray import tune

    from rollrl.training.runner import train

    cfg = _config_from_dict(spec["config"], source="sweep trial")
    train(
        cfg,
        spec["out"],
        progress=False,
        command=spec["command"],
        on_evaluation=lambda metrics: tune.report(dict(metrics)),
    )


@dataclass(frozen=True)
class SweepResult:
    """What :func:`sweep` produced."""

    folder: Path
    """The finished sweep folder."""
    trials: list[dict]
    """Per trial: point, seed, run folder (relative to ``folder``), final and best evaluation,
    learning curve."""
    groups: list[dict]
    """Per grid point: the point, seeds, mean and std of each metric over seeds."""


def _aggregate(trials: list[dict], points: list[dict]) -> list[dict]:
    groups = []
    for point in points:
        rows = [t for t in trials if t["point"] == point]
        group: dict[str, Any] = {"point": point, "seeds": [t["seed"] for t in rows]}
        for stat in ("mean", "std"):
            group[stat] = {}
        for metric in (*METRICS, "best_success_rate"):
            values = np.array(
                [t["best_success_rate"] if metric == "best_success_rate" else t["final"][metric]
                 for t in rows]
            )
            group["mean"][metric] = float(values.mean())
            group["std"][metric] = float(values.std(ddof=1)) if len(values) > 1 else 0.0
        groups.append(group)
    return groups


def _write_reports(folder: Path, name: str, trials: list[dict], groups: list[dict]) -> None:
    lines = [
        f"Sweep `{name}`: mean ± std over seeds of the final evaluation.",
        "",
        "| point | seeds | success | best success | final error median (rad) "
        "| plate travel median (m) | return |",
        "|---|---|---|---|---|---|---|",
    ]
    def cell(g: dict, key: str, fmt: str = "{:.3f}") -> str:
        return f"{fmt.format(g['mean'][key])} ± {fmt.format(g['std'][key])}"

    for g in groups:
        lines.append(
            f"| {_point_name(g['point'])} | {len(g['seeds'])} | {cell(g, 'success_rate')} "
            f"| {cell(g, 'best_success_rate')} | {cell(g, 'final_error_median', '{:.4f}')} "
            f"| {cell(g, 'plate_travel_median')} | {cell(g, 'return_mean', '{:.1f}')} |"
        )
    (folder / "sweep.md").write_text("\n".join(lines) + "\n")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10.0, 3.8))
    panels = (("success_rate", "success rate (held-out goals)", False),
              ("final_error_median", "final error median (rad)", True))
    for ax, (metric, label, log) in zip(axes, panels, strict=True):
        for g in groups:
            curves = [t["curve"] for t in trials if t["point"] == g["point"]]
            n = min(len(c) for c in curves)
            steps = np.array([row["timesteps"] for row in curves[0][:n]])
            values = np.array([[row[metric] for row in c[:n]] for c in curves])
            mean, std = values.mean(axis=0), values.std(axis=0)
            ax.plot(steps, mean, marker="o", label=f"{_point_name(g['point'])} (n={len(curves)})")
            ax.fill_between(steps, mean - std, mean + std, alpha=0.2)
        ax.set_xlabel("environment steps")
        ax.set_ylabel(label)
        if log:
            ax.set_yscale("log")
        else:
            ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"sweep {name}: periodic evaluation, mean ± std over seeds")
    fig.tight_layout()
    fig.savefig(folder / "sweep.png", dpi=120)
    plt.close(fig)


def sweep(
    cfg: ExperimentConfig,
    out: str | Path = "runs",
    *,
    seeds: list[int],
    grid: dict[str, list[Any]] | None = None,
    address: str | None = None,
    cpus_per_trial: float = 1.0,
    num_cpus: int | None = None,
    command: str | None = None,
) -> SweepResult:
    """Train every grid point × seed with Ray Tune and aggregate mean ± std over seeds.

    Args:
        cfg: the base experiment.
        out: parent folder of the sweep folder ``NAME-sweep``.
        seeds: training seeds (``train.seed`` of each trial).
        grid: dotted config key → list of values; the product of the lists is the grid.
        address: a Ray cluster's address (``"auto"``, ``"ray://host:10001"``); None starts a
            local Ray on this machine.
        cpus_per_trial: CPUs Tune reserves per trial (trials run concurrently as CPUs allow).
        num_cpus: CPUs of the local Ray (None: all); ignored with ``address``.
        command: the command line to record in each run folder.

    Raises:
        ImportError: Ray Tune is not installed (``pip install -e .[sweep]``).
        ConfigError: an unknown key or an invalid value in the grid.
        RunError: the sweep folder exists (finished or ``.partial``: never replaced), or a
            trial failed (its error is in the message; the
            folder stays ``….partial``).
    """
    try:
        import ray
        from ray import tune
    except ImportError as exc:
        raise ImportError(
            "sweeps need Ray Tune: install the optional extra with `pip install -e .[sweep]`"
        ) from exc
    if not seeds:
        raise ConfigError("sweep: give at least one seed")
    if len(set(seeds)) != len(seeds):
        raise ConfigError(f"sweep: seeds must be distinct, got {seeds}")
    if cpus_per_trial <= 0:
        raise ConfigError(f"sweep: cpus_per_trial must be > 0, got {cpus_per_trial}")
    grid = dict(grid or {})
    keys = list(grid)
    points = [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*grid.values())]
    configs = {}
    for i, point in enumerate(points):
        base = apply_overrides(cfg, point)
        for seed in seeds:
            configs[i, seed] = apply_overrides(base, {"train.seed": int(seed)})

    for key, trial_cfg in configs.items():  # every trial runnable, before any folder exists
        validate_config(trial_cfg, source=f"sweep point {_point_name(points[key[0]])}")

    final = Path(out).resolve() / f"{cfg.name}-sweep"
    if final.exists():
        raise RunError(f"{final} exists already (kept as it is): choose another --out")
    folder = final.with_name(final.name + ".partial")
    if folder.exists():
        raise RunError(f"{folder} exists already (an interrupted sweep, kept as it is; sweeps do "
                       "not resume): choose another --out, or move it away yourself")
    try:
        (folder / "trials").mkdir(parents=True)
    except OSError as exc:
        raise RunError(f"--out {out}: cannot create the sweep folder {folder} "
                       f"({exc.strerror})") from None
    (folder / "base_config.yaml").write_text(yaml.safe_dump(cfg.to_dict(), sort_keys=False))

    specs = []
    for (i, seed), trial_cfg in configs.items():
        specs.append({
            "point_index": i,
            "seed": int(seed),
            "config": trial_cfg.to_dict(),
            "out": str(folder / "trials" / _point_name(points[i])),
            "command": command or f"sweep {cfg.name} point {_point_name(points[i])} seed {seed}",
        })

    started_here = not ray.is_initialized()
    if started_here:
        ray.init(
            address=address,
            num_cpus=None if address else num_cpus,
            include_dashboard=False,
            log_to_driver=False,
            configure_logging=False,
        )
    try:
        tuner = tune.Tuner(
            tune.with_resources(_trial, {"cpu": cpus_per_trial}),
            param_space=tune.grid_search(specs),
            run_config=tune.RunConfig(
                name="ray", storage_path=str(folder), verbose=0,
                failure_config=tune.FailureConfig(max_failures=0),
            ),
            tune_config=tune.TuneConfig(metric="success_rate", mode="max"),
        )
        t0 = time.perf_counter()
        results = tuner.fit()
        elapsed = time.perf_counter() - t0
    finally:
        if started_here:
            ray.shutdown()

    errors = [r.error for r in results if r.error is not None]
    if errors:
        raise RunError(
            f"sweep {cfg.name}: {len(errors)} of {len(specs)} trials failed; first: "
            f"{errors[0]}; the partial sweep is in {folder}"
        )
    trials = []
    for r in results:
        spec = r.config
        curve = [
            {k: float(row[k]) for k in ("timesteps", *METRICS)}
            for _, row in r.metrics_dataframe.iterrows()
        ]
        trials.append({
            "point": points[spec["point_index"]],
            "seed": spec["seed"],
            "run": str((Path(spec["out"]) / f"{cfg.name}-seed{spec['seed']}").relative_to(folder)),
            "final": curve[-1],
            "best_success_rate": max(row["success_rate"] for row in curve),
            "curve": curve,
        })
    trials.sort(key=lambda t: (points.index(t["point"]), t["seed"]))
    groups = _aggregate(trials, points)
    (folder / "sweep.json").write_text(json.dumps({
        "name": cfg.name,
        "seeds": [int(s) for s in seeds],
        "grid": grid,
        "address": address,
        "wall_time_s": elapsed,
        "trials": trials,
        "groups": groups,
    }, indent=2))
    _write_reports(folder, cfg.name, trials, groups)
    folder.rename(final)
    return SweepResult(final, trials, groups)
