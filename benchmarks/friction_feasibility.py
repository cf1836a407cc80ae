"""Which tasks of a PlateRoll suite the plates can solve inside the friction cone; who fails them.

Reads ``eval.py`` output folders (``episodes.csv``) of one PlateRoll suite and, for every task
(body, start, goal), the quasi-static friction bottleneck ρ* of
:mod:`rollrl.dynamics.friction_paths`: the least, over all rolling paths from the start's up
direction n₀ = R₀ᵀe_z to the goal's n_g = R_gᵀe_z, of the largest tangential/normal force
ratio at the two contacts, with the body's weight (density × mesh volume, at the mesh's
centroid) and the suite's grasp force.  A task with ρ* > μ cannot be solved without sliding a
contact, however the plates move.  Prints the tasks by ρ*/μ and each contender's success and
ends in each class.

    .venv/bin/python benchmarks/friction_feasibility.py \\
        checkpoints/plateroll-seed0/eval-plateroll-mujoco-test --mu 1

μ defaults to the MuJoCo model's (``MuJoCoGripperConfig.friction[0]``), the density to its
``object_density``.  ρ* is a necessary condition: MuJoCo also loses bodies below it when the
carriage cannot follow the gap (docs/results.md, *In MuJoCo physics*).
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import time
from collections import defaultdict
from pathlib import Path

import gymnasium as gym
import numpy as np

import rollrl  # noqa: F401  (registers the envs)
from rollrl.dynamics.friction_paths import friction_bottleneck
from rollrl.dynamics.plates_forces import GraspSpec
from rollrl.envs.mujoco_config import MuJoCoGripperConfig
from rollrl.errors import InvalidInputError
from rollrl.evaluation.suites import get_suite
from rollrl.geometry.mesh import surface_mesh
from rollrl.geometry.so3 import quat_to_matrix

CLASSES = ("ρ* < 0.9 μ", "0.9 μ ≤ ρ* ≤ μ", "ρ* > μ")


def _quat(text: str) -> np.ndarray:
    return np.array(text.split(), dtype=np.float64)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("eval_dirs", type=Path, nargs="+",
                    help="eval.py output folders of one suite (episodes.csv, results.json)")
    ap.add_argument("--mu", type=float, default=None, help="friction coefficient (default: "
                    "the MuJoCo model's)")
    ap.add_argument("--density", type=float, default=None, help="body density, kg/m³ "
                    "(default: the MuJoCo model's)")
    ap.add_argument("--subdivisions", type=int, default=5, help="of the direction grid")
    ap.add_argument("--list", action="store_true", help="print every task")
    ap.add_argument("--by-start", action="store_true",
                    help="also success by the start's force ratio (with the weight) in bands "
                    "of μ, and how many failures end within 4 steps")
    args = ap.parse_args()
    mj = MuJoCoGripperConfig()
    mu = mj.friction[0] if args.mu is None else args.mu
    density = mj.object_density if args.density is None else args.density
    if not (np.isfinite(density) and density >= 0):
        raise InvalidInputError(f"--density must be a finite number ≥ 0, got {density}")
    suites = {json.loads((d / "results.json").read_text())["suite"] for d in args.eval_dirs}
    if len(suites) != 1:
        raise InvalidInputError(f"the eval folders hold different suites: {sorted(suites)}")
    suite = get_suite(suites.pop())
    env = gym.make(suite.env_id, config=suite.config)
    core = env.unwrapped.core
    bodies = {o.name: o for o in core.objects}
    grasp_force = suite.config.physics.grasp_force
    rows = {d: list(csv.DictReader(open(d / "episodes.csv"))) for d in args.eval_dirs}
    tasks = {}  # episode -> (object, R0, Rg), the same in every folder
    for rs in rows.values():
        for r in rs:
            tasks.setdefault(int(r["episode"]), (r["object"], r["initial_orientation"],
                                                 r["goal_orientation"]))
    t0 = time.perf_counter()
    specs = {}
    for name, body in bodies.items():
        mesh = surface_mesh(body.surface, mj.mesh_subdivisions)
        specs[name] = GraspSpec(grasp_force=grasp_force, mu=mu, mass=density * mesh.volume(),
                                com=tuple(mesh.centroid()))
    ez = np.array([0.0, 0.0, 1.0])
    result = {}
    for ep, (name, q0, qg) in sorted(tasks.items()):
        n0 = quat_to_matrix(_quat(q0)).T @ ez
        ng = quat_to_matrix(_quat(qg)).T @ ez
        result[ep] = friction_bottleneck(bodies[name].surface, n0, ng, specs[name],
                                         args.subdivisions)
    print(f"suite {suite.name}: {len(tasks)} tasks, μ = {mu:g}, grasp {grasp_force:g} N, "
          f"density {density:g} kg/m³ ({time.perf_counter() - t0:.1f} s); ρ* = the least "
          "largest force ratio over rolling paths from start to goal")
    worst = max(b.grid_error for b in result.values())
    print(f"  grid error estimate (change from one subdivision fewer): max {worst:.4f}")
    klass = {e: 0 if b.value < 0.9 * mu else 1 if b.value <= mu else 2 for e, b in result.items()}
    for k, label in enumerate(CLASSES):
        eps = {e for e, c in klass.items() if c == k}
        print(f"  {label}: {len(eps)} tasks")
        for d, rs in rows.items():
            by = defaultdict(list)
            for r in rs:
                if int(r["episode"]) in eps:
                    by[r["contender"]].append(r)
            for who, rr in by.items():
                ok = np.array([int(r["success"]) for r in rr])
                ends = defaultdict(int)
                for r in rr:
                    ends[r["end"]] += 1
                se = np.sqrt(ok.mean() * (1 - ok.mean()) / len(ok))
                failed = " ".join(f"{r['episode']} ({result[int(r['episode'])].value:.2f})"
                                  for r in rr if not int(r["success"]))
                print(f"    {d} {who}: success {ok.mean():.3f} ± {se:.3f} (n={len(ok)}); "
                      + ", ".join(f"{k} {v}" for k, v in sorted(ends.items()))
                      + (f"; failed tasks (ρ*): {failed}" if failed else ""))
    if args.by_start:
        _by_start(rows, result, mu)
    if args.list:
        for ep, b in sorted(result.items()):
            print(f"  task {ep:3d} {tasks[ep][0]:24s} ρ* {b.value:.3f} start {b.start:.3f} "
                  f"goal {b.goal:.3f}")


START_BANDS = (0.0, 0.5, 0.7, 0.9, 1.0)
"""Edges of the start-ratio bands of ``--by-start``, in units of μ (the last band is > μ)."""


def _by_start(rows, result, mu: float) -> None:
    """Success of each contender by the start's force ratio (``--by-start``).

    The start's ratio is the one the grasp needs before the plates move (the bottleneck
    path's first point, with the weight): a task that starts near μ is lost by any move that
    raises it, whatever its ρ*.
    """
    edges = [e * mu for e in START_BANDS] + [np.inf]
    print(f"  by the start's force ratio ρ₀ (with the weight; bands of μ = {mu:g}):")
    for d, rs in rows.items():
        by = defaultdict(list)
        for r in rs:
            by[r["contender"]].append(r)
        for who, rr in by.items():
            cells = []
            for lo, hi in itertools.pairwise(edges):
                band = [r for r in rr if lo <= result[int(r["episode"])].start < hi]
                if not band:
                    continue
                ok = np.array([int(r["success"]) for r in band])
                early = sum(1 for r in band if not int(r["success"]) and int(r["steps"]) <= 4)
                hi_text = "∞" if not np.isfinite(hi) else f"{hi / mu:.1f}μ"
                cells.append(f"[{lo / mu:.1f}μ, {hi_text}): {ok.mean():.3f} of {len(ok)} "
                             f"({early} of {len(ok) - ok.sum()} failures within 4 steps)")
            print(f"    {d} {who}: " + "; ".join(cells))


if __name__ == "__main__":
    main()
