"""The MuJoCo gripper: throughput, and measured slip, spin and agreement with the kinematics.

Run:  .venv/bin/python benchmarks/bench_mujoco.py [--seconds S] [--no-star]

Throughput (one env, one thread): "bare mj_step" is MuJoCo alone on the gripper model (the
plate held still by constant controls); "step()" is :meth:`MuJoCoGripper.step` at the control
step dt = 0.05 s (50 physics steps): the servo update each physics step, plus the slip/spin
integral and the spin damper (spin_law "axis") where enabled, plus one ``mj_forward``.

Agreement: the same plate velocities (a 2 s arc turning at 1.5 rad/s and random smooth
velocities, both ≤ 20 mm/s; a 4 s "jerky" random walk of the velocity, a new value every
control step, ≤ 50 mm/s per axis) drive MuJoCo and the analytic :class:`Plates` model from the same
start; the table gives the final orientation error, ∫|ω| dt (how far the object rolled), the
error per radian rolled, the centre's error, the slip path length at each plate and ∫|ω·d̂| dt.
"""

from __future__ import annotations

import argparse
import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import time  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from rollrl.envs.mujoco_gripper import MuJoCoGripper, MuJoCoGripperConfig  # noqa: E402
from rollrl.geometry import Ellipsoid, Sphere, StarSurface, SurfaceOfRevolution  # noqa: E402
from rollrl.geometry.so3 import geodesic_angle, matrix_to_quat  # noqa: E402
from rollrl.kinematics.plates import Plates  # noqa: E402

DT = 0.05
TILTED = np.array([0.9, 0.2, 0.3, 0.1]) / np.linalg.norm([0.9, 0.2, 0.3, 0.1])


def arc_velocities(T=2.0, speed=0.02, turn=1.5):
    t = np.arange(round(T / DT)) * DT
    return speed * np.stack([np.cos(turn * t), np.sin(turn * t)], axis=1)


def smooth_velocities(T=2.0, speed=0.02, seed=1):
    rng = np.random.default_rng(seed)
    t = np.arange(round(T / DT)) * DT
    f, phase, a = rng.uniform(0.3, 1.5, (2, 3)), rng.uniform(0, 2 * np.pi, (2, 3)), rng.normal(
        size=(2, 3))
    u = np.stack([(a[i] * np.sin(2 * np.pi * f[i] * t[:, None] + phase[i])).sum(1)
                  for i in range(2)], axis=1)
    return speed * u / np.abs(u).max()


def jerky_velocities(T=4.0, speed=0.05, seed=3):
    """A random walk of the velocity, a new value every control step, |v_i| ≤ speed."""
    rng = np.random.default_rng(seed)
    v, out = np.zeros(2), []
    for _ in range(round(T / DT)):
        v = np.clip(v + rng.normal(0.0, 0.01, 2), -speed, speed)
        out.append(v)
    return np.array(out)


def objects(with_star: bool):
    out = [
        ("sphere r=30mm", Sphere(0.03), np.array([1.0, 0.0, 0.0, 0.0])),
        ("ellipsoid 35/30/22 tilted", Ellipsoid((0.035, 0.03, 0.022)), TILTED),
        ("egg mesh (10,242 v)", SurfaceOfRevolution.egg(0.03, 0.2), TILTED),
    ]
    if with_star:
        out.append(("star mesh (10,242 v)", StarSurface.random(4, seed=0), TILTED))
    return out


def throughput(surface, q, seconds: float) -> dict[str, float]:
    res = {}
    t0 = time.perf_counter()
    g = MuJoCoGripper(surface)
    res["build_s"] = time.perf_counter() - t0
    g.reset(q)
    m, d = g.model, g.data
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for _ in range(100):
            mujoco.mj_step(m, d)
        n += 100
    res["bare"] = n / (time.perf_counter() - t0)
    rng = np.random.default_rng(0)
    for key, cfg in [
        ("axis+slip", MuJoCoGripperConfig()),
        ("axis", MuJoCoGripperConfig(track_slip=False)),
        ("normal", MuJoCoGripperConfig(spin_law="normal", track_slip=False)),
    ]:
        g = MuJoCoGripper(surface, config=cfg)
        g.reset(q)
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            g.step(rng.uniform(-0.01, 0.01, 2), DT)
            n += 1
        res[key] = n / (time.perf_counter() - t0)
    return res


