"""cProfile of the batched PlateRoll step: where a vector step's time goes.

Run:  .venv/bin/python benchmarks/profile_envs.py [--envs 128] [--steps 30] [--top 25]
      [--objects mixed] [--config configs/plateroll.yaml]
      ROLLRL_COMPILED=0 .venv/bin/python benchmarks/profile_envs.py   # the numpy reference path

Profiles ``make_vec_env("rollrl/PlateRoll-v0", N)`` (sensing observations, ``mixed`` set, random
actions in [−1, 1]²; with ``--config`` the env kwargs of a training config, e.g. the headline's
wide set, clock features and degree-0 fit, ``--objects`` then overriding its set only when
given) after three warm-up steps, one thread (BLAS pinned).  Prints the step time
with and without the profiler, the Python-level function calls per step, the share of the step
spent under a few entry points (cumulative), and the top entries by cumulative and by own time.
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import time

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import numpy as np  # noqa: E402

import rollrl  # noqa: E402, F401  (registers the envs)
from rollrl.envs import make_vec_env  # noqa: E402
from rollrl.geometry import compiled  # noqa: E402

PARTS = {  # (file suffix, function name) of the entry points whose cumulative share is shown
    "physics (AnalyticPhysics.step)": ("envs/physics.py", "step"),
    "support queries (ShapeBatch.support_point)": ("geometry/support.py", "support_point"),
    "compiled plates CF4 step (_plates_cf4)": ("kinematics/plates.py", "_plates_cf4"),
    "plates model rates, numpy (Plates.rates)": ("kinematics/plates.py", "rates"),
    "CF4 retraction, numpy (retract)": ("kinematics/base.py", "retract"),
    "sensor readings (SensingEstimate.read, 10 per step)": ("envs/sensing_estimate.py", "read"),
    "pose update + reconstruction (SensingEstimate.end_step)": ("envs/sensing_estimate.py",
                                                                "end_step"),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=128, help="sub-envs")
    parser.add_argument("--steps", type=int, default=30, help="profiled vector steps")
    parser.add_argument("--top", type=int, default=25, help="entries per table")
    parser.add_argument("--objects", default=None, help="object_set (mixed, wide, ...)")
    parser.add_argument("--config", help="a training config whose env kwargs to use")
    args = parser.parse_args()
    n = args.envs
    kwargs = {"object_set": "mixed"}
    if args.config:
        from rollrl.training.config import load_config

        kwargs = dict(load_config(args.config, check_env=False).env.kwargs)
    if args.objects:
        kwargs["object_set"] = args.objects
    venv = make_vec_env("rollrl/PlateRoll-v0", n, seed=0, **kwargs)
    venv.reset()
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (3 + 2 * args.steps, n, 2)).astype(np.float32)
    for a in actions[:3]:
        venv.step(a)
    t0 = time.perf_counter()
    for a in actions[3 : 3 + args.steps]:
        venv.step(a)
    plain = (time.perf_counter() - t0) / args.steps
    prof = cProfile.Profile()
    prof.enable()
    for a in actions[3 + args.steps :]:
        venv.step(a)
    prof.disable()
    stats = pstats.Stats(prof)
    total = stats.total_tt
    print(f"PlateRoll (sensing), {n} sub-envs, env kwargs {kwargs}, "
          f"compiled kernels: {compiled.ENABLED}")
    print(f"step: {1e3 * plain:.2f} ms ({1e3 * total / args.steps:.2f} ms under the profiler); "
          f"{stats.total_calls / args.steps:,.0f} Python-level calls per step")
    for label, (suffix, name) in PARTS.items():
        cum = sum(v[3] for k, v in stats.stats.items() if k[0].endswith(suffix) and k[2] == name)
        print(f"  {label:<56}{100 * cum / total:5.1f} %")
    stats.sort_stats("cumulative").print_stats(args.top)
    stats.sort_stats("tottime").print_stats(args.top)


if __name__ == "__main__":
    main()
