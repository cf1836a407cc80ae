"""Drift of the sensing pose estimate: sensor rate, noise, body family and aspect ratio.

Run:  .venv/bin/python benchmarks/bench_sensing.py [--envs 16] [--steps 40] [--quick]
      [--json FILE] [--pose-correction]

What it measures (issue 19), with the env's own sensing pipeline (:class:`RollingCore`: F/T
sensor → located contacts → :class:`~rollrl.sensing.PoseIntegrator`), random actions
a ~ U[−1, 1]² at the PlateRoll defaults (dt 0.15 s, max_speed 0.1 m/s, grasp 5 N):

- **Drift per radian rolled**: at the end of ``--steps`` steps, the angle between the estimated
  rotation since the start R̂ and the true one R R₀ᵀ, divided by the angle rolled (the sum of
  the true per-step rotation angles); median and p95 over ``--envs`` sub-envs with random start
  orientations.  Bodies: ellipsoids of aspect ratio A = 1–4 (semi-axes 45/A, 45/√A, 45 mm;
  A = 1 is a 30 mm sphere), the 12.5/15/45 mm "cigar" of the issue, and held-out bodies of
  each family (``ellipsoids/test/5``, 15/38/41 mm; ``superellipsoids/test/0``;
  ``star/test/0``).  The harmonic families have no aspect sweep: the degree-4 and degree-6
  projections of superellipsoids (ε = 0.8–1.0) of aspect ≥ 2 are not convex.
  Rates: 1/dt (one reading per step, the integration before issue 19), 33.3, 40, 66.7 (the
  default) and 100 Hz (k = 5, 6, 10, 15 readings per step); sensor noise "noise-free" and the
  default "nano17".  The truth is made accurate independently of the rate: each physics call
  takes ⌈16/k⌉ CF4 substeps (≥ 16 per control step), so what is measured is the estimate.
- **Final-error gap on plateroll-test bodies**: 100-step episodes (random actions) on the 24
  held-out bodies at the env's defaults (no substep override); |θ̂ − θ| of the estimated and
  true orientation errors to the goal at the end, and the estimate's rotation error; also with
  ``pose_correction`` at 1/dt and 40 Hz.
- **Cost**: env-steps/s of the batched env (``--envs`` sub-envs, mixed set) at each rate
  against one reading per step, in the same run.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import numpy as np  # noqa: E402

from rollrl.envs import AnalyticPhysics, RollingCore, RollingObject, SensingConfig  # noqa: E402
from rollrl.envs.objects import object_set  # noqa: E402
from rollrl.envs.plate_roll import PlateRollEnv  # noqa: E402
from rollrl.envs.task import TaskConfig  # noqa: E402
from rollrl.geometry import Ellipsoid, Sphere, StarSurface  # noqa: E402
from rollrl.geometry.so3 import rotation_angle_between  # noqa: E402
from rollrl.sensing import noise_model  # noqa: E402

DT = 0.15
RATES = {"1/dt": 1 / DT, "33 Hz": 100 / 3, "40 Hz": 40.0, "67 Hz": 200 / 3, "100 Hz": 100.0}
NOISES = ("noise-free", "nano17")


def _ellipsoid_rho(a, b, c):
    def rho(u, v):
        d = np.stack([np.cos(v) * np.cos(u), np.cos(v) * np.sin(u), np.sin(v)])
        return 1.0 / np.sqrt((d[0] / a) ** 2 + (d[1] / b) ** 2 + (d[2] / c) ** 2)
    return rho


def bodies() -> dict[str, RollingObject]:
    """The benchmark's bodies by name (module doc)."""
    out = {}
    for A in (1, 2, 3, 4):
        axes = (0.03,) * 3 if A == 1 else (0.045 / A, 0.045 / math.sqrt(A), 0.045)
        coef = StarSurface.from_function(_ellipsoid_rho(*axes), 6).coefficients.copy()
        if A == 1:
            out["sphere"] = RollingObject("sphere", "sphere", Sphere(0.03), axes, coef, 0.03, True)
            continue
        out[f"ellipsoid A={A}"] = RollingObject(f"ell{A}", "ellipsoids", Ellipsoid(axes), axes,
                                                coef, max(axes), True)
    cigar = (0.0125, 0.015, 0.045)
    out["cigar 12.5/15/45"] = RollingObject(
        "cigar", "ellipsoids", Ellipsoid(cigar), cigar,
        StarSurface.from_function(_ellipsoid_rho(*cigar), 6).coefficients.copy(), 0.045, True)
    out["ellipsoids/test/5 (15/38/41)"] = object_set("ellipsoids", "test")[5]
    out["superellipsoids/test/0"] = object_set("superellipsoids", "test")[0]
    out["star/test/0"] = object_set("star", "test")[0]
    return out


