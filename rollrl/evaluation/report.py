"""The results tables of ``docs/results.md`` and the README, built from the committed evidence.

Every figure in those tables is read from a ``results.json`` that ``eval.py`` wrote into a
committed run folder under ``checkpoints/`` (a contender's summary: ``success_rate``,
``final_error_median``, ...; :func:`rollrl.evaluation.write_results`), from a run's
``metrics.csv`` (periodic evaluations during training), or computed from several of them (mean
± sample standard deviation over seeds, ddof 1).  A markdown file holds each table between two
marker comments::

    <!-- report:NAME -->
    | ... the table ... |
    <!-- /report:NAME -->

and this module rewrites what lies between them, so that no figure drifts from its evidence:

    python -m rollrl.evaluation.report            # print every table
    python -m rollrl.evaluation.report --write    # rewrite the tables in README.md, docs/
    python -m rollrl.evaluation.report --check    # exit 1, naming each table that differs

A table row names its evidence (run folder, evaluation folder, contender); a cell whose
evaluation folder is not committed shows "–".  Rows that claim sampled actions or a seed check
the ``deterministic`` and ``seed`` fields of their file.  Paths are relative to the repository
root (``--root``, default the current directory).
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from rollrl.errors import InvalidInputError

__all__ = ["TABLES", "TABLE_FILES", "build_tables", "check", "render", "replace_tables"]

_MISSING = "–"


class _Evidence:
    """Cached reads of the committed run folders under a repository root."""

    def __init__(self, root: Path):
        self.root = Path(root)
        self._cache: dict[Path, dict] = {}

    def exists(self, run: str, evaluation: str) -> bool:
        return (self.root / "checkpoints" / run / evaluation / "results.json").is_file()

    def results(self, run: str, evaluation: str) -> dict:
        path = self.root / "checkpoints" / run / evaluation / "results.json"
        if path not in self._cache:
            if not path.is_file():
                raise InvalidInputError(f"evidence {path} does not exist (run {run!r}, "
                                        f"evaluation {evaluation!r})")
            self._cache[path] = json.loads(path.read_text())
        return self._cache[path]

    def contender(self, run: str, evaluation: str, name: str = "agent", *,
                  seed: int | None = None, deterministic: bool | None = None) -> dict:
        """One contender's summary; ``seed``/``deterministic`` are checked against the file."""
        results = self.results(run, evaluation)
        where = f"checkpoints/{run}/{evaluation}/results.json"
        if name not in results["contenders"]:
            raise InvalidInputError(f"contender {name!r} is not in {where} (it has "
                                    f"{sorted(results['contenders'])})")
        if deterministic is not None and results.get("deterministic", True) != deterministic:
            raise InvalidInputError(f"{where}: deterministic is "
                                    f"{results.get('deterministic', True)}, the row claims "
                                    f"{deterministic}")
        if seed is not None and results.get("seed", 0) != seed:
            raise InvalidInputError(f"{where}: seed is {results.get('seed', 0)}, the row claims "
                                    f"{seed}")
        return results["contenders"][name]

    def periodic(self, run: str, timesteps: int) -> dict | None:
        """The metrics.csv row nearest to ``timesteps`` (within 5 %), or None."""
        path = self.root / "checkpoints" / run / "metrics.csv"
        if not path.is_file():
            raise InvalidInputError(f"evidence {path} does not exist (run {run!r})")
        with path.open() as f:
            rows = list(csv.DictReader(f))
        if not rows:
            return None
        best = min(rows, key=lambda r: abs(int(r["timesteps"]) - timesteps))
        return best if abs(int(best["timesteps"]) - timesteps) <= 0.05 * timesteps else None


# -- cell formats: those of the per-run results.md (rollrl.evaluation.headtohead) ----------------

def _rate(x: float) -> str:
    return f"{x:.3f}"


def _g(x: float) -> str:
    return f"{x:.3g}"


def _m(x: float) -> str:
    return f"{x:.3f}"


def _mean_std(values: Sequence[float]) -> str:
    """Mean ± sample standard deviation (ddof 1) of two or more values, 3 decimals."""
    v = np.asarray(values, dtype=float)
    if v.size < 2:
        raise InvalidInputError(f"mean ± std needs at least two values, got {list(values)}")
    return f"{v.mean():.3f} ± {v.std(ddof=1):.3f}"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


_FULL_HEADER = ("contender", "success", "final error median (rad)", "p90 (rad)",
                "plate travel median (m)", "steps median", "decision ms (mean per step)",
                "slowest decision ms", "episode s")


def _full_row(label: str, c: dict) -> list[str]:
    return [label, _rate(c["success_rate"]), _g(c["final_error_median"]),
            _g(c["final_error_p90"]), _m(c["plate_travel_median"]), f"{c['steps_median']:.0f}",
            _g(c["decision_time_ms_median"]), _g(c["decision_time_ms_max_median"]),
            _g(c["episode_time_s_median"])]


def _full_table(ev: _Evidence, rows: Sequence[tuple[str, str, str, str]]) -> str:
    """Rows (label, run, evaluation, contender) with every column of ``eval.py``'s table."""
    return _table(_FULL_HEADER, [_full_row(label, ev.contender(run, evaluation, name))
                                 for label, run, evaluation, name in rows])


# -- the tables ----------------------------------------------------------------------------------

def _plateball_test(ev: _Evidence) -> str:
    run, e = "plateball-seed0", "eval-plateball-test"
    return _full_table(ev, [(n, run, e, n) for n in
                            ("agent", "continuation", "continuation-replan", "shooting",
                             "random")])


