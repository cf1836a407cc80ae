"""Why the pose correction helps only with an accurate map: a diagnosis (issue 19, item 3).

Run:  .venv/bin/python benchmarks/diagnose_pose_correction.py [--envs 8] [--steps 100]

Hypotheses tested (docs/results.md, *Pose correction*): the iterated EKF of
:func:`~rollrl.sensing.correct_pose` makes the estimate worse in the env because (a) the map is
fitted from contacts located with the drifting pose, (b) the map's error is far above the
measurement σ, or (c) the filter's gate, prior or linearization are wrong.  Printed:

A. **The update alone** (no env): a 12.5/15/45 mm "cigar" between the plates at 64 random
   poses, the pose drifted by N(0, s²) per axis, one update with the prior σ = s against a
   map that is the least-squares degree-N fit of the *true* body (6000 surface points): the
   map's residual at the true pose and the median rotation error before/after, the fraction
   made worse, for map degrees 4, 8, 12 and measurement σ 1e-4 … 3e-3 m.
B. **In the env** at one reading per step (``sensor_rate = 1/dt``, where the integration
   drifts), Nano17 noise, random actions, ``--envs`` seeded episodes of ``--steps`` steps on
   the cigar: the rotation error of the estimate against the true rotation since the start at
   the end, without correction; with it against a known map (the body's degree-4, 8 or 12
   fit in the estimate's frame, ``use_map``, σ about its residual at the truth); with the
   env's own map from every sample (``correction_trust`` = ∞); with the default map of
   trusted samples.
C. The same at the default 66.7 Hz (the integration's drift is ~0.02 %/rad there).
"""

from __future__ import annotations

import argparse
import math
import os
import time

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import numpy as np  # noqa: E402

from rollrl.envs import AnalyticPhysics, RollingCore, RollingObject, SensingConfig  # noqa: E402
from rollrl.envs.task import TaskConfig  # noqa: E402
from rollrl.geometry import Ellipsoid  # noqa: E402
from rollrl.geometry.harmonics import real_sph_harm  # noqa: E402
from rollrl.geometry.so3 import (  # noqa: E402
    exp_so3,
    matrix_to_quat,
    random_rotations,
    rotation_angle_between,
)
from rollrl.kinematics.plates import Plates  # noqa: E402
from rollrl.sensing import noise_model  # noqa: E402
from rollrl.sensing.correction import contact_residual, correct_pose  # noqa: E402

DT = 0.15
CIGAR = (0.0125, 0.015, 0.045)


def cigar() -> RollingObject:
    """The 12.5/15/45 mm ellipsoid of issue 19 (coefficients: its degree-6 fit)."""
    f = ellipsoid_map(CIGAR, np.eye(3)[None], np.zeros((1, 3)), 6)[0]
    return RollingObject("cigar", "ellipsoids", Ellipsoid(CIGAR), CIGAR, f, max(CIGAR), True)


def ellipsoid_map(axes, R0, shift, degree, n_points=6000, seed=0) -> np.ndarray:
    """Least-squares degree-N fit of ρ of an ellipsoid placed by x ↦ R0 x + shift, [k, p].

    R0 [k, 3, 3], shift [k, 3]: the body in a frame where its centre is at ``shift``.
    """
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n_points, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    a, b, c = axes
    x = d / np.sqrt((d[:, 0] / a) ** 2 + (d[:, 1] / b) ** 2 + (d[:, 2] / c) ** 2)[:, None]
    out = []
    for Rb, sb in zip(R0, shift, strict=True):
        y = x @ Rb.T + sb
        u = np.arctan2(y[:, 1], y[:, 0])
        v = np.arctan2(y[:, 2], np.hypot(y[:, 0], y[:, 1]))
        out.append(np.linalg.lstsq(real_sph_harm(degree, u, v).value, np.linalg.norm(y, axis=1),
                                   rcond=None)[0])
    return np.array(out)


