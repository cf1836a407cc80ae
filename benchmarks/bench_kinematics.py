"""Throughput of the batched kinematics: state updates per second, batched vs looped.

Run:  .venv/bin/python benchmarks/bench_kinematics.py [--seconds S]

A "state update" is one env advanced by one control step (dt = 0.05 s, input held).  The
plate–ball uses its exact one-exponential step; the ellipsoid uses the general plates model
(closed-form support map) with one CF4 step.  "looped" advances the same B states one at a
time in a Python loop; the ratio batched/looped is measured in the same process.  One thread:
BLAS/OpenMP threads are pinned to 1 before numpy is imported.
"""

from __future__ import annotations

import argparse
import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import time  # noqa: E402

import numpy as np  # noqa: E402

from rollrl.geometry import Ellipsoid  # noqa: E402
from rollrl.geometry.so3 import matrix_to_quat, random_rotations  # noqa: E402
from rollrl.kinematics.plates import PlateBall, Plates  # noqa: E402

DT = 0.05


def rate(fn, n_updates: int, seconds: float) -> float:
    """Updates per second of fn (called repeatedly for at least ``seconds``)."""
    fn()  # warm up
    calls, t0 = 0, time.perf_counter()
    while True:
        fn()
        calls += 1
        elapsed = time.perf_counter() - t0
        if elapsed >= seconds:
            return calls * n_updates / elapsed


def bench(name, sys, batch, seconds, rng):
    x = sys.initial_state(matrix_to_quat(random_rotations(batch, rng)))
    u = rng.uniform(-0.05, 0.05, (batch, sys.n_inputs))
    state = {"x": x}

    def batched():
        state["x"] = sys.step(state["x"], u, DT)

    singles = [x[i : i + 1].copy() for i in range(batch)]

    def looped():
        for i in range(batch):
            singles[i] = sys.step(singles[i], u[i : i + 1], DT)

    b = rate(batched, batch, seconds)
    lp = rate(looped, batch, seconds) if batch > 1 else b
    print(f"{name:<22} {batch:>6} {b:>16,.0f} {lp:>16,.0f} {b / lp:>8.1f}x")
    return b


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=1.0, help="time per measurement")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    print(f"{'system':<22} {'batch':>6} {'batched upd/s':>16} {'looped upd/s':>16} {'ratio':>9}")
    best = 0.0
    for batch in (1, 64, 1024):
        best = max(best, bench("plate-ball", PlateBall(0.03), batch, args.seconds, rng))
    for batch in (1, 64, 1024):
        ellipsoid = Plates(Ellipsoid((0.035, 0.03, 0.022)))
        bench("ellipsoid (plates)", ellipsoid, batch, args.seconds, rng)
    aim = 1_000_000
    verdict = "meets" if best >= aim else "misses"
    print(f"plate-ball at batch 1024: {best:,.0f} updates/s ({verdict} the aim of {aim:,}/s)")


if __name__ == "__main__":
    main()