def _plateball_tight_test(ev: _Evidence) -> str:
    run, e = "plateball-tight-seed0", "eval-plateball-tight-test"
    return _full_table(ev, [(n, run, e, n) for n in ("agent", "continuation-replan", "random")])


_MIXED = "ablations/plateroll-mixed-seed0"
"""An early headline agent (mixed set, no clock), whose folder holds the contenders' runs."""

_FORMER = "ablations/plateroll-short-seed0"
"""The headline before the re-base onto γ = 0.995, λ = 0.98 (``plateroll_short.yaml``)."""


def _plateroll_test(ev: _Evidence) -> str:
    e = "eval-plateroll-test"
    rows = [("agent: the headline (`plateroll.yaml`)", "plateroll-seed0", e, "agent"),
            ("agent: the headline with the shape at degree 4 (`plateroll_shape.yaml`)",
             "ablations/plateroll-shape-seed0", e, "agent"),
            ("agent: the former headline, γ = 0.98, λ = 0.95 (`plateroll_short.yaml`)", _FORMER,
             e, "agent"),
            ("agent: the former headline with the shape at degree 4 "
             "(`plateroll_wide_clock.yaml`)", "ablations/plateroll-wide-clock-seed0", e, "agent"),
            ("agent: the mixed-set agent (`plateroll_mixed.yaml`; earlier env)", _MIXED, e,
             "agent")]
    rows += [(n if n != "continuation" else "continuation (oracle: true shape and state)",
              "plateroll-seed0", e, n) for n in
             ("continuation", "continuation-reconstructed", "continuation-replan", "random")]
    rows += [(f"continuation-replan-friction on the ellipsoid of the located contacts and "
              f"their normals (`--env planner_shape=ellipsoid`, seed {k})", "plateroll-seed0",
              "eval-plateroll-test-replan-ellipsoid" + tail, "continuation-replan-friction")
             for k, tail in enumerate(("", "-seed1", "-seed2"))]
    rows += [(f"{n} (earlier env)", _MIXED, e, n) for n in
             ("continuation-reconstructed", "continuation-replan", "random")]
    rows.append(("continuation (oracle: true shape and state; earlier env)", _MIXED,
                 "eval-plateroll-test-oracle", "continuation"))
    return _full_table(ev, rows)


def _plateroll_sampled(ev: _Evidence) -> str:
    run = _MIXED
    rows = [("mean action (the table above)",
             ev.contender(run, "eval-plateroll-test", deterministic=True))]
    sampled = []
    for seed in (0, 1, 2):
        c = ev.contender(run, f"eval-plateroll-test-stochastic-seed{seed}", seed=seed,
                         deterministic=False)
        sampled.append(c["success_rate"])
        rows.append((f"sampled, `--stochastic --seed {seed}`", c))
    body = [[label, _rate(c["success_rate"]), _g(c["final_error_median"]),
             _m(c["plate_travel_median"])] for label, c in rows]
    body.append(["sampled, mean ± sample std over the 3 seeds", _mean_std(sampled), "", ""])
    return _table(("agent actions on `plateroll-test` (200 episodes)", "success",
                   "final error median (rad)", "plate travel median (m)"), body)


_HEADLINE_SEEDS = ("plateroll-seed0", "ablations/plateroll-gamma-lambda-seed1",
                   "ablations/plateroll-gamma-lambda-seed2",
                   *(f"ablations/plateroll-seed{s}" for s in (3, 4, 5)))
"""The headline's training seeds 0-5 (seeds 1 and 2 trained as ``plateroll_gamma_lambda.yaml``,
identical but for the name; seeds 3-5 added after the re-base)."""

_HEADLINE_4M_SEEDS = (*(f"ablations/plateroll-gamma-lambda-4M-seed{s}" for s in (0, 1, 2)),
                      *(f"ablations/plateroll-4M-seed{s}" for s in (3, 4, 5)))
"""The headline's six seeds resumed from 2 M to 4 M steps (``train.py --resume RUN --timesteps
4000000`` on a copy of each run folder)."""

_FORMER_SEEDS = (_FORMER, "ablations/plateroll-short-seed1", "ablations/plateroll-short-seed2")


