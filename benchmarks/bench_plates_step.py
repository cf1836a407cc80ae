"""One doubling trial of ``Plates(ShapeBatch)``: the compiled kernel against the numpy model.

Run:  PYTHONPATH=. .venv/bin/python benchmarks/bench_plates_step.py [--batch 128 1024]
      [--objects mixed wide] [--repeats 5]

The physics call that a PlateRoll step makes 10 times (issue 16): two CF4 steps of h/2 and one of
h with the Richardson estimate, from random orientations at rest, h = 15 ms, random plate
velocities; "numpy" is :meth:`DriftlessSystem.doubling_step` (batched numpy model, the compiled
support query) and "compiled" :meth:`Plates.doubling_step` (one call, ``_plates_cf4``), timed
alternately on the same state in one process (best of ``--repeats`` rounds of 5 calls each).
One thread.
"""

from __future__ import annotations

import argparse
import os
import time

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import numpy as np  # noqa: E402

from rollrl.envs.objects import object_set  # noqa: E402
from rollrl.geometry import ShapeBatch  # noqa: E402
from rollrl.geometry.so3 import matrix_to_quat, random_rotations  # noqa: E402
from rollrl.kinematics.base import DriftlessSystem  # noqa: E402
from rollrl.kinematics.plates import Plates  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, nargs="+", default=[128, 1024])
    parser.add_argument("--objects", nargs="+", default=["mixed", "wide"])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    print(f"{'set':<8}{'batch':>7}{'numpy (ms)':>12}{'compiled (ms)':>15}{'ratio':>8}")
    for name in args.objects:
        objs = object_set(name, "train").objects
        for B in args.batch:
            rng = np.random.default_rng(0)
            assign = rng.integers(0, len(objs), B)
            model = Plates(ShapeBatch(objs, assign), min_gap_ratio=0.05)
            x = model.initial_state(matrix_to_quat(random_rotations(B, rng)), np.zeros((B, 2)))
            u = rng.uniform(-0.1, 0.1, (B, 2))
            h = np.full(B, 0.015)
            model.doubling_step(x, u, h)  # compile / load the kernels, warm the slots
            best = {"numpy": np.inf, "compiled": np.inf}
            for _ in range(args.repeats):
                for label, fn in (("numpy", DriftlessSystem.doubling_step),
                                  ("compiled", Plates.doubling_step)):
                    t0 = time.perf_counter()
                    for _ in range(5):
                        fn(model, x, u, h)
                    best[label] = min(best[label], (time.perf_counter() - t0) / 5)
            print(f"{name:<8}{B:>7}{1e3 * best['numpy']:>12.2f}{1e3 * best['compiled']:>15.2f}"
                  f"{best['numpy'] / best['compiled']:>7.2f}×", flush=True)


if __name__ == "__main__":
    main()
