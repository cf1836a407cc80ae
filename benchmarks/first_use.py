"""Time a process's first PlateRoll env: import, construction, reset, first and second step.

Run:  PYTHONPATH=. NUMBA_CACHE_DIR=DIR .venv/bin/python benchmarks/first_use.py mixed wide

With an empty DIR (or a fresh clone) the first env pays the compilation of the numba kernels
(``rollrl/geometry/compiled.py``, ``rollrl/kinematics/plates.py``); run it again for the cached
load.  16 sub-envs per set, sensing, default truth.  Time it with ``time`` for the CPU seconds.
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
print(f"import {t_imp:.1f} s; total {time.perf_counter() - t0:.1f} s; rollrl from "
      f"{rollrl.__file__}; NUMBA_CACHE_DIR={os.environ.get('NUMBA_CACHE_DIR')}")