def _plateroll_mujoco(ev: _Evidence) -> str:
    e = "eval-plateroll-mujoco-test"
    return _table(_FULL_HEADER, [
        _full_row("headline agent (`plateroll.yaml`; 50 episodes)",
                  ev.contender("plateroll-seed0", e, deterministic=True)),
        _full_row("former headline agent (`plateroll_short.yaml`; 50 episodes)",
                  ev.contender(_FORMER, e, deterministic=True)),
        _full_row("mixed-set agent", ev.contender(_MIXED, e, deterministic=True)),
        _full_row("random", ev.contender(_MIXED, e, "random")),
        _full_row("mixed-set agent, sampled (`--stochastic --seed 0`)",
                  ev.contender(_MIXED, e + "-stochastic-seed0", seed=0,
                               deterministic=False)),
        _full_row("clock-feature agent (`plateroll-clock-seed0`)",
                  ev.contender("ablations/plateroll-clock-seed0", e, deterministic=True)),
        _full_row("former headline + friction limit 0.8 (`plateroll_ratio.yaml`; 50 episodes)",
                  ev.contender("ablations/plateroll-ratio-seed0", e, deterministic=True)),
        _full_row("former headline + friction cost (`plateroll_friction.yaml`; 50 episodes)",
                  ev.contender("ablations/plateroll-friction-seed0", e, deterministic=True)),
        _full_row("former headline + 10× friction cost (`plateroll_friction_strong.yaml`; "
                  "50 episodes)",
                  ev.contender("ablations/plateroll-friction-strong-seed0", e,
                               deterministic=True)),
        _full_row("former headline + friction limit 0.85 costing 10 "
                  "(`plateroll_ratio_costly.yaml`; 50 episodes)",
                  ev.contender("ablations/plateroll-ratio-costly-seed0", e, deterministic=True)),
        _full_row("world-frame shape + friction cost (`plateroll_world_friction.yaml`; "
                  "50 episodes)",
                  ev.contender("ablations/plateroll-world-friction-seed0", e,
                               deterministic=True)),
        _full_row("former headline trained and run with the carriage guard (`plateroll_lift.yaml`, "
                  "seed 0; 200 episodes)",
                  ev.contender("ablations/plateroll-lift-seed0", e + "-200", deterministic=True)),
        _full_row("former headline + asymmetric critic (`plateroll_asym.yaml`, seed 0; "
                  "200 episodes)",
                  ev.contender("ablations/plateroll-asym-seed0", e + "-200", deterministic=True)),
        _full_row("imitation of the true-shape planner, then PPO (`plateroll_imitation.yaml`, "
                  "seed 0; 200 episodes)",
                  ev.contender("ablations/plateroll-imitation-seed0", e + "-200",
                               deterministic=True)),
        _full_row("its control, σ₀ = e⁻¹ (`plateroll_lowstd.yaml`, seed 0; 200 episodes)",
                  ev.contender("ablations/plateroll-lowstd-seed0", e + "-200",
                               deterministic=True)),
        _full_row("former headline with γ = 0.995 (`plateroll_gamma.yaml`, seed 0; 200 episodes)",
                  ev.contender("ablations/plateroll-gamma-seed0", e + "-200",
                               deterministic=True)),
        *(_full_row(f"headline agent (`plateroll.yaml`, seed {k}; 200 episodes)",
                    ev.contender(run, e + "-200", deterministic=True))
          for k, run in enumerate(_HEADLINE_SEEDS)),
        *(_full_row(f"the headline resumed to 4 M steps (seed {k}; 200 episodes)",
                    ev.contender(run, e + "-200", deterministic=True))
          for k, run in enumerate(_HEADLINE_4M_SEEDS)),
        _full_row("the re-planning planner on the reconstruction, what the agent sees "
                  "(`--compare continuation-replan`; 200 episodes)",
                  ev.contender("plateroll-seed0", e + "-replan", "continuation-replan")),
        _full_row("the same inside the friction cone (`--compare continuation-replan-friction`; "
                  "200 episodes)",
                  ev.contender("plateroll-seed0", e + "-replan-friction",
                               "continuation-replan-friction")),
        *(_full_row(f"… planning on the ellipsoid of the located contacts and their normals "
                    f"(`--env planner_shape=ellipsoid`, seed {k}; 200 episodes)",
                    ev.contender("plateroll-seed0", e + "-replan-ellipsoid" + tail,
                                 "continuation-replan-friction", seed=k))
          for k, tail in enumerate(("", "-seed1", "-seed2"))),
        _full_row("… the same without the cone (`--compare continuation-replan --env "
                  "planner_shape=ellipsoid`, seed 0; 200 episodes)",
                  ev.contender("plateroll-seed0", e + "-replan-ellipsoid-nocone",
                               "continuation-replan")),
        *(_full_row(f"… with the fit's prior {w} (`--env ellipsoid_prior={w}`, seed {k}; "
                    "200 episodes)",
                    ev.contender("plateroll-seed0", e + f"-replan-ellipsoid-prior{w}" + tail,
                                 "continuation-replan-friction", seed=k))
          for w, k, tail in (("0.01", 0, ""), ("0.01", 1, "-seed1"), ("0.01", 2, "-seed2"),
                             ("1", 0, ""))),
        _full_row("the true-shape continuation planner in MuJoCo (`--compare continuation`; "
                  "200 episodes)", ev.contender("plateroll-seed0", e + "-continuation",
                                                "continuation")),
        _full_row("the same keeping its plans inside the friction cone, restarts only (`--compare "
                  "continuation-friction` before the repair, at 61d4b62: μ = 0.9 with the "
                  "weight; 200 episodes)",
                  ev.contender("plateroll-seed0", e + "-friction", "continuation-friction")),
        _full_row("the same with the carriage guard (`--env max_lift_change=0.03`; 200 episodes)",
                  ev.contender("plateroll-seed0", e + "-friction-lift", "continuation-friction")),
        _full_row("the in-cone planner with its repair (`--compare continuation-friction`; 200 "
                  "episodes)",
                  ev.contender("plateroll-seed0", e + "-friction-repair", "continuation-friction")),
        _full_row("the same with the carriage guard (`--env max_lift_change=0.03`; 200 episodes)",
                  ev.contender("plateroll-seed0", e + "-friction-repair-lift",
                               "continuation-friction")),
        *(_full_row(f"the headline + a friction cost (`plateroll_cone_cost.yaml`, seed {k}; "
                    "200 episodes)",
                    ev.contender(f"ablations/plateroll-cone-cost-seed{k}", e + "-200",
                                 deterministic=True))
          for k in range(3)),
        _full_row("the headline + a friction limit 0.85 costing 10 (`plateroll_cone_limit.yaml`, "
                  "seed 0; 200 episodes)",
                  ev.contender("ablations/plateroll-cone-limit-seed0", e + "-200",
                               deterministic=True)),
        *(_full_row(f"the headline after imitation of the true-shape planner "
                    f"(`plateroll_imitation_long.yaml`, seed {k}; 200 episodes)",
                    ev.contender(f"ablations/plateroll-imitation-long-seed{k}", e + "-200",
                                 deterministic=True))
          for k in _IMITATION_SEEDS),
        *(_full_row(f"… of the planner kept inside the friction cone "
                    f"(`plateroll_imitation_friction.yaml`, seed {k}; 200 episodes)",
                    ev.contender(f"ablations/plateroll-imitation-friction-seed{k}", e + "-200",
                                 deterministic=True))
          for k in _IMITATION_SEEDS),
        _full_row("former headline agent (`plateroll_short.yaml`, seed 0; 200 episodes)",
                  ev.contender(_FORMER, e + "-200", deterministic=True)),
        _full_row("it fine-tuned in MuJoCo, 200 k steps (`plateroll_mujoco.yaml`; 200 episodes)",
                  ev.contender("ablations/plateroll-mujoco-seed0", e + "-200",
                               deterministic=True)),
        _full_row("it fine-tuned in MuJoCo at lr 3e-4, lost contact costing 10, 300 k steps "
                  "(`plateroll_mujoco_penalty.yaml`; 200 episodes)",
                  ev.contender("ablations/plateroll-mujoco-penalty-seed0", e + "-200",
                               deterministic=True)),
        _full_row("the same with hard bodies 4× as often, 200 k steps "
                  "(`plateroll_mujoco_hard.yaml`; 200 episodes)",
                  ev.contender("ablations/plateroll-mujoco-hard-seed0", e + "-200",
                               deterministic=True)),
    ])