def update_alone(n: int = 64, seed: int = 1) -> None:
    """Part A of the module doc."""
    obj = cigar()
    plates = Plates(obj.surface)
    rng = np.random.default_rng(seed)
    x = plates.initial_state(matrix_to_quat(random_rotations(n, rng)))
    R, o = plates.rotation(x), x[:, 9:12]
    c1, c2 = plates.contacts(x)
    print("A. one update on the cigar, exact contacts, map = degree-N fit of the true body")
    print("| degree | map residual at truth, radial / normal (m) | prior s (rad) | σ (m) | "
          "error before → after (median, rad) | made worse |")
    print("|---|---|---|---|---|---|")
    for deg in (4, 8, 12):
        f = np.repeat(ellipsoid_map(CIGAR, np.eye(3)[None], np.zeros((1, 3)), deg), n, axis=0)
        r = np.abs(contact_residual(f, R, o, c1, c2))
        fit = f"{np.median(r[:, [0, 4]]):.1e} / {np.median(r[:, [1, 2, 3, 5, 6, 7]]):.1e}"
        for s_th in (0.03, 0.1, 0.3):
            for sigma in (1e-4, 1e-3, 3e-3):
                Rp = exp_so3(rng.normal(0, s_th / np.sqrt(3), (n, 3))) @ R
                op = o + rng.normal(0, 1e-3 / np.sqrt(3), (n, 3))
                P = np.zeros((n, 6, 6))
                P[:, :3, :3] = np.eye(3) * s_th**2
                P[:, 3:, 3:] = np.eye(3) * (s_th * 0.03) ** 2
                res = correct_pose(f, Rp, op, P, c1, c2, sigma=sigma)
                b, a = rotation_angle_between(Rp, R), rotation_angle_between(res.R, R)
                print(f"| {deg} | {fit} | {s_th} | {sigma:g} | {np.median(b):.3f} → "
                      f"{np.median(a):.3f} | {np.mean(a > b):.2f} |", flush=True)


def episode_errors(rate: float, n_envs: int, steps: int, *, correction: bool,
                   known: int | None = None, sigma: float = 3e-3, seed: int = 0,
                   **config) -> tuple[np.ndarray, int]:
    """End-of-episode |R̂ vs R R₀ᵀ| (rad) [n_envs] and the updates accepted (parts B, C)."""
    obj = cigar()
    sensing = SensingConfig(sensor_rate=rate, pose_correction=correction, **config)
    k = sensing.readings_per_step(DT)
    physics = AnalyticPhysics(n_envs, [obj], substeps=math.ceil(16 / k))
    core = RollingCore(TaskConfig(dt=DT, max_steps=steps + 1), physics, objects_named=True,
                       privileged=False, sensing=sensing, shape_degree=4,
                       sensor_noise=noise_model("nano17"))
    rows = np.arange(n_envs)
    core.seed(rows, seed + rows)
    core.reset(rows)
    s = core.sensing
    R0 = physics.rotation().copy()
    if known is not None:  # the body in the estimate's frame: x_est = R0 x + (o0 − ô0)
        shift = physics.position() - s.pose.o
        # σ: ≥ the degree-N fit's residual at the true pose (part A).
        s.use_map(rows, ellipsoid_map(CIGAR, R0, shift, known), sigma)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        core.step(rng.uniform(-1, 1, (n_envs, 2)))
    e = rotation_angle_between(s.pose.R, physics.rotation() @ np.swapaxes(R0, 1, 2))
    e[physics.singular()] = np.nan
    return e, int(s.corrections.sum())


def in_env(rate: float, label: str, n_envs: int, steps: int, known_degrees=(4,)) -> None:
    """Parts B and C of the module doc."""
    print(f"\n{label}: cigar, {n_envs} episodes × {steps} random steps, Nano17; rotation error "
          "at the end (rad)")
    print("| estimate | median | mean | max | updates accepted |")
    print("|---|---|---|---|---|")
    sigmas = {4: 3e-3, 8: 2e-3, 12: 1e-3}
    rows = [("integration alone", {"correction": False})]
    rows += [(f"+ correction, known degree-{N} map (σ {sigmas[N] * 1e3:g} mm)",
              {"correction": True, "known": N, "sigma": sigmas[N]}) for N in known_degrees]
    rows += [("+ correction, env map from every sample", {"correction": True,
                                                         "correction_trust": 1e9}),
             ("+ correction, env defaults (trusted samples)", {"correction": True})]
    for name, kw in rows:
        t0 = time.perf_counter()
        e, nc = episode_errors(rate, n_envs, steps, **kw)
        print(f"| {name} | {np.nanmedian(e):.4f} | {np.nanmean(e):.4f} | {np.nanmax(e):.4f} | "
              f"{nc} | ({time.perf_counter() - t0:.0f} s)", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--envs", type=int, default=8, help="episodes per row (parts B, C)")
    ap.add_argument("--steps", type=int, default=100, help="steps per episode")
    args = ap.parse_args()
    update_alone()
    in_env(1 / DT, "B. one reading per step", args.envs, args.steps, (4, 8, 12))
    in_env(200 / 3, "C. 66.7 Hz (the default)", args.envs, args.steps)


if __name__ == "__main__":
    main()