def agreement(surface, q, velocities, spin_law="axis") -> dict[str, float]:
    g = MuJoCoGripper(surface, config=MuJoCoGripperConfig(spin_law=spin_law))
    g.reset(q)
    system = Plates(surface)
    x = g.state()
    x[14] = system.width(x[None, :9].reshape(1, 3, 3))[0]
    rolled = 0.0
    for u in velocities:
        g.step(u, DT)
        rolled += float(np.linalg.norm(system.rates(x[None], u[None])["omega"])) * DT
        x = system.step(x, u, DT, substeps=2)[0]
    err = float(geodesic_angle(g.orientation, matrix_to_quat(x[:9].reshape(3, 3))))
    s = g.slip_since_reset
    return {"err": err, "rolled": rolled, "centre": float(np.linalg.norm(g.position[:2] - x[9:11])),
            "slip_top": s.path[0], "slip_bot": s.path[1], "spin": s.abs_spin}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=1.0, help="timing per measurement (s)")
    ap.add_argument("--no-star", action="store_true", help="skip the star mesh (slow analytic)")
    args = ap.parse_args()
    objs = objects(not args.no_star)
    print(f"mujoco {mujoco.__version__}, timestep 1 ms, control step dt = {DT} s "
          f"({round(DT / 1e-3)} physics steps); one thread\n")
    print("Throughput: physics steps/s (control steps/s = physics/50)")
    head = (f"{'object':<27} {'build s':>8} {'bare mj_step':>13} {'step() axis+slip':>17} "
            f"{'axis':>9} {'normal':>9} {'ctrl/s axis+slip':>17}")
    print(head)
    print("-" * len(head))
    per = round(DT / 1e-3)
    for name, surface, q in objs:
        r = throughput(surface, q, args.seconds)
        print(f"{name:<27} {r['build_s']:>8.2f} {r['bare']:>13,.0f} "
              f"{r['axis+slip'] * per:>17,.0f} {r['axis'] * per:>9,.0f} {r['normal'] * per:>9,.0f}"
              f" {r['axis+slip']:>17,.1f}")

    print("\nAgreement with Plates (spin_law 'axis', the §3.2 law ω·d = 0)")
    head = (f"{'object':<27} {'motion':<7} {'err rad':>9} {'rolled':>7} {'err/rad':>8} "
            f"{'centre m':>9} {'slip top m':>11} {'slip bot m':>11} {'∫|ω·d̂|':>9}")
    print(head)
    print("-" * len(head))
    motions = [("arc", arc_velocities()), ("smooth", smooth_velocities()),
               ("jerky", jerky_velocities())]
    for name, surface, q in objs:
        for mname, vel in motions:
            a = agreement(surface, q, vel)
            print(f"{name:<27} {mname:<7} {a['err']:>9.2e} {a['rolled']:>7.3f} "
                  f"{a['err'] / a['rolled']:>8.1e} {a['centre']:>9.1e} {a['slip_top']:>11.1e} "
                  f"{a['slip_bot']:>11.1e} {a['spin']:>9.1e}")
    print("\nSoft-finger contacts (spin_law 'normal', condim 4: ω_z = 0) against the same Plates")
    print(head)
    print("-" * len(head))
    for name, surface, q in objs[:3]:
        a = agreement(surface, q, motions[0][1], spin_law="normal")
        print(f"{name:<27} {'arc':<7} {a['err']:>9.2e} {a['rolled']:>7.3f} "
              f"{a['err'] / a['rolled']:>8.1e} {a['centre']:>9.1e} {a['slip_top']:>11.1e} "
              f"{a['slip_bot']:>11.1e} {a['spin']:>9.1e}")


if __name__ == "__main__":
    main()
