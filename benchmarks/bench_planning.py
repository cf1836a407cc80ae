"""Planner benchmark: continuation vs shooting vs flatness on seeded random goal sets.

Run:  .venv/bin/python benchmarks/bench_planning.py [--goals 200] [--sets ...]
      [--planners continuation ...] [--jacobian forward|central]
      [--json FILE]

Sets (each start and goal drawn from a fixed seed, the same for every planner):

- ``plateball-3d``: plate–ball (r = 30 mm), start and goal orientations uniform on SO(3).
- ``plateball-5d``: also the lower contact's final (x, y), uniform in ±50 mm.
- ``vertical``: rotations by θ ∈ (0.1, 2π − 0.1) about the vertical, position free; plate travel
  is reported against the isoperimetric bound 2L*, L*(θ) = r√(φ(4π − φ)), φ = min(θ, 2π − θ).
- ``ellipsoid``: random ellipsoids (semi-axes uniform in [15, 45] mm), orientations uniform.
- ``reconstructed``: a star-shaped surface (degree 6, GCV) reconstructed from a 60 s
  sensing-only exploration of an ellipsoid with 1 % force noise.
- ``fitted``: the ellipsoid fitted to the same exploration's contacts and their plate normals
  (:func:`~rollrl.reconstruction.ellipsoid_fit.fit_ellipsoid`, prior 0.1: what a sensing env's
  planners plan on with ``planner_shape: ellipsoid``), turned and off the origin.

All planners use a Fourier basis with 3 harmonics, T = 1 s, executed on 40 steps; success is
|r| < 1e-6 at the endpoint of a fresh rollout.  One thread (BLAS pinned before numpy loads).
"CPU ms" is the process's CPU time per plan (one thread, so it is the plan's compute whatever
else loads the machine; the wall time is the planner's own ``wall_time``); "vs plate–ball" is a
planner's median CPU time on a set over its median on the first set of the run
(``plateball-3d`` by default), measured in the same process.  ``--jacobian`` sets the endpoint
map's differences (``EndpointMap(jacobian=...)``: P + 1 or 2P + 1 rows per Jacobian).
"""

from __future__ import annotations

import argparse
import json
import os
import time

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from rollrl.geometry import Ellipsoid  # noqa: E402
from rollrl.geometry.so3 import exp_so3, matrix_to_quat, random_rotations  # noqa: E402
from rollrl.kinematics.plates import PlateBall, Plates  # noqa: E402
from rollrl.planning import (  # noqa: E402
    ContinuationPlanner,
    EndpointMap,
    FourierBasis,
    OrientationContactGoal,
    OrientationGoal,
    ShootingPlanner,
)
from rollrl.planning.flatness import FlatnessPlanner  # noqa: E402

R = 0.03
N_STEPS = 40


PLANNERS = ("continuation", "shooting", "flatness")


def planners_for(system, flat: bool, names=PLANNERS, jacobian="forward"):
    emap = EndpointMap(system, FourierBasis(2, 3, 1.0), n_steps=N_STEPS, jacobian=jacobian)
    out = [ContinuationPlanner(emap), ShootingPlanner(emap)]
    if flat:
        out.append(FlatnessPlanner(emap))
    return [p for p in out if p.name in names]


def tasks(name: str, n: int, seed: int):
    """Yield (system, x0, goal, extra) for a set."""
    rng = np.random.default_rng(seed)
    ball = PlateBall(R)
    for _ in range(n):
        if name == "plateball-3d":
            x0 = ball.initial_state(matrix_to_quat(random_rotations(1, rng)))
            yield ball, x0, OrientationGoal(random_rotations(1, rng)[0]), {}
        elif name == "plateball-5d":
            x0 = ball.initial_state(matrix_to_quat(random_rotations(1, rng)))
            goal = OrientationContactGoal(
                random_rotations(1, rng)[0], rng.uniform(-0.05, 0.05, 2), length_scale=R
            )
            yield ball, x0, goal, {}
        elif name == "vertical":
            R0 = random_rotations(1, rng)[0]
            theta = rng.uniform(0.1, 2 * np.pi - 0.1)
            phi = min(theta, 2 * np.pi - theta)
            goal = OrientationGoal(exp_so3(np.array([0.0, 0.0, theta])) @ R0)
            bound = 2 * R * np.sqrt(phi * (4 * np.pi - phi))
            yield ball, ball.initial_state(matrix_to_quat(R0)), goal, {"bound": bound}
        elif name in ("ellipsoid", "reconstructed", "fitted"):
            if name == "ellipsoid":
                surface = Ellipsoid(rng.uniform(0.015, 0.045, 3))
            elif name == "fitted":
                surface = fitted_surface()
            else:
                surface = reconstructed_surface()
            sys = Plates(surface)
            x0 = sys.initial_state(matrix_to_quat(random_rotations(1, rng)))
            yield sys, x0, OrientationGoal(random_rotations(1, rng)[0]), {}
        else:
            raise SystemExit(f"unknown set {name!r}")


_RECON = {}