def _plateroll_mujoco_guard(ev: _Evidence) -> str:
    """Both headlines' seeds in MuJoCo (200 episodes), without and with the carriage guard.

    The guard's column is ``eval.py --env max_lift_change=0.03``; each file's
    ``env_overrides`` and episode count are checked.
    """
    cols = (("eval-plateroll-mujoco-test-200", {}),
            ("eval-plateroll-mujoco-test-lift", {"max_lift_change": 0.03}))
    body = []
    for agent, runs in (("headline", _HEADLINE_SEEDS), ("former headline", _FORMER_SEEDS)):
        rates: list[list[float]] = [[], []]
        for seed, run in enumerate(runs):
            row = [f"{agent}, seed {seed} (`{run}`)"]
            for k, (e, overrides) in enumerate(cols):
                results = ev.results(run, e)
                if results.get("env_overrides", {}) != overrides or results["episodes"] != 200:
                    raise InvalidInputError(
                        f"checkpoints/{run}/{e}/results.json: env_overrides "
                        f"{results.get('env_overrides', {})}, {results['episodes']} episodes; "
                        f"the row claims {overrides}, 200")
                c = ev.contender(run, e, deterministic=True)
                rates[k].append(c["success_rate"])
                row += [_rate(c["success_rate"]), _g(c["final_error_median"]),
                        _m(c["plate_travel_median"])]
            body.append(row)
        body.append([f"{agent}, mean ± std over the {len(runs)} seeds", _mean_std(rates[0]), "", "",
                     _mean_std(rates[1]), "", ""])
    return _table(("agent, `plateroll-mujoco-test` (200 episodes)", "success",
                   "final error median (rad)", "plate travel median (m)",
                   "with the carriage guard: success", "final error median (rad)",
                   "plate travel median (m)"), body)


_PLATEROLL_ABLATIONS = (
    # label, config, PPO steps, run folder
    ("sensing + reconstruction (degree 4), the mixed-set agent", "`plateroll_mixed.yaml`",
     "3 M", _MIXED),
    ("privileged: true orientation, contacts and shape", "`plateroll_privileged.yaml`", "3 M",
     "ablations/plateroll-privileged-seed0"),
    ("no shape features: reconstruction at degree 0 (size only)", "`plateroll_noshape.yaml`",
     "3 M", "ablations/plateroll-noshape-seed0"),
    ("curriculum: goals within 0.5 rad widening to uniform SO(3) over 1.5 M steps",
     "`plateroll_curriculum.yaml`", "3 M", "ablations/plateroll-curriculum-seed0"),
    ("recurrent: an LSTM of 64 units before the MLP (RecurrentPPO), resumed 1 M → 2 M",
     "`plateroll_recurrent.yaml`", "2 M", "ablations/plateroll-recurrent-seed0"),
    ("the mixed-set run resumed to 6 M steps", "`plateroll_mixed.yaml`, 6 M", "6 M",
     "ablations/plateroll-6M-seed0"),
    ("4× the training objects (128 per family, 384)", "`plateroll_moreobjects.yaml`", "3 M",
     "ablations/plateroll-moreobjects-seed0"),
    ("shaping by the planner's cost-to-go instead of the error "
     "(`reward: {progress: 0, cost_to_go: 5}`)", "`plateroll_costtogo.yaml`", "3 M",
     "ablations/plateroll-costtogo-seed0"),
    ("**clock features** sin/cos(2πt/P), P = 8, 16, 32 steps (`clock_periods`)",
     "`plateroll_clock.yaml`", "3 M", "ablations/plateroll-clock-seed0"),
)


def _success_or_missing(ev: _Evidence, run: str, evaluation: str) -> str:
    if not ev.exists(run, evaluation):
        return _MISSING
    return _rate(ev.contender(run, evaluation, deterministic=True)["success_rate"])