def drift(obj: RollingObject, rate: float, noise: str, n_envs: int, steps: int,
          seed: int = 0, correction: bool = False) -> np.ndarray:
    """Drift per radian rolled of ``n_envs`` random-action runs, [n_envs] (NaN if singular)."""
    sensing = SensingConfig(sensor_rate=rate, pose_correction=correction)
    k = sensing.readings_per_step(DT)
    physics = AnalyticPhysics(n_envs, [obj], substeps=math.ceil(16 / k))
    core = RollingCore(TaskConfig(dt=DT, max_steps=steps + 1), physics, objects_named=True,
                       privileged=False, sensing=sensing, shape_degree=4,
                       sensor_noise=noise_model(noise))
    core.seed(np.arange(n_envs), seed + np.arange(n_envs))
    core.reset(np.arange(n_envs))
    rng = np.random.default_rng(seed)
    R0 = physics.rotation()
    R_prev, rolled = R0, np.zeros(n_envs)
    for _ in range(steps):
        core.step(rng.uniform(-1, 1, (n_envs, 2)))
        R = physics.rotation()
        rolled += rotation_angle_between(R, R_prev)
        R_prev = R
    err = rotation_angle_between(core.sensing.pose.R, R @ np.swapaxes(R0, 1, 2))
    out = err / np.maximum(rolled, 1e-12)
    out[physics.singular()] = np.nan
    return out


def final_gap(rate: float, noise: str, n_envs: int, steps: int = 100, seed: int = 2001,
              correction: bool = False):
    """(|θ̂ − θ|, estimate's rotation error) at the end of plateroll-test episodes, [n] each."""
    core = PlateRollEnv.build_core(n_envs, split="test", sensor_rate=rate, sensor_noise=noise,
                                   max_steps=steps, pose_correction=correction)
    core.seed(np.arange(n_envs), seed + np.arange(n_envs))
    n_obj = len(core.objects)
    core.reset(np.arange(n_envs), [{"object": i % n_obj} for i in range(n_envs)])
    R0 = core.physics.rotation()
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        core.step(rng.uniform(-1, 1, (n_envs, 2)))
    ok = ~core.physics.singular()
    gap = np.abs(core.est_error - core.error)[ok]
    rot = rotation_angle_between(core.sensing.pose.R,
                                 core.physics.rotation() @ np.swapaxes(R0, 1, 2))[ok]
    return gap, rot


def speed(rate: float, n_envs: int, seconds: float) -> float:
    """Best env-steps/s of the batched PlateRoll core (mixed set, default noise)."""
    core = PlateRollEnv.build_core(n_envs, sensor_rate=rate)
    core.reset(np.arange(n_envs))
    rng = np.random.default_rng(0)
    core.step(rng.uniform(-1, 1, (n_envs, 2)))
    best = 0.0
    for _ in range(2):
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            _, term, trunc, _ = core.step(rng.uniform(-1, 1, (n_envs, 2)))
            done = np.flatnonzero(term | trunc)
            if done.size:
                core.reset(done)
            n += 1
        best = max(best, n * n_envs / (time.perf_counter() - t0))
    return best


