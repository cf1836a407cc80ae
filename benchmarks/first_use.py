"""Time a process's first PlateRoll env: import, construction, reset, first and second step.

Run:  PYTHONPATH=. NUMBA_CACHE_DIR=DIR .venv/bin/python benchmarks/first_use.py mixed wide

With an empty DIR (or a fresh clone) the first env pays the compilation of the numba kernels
(``rollrl/geometry/compiled.py``, ``rollrl/kinematics/plates.py``); run it again for the cached
load.  16 sub-envs per set, sensing, default truth.  Time it with ``time`` for the CPU seconds
(the last line prints this process's CPU seconds too).

Then a table of what numba compiled (its ``numba:compile`` events: a cache hit fires none):
per dispatcher the signatures compiled, the wall seconds from start to end of each compile
(``incl.``, nested compiles of the functions it calls included) and without them (``own``).
"""
from __future__ import annotations

import os
import sys
import time

for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[v] = "1"
t0 = time.perf_counter()
import numpy as np  # noqa: E402

from rollrl.envs import make_vec_env  # noqa: E402

t_imp = time.perf_counter() - t0
import rollrl  # noqa: E402
from rollrl.geometry.compiled import numba  # noqa: E402


class _CompileTimes(numba.core.event.Listener):
    """Inclusive and own wall time of each dispatcher's compiles (nested compiles nest)."""

    def __init__(self):
        self.stack: list[list] = []  # [name, start, time of nested compiles]
        self.times: dict[str, list[float]] = {}  # name -> [count, incl., own]

    def on_start(self, event):
        self.stack.append([event.data["dispatcher"].py_func.__qualname__, time.perf_counter(),
                           0.0])

    def on_end(self, event):
        name, start, nested = self.stack.pop()
        incl = time.perf_counter() - start
        c = self.times.setdefault(name, [0, 0.0, 0.0])
        c[0], c[1], c[2] = c[0] + 1, c[1] + incl, c[2] + incl - nested
        if self.stack:
            self.stack[-1][2] += incl


listener = _CompileTimes()
numba.core.event.register("numba:compile", listener)

for name in sys.argv[1:]:
    t0_make = time.perf_counter()
    venv = make_vec_env("rollrl/PlateRoll-v0", 16, seed=0, object_set=name)
    t1 = time.perf_counter()
    venv.reset()
    t2 = time.perf_counter()
    a = np.random.default_rng(0).uniform(-1, 1, (16, 2)).astype(np.float32)
    venv.step(a)
    t3 = time.perf_counter()
    venv.step(a)
    t4 = time.perf_counter()
    print(f"{name}: make {t1 - t0_make:.1f} s, reset {t2 - t1:.1f} s, first step "
          f"{t3 - t2:.1f} s, second step {t4 - t3:.3f} s", flush=True)
print(f"{'numba compile (wall s)':<28} {'sigs':>4} {'incl.':>7} {'own':>7}")
for name, (count, incl, own) in sorted(listener.times.items(), key=lambda kv: -kv[1][2]):
    print(f"{name:<28} {count:>4} {incl:>7.1f} {own:>7.1f}")
print(f"compiles: {sum(c[2] for c in listener.times.values()):.1f} s wall in all; "
      f"process CPU {time.process_time():.1f} s")
print(f"import {t_imp:.1f} s; total {time.perf_counter() - t0:.1f} s; rollrl from "
      f"{rollrl.__file__}; NUMBA_CACHE_DIR={os.environ.get('NUMBA_CACHE_DIR')}")