def _plateroll_ablations(ev: _Evidence) -> str:
    body = []
    for label, config, steps, run in _PLATEROLL_ABLATIONS:
        c = ev.contender(run, "eval-plateroll-test", deterministic=True)
        body.append([label, config, steps, _rate(c["success_rate"]),
                     _g(c["final_error_median"]), _g(c["final_error_p90"]),
                     _m(c["plate_travel_median"]),
                     _success_or_missing(ev, run, "eval-plateroll-train"),
                     _success_or_missing(ev, run, "eval-plateroll-test-wide")])
    return _table(("variant", "config", "PPO steps", "`plateroll-test` success",
                   "final error median (rad)", "p90 (rad)", "plate travel median (m)",
                   "`plateroll-train`", "`plateroll-test-wide`"), body)


_PLATEROLL_SEEDS = (
    # label, [(seed, run, evaluation of plateroll-test, evaluation of the wide suite or None)]
    ("mixed-set config (degree 4)",
     [(0, _MIXED, "eval-plateroll-test", "eval-plateroll-test-wide"),
      (1, "sweeps/plateroll-shape-seed1", "eval-degree4", None)]),
    ("size only (degree 0)",
     [(0, "ablations/plateroll-noshape-seed0", "eval-plateroll-test",
       "eval-plateroll-test-wide"),
      (1, "sweeps/plateroll-shape-seed1", "eval-degree0", None)]),
    ("clock features",
     [(s, f"ablations/plateroll-clock-seed{s}", "eval-plateroll-test",
       "eval-plateroll-test-wide") for s in (0, 1, 2)]),
)


def _per_seed(values: list[float], seeds: list[int]) -> str:
    listed = ", ".join(_rate(v) for v in values)
    return f"{listed} (seed{'s' if len(seeds) > 1 else ''} {', '.join(map(str, seeds))})"


def _plateroll_seeds(ev: _Evidence) -> str:
    body = []
    for label, runs in _PLATEROLL_SEEDS:
        seeds = [s for s, *_ in runs]
        test = [ev.contender(run, e, deterministic=True)["success_rate"]
                for _, run, e, _ in runs]
        wide = [(s, ev.contender(run, w, deterministic=True)["success_rate"])
                for s, run, _, w in runs if w is not None]
        wide_cell = _per_seed([v for _, v in wide], [s for s, _ in wide])
        if len(wide) > 1:
            wide_cell += f"; {_mean_std([v for _, v in wide])}"
        body.append([label, _per_seed(test, seeds), _mean_std(test), wide_cell])
    return _table(("variant", "`plateroll-test` per seed", "mean ± sample std",
                   "`plateroll-test-wide` per seed"), body)


_IMITATION_SEEDS = (0, 1)
"""Seeds of the imitation runs at the headline's horizon (plateroll_imitation_long.yaml,
plateroll_imitation_friction.yaml) that the tables show."""

_WIDE_SUITES = ("plateroll-test", "plateroll-test-wide", "plateroll-test-hard")

