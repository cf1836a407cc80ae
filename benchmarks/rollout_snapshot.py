"""A seeded PlateRoll rollout saved to an npz, and the comparison of two such files.

Run:  PYTHONPATH=. .venv/bin/python benchmarks/rollout_snapshot.py OUT.npz [--perturb EPS]
      .venv/bin/python benchmarks/rollout_snapshot.py --compare A.npz B.npz

16 sub-envs of PlateRoll-v0 (sensing, default truth), seed 3, 25 seeded random actions, on the
``mixed`` and ``wide`` sets: the observations and the physics state after every step.  Run it
from two trees (e.g. main exported with ``git archive`` and this branch, each with its own
``NUMBA_CACHE_DIR``) or with ``ROLLRL_COMPILED=0``, then ``--compare``.  ``--perturb EPS``
rotates every object by EPS rad about x after the reset: the growth of a round-off-sized
difference along the same rollout, the scale against which two code paths are compared.
"""

from __future__ import annotations

import os
import sys

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import numpy as np  # noqa: E402

SETS = ("mixed", "wide")


def rollout(out: str, eps: float) -> None:
    import rollrl
    from rollrl.envs import make_vec_env

    res = {}
    for name in SETS:
        venv = make_vec_env("rollrl/PlateRoll-v0", 16, seed=3, object_set=name)
        obs = [venv.reset()]
        physics = venv.core.physics
        if eps:
            c, s = np.cos(eps), np.sin(eps)
            Q = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
            physics.x[:, :9] = (physics.x[:, :9].reshape(-1, 3, 3) @ Q).reshape(-1, 9)
        xs = [physics.x.copy()]
        rng = np.random.default_rng(4)
        for _ in range(25):
            obs.append(venv.step(rng.uniform(-1, 1, (16, 2)).astype(np.float32))[0])
            xs.append(physics.x.copy())
        res[f"{name}_obs"], res[f"{name}_x"] = np.array(obs), np.array(xs)
    np.savez(out, **res)
    print("saved", out, "rollrl from", rollrl.__file__)


def compare(path_a: str, path_b: str) -> None:
    a, b = np.load(path_a), np.load(path_b)
    for name in SETS:
        dx = np.abs(a[f"{name}_x"] - b[f"{name}_x"]).max(axis=(1, 2))
        do = np.abs(a[f"{name}_obs"].astype(np.float64) - b[f"{name}_obs"]).max(axis=(1, 2))
        print(f"{name}: max |Δx| at steps 0, 5, .., 25 {np.array2string(dx[::5], precision=1)} "
              f"(all {dx.max():.1e}); max |Δobs| {do.max():.1e} "
              f"(steps with any: {(do > 0).sum()}/{do.size})")


if __name__ == "__main__":
    if sys.argv[1] == "--compare":
        compare(sys.argv[2], sys.argv[3])
    else:
        rollout(sys.argv[1], float(sys.argv[sys.argv.index("--perturb") + 1])
                if "--perturb" in sys.argv else 0.0)