def _exploration():
    """A 60 s sensing-only exploration of an ellipsoid (35/30/22 mm) with 1 % force noise."""
    if "x" not in _RECON:
        from rollrl.sensing import SensorNoise, explore

        _RECON["x"] = explore(
            Ellipsoid((0.035, 0.03, 0.022)),
            duration=60.0,
            dt=0.02,
            seed=7,
            noise=SensorNoise(force_rel_std=0.01),
        )
    return _RECON["x"]


def reconstructed_surface():
    """The star surface (degree 6, GCV) reconstructed from :func:`_exploration` (cached)."""
    if "s" not in _RECON:
        from rollrl.reconstruction import fit_star_surface

        _RECON["s"] = fit_star_surface(_exploration().points, degree=6, lam="gcv")
    return _RECON["s"]


def fitted_surface():
    """The ellipsoid fitted to :func:`_exploration`'s contacts and normals (cached)."""
    if "e" not in _RECON:
        from rollrl.reconstruction.ellipsoid_fit import fit_ellipsoid

        res = _exploration()
        _RECON["e"] = fit_ellipsoid(res.points[None], res.normals[None],
                                    prior_weight=0.1).surface(0)
    return _RECON["e"]


def run_set(name: str, n: int, seed: int, names=PLANNERS,
            jacobian="forward") -> dict[str, dict[str, float]]:
    rows: dict[str, list] = {}
    cache = {}
    for sys, x0, goal, extra in tqdm(list(tasks(name, n, seed)), desc=name, leave=False):
        key = id(sys)
        if key not in cache:
            cache = {key: planners_for(sys, isinstance(sys, PlateBall), names, jacobian)}
        for planner in cache[key]:
            cpu = time.process_time()
            plan = planner.plan(x0, goal)
            cpu = time.process_time() - cpu
            rec = rows.setdefault(planner.name, [])
            ratio = plan.plate_travel / extra["bound"] if "bound" in extra else np.nan
            rec.append(
                (
                    plan.success,
                    plan.errors["orientation_error"],
                    plan.diagnostics.get("jacobian_evals", np.nan),
                    plan.diagnostics["wall_time"] * 1e3,
                    plan.plate_travel,
                    ratio,
                    cpu * 1e3,
                )
            )
    out = {}
    for pname, rec in rows.items():
        a = np.array(rec, dtype=float)
        out[pname] = {
            "success_rate": float(a[:, 0].mean()),
            "error_median": float(np.median(a[:, 1])),
            "error_p95": float(np.percentile(a[:, 1], 95)),
            "jacobians_median": float(np.median(a[:, 2])),
            "time_ms_median": float(np.median(a[:, 3])),
            "time_ms_p95": float(np.percentile(a[:, 3], 95)),
            "cpu_ms_median": float(np.median(a[:, 6])),
            "travel_m_median": float(np.median(a[:, 4])),
            "travel_over_2Lstar_median": float(np.nanmedian(a[:, 5]))
            if name == "vertical"
            else None,
            "travel_over_2Lstar_max": float(np.nanmax(a[:, 5])) if name == "vertical" else None,
            "goals": len(rec),
        }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--goals", type=int, default=200, help="goals per set")
    parser.add_argument(
        "--sets",
        nargs="+",
        default=["plateball-3d", "plateball-5d", "vertical", "ellipsoid", "reconstructed"],
    )
    parser.add_argument("--planners", nargs="+", default=list(PLANNERS), choices=PLANNERS)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jacobian", default="forward", choices=["forward", "central"],
                        help="the endpoint map's differences (EndpointMap(jacobian=...))")
    parser.add_argument("--json", help="also write the figures to this JSON file")
    args = parser.parse_args()
    results = {}
    print(
        "| set | planner | success | error median (rad) | error p95 | Jacobians | "
        "time median (ms) | time p95 | CPU ms median | vs plate–ball | travel median (m) | "
        "travel/2L* median, max |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    first: dict[str, float] = {}
    for name in args.sets:
        try:
            results[name] = run_set(name, args.goals, args.seed, args.planners, args.jacobian)
        except ImportError as exc:
            print(f"| {name} | skipped: {exc} |")
            continue
        for pname, r in results[name].items():
            ratio = (
                f"{r['travel_over_2Lstar_median']:.3f}, {r['travel_over_2Lstar_max']:.3f}"
                if r["travel_over_2Lstar_median"] is not None
                else "–"
            )
            base = first.setdefault(pname, r["cpu_ms_median"])
            r["cpu_vs_first_set"] = r["cpu_ms_median"] / base
            print(
                f"| {name} | {pname} | {r['success_rate']:.3f} | {r['error_median']:.1e} | "
                f"{r['error_p95']:.1e} | {r['jacobians_median']:.0f} | {r['time_ms_median']:.1f} | "
                f"{r['time_ms_p95']:.1f} | {r['cpu_ms_median']:.1f} | "
                f"{r['cpu_vs_first_set']:.1f}× | {r['travel_m_median']:.3f} | {ratio} |",
                flush=True,
            )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2)


if __name__ == "__main__":
    main()