_PLATEROLL_WIDE = (
    # label, config, PPO steps, run folders by seed (each with eval-SUITE for _WIDE_SUITES)
    ("the mixed-set config on the accurate env", "`plateroll_mixed.yaml`", "3 M",
     {0: "ablations/plateroll-accurate-seed0"}),
    ("wide set, the mixed-set observations", "`plateroll_wide.yaml`", "2 M",
     {s: f"ablations/plateroll-wide-seed{s}" for s in (0, 1, 2)}),
    ("+ the shape in the world frame (`shape_world`, `contact_curvature`)",
     "`plateroll_wide_world.yaml`", "2 M", {0: "ablations/plateroll-wide-world-seed0"}),
    ("hard bodies 4× as often (`hard_weight: 4`)", "`plateroll_wide_hard.yaml`", "2 M",
     {s: f"ablations/plateroll-wide-hard-seed{s}" for s in (0, 1)}),
    ("spin episodes (`spin_fraction: 0.25`)", "`plateroll_wide_spin.yaml`", "2 M",
     {s: f"ablations/plateroll-wide-spin-seed{s}" for s in (0, 1)}),
    ("spin episodes + clock", "`plateroll_wide_spin_clock.yaml`", "2 M",
     {s: f"ablations/plateroll-wide-spin-clock-seed{s}" for s in (0, 1, 2)}),
    ("clock (`clock_periods: [8, 16, 32]`)", "`plateroll_wide_clock.yaml`", "2 M",
     {s: f"ablations/plateroll-wide-clock-seed{s}" for s in (0, 1, 2)}),
    ("the former headline: clock, the shape's size only (`shape_degree: 0`), γ = 0.98, "
     "λ = 0.95", "`plateroll_short.yaml`", "2 M", dict(enumerate(_FORMER_SEEDS))),
    ("the former headline + spin episodes (`spin_fraction: 0.25`)", "`plateroll_spin.yaml`", "2 M",
     {s: f"ablations/plateroll-spin-seed{s}" for s in (0, 1)}),
    ("the former headline + hard bodies 4× as often (`hard_weight: 4`)", "`plateroll_hard.yaml`",
     "2 M", {0: "ablations/plateroll-hard-seed0"}),
    ("the former headline fitted at degree 4, its size observed (`shape_observed_degree: 0`)",
     "`plateroll_fit4.yaml`", "2 M", {s: f"ablations/plateroll-fit4-seed{s}" for s in (0, 1)}),
    ("… + the degree-4 shape in the world frame (`world_shape`)", "`plateroll_world.yaml`",
     "2 M", {0: "ablations/plateroll-world-seed0"}),
    ("the former headline resumed to 4 M steps", "`plateroll_short.yaml`, 4 M", "4 M",
     {s: f"ablations/plateroll-short-4M-seed{s}" for s in (0, 1, 2)}),
    ("the former headline with 256 × 256 networks", "`plateroll_large.yaml`", "2 M",
     {0: "ablations/plateroll-large-seed0"}),
    ("the former headline + a friction cost (`reward: {friction: 5}`)", "`plateroll_friction.yaml`",
     "2 M", {0: "ablations/plateroll-friction-seed0"}),
    ("the former headline + a 10× friction cost from 0.7 (`friction: 50`)",
     "`plateroll_friction_strong.yaml`", "2 M", {0: "ablations/plateroll-friction-strong-seed0"}),
    ("the former headline + a friction limit of 0.85 whose end costs 10",
     "`plateroll_ratio_costly.yaml`", "2 M", {0: "ablations/plateroll-ratio-costly-seed0"}),
    ("… + the degree-4 shape in the world frame + a friction cost (`friction: 20` from 0.7)",
     "`plateroll_world_friction.yaml`", "2 M", {0: "ablations/plateroll-world-friction-seed0"}),
    ("the former headline trained with the carriage guard (`max_lift_change: 0.03`)",
     "`plateroll_lift.yaml`", "2 M", {s: f"ablations/plateroll-lift-seed{s}" for s in (0, 1)}),
    ("the former headline + an asymmetric critic (true state and shape; `critic_state`)",
     "`plateroll_asym.yaml`", "2 M", {s: f"ablations/plateroll-asym-seed{s}" for s in (0, 1, 2)}),
    ("diagnosis: the former headline + the *true* body's shape in the world frame, the rest "
     "sensing (`world_shape_truth`)", "`plateroll_world_truth.yaml`", "2 M",
     {s: f"ablations/plateroll-world-truth-seed{s}" for s in (0, 1, 2)}),
    ("imitation of the true-shape planner (a privileged teacher, 40 k steps), then PPO "
     "(σ₀ = e⁻¹)", "`plateroll_imitation.yaml`", "2 M",
     {s: f"ablations/plateroll-imitation-seed{s}" for s in (0, 1, 2)}),
    ("its control: the former headline with σ₀ = e⁻¹, no imitation", "`plateroll_lowstd.yaml`",
     "2 M", {0: "ablations/plateroll-lowstd-seed0"}),
    ("the former headline with a longer discount horizon (γ = 0.995 instead of 0.98)",
     "`plateroll_gamma.yaml`", "2 M", {s: f"ablations/plateroll-gamma-seed{s}" for s in range(6)}),
    ("γ = 0.995, the same six runs resumed to 4 M steps", "`plateroll_gamma.yaml`, 4 M", "4 M",
     {s: f"ablations/plateroll-gamma-4M-seed{s}" for s in range(6)}),
    ("**the headline**: the former one with γ = 0.995 and GAE λ = 0.98 (credit looking ahead "
     "≈ 40 steps, not 16)", "`plateroll.yaml`", "2 M", dict(enumerate(_HEADLINE_SEEDS))),
    ("the headline, the same six runs resumed to 4 M steps", "`plateroll.yaml`, 4 M", "4 M",
     dict(enumerate(_HEADLINE_4M_SEEDS))),
    ("the headline observing the shape at degree 4 (`shape_degree: 4`)",
     "`plateroll_shape.yaml`", "2 M", {s: f"ablations/plateroll-shape-seed{s}" for s in range(3)}),
    ("the headline without the clock features (`clock_periods: []`)", "`plateroll_noclock.yaml`",
     "2 M", {s: f"ablations/plateroll-noclock-seed{s}" for s in range(3)}),
    ("the headline + hard bodies 4× as often (`hard_weight: 4`)", "`plateroll_oversample.yaml`",
     "2 M", {s: f"ablations/plateroll-oversample-seed{s}" for s in range(6)}),
    ("the headline + a friction cost (`reward: {friction: 5}`)", "`plateroll_cone_cost.yaml`",
     "2 M", {s: f"ablations/plateroll-cone-cost-seed{s}" for s in range(3)}),
    ("the headline + a friction limit of 0.85 whose end costs 10", "`plateroll_cone_limit.yaml`",
     "2 M", {0: "ablations/plateroll-cone-limit-seed0"}),
    ("the headline after imitation of the true-shape planner (40 k steps, σ₀ = e⁻¹)",
     "`plateroll_imitation_long.yaml`", "2 M",
     {s: f"ablations/plateroll-imitation-long-seed{s}" for s in _IMITATION_SEEDS}),
    ("… of the true-shape planner kept inside the friction cone (`friction: 0.9`)",
     "`plateroll_imitation_friction.yaml`", "2 M",
     {s: f"ablations/plateroll-imitation-friction-seed{s}" for s in _IMITATION_SEEDS}),
)


def _seeds_cell(values: list[float]) -> str:
    """Per-seed values, and their mean ± sample std where there are two or more."""
    listed = " / ".join(_rate(v) for v in values)
    return f"{listed} → {_mean_std(values)}" if len(values) > 1 else listed


def _plateroll_wide(ev: _Evidence) -> str:
    body = []
    for label, config, steps, runs in _PLATEROLL_WIDE:
        cells = [_seeds_cell([ev.contender(run, f"eval-{suite}", deterministic=True)
                              ["success_rate"] for run in runs.values()])
                 for suite in _WIDE_SUITES]
        body.append([label, config, steps, ", ".join(map(str, runs)), *cells])
    return _table(("variant", "config", "PPO steps", "seeds",
                   *(f"`{suite}`" for suite in _WIDE_SUITES)), body)


