"""Accuracy of the analytic truth: the env's plates integration against a fine reference.

Run:  .venv/bin/python benchmarks/bench_truth.py [--rows 16] [--steps 20] [--dt 0.15]
      [--max-speed 0.1] [--tolerance 1e-5] [--quick] [--json FILE]

For each body (the held-out sets of every family, ellipsoids of aspect 1–4 and the size
extremes, semi-axes 10–55 mm), ``--rows`` envs start at random orientations and take ``--steps``
random actions (uniform in the action box [−1, 1]², v = max_speed·a) through
:class:`~rollrl.envs.physics.AnalyticPhysics`, once at ``substeps=1`` without step control (the
earlier default) and once with ``step_tolerance``.  Columns:

- ``step max``/``step p50``: orientation error (rad, geodesic angle) of one env step against the
  reference started from the same state, over every step and row;
- ``20-step max``: the orientation after all steps against the reference trajectory from the
  same start under the same actions;
- ``substeps``: mean accepted controlled steps per env step (max in brackets);
- ``cost``: env-steps/s with step control over env-steps/s at substeps=1, same run, same rows.

The reference is independent of CF4: the classical RK4 on the quaternion q̇ = ½(0, ω) ⊗ q and
the Euclidean part, with the plates model's rates (:meth:`Plates.velocity`) and ``--ref``
substeps per env step (200), renormalizing q.  Its own error is shown by ``ref self-check``: the
same reference at half its substeps, against it.  One thread (BLAS pinned before numpy loads).

``--env N``: batched PlateRoll-v0 throughput (N sub-envs, mixed train set, random actions,
privileged and with sensing) with the default step control and with ``step_tolerance=None``.

``--planner``: plan accuracy of the continuation planner's model (the env's in-env settings:
20 intervals of dt, 2 harmonics, tolerance 0.01 rad) on elongated bodies, with the endpoint
map's step control and without: the planned endpoint against the plan's controls executed on
the fine reference (orientation angle), and the plan time.
"""

from __future__ import annotations

import argparse
import json
import os
import time

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import numpy as np  # noqa: E402

from rollrl.envs.objects import RollingObject, object_set  # noqa: E402
from rollrl.envs.physics import AnalyticPhysics  # noqa: E402
from rollrl.geometry import Ellipsoid, ShapeBatch  # noqa: E402
from rollrl.geometry.so3 import matrix_to_quat, quat_to_matrix  # noqa: E402
from rollrl.kinematics.plates import Plates  # noqa: E402


def ellipsoid(a: float, b: float, c: float, name: str) -> RollingObject:
    """An ellipsoid body of semi-axes a, b, c (mm) outside the object sets."""
    axes = (a / 1e3, b / 1e3, c / 1e3)
    return RollingObject(name, "ellipsoids", Ellipsoid(axes), axes, np.zeros(1), max(axes), True)


def bodies(quick: bool) -> dict[str, list[RollingObject]]:
    """Groups of bodies: the held-out families, aspects 1–4 and the size extremes."""
    n = 2 if quick else 8
    return {
        "ellipsoids/test": list(object_set("ellipsoids", "test").objects[:n]),
        "superellipsoids/test": list(object_set("superellipsoids", "test").objects[:n]),
        "star/test": list(object_set("star", "test").objects[:n]),
        "aspect 1 (30/30/30)": [ellipsoid(30, 30, 30, "a1")],
        "aspect 2 (20/25/40)": [ellipsoid(20, 25, 40, "a2")],
        "aspect 3 (15/20/45)": [ellipsoid(15, 20, 45, "a3")],
        "aspect 3.6 cigar (12.5/15/45)": [ellipsoid(12.5, 15, 45, "cigar")],
        "aspect 4 (12/15/48)": [ellipsoid(12, 15, 48, "a4")],
        "aspect 4 small (10/12/40)": [ellipsoid(10, 12, 40, "a4s")],
        "aspect 4 large (13.75/20/55)": [ellipsoid(13.75, 20, 55, "a4l")],
        "large (55/50/40)": [ellipsoid(55, 50, 40, "big")],
        "small (10/12/14)": [ellipsoid(10, 12, 14, "tiny")],
    }


def _qmul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = np.moveaxis(p, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(q, -1, 0)
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2],
                    -1)


