"""PlateRoll steps with the compiled plates step on and off, alternating, in one process.

Run:  PYTHONPATH=. .venv/bin/python benchmarks/ab_plates_step.py SET B ROUNDS STEPS

ROUNDS rounds of STEPS env steps (sensing, default truth) with the compiled plates step
(``_plates_cf4``), then STEPS without it (``Plates._compiled_cf4`` answering None: the numpy
model with the compiled support query, the path before the kernel), on the same env, so both
see the same load swings and the same rollout (to round-off).  Prints ms per env step and the
ratio per round, and how many kernel calls handed back to the numpy path.  One thread.
"""
from __future__ import annotations

import os
import sys
import time

for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[v] = "1"
import numpy as np  # noqa: E402

from rollrl.envs import make_vec_env  # noqa: E402
from rollrl.kinematics.plates import Plates  # noqa: E402

kernel = Plates._compiled_cf4
stats = {"calls": 0, "handed_back": 0, "t": 0.0, "t_back": 0.0}


def spy(self, x, u, h, doubling):
    t0 = time.perf_counter()
    res = kernel(self, x, u, h, doubling)
    dt = time.perf_counter() - t0
    stats["calls"] += 1
    stats["t"] += dt
    if res is None:
        stats["handed_back"] += 1
        stats["t_back"] += dt
    return res


name, B, rounds, steps = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
venv = make_vec_env("rollrl/PlateRoll-v0", B, seed=0, object_set=name)
venv.reset()
rng = np.random.default_rng(1)
for _ in range(2):
    venv.step(rng.uniform(-1, 1, (B, 2)).astype(np.float32))
tot = {"kernel": 0.0, "numpy": 0.0}
for r in range(rounds):
    line = []
    for mode in ("kernel", "numpy"):
        Plates._compiled_cf4 = spy if mode == "kernel" else (lambda self, *a: None)
        t0 = time.perf_counter()
        for _ in range(steps):
            venv.step(rng.uniform(-1, 1, (B, 2)).astype(np.float32))
        dt = (time.perf_counter() - t0) / steps
        tot[mode] += dt
        line.append(f"{mode} {1e3 * dt:.0f} ms/step")
    ratio = float(line[1].split()[1]) / float(line[0].split()[1])
    print(f"round {r}: " + ", ".join(line) + f", numpy/kernel {ratio:.2f}×", flush=True)
print(f"{name} B={B}: mean numpy/kernel {tot['numpy'] / tot['kernel']:.2f}×; kernel calls "
      f"{stats['calls']}, handed back to numpy {stats['handed_back']} "
      f"({stats['t_back']:.2f} s of {stats['t']:.2f} s in the kernel wrapper)")
