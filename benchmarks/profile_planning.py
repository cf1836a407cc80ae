"""cProfile of the continuation planner: where a plan's time goes, per body.

Run:  .venv/bin/python benchmarks/profile_planning.py [--sets plateball-3d ellipsoid
      reconstructed] [--goals 3] [--top 12]
      ROLLRL_COMPILED=0 .venv/bin/python benchmarks/profile_planning.py   # numpy reference

Plans the first ``--goals`` goals of each set of ``benchmarks/bench_planning.py`` (same seeds,
Fourier basis with 3 harmonics, T = 1 s on 40 steps) with the continuation planner, one
thread (BLAS pinned), and prints per set the median plan time without and under the profiler,
the share of the profiled time under a few entry points (cumulative) and the top entries by own
time.
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import sys
import time

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bench_planning  # noqa: E402

from rollrl.planning import ContinuationPlanner, EndpointMap, FourierBasis  # noqa: E402

PARTS = {  # (file suffix, function name) of the entry points whose cumulative share is shown
    "rollouts (EndpointMap.endpoint)": ("planning/endpoint.py", "endpoint"),
    "plates rates (Plates.rates)": ("kinematics/plates.py", "rates"),
    "compiled plates step (Plates._compiled_cf4)": ("kinematics/plates.py", "_compiled_cf4"),
    "support solve (Surface.support_parameters)": ("geometry/surface.py", "support_parameters"),
    "retraction (retract, retract_sequence)": ("kinematics/base.py", "retract*"),
    "exp_so3": ("geometry/so3.py", "exp_so3"),
    "SVDs (numpy.linalg.svd)": ("linalg/_linalg.py", "svd"),
}


def _share(stats: pstats.Stats, suffix: str, name: str) -> tuple[float, int]:
    """Cumulative seconds and calls of the functions ``name`` (a trailing * = prefix)."""
    total, calls = 0.0, 0
    for (file, _, fn), (_, nc, _, ct, _) in stats.stats.items():
        match = fn.startswith(name[:-1]) if name.endswith("*") else fn == name
        if file.endswith(suffix) and match:
            total, calls = total + ct, calls + nc
    return total, calls


def profile_set(name: str, goals: int, top: int) -> None:
    items = list(bench_planning.tasks(name, goals, 0))
    plain, profiled = [], []
    prof = cProfile.Profile()
    for system, x0, goal, _ in items:
        for timings, on in ((plain, False), (profiled, True)):
            planner = ContinuationPlanner(EndpointMap(system, FourierBasis(2, 3, 1.0),
                                                      n_steps=bench_planning.N_STEPS))
            t0 = time.perf_counter()
            if on:
                prof.enable()
            plan = planner.plan(x0, goal)
            if on:
                prof.disable()
            timings.append(time.perf_counter() - t0)
    stats = pstats.Stats(prof)
    print(f"\n== {name}: {len(items)} plans, median {np.median(plain) * 1e3:.1f} ms "
          f"({np.median(profiled) * 1e3:.1f} ms profiled), last plan {plan.reason}, "
          f"{plan.diagnostics['jacobian_evals']} Jacobians")
    total = stats.total_tt
    for label, (suffix, fn) in PARTS.items():
        t, calls = _share(stats, suffix, fn)
        if calls:
            print(f"  {label:48s} {100 * t / total:5.1f} %  ({calls} calls)")
    stats.sort_stats("tottime").print_stats(top)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sets", nargs="+", default=["plateball-3d", "ellipsoid",
                                                      "reconstructed"])
    parser.add_argument("--goals", type=int, default=3)
    parser.add_argument("--top", type=int, default=12)
    args = parser.parse_args()
    for name in args.sets:
        profile_set(name, args.goals, args.top)


if __name__ == "__main__":
    main()
