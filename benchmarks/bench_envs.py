"""Env throughput: single envs, a Python loop over single envs, and the batched vector env.

Run:  .venv/bin/python benchmarks/bench_envs.py [--seconds 2] [--json FILE] [--quick] [--general]
      [--objects mixed|wide] [--config configs/plateroll.yaml] [--baseline DIR]
      [--before-threads 1]

Rows (env-steps per second, random actions in [−1, 1]², auto-reset included):

- ``single``: one env made by ``gymnasium.make`` (with gymnasium's checker wrappers).
- ``loop×64``: a Python loop over 64 single envs, each stepped and reset on its own (what
  SB3's ``DummyVecEnv`` does).
- ``batched×64``, ``batched×1024``: :func:`rollrl.envs.make_vec_env` (SB3 ``VecEnv``), one
  array operation per step for all sub-envs.
- ``ratio``: batched×1024 over loop×64.
- ``PlateRollMuJoCo``: the same task in MuJoCo physics (``rollrl/PlateRollMuJoCo-v0``, sensing,
  ellipsoids: native geoms), single env only (MuJoCo simulates one gripper per model; its
  "loop" row is a loop over 8 envs).

PlateRoll runs with its default sensing observations (F/T contact location, pose integration,
streaming SH reconstruction refitted every 10 steps, coverage) on the ``mixed`` object set, and
with ``privileged=True`` (kinematics of the true shapes only).  Aims (issue 5): PlateBall
batched ≥ 200,000 env-steps/s at 1,024 sub-envs and ≥ 20× the loop; PlateRoll with streaming
reconstruction ≥ 20,000 env-steps/s batched.  One thread: BLAS is pinned before numpy loads.
Timings on a shared machine are noisy: each figure is the best of ``--repeats`` windows.

General bodies (issue 16; ``--general`` prints only this table): PlateRoll (sensing, ``mixed``
set) and PlateBall batched at 128 and 1,024 sub-envs in the same run (their windows interleaved),
PlateRoll's rate as a
fraction of PlateBall's at the same batch, and the step time split into a fixed cost and a cost
per sub-env by the line through the two PlateRoll step times, t(B) = t₀ + B·t₁.  Aims: PlateRoll
≥ 25 % of PlateBall at 1,024 sub-envs, t₀ ≤ 3 ms.  ``--objects`` picks PlateRoll's object set
(``wide``: degree-6 harmonic bodies and aspect up to 4); ``--config`` runs PlateRoll with a
training config's env kwargs instead (e.g. the headline ``configs/plateroll.yaml``: the wide
set, clock features, degree-0 fit), ``--objects`` then overriding its set only when given.

Before/after in one run (``--general --baseline DIR``): DIR is a checkout of the code to compare
against (e.g. ``git archive <commit> | tar -x -C DIR``); the general-bodies table is measured
for DIR's ``rollrl`` and for this one in alternating subprocesses (``PYTHONPATH``), one window
each per round, best of ``--repeats`` rounds, and printed with the ratio after/before.
``--before-threads N`` runs the "before" with ``ROLLRL_THREADS=N`` (on this checkout unless
``--baseline`` is given): the control step's threads against one.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import rollrl  # noqa: E402, F401  (registers the envs)
from rollrl.envs import make_vec_env  # noqa: E402


def _rate(step_fn, seconds: float, per_call: int, repeats: int) -> float:
    """Best env-steps/s over ``repeats`` windows of ``seconds`` each."""
    step_fn()  # warm-up (first support solves, caches)
    best = 0.0
    for _ in range(repeats):
        n, t0 = 0, time.perf_counter()
        while True:
            step_fn()
            n += 1
            dt = time.perf_counter() - t0
            if dt >= seconds:
                break
        best = max(best, n * per_call / dt)
    return best


def bench_single(env_id: str, kwargs: dict, seconds: float, repeats: int) -> float:
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    rng = np.random.default_rng(0)

    def step():
        _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        if term or trunc:
            env.reset()

    return _rate(step, seconds, 1, repeats)


def bench_loop(env_id: str, kwargs: dict, n: int, seconds: float, repeats: int) -> float:
    envs = [gym.make(env_id, **kwargs) for _ in range(n)]
    for i, e in enumerate(envs):
        e.reset(seed=i)
    rng = np.random.default_rng(0)

    def step():
        a = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
        for i, e in enumerate(envs):
            _, _, term, trunc, _ = e.step(a[i])
            if term or trunc:
                e.reset()

    return _rate(step, seconds, n, repeats)


def bench_batched(env_id: str, kwargs: dict, n: int, seconds: float, repeats: int) -> float:
    venv = make_vec_env(env_id, n, seed=0, **kwargs)
    venv.reset()
    rng = np.random.default_rng(0)

    def step():
        venv.step(rng.uniform(-1, 1, (n, 2)).astype(np.float32))

    return _rate(step, seconds, n, repeats)


CASES = {
    "PlateBall": ("rollrl/PlateBall-v0", {}),
    "PlateRoll (sensing)": ("rollrl/PlateRoll-v0", {}),
    "PlateRoll (privileged)": ("rollrl/PlateRoll-v0", {"privileged": True}),
    "PlateRollMuJoCo": ("rollrl/PlateRollMuJoCo-v0", {"object_set": "ellipsoids"}),
}


def _plateroll_kwargs(objects: str | None, config: str | None) -> dict:
    """PlateRoll's kwargs of the general-bodies table: a config's env kwargs, or the set."""
    kwargs = {"object_set": "mixed"}
    if config:
        from rollrl.training.config import load_config

        kwargs = dict(load_config(config, check_env=False).env.kwargs)
    if objects:
        kwargs["object_set"] = objects
    return kwargs


def general_bodies(seconds: float, repeats: int, objects: str | None = None,
                   quiet: bool = False, config: str | None = None) -> dict:
    """PlateRoll (sensing) against PlateBall at 128 and 1,024 sub-envs, and t₀, t₁ of PlateRoll.

    The four configurations are timed in turn, one window each per round, best of ``repeats``
    rounds: on a shared machine a change of load then hits all four alike.
    """
    sizes = (128, 1024)
    roll_kwargs = _plateroll_kwargs(objects, config)
    objects = roll_kwargs["object_set"] if config is None else f"{config}: {roll_kwargs}"
    cases = [(env_id, n) for env_id in ("rollrl/PlateBall-v0", "rollrl/PlateRoll-v0")
             for n in sizes]
    steppers = {}
    for env_id, n in cases:
        kw = roll_kwargs if env_id == "rollrl/PlateRoll-v0" else {}
        venv = make_vec_env(env_id, n, seed=0, **kw)
        venv.reset()
        rng = np.random.default_rng(0)

        def step(venv=venv, rng=rng, n=n):
            venv.step(rng.uniform(-1, 1, (n, 2)).astype(np.float32))

        step()  # warm-up (first support solves, caches)
        steppers[env_id, n] = step
    best = dict.fromkeys(cases, 0.0)
    for _ in range(repeats):
        for case in cases:
            k, t0 = 0, time.perf_counter()
            while True:
                steppers[case]()
                k += 1
                dt = time.perf_counter() - t0
                if dt >= seconds:
                    break
            best[case] = max(best[case], k * case[1] / dt)
    ball = {n: best["rollrl/PlateBall-v0", n] for n in sizes}
    roll = {n: best["rollrl/PlateRoll-v0", n] for n in sizes}
    step_ms = {n: 1e3 * n / roll[n] for n in sizes}  # ms per vector step
    (n0, n1), (t0, t1) = sizes, (step_ms[sizes[0]], step_ms[sizes[1]])
    per_env = (t1 - t0) / (n1 - n0)
    fixed = t0 - n0 * per_env
    out = {
        "objects": objects,
        "plateball": {str(n): ball[n] for n in sizes},
        "plateroll_sensing": {str(n): roll[n] for n in sizes},
        "ratio": {str(n): roll[n] / ball[n] for n in sizes},
        "step_ms": {str(n): step_ms[n] for n in sizes},
        "fixed_ms": fixed,
        "per_env_us": 1e3 * per_env,
    }
    if quiet:
        return out
    print(f"PlateRoll (sensing) on the {objects!r} set")
    header = f"{'sub-envs':>9}{'PlateBall':>12}{'PlateRoll':>12}{'ratio':>8}{'step (ms)':>11}"
    print(header)
    print("-" * len(header))
    for n in sizes:
        print(f"{n:>9}{ball[n]:>12,.0f}{roll[n]:>12,.0f}{roll[n] / ball[n]:>7.1%}"
              f"{step_ms[n]:>11.2f}", flush=True)
    print(f"PlateRoll step = {fixed:.2f} ms fixed + {1e3 * per_env:.1f} µs per sub-env "
          f"(line through the two step times)")
    return out


def before_after(baseline: str | None, seconds: float, repeats: int, objects: str | None,
                 config: str | None = None, before_threads: int | None = None) -> dict:
    """The general-bodies table of ``baseline``'s code and of this one, alternating (module doc).

    ``before_threads``: the "before" runs with ``ROLLRL_THREADS`` set to it (``baseline`` None:
    this checkout), e.g. 1 against the default's threads.
    """
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    codes = {"before": os.path.abspath(baseline) if baseline else here, "after": here}
    extra = {"before": {} if before_threads is None else {"ROLLRL_THREADS": str(before_threads)},
             "after": {}}
    runs: dict[str, list[dict]] = {k: [] for k in codes}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(repeats):
            for tag, path in codes.items():
                out = os.path.join(tmp, f"{tag}.json")
                subprocess.run(
                    [sys.executable, os.path.abspath(__file__), "--general", "--quiet",
                     "--seconds", str(seconds), "--repeats", "1", "--json", out,
                     *(["--objects", objects] if objects else []),
                     *(["--config", os.path.abspath(config)] if config else [])],
                    env={**os.environ, "PYTHONPATH": path, **extra[tag]}, check=True,
                )
                with open(out) as fh:
                    runs[tag].append(json.load(fh)["general"])
    best = {}
    for tag, rows in runs.items():
        roll = {n: max(r["plateroll_sensing"][n] for r in rows) for n in ("128", "1024")}
        ball = {n: max(r["plateball"][n] for r in rows) for n in ("128", "1024")}
        step = {n: 1e3 * int(n) / roll[n] for n in roll}
        per_env = (step["1024"] - step["128"]) / (1024 - 128)
        best[tag] = {"plateroll_sensing": roll, "plateball": ball, "step_ms": step,
                     "fixed_ms": step["128"] - 128 * per_env, "per_env_us": 1e3 * per_env}
    b, a = best["before"], best["after"]
    print(f"PlateRoll (sensing) on {runs['after'][0]['objects']!r}, env-steps/s (best of "
          f"{repeats} alternating rounds); before = {codes['before']}"
          + (f" on ROLLRL_THREADS={before_threads}" if before_threads is not None else ""))
    header = f"{'':<22}{'before':>12}{'after':>12}{'after/before':>14}"
    print(header)
    print("-" * len(header))
    for n in ("128", "1024"):
        print(f"{'PlateRoll ×' + n:<22}{b['plateroll_sensing'][n]:>12,.0f}"
              f"{a['plateroll_sensing'][n]:>12,.0f}"
              f"{a['plateroll_sensing'][n] / b['plateroll_sensing'][n]:>13.2f}×")
    for n in ("128", "1024"):
        rb = b["plateroll_sensing"][n] / b["plateball"][n]
        ra = a["plateroll_sensing"][n] / a["plateball"][n]
        print(f"{'  of PlateBall ×' + n:<22}{rb:>12.1%}{ra:>12.1%}{ra / rb:>13.2f}×")
    for key, label, unit in (("fixed_ms", "fixed cost t₀", "ms"),
                             ("per_env_us", "per sub-env t₁", "µs")):
        print(f"{label + ' (' + unit + ')':<22}{b[key]:>12.2f}{a[key]:>12.2f}"
              f"{b[key] / a[key]:>12.2f}× less")
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="length of a timing window")
    parser.add_argument("--repeats", type=int, default=3, help="windows per figure (best kept)")
    parser.add_argument("--json", help="write the figures to this file")
    parser.add_argument("--quick", action="store_true", help="short windows (smoke test)")
    parser.add_argument("--general", action="store_true",
                        help="only the general-bodies table (PlateRoll vs PlateBall, fixed cost)")
    parser.add_argument("--objects", default=None,
                        help="PlateRoll's object set (--general; default mixed)")
    parser.add_argument("--config", help="--general: PlateRoll with a training config's env kwargs")
    parser.add_argument("--baseline", help="with --general: a checkout to compare against")
    parser.add_argument("--before-threads", type=int, default=None,
                        help="with --general: run the baseline (default: this checkout) with "
                             "ROLLRL_THREADS set to this, e.g. 1")
    parser.add_argument("--quiet", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    seconds, repeats = (0.3, 1) if args.quick else (args.seconds, args.repeats)
    results = {}
    if args.general and (args.baseline or args.before_threads is not None):
        results["before_after"] = before_after(args.baseline, seconds, repeats, args.objects,
                                               args.config, args.before_threads)
        if args.json:
            with open(args.json, "w") as fh:
                json.dump(results, fh, indent=2)
        return
    if args.general:
        results["general"] = general_bodies(seconds, repeats, args.objects, args.quiet,
                                            args.config)
        if not args.quiet:
            from rollrl.geometry import compiled

            print(f"env-steps/s, one BLAS thread, control step on {compiled.THREADS} "
                  f"thread(s) (ROLLRL_THREADS); best of {repeats} windows of {seconds} s")
        if args.json:
            with open(args.json, "w") as fh:
                json.dump(results, fh, indent=2)
        return
    header = f"{'env':<24}{'single':>10}{'loop×64':>10}{'batched×64':>12}{'batched×1024':>14}" \
             f"{'ratio':>8}"
    print(header)
    print("-" * len(header))
    for name, (env_id, kw) in CASES.items():
        if "MuJoCo" in env_id:
            row = {
                "single": bench_single(env_id, kw, seconds, repeats),
                "loop8": bench_loop(env_id, kw, 8, seconds, repeats),
            }
            results[name] = row
            print(f"{name:<24}{row['single']:>10,.0f}{row['loop8']:>10,.0f}{'–':>12}{'–':>14}"
                  f"{'–':>8}", flush=True)
            continue
        row = {
            "single": bench_single(env_id, kw, seconds, repeats),
            "loop64": bench_loop(env_id, kw, 64, seconds, repeats),
            "batched64": bench_batched(env_id, kw, 64, seconds, repeats),
            "batched1024": bench_batched(env_id, kw, 1024, seconds, repeats),
        }
        row["ratio"] = row["batched1024"] / row["loop64"]
        results[name] = row
        print(f"{name:<24}{row['single']:>10,.0f}{row['loop64']:>10,.0f}"
              f"{row['batched64']:>12,.0f}{row['batched1024']:>14,.0f}{row['ratio']:>7.0f}×",
              flush=True)
    print()
    results["general"] = general_bodies(seconds, repeats)
    print("env-steps/s, one thread; best of", repeats, "windows of", seconds, "s")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2)


if __name__ == "__main__":
    main()