_PLATEBALL_TIGHT_ABLATIONS = (
    # label, config, PPO steps, run, evaluation, contender, periodic evaluation at 0.5 M
    ("PPO from scratch (committed)", "`plateball_tight.yaml`", "3 M", "plateball-tight-seed0",
     "eval-plateball-tight-test", "agent", True),
    ("imitation of the re-planning planner (20 k demo steps), then PPO",
     "`plateball_tight_imitation.yaml`", "1.5 M", "ablations/plateball-tight-imitation-seed0",
     "eval-plateball-tight-test", "agent", True),
    ("residual PPO on the in-env re-planning planner, final weights",
     "`plateball_tight_residual.yaml`", "0.3 M", "ablations/plateball-tight-residual-seed0",
     "eval-plateball-tight-test", "agent", False),
    ("the same run, best periodic weights (at 0.1 M; `--best`)", "", "",
     "ablations/plateball-tight-residual-seed0", "eval-plateball-tight-test-best", "agent",
     False),
    ("residual PPO with small initial noise (σ₀ = e⁻² ≈ 0.14, `policy.log_std_init: -2`)",
     "`plateball_tight_residual_lowstd.yaml`", "0.3 M",
     "ablations/plateball-tight-residual-lowstd-seed0", "eval-plateball-tight-test", "agent",
     False),
    ("shaping by the planner's cost-to-go instead of the error "
     "(`reward: {progress: 0, cost_to_go: 5}`)", "`plateball_tight_costtogo.yaml`", "3 M",
     "ablations/plateball-tight-costtogo-seed0", "eval-plateball-tight-test", "agent", True),
    ("clock features, periods 8, 16, 32 steps (`clock_periods`)",
     "`plateball_tight_clock.yaml`", "3 M", "ablations/plateball-tight-clock-seed0",
     "eval-plateball-tight-test", "agent", True),
    ("the planner alone (`continuation-replan`, for reference)", "–", "–",
     "plateball-tight-seed0", "eval-plateball-tight-test", "continuation-replan", False),
)


def _plateball_tight_ablations(ev: _Evidence) -> str:
    body = []
    for label, config, steps, run, e, name, periodic in _PLATEBALL_TIGHT_ABLATIONS:
        c = ev.contender(run, e, name)
        cell = _MISSING
        if periodic:
            row = ev.periodic(run, 500_000)
            if row is not None:
                cell = (f"{float(row['success_rate']):.3f}, "
                        f"{float(row['final_error_median']):.3g} rad")
        body.append([label, config, steps, _rate(c["success_rate"]),
                     _g(c["final_error_median"]), _g(c["final_error_p90"]),
                     _m(c["plate_travel_median"]), cell])
    return _table(("variant", "config", "PPO steps", "success", "final error median (rad)",
                   "p90 (rad)", "plate travel median (m)",
                   "periodic eval at 0.5 M: success, error median"), body)


def _polyroll_test(ev: _Evidence) -> str:
    run, e = "polyroll-seed0", "eval-polyroll-test"
    labels = {"tipping": "tipping (shortest sequence)"}
    body = []
    for name in ("agent", "tipping", "random"):
        c = ev.contender(run, e, name)
        body.append([labels.get(name, name), _rate(c["success_rate"]),
                     _g(c["final_error_median"]), _g(c["final_error_p90"]),
                     _m(c["plate_travel_median"]), f"{c['steps_median']:.0f}",
                     _g(c["decision_time_ms_median"])])
    return _table(("contender", "success", "final D median (m)", "p90 (m)",
                   "centroid travel median (m)", "steps median", "decision ms"), body)


_HEADLINE = (
    # suite, label, run, evaluation, contender
    ("plateball-test", "PPO agent", "plateball-seed0", "eval-plateball-test", "agent"),
    ("plateball-test", "continuation, re-planning", "plateball-seed0", "eval-plateball-test",
     "continuation-replan"),
    ("plateball-tight-test", "PPO agent", "plateball-tight-seed0", "eval-plateball-tight-test",
     "agent"),
    ("plateball-tight-test", "continuation, re-planning", "plateball-tight-seed0",
     "eval-plateball-tight-test", "continuation-replan"),
    ("plateroll-test", "PPO agent (sensing only)", "plateroll-seed0", "eval-plateroll-test",
     "agent"),
    ("plateroll-test", "continuation on the reconstruction, re-planning", "plateroll-seed0",
     "eval-plateroll-test", "continuation-replan"),
    ("plateroll-test", "continuation on the true shape (oracle)", "plateroll-seed0",
     "eval-plateroll-test", "continuation"),
    ("plateroll-test", "continuation in the friction cone on the ellipsoid of the sensed "
     "contacts, re-planning (sensing only)", "plateroll-seed0",
     "eval-plateroll-test-replan-ellipsoid", "continuation-replan-friction"),
    ("plateroll-test-hard", "PPO agent (sensing only)", "plateroll-seed0",
     "eval-plateroll-test-hard", "agent"),
    ("plateroll-test-hard", "continuation in the cone on the sensed contacts' ellipsoid, "
     "re-planning", "plateroll-seed0", "eval-plateroll-test-hard-replan-ellipsoid",
     "continuation-replan-friction"),
    ("plateroll-mujoco-test", "PPO agent (sensing only; 50 episodes)", "plateroll-seed0",
     "eval-plateroll-mujoco-test", "agent"),
    ("plateroll-mujoco-test", "continuation in the cone on the sensed contacts' ellipsoid, "
     "re-planning (200 episodes)", "plateroll-seed0",
     "eval-plateroll-mujoco-test-replan-ellipsoid", "continuation-replan-friction"),
    ("polyroll-test", "PPO agent", "polyroll-seed0", "eval-polyroll-test", "agent"),
    ("polyroll-test", "tipping search", "polyroll-seed0", "eval-polyroll-test", "tipping"),
)