def reference_step(model: Plates, x: np.ndarray, u: np.ndarray, dt: float, n: int) -> np.ndarray:
    """Classical RK4 on (q, z) with n substeps, the plates rates as the field; x [B, 17]."""
    q = matrix_to_quat(model.rotation(x))
    z = model.vector_part(x).copy()

    def f(q, z):
        qn = q / np.linalg.norm(q, axis=1, keepdims=True)
        v = model.velocity(model.pack(quat_to_matrix(qn), z), u)
        w = np.concatenate([np.zeros((v.shape[0], 1)), v[:, :3]], axis=1)
        return 0.5 * _qmul(w, qn), v[:, 3:]

    h = dt / n
    for _ in range(n):
        k1 = f(q, z)
        k2 = f(q + 0.5 * h * k1[0], z + 0.5 * h * k1[1])
        k3 = f(q + 0.5 * h * k2[0], z + 0.5 * h * k2[1])
        k4 = f(q + h * k3[0], z + h * k3[1])
        q = q + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        z = z + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        q /= np.linalg.norm(q, axis=1, keepdims=True)
    return model.pack(quat_to_matrix(q), z)


def angle(model: Plates, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Geodesic angle between the orientations of states a, b [B, 17] -> [B] (rad)."""
    return np.linalg.norm(model.difference(a, b)[:, :3], axis=1)


def run_group(objs, rows: int, steps: int, dt: float, vmax: float, tol: float, ref_n: int,
              seed: int) -> dict:
    B = rows * len(objs)
    index = np.repeat(np.arange(len(objs)), rows)
    rng = np.random.default_rng(seed)
    q0 = rng.standard_normal((B, 4))
    q0 /= np.linalg.norm(q0, axis=1, keepdims=True)
    actions = vmax * rng.uniform(-1.0, 1.0, (steps, B, 2))
    model = Plates(ShapeBatch(objs, index), min_gap_ratio=0.05)
    out: dict = {}
    for label, kwargs in (("substeps=1", {"step_tolerance": None}),
                          ("controlled", {"step_tolerance": tol})):
        phys = AnalyticPhysics(B, objs, **kwargs)
        phys.reset(np.arange(B), q0, np.zeros((B, 2)), index)
        xs = [phys.state()]
        subs, t_phys = [], 0.0
        for k in range(steps):
            t0 = time.perf_counter()
            phys.step(actions[k], dt)
            t_phys += time.perf_counter() - t0
            xs.append(phys.state())
            subs.append(phys.last_substeps.copy())
        live = ~phys.singular()
        step_err = np.stack([angle(model, xs[k + 1], reference_step(model, xs[k], actions[k],
                                                                       dt, ref_n))
                             for k in range(steps)])[:, live]
        subs = np.stack(subs)[:, live]
        out[label] = {"x": xs, "step_err": step_err, "rate": B * steps / t_phys, "subs": subs,
                      "live": live}
    # The continuous reference trajectory from the same start, and its self-check.
    x_ref = x_half = out["controlled"]["x"][0]
    for k in range(steps):
        x_ref = reference_step(model, x_ref, actions[k], dt, ref_n)
        x_half = reference_step(model, x_half, actions[k], dt, ref_n // 2)
    live = out["substeps=1"]["live"] & out["controlled"]["live"]
    res = {"rows": int(live.sum()),
           "ref_self_check": float(angle(model, x_half, x_ref)[live].max())}
    for label, r in out.items():
        total = angle(model, r["x"][-1], x_ref)[live]
        res[label] = {
            "step_max": float(r["step_err"].max()), "step_p50": float(np.median(r["step_err"])),
            "total_max": float(total.max()), "substeps_mean": float(r["subs"].mean()),
            "substeps_max": int(r["subs"].max()), "env_steps_per_s": r["rate"],
        }
    res["cost_ratio"] = res["controlled"]["env_steps_per_s"] / res["substeps=1"]["env_steps_per_s"]
    return res


def run_planner(goals: int, dt: float, vmax: float, tol: float, ref_n: int, seed: int) -> None:
    """Planned vs executed-on-the-reference endpoints, with and without step control."""
    from rollrl.geometry.so3 import random_rotations
    from rollrl.planning import (
        ContinuationConfig,
        ContinuationPlanner,
        EndpointMap,
        FourierBasis,
        OrientationGoal,
    )

    cases = {"ellipsoids/test/5": object_set("ellipsoids", "test")[5],
             "cigar (12.5/15/45)": ellipsoid(12.5, 15, 45, "cigar"),
             "aspect 4 (12/15/48)": ellipsoid(12, 15, 48, "a4")}
    print(f"\nplanner: {goals} random goals per body, 20 × {dt} s, tolerance 0.01 rad; "
          f"error = planned endpoint vs the controls executed on the reference")
    print(f"{'body':22s} {'step control':>12s} {'success':>7s} {'error max':>10s} "
          f"{'error p50':>10s} {'plan s (p50)':>12s}")
    for name, obj in cases.items():
        model = Plates(obj.surface)
        rng = np.random.default_rng(seed)
        q0 = rng.standard_normal((goals, 4))
        q0 /= np.linalg.norm(q0, axis=1, keepdims=True)
        R_goal = random_rotations(goals, rng)
        for label, st in (("off", None), (f"{tol:g}", tol)):
            errs, times, ok = [], [], 0
            for g in range(goals):
                basis = FourierBasis(2, 2, horizon=20 * dt)
                emap = EndpointMap(model, basis, n_steps=20, step_tolerance=st)
                planner = ContinuationPlanner(
                    emap, ContinuationConfig(tol=0.01, control_scale=0.5 * vmax), seed=g)
                x0 = model.initial_state(q0[g])
                t0 = time.perf_counter()
                plan = planner.plan(x0, OrientationGoal(R_goal[g]))
                times.append(time.perf_counter() - t0)
                ok += plan.success
                x = x0
                for u in plan.controls:
                    x = reference_step(model, x, u[None], plan.dt, ref_n)
                errs.append(angle(model, plan.trajectory[-1:], x)[0])
            print(f"{name:22s} {label:>12s} {ok:4d}/{goals:<2d} {max(errs):10.1e} "
                  f"{np.median(errs):10.1e} {np.median(times):12.2f}", flush=True)


def run_env(n_envs: int, steps: int = 10) -> None:
    """Env-steps/s of the batched PlateRoll env with and without step control."""
    import rollrl  # noqa: F401  (registers the envs)
    from rollrl.envs import make_vec_env

    print(f"\nPlateRoll-v0, {n_envs} batched sub-envs, env-steps/s:")
    for label, kw in (("privileged", {"privileged": True}), ("sensing", {})):
        rates = []
        for st in (None, 1e-5):
            env = make_vec_env("rollrl/PlateRoll-v0", n_envs, seed=0, step_tolerance=st, **kw)
            env.reset()
            rng = np.random.default_rng(0)
            for _ in range(3):  # warm-up: the first steps' support solves and step sizes
                env.step(rng.uniform(-1, 1, (n_envs, 2)).astype(np.float32))
            t0 = time.perf_counter()
            for _ in range(steps):
                env.step(rng.uniform(-1, 1, (n_envs, 2)).astype(np.float32))
            rates.append(n_envs * steps / (time.perf_counter() - t0))
        print(f"  {label:10s} step_tolerance=None {rates[0]:8.0f}   1e-5 (default) {rates[1]:8.0f}"
              f"   ratio {rates[0] / rates[1]:.1f}×", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rows", type=int, default=16, help="envs per body")
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--dt", type=float, default=0.15)
    ap.add_argument("--max-speed", type=float, default=0.1)
    ap.add_argument("--tolerance", type=float, default=1e-5, help="step_tolerance (rad)")
    ap.add_argument("--ref", type=int, default=200, help="reference RK4 substeps per env step")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="2 bodies per family, 4 rows")
    ap.add_argument("--json", help="write the figures here")
    ap.add_argument("--groups", nargs="*", help="only the groups whose name starts so")
    ap.add_argument("--env", type=int, default=0, metavar="N",
                    help="also time the batched PlateRoll env with N sub-envs")
    ap.add_argument("--planner", type=int, default=0, metavar="GOALS",
                    help="also measure plan accuracy on this many goals per body")
    args = ap.parse_args()
    rows = 4 if args.quick else args.rows
    print(f"dt {args.dt} s, max_speed {args.max_speed} m/s, {args.steps} random steps, "
          f"step_tolerance {args.tolerance:g}, reference RK4 × {args.ref}")
    head = (f"{'body':31s} {'rows':>4s} | {'substeps=1: step max':>20s} {'p50':>8s} "
            f"{'20-step':>8s} | {'controlled: step max':>20s} {'p50':>8s} {'20-step':>8s} "
            f"{'substeps':>11s} {'cost':>5s} | {'ref check':>9s}")
    print(head)
    print("-" * len(head))
    report = {"args": vars(args), "groups": {}}
    for i, (name, objs) in enumerate(bodies(args.quick).items()):
        if args.groups is not None and not any(name.startswith(g) for g in args.groups):
            continue
        r = run_group(objs, rows, args.steps, args.dt, args.max_speed, args.tolerance, args.ref,
                      args.seed + i)
        report["groups"][name] = r
        a, c = r["substeps=1"], r["controlled"]
        print(f"{name:31s} {r['rows']:4d} | {a['step_max']:20.1e} {a['step_p50']:8.1e} "
              f"{a['total_max']:8.1e} | {c['step_max']:20.1e} {c['step_p50']:8.1e} "
              f"{c['total_max']:8.1e} {c['substeps_mean']:5.2f} ({c['substeps_max']:3d}) "
              f"{1 / r['cost_ratio']:4.1f}× | {r['ref_self_check']:9.1e}", flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=1)
    if args.env:
        run_env(args.env)
    if args.planner:
        run_planner(args.planner, args.dt, args.max_speed, args.tolerance, args.ref, args.seed)


if __name__ == "__main__":
    main()
