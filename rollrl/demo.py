"""A short tour of the rolling kinematics that prints its results (``python -m rollrl.demo``).

1. The plate–ball holonomy: rolling the ball's centre once round circles of radius ρr turns the
   ball by 2π√(1+ρ²) mod 2π (the identity at ρ = √3), compared with the exact value.
2. An ellipsoid between the plates rolled by a random plate motion: how far it turned and how
   well the model keeps its invariants (bottom contact on z = 0, gap = width, ω·d = 0).
3. Throughput of the batched plate–ball step.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from rollrl.geometry import Ellipsoid
from rollrl.geometry.planar_curves import wrap_angle
from rollrl.geometry.so3 import matrix_to_quat, random_rotations, rotation_angle_between
from rollrl.kinematics.plates import PlateBall, Plates


def holonomy_table(radius: float = 0.03, n_steps: int = 2000) -> list[tuple[float, float, float]]:
    """(ρ, measured angle, exact angle) for a few loop radii ρr."""
    sys = PlateBall(radius)
    rows = []
    for rho in (0.5, 1.0, np.sqrt(3.0), 2.0):
        a = rho * radius
        t = (np.arange(n_steps) + 0.5) * 2 * np.pi / n_steps
        plate_vel = 2 * a * np.stack([-np.sin(t), np.cos(t)], axis=1)
        traj = sys.rollout(sys.initial_state(position_xy=(a, 0.0)), plate_vel, 2 * np.pi / n_steps)
        angle = float(rotation_angle_between(sys.rotation(traj[-1])[0], np.eye(3)))
        exact = float(abs(wrap_angle(2 * np.pi * np.sqrt(1 + rho**2))))
        rows.append((rho, angle, exact))
    return rows


def ellipsoid_run(seed: int = 0, seconds: float = 3.0, dt: float = 0.02) -> dict[str, float]:
    """Roll an ellipsoid with a random smooth plate motion; return invariant residuals."""
    rng = np.random.default_rng(seed)
    sys = Plates(Ellipsoid((0.035, 0.03, 0.022)))
    R0 = random_rotations(1, rng)
    x = sys.initial_state(matrix_to_quat(R0))
    steps = int(seconds / dt)
    u = np.clip(np.cumsum(rng.standard_normal((steps, 1, 2)) * 0.01, axis=0), -0.05, 0.05)
    worst = {"bottom_z": 0.0, "gap_minus_width": 0.0, "omega_dot_d": 0.0}
    travel = 0.0
    for k in range(steps):
        r = sys.rates(x, u[k])
        worst["omega_dot_d"] = max(worst["omega_dot_d"], float(abs(r["omega"][0] @ r["d"][0])))
        x = sys.step(x, u[k], dt, substeps=2)
        _, c_bot = sys.contacts(x)
        worst["bottom_z"] = max(worst["bottom_z"], float(abs(c_bot[0, 2])))
        gap_err = abs(float(sys.width(sys.rotation(x))[0] - x[0, 14]))
        worst["gap_minus_width"] = max(worst["gap_minus_width"], gap_err)
        travel += float(np.linalg.norm(u[k])) * dt
    worst["turned_rad"] = float(rotation_angle_between(sys.rotation(x)[0], R0[0]))
    worst["plate_travel_m"] = travel
    return worst


def throughput(batch: int = 1024, seconds: float = 0.5) -> float:
    """Plate–ball state updates per second at this batch size."""
    sys = PlateBall(0.03)
    x = sys.initial_state(batch=batch)
    u = np.random.default_rng(0).uniform(-0.05, 0.05, (batch, 2))
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        x = sys.step(x, u, 0.05)
        n += 1
    return n * batch / (time.perf_counter() - t0)


def main(argv: list[str] | None = None) -> None:
    """Run the tour and print its results."""
    parser = argparse.ArgumentParser(
        prog="python -m rollrl.demo", description="Print a short tour of rollrl's kinematics."
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the ellipsoid run")
    args = parser.parse_args(argv)
    print("1. Plate-ball holonomy: centre rolled once round a circle of radius rho*r")
    print(f"   {'rho':>6} {'measured (rad)':>15} {'exact (rad)':>12}")
    for rho, angle, exact in holonomy_table():
        print(f"   {rho:>6.3f} {angle:>15.6f} {exact:>12.6f}")
    res = ellipsoid_run(args.seed)
    print("2. Ellipsoid (35/30/22 mm) rolled for 3 s by a random plate motion")
    travel_mm = res["plate_travel_m"] * 1000
    print(f"   turned {res['turned_rad']:.3f} rad for {travel_mm:.1f} mm of plate travel")
    print(
        f"   worst |bottom contact z| {res['bottom_z']:.1e} m, |gap - width| "
        f"{res['gap_minus_width']:.1e} m, |omega.d| {res['omega_dot_d']:.1e}"
    )
    print(f"3. Batched plate-ball step: {throughput():,.0f} state updates/s at batch 1024")


if __name__ == "__main__":
    main()