def _headline(ev: _Evidence) -> str:
    body = []
    for suite, label, run, e, name in _HEADLINE:
        results = ev.results(run, e)
        if results["suite"] != suite:
            raise InvalidInputError(f"checkpoints/{run}/{e}/results.json is suite "
                                    f"{results['suite']!r}, the headline row claims {suite!r}")
        c = ev.contender(run, e, name)
        unit = results.get("error_unit", "rad")
        body.append([f"`{suite}`", label, _rate(c["success_rate"]),
                     f"{_g(c['final_error_median'])} {unit}", _m(c["plate_travel_median"]),
                     f"[{e}](checkpoints/{run}/{e}/results.md)"])
    return _table(("suite", "contender", "success", "final error median",
                   "plate travel median (m)", "evidence"), body)


TABLES: dict[str, Callable[[_Evidence], str]] = {
    "headline": _headline,
    "plateball-test": _plateball_test,
    "plateball-tight-test": _plateball_tight_test,
    "plateroll-test": _plateroll_test,
    "plateroll-sampled": _plateroll_sampled,
    "plateroll-mujoco": _plateroll_mujoco,
    "plateroll-mujoco-guard": _plateroll_mujoco_guard,
    "plateroll-ablations": _plateroll_ablations,
    "plateroll-seeds": _plateroll_seeds,
    "plateroll-wide": _plateroll_wide,
    "plateball-tight-ablations": _plateball_tight_ablations,
    "polyroll-test": _polyroll_test,
}
"""Every generated table, by the name its markers carry."""

TABLE_FILES: dict[str, tuple[str, ...]] = {
    "README.md": ("headline",),
    "docs/results.md": tuple(name for name in TABLES if name != "headline"),
}
"""Which markdown file (relative to the root) holds which tables."""


def build_tables(root: str | Path = ".") -> dict[str, str]:
    """Every table of :data:`TABLES` as markdown, built from the evidence under ``root``."""
    ev = _Evidence(Path(root))
    return {name: build(ev) for name, build in TABLES.items()}


_MARKER = re.compile(r"<!-- report:(?P<name>[\w-]+) -->\n(?P<body>.*?)<!-- /report:(?P=name) -->",
                     re.DOTALL)


def replace_tables(text: str, tables: dict[str, str], names: Sequence[str], where: str = "text"
                   ) -> str:
    """``text`` with the body between each named table's markers replaced by ``tables[name]``.

    Raises:
        InvalidInputError: a named table has no (or more than one) pair of markers in ``text``,
            or the text has markers of a table that is not among ``names``.
    """
    found = [m["name"] for m in _MARKER.finditer(text)]
    for name in names:
        if found.count(name) != 1:
            raise InvalidInputError(f"{where} must hold the markers <!-- report:{name} --> … "
                                    f"<!-- /report:{name} --> exactly once, found "
                                    f"{found.count(name)}")
    unknown = sorted(set(found) - set(names))
    if unknown:
        raise InvalidInputError(f"{where} has markers of tables it does not own: {unknown}")

    def sub(m: re.Match) -> str:
        name = m["name"]
        return f"<!-- report:{name} -->\n{tables[name]}\n<!-- /report:{name} -->"

    return _MARKER.sub(sub, text)


def check(root: str | Path = ".") -> list[str]:
    """"FILE: NAME" for every committed table that differs from what its evidence gives."""
    root = Path(root)
    tables = build_tables(root)
    stale = []
    for file, names in TABLE_FILES.items():
        text = (root / file).read_text()
        committed = {m["name"]: m["body"] for m in _MARKER.finditer(text)}
        replace_tables(text, tables, names, file)  # validates the markers
        stale += [f"{file}: {n}" for n in names if committed[n] != tables[n] + "\n"]
    return stale


def render(tables: dict[str, str]) -> str:
    """Every table under a heading naming it (what the command prints)."""
    return "\n\n".join(f"## {name}\n\n{body}" for name, body in tables.items()) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    """The command line: print the tables, ``--write`` them into the files, or ``--check``."""
    parser = argparse.ArgumentParser(prog="python -m rollrl.evaluation.report",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--root", default=".", help="the repository root (default: .)")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--write", action="store_true",
                      help="rewrite the tables between their markers in " +
                           ", ".join(TABLE_FILES))
    mode.add_argument("--check", action="store_true",
                      help="exit 1 if a committed table differs from its evidence")
    args = parser.parse_args(argv)
    root = Path(args.root)
    if args.check:
        stale = check(root)
        for s in stale:
            print(f"stale table: {s} (run python -m rollrl.evaluation.report --write)")
        return 1 if stale else 0
    tables = build_tables(root)
    if args.write:
        for file, names in TABLE_FILES.items():
            path = root / file
            path.write_text(replace_tables(path.read_text(), tables, names, file))
            print(f"wrote {len(names)} table(s) into {path}")
        return 0
    sys.stdout.write(render(tables))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