def correction_rows(n_envs: int) -> None:
    """``--pose-correction``: final_gap with and without the correction (Nano17 noise)."""
    print("plateroll-test bodies, 100 random-action steps: |θ̂ − θ| at the end, rad (median / "
          "p95 / max), and the estimate's rotation error (median / max)")
    for rname in ("1/dt", "67 Hz"):
        for corr in (False, True):
            gap, rot = final_gap(RATES[rname], "nano17", n_envs, correction=corr)
            print(f"  {rname:6s} {'+ correction' if corr else 'integration':12s}: "
                  f"{np.median(gap):.4f} / {np.percentile(gap, 95):.4f} / {gap.max():.4f}   "
                  f"rotation {np.median(rot):.4f} / {rot.max():.4f}  (n = {gap.size})",
                  flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--envs", type=int, default=16, help="sub-envs per body and setting")
    ap.add_argument("--steps", type=int, default=40, help="steps per drift run")
    ap.add_argument("--quick", action="store_true", help="ellipsoid A=4 and cigar only")
    ap.add_argument("--seconds", type=float, default=3.0, help="timing window")
    ap.add_argument("--json", help="write the figures to this file")
    ap.add_argument("--pose-correction", action="store_true",
                    help="only the plateroll-test final-error rows, with and without "
                         "pose_correction, at one reading per step and the default rate")
    args = ap.parse_args()
    if args.pose_correction:
        correction_rows(max(24, args.envs))
        return
    results: dict = {"drift": {}, "final_gap": {}, "speed": {}}
    objs = bodies()
    if args.quick:
        objs = {k: v for k, v in objs.items() if k in ("ellipsoid A=4", "cigar 12.5/15/45")}
    print("drift per radian rolled, % (median / p95), truth ≥ 16 CF4 substeps per step")
    head = " | ".join(f"{r} {n}" for n in NOISES for r in RATES)
    print(f"| body | {head} |")
    for name, obj in objs.items():
        cells = []
        for noise in NOISES:
            for rname, rate in RATES.items():
                d = drift(obj, rate, noise, args.envs, args.steps)
                d = d[np.isfinite(d)]
                med, p95 = (100 * np.median(d), 100 * np.percentile(d, 95)) if d.size else (
                    np.nan, np.nan)
                results["drift"][f"{name} | {rname} | {noise}"] = [med, p95, int(d.size)]
                cells.append(f"{med:.3f} / {p95:.3f}")
        print(f"| {name} | " + " | ".join(cells) + " |", flush=True)
    print("\nplateroll-test bodies, 100 random-action steps, env defaults: |θ̂ − θ| at the end "
          "(rad: median / p95 / max)")
    n_gap = max(24, args.envs)
    runs = [(noise, rname, False) for noise in NOISES for rname in RATES]
    runs += [("nano17", "1/dt", True), ("nano17", "40 Hz", True)]
    for noise, rname, corr in runs:
        gap, rot = final_gap(RATES[rname], noise, n_gap, correction=corr)
        label = f"{noise}{' + correction' if corr else ''}"
        results["final_gap"][f"{rname} | {label}"] = [float(np.median(gap)),
                                                      float(np.percentile(gap, 95)),
                                                      float(gap.max()), int(gap.size)]
        print(f"  {rname:7s} {label:23s}: {np.median(gap):.4f} / "
              f"{np.percentile(gap, 95):.4f} / {gap.max():.4f}  "
              f"(estimate's rotation error median {np.median(rot):.4f}, n = {gap.size})",
              flush=True)
    print(f"\nbatched PlateRoll core, {args.envs * 4} sub-envs, mixed set, env-steps/s")
    base = None
    for rname, rate in RATES.items():
        r = speed(rate, args.envs * 4, args.seconds)
        base = base or r
        results["speed"][rname] = r
        print(f"  {rname:7s}: {r:8.0f}  ({r / base:.2f}× one reading per step)", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)


if __name__ == "__main__":
    main()
