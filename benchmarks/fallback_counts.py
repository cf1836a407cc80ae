"""How often the compiled plates step hands rows to the numpy path in PlateRoll, and its cost.

Run:  PYTHONPATH=. .venv/bin/python benchmarks/fallback_counts.py [--sets mixed wide]
      [--envs 128] [--steps 200] [--seed 0]

A PlateRoll vector env (sensing, default truth, auto-reset) per object set, seeded random
actions in [−1, 1]²; after two warm-up steps the counters of
:data:`rollrl.kinematics.plates.KERNEL_COUNTS` are cleared and ``--steps`` steps run.  Prints
per set: the compiled physics calls (``Plates.controlled_period``) and those handed back to the
numpy path (a row needing the generic solve or breaking the singularity rule at a stage; that
path then runs the per-trial kernel below); per-trial kernel calls and the rows they held; rows
redone alone on the numpy path because a support solve was left to the generic one
(``fallback_rows``, per million rows); calls handed back whole (the singularity rule); the
wall seconds of those fallbacks against the seconds in the kernel wrapper
(``Plates._compiled_cf4``) and in the whole stepping; and, for the support
queries outside the kernel (``ShapeBatch.support_point``: contacts, resets), the rows that took
the generic solve (``ShapeBatch._generic``) and their time.  One thread.
"""

from __future__ import annotations

import argparse
import os
import time

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import numpy as np  # noqa: E402

from rollrl.envs import make_vec_env  # noqa: E402
from rollrl.geometry import ShapeBatch  # noqa: E402
from rollrl.kinematics import plates  # noqa: E402

_kernel = plates.Plates._compiled_cf4
_generic = ShapeBatch._generic
_times = {"kernel": 0.0, "generic": 0.0, "generic_rows": 0, "in_kernel": 0}


def _timed_kernel(self, *args):
    t0 = time.perf_counter()
    _times["in_kernel"] += 1
    try:
        return _kernel(self, *args)
    finally:
        _times["in_kernel"] -= 1
        _times["kernel"] += time.perf_counter() - t0


def _timed_generic(self, surf, rows, n, uv0):
    if _times["in_kernel"]:  # a kernel fallback's own queries: counted by KERNEL_COUNTS
        return _generic(self, surf, rows, n, uv0)
    t0 = time.perf_counter()
    try:
        return _generic(self, surf, rows, n, uv0)
    finally:
        _times["generic"] += time.perf_counter() - t0
        _times["generic_rows"] += len(rows)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--sets", nargs="+", default=["mixed", "wide"])
    p.add_argument("--envs", type=int, default=128)
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    plates.Plates._compiled_cf4 = _timed_kernel
    ShapeBatch._generic = _timed_generic
    for name in args.sets:
        venv = make_vec_env("rollrl/PlateRoll-v0", args.envs, seed=args.seed, object_set=name)
        venv.reset()
        rng = np.random.default_rng(args.seed + 1)
        for _ in range(2):
            venv.step(rng.uniform(-1, 1, (args.envs, 2)).astype(np.float32))
        plates.KERNEL_COUNTS.clear()
        _times.update(kernel=0.0, generic=0.0, generic_rows=0)
        t0 = time.perf_counter()
        for _ in range(args.steps):
            venv.step(rng.uniform(-1, 1, (args.envs, 2)).astype(np.float32))
        total = time.perf_counter() - t0
        c = plates.KERNEL_COUNTS
        rows = max(c["rows"], 1)
        print(f"{name}, {args.envs} sub-envs, {args.steps} steps ({total:.1f} s): compiled "
              f"physics calls {c['period_calls']:,}, handed back {c['period_handed_back']}; "
              f"per-trial kernel calls "
              f"{c['calls']:,}, rows {c['rows']:,}; rows redone alone on the numpy path "
              f"{c['fallback_rows']} ({1e6 * c['fallback_rows'] / rows:.1f} per million rows); "
              f"calls handed back whole {c['whole_calls']}; fallback time {c['fallback_s']:.3f} s "
              f"of {_times['kernel']:.1f} s in the kernel wrapper "
              f"({100 * c['fallback_s'] / max(_times['kernel'], 1e-12):.2f} %) and "
              f"{total:.1f} s stepping ({100 * c['fallback_s'] / total:.2f} %); outside the "
              f"kernel: {_times['generic_rows']} generic-solve rows, {_times['generic']:.3f} s",
              flush=True)
        venv.close()


if __name__ == "__main__":
    main()
