"""Tactile exploration of an unknown planar curve by rolling and by gliding (seed 001).

A three-link arm in a vertical plane presses its disk end effector (ρ_e = 5 cm) on a curve it
does not know, an ellipse and a sine bump, and moves the contact along it at 0.15 m/s with the
on-line hybrid force/velocity controller (:class:`rollrl.dynamics.ContactController`, γ_d = 2 N),
once rolling and once gliding (kinetic friction μ = 0.3; rolling μ = 0.5).  All it sees are
noisy encoders (0.1 mrad, 1 mrad/s), a force sensor (0.02 N) and a tactile normal (0.01 rad).
As it goes it

- evaluates the differential surface models (eqs. 24–31): the contact point, the normal and
  the curvature κ_u from the dynamics (eq. 28), which also feed the controller (filtered);
- streams the samples, every 0.1 s, into the sequential least squares of the curve's
  parameters (eqs. 32–34): a conic x²β₀ + y²β₁ + xyβ₂ + xβ₃ + yβ₄ = 1 for the ellipse, and
  y = β₀ + β₁ sin kx + β₂ cos kx (known wavelength) for the bump.

The figure (``examples/figures/tactile_exploration.png``) has one row per run: the true and
the estimated curve with the arm; the curvature at the contact over time (truth, eq. 28 raw
and filtered, and the fitted curve's); the contact forces γ, λ against the friction cone ±μγ;
the parameter error over time.  The script prints the final parameter errors.

Run:  ``python examples/tactile_exploration.py`` (``--quick`` for a short smoke run).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from rollrl.dynamics import (
    ConicModel,
    ContactController,
    ContactSensors,
    CurvatureFilter,
    DifferentialSurfaceModel,
    DiskEffector,
    Ellipse,
    GraphModel,
    PlanarContactDynamics,
    SequentialSurfaceEstimator,
    SineBump,
    TactileNoise,
    ThreeLinkArm,
)

ARM = ThreeLinkArm(base=(0.0, 0.6))
EFFECTOR = DiskEffector(0.05)
NOISE = TactileNoise(q_std=1e-4, qd_std=1e-3, force_std=0.02, normal_std=0.01)
POINT_STD = 1.5e-4  # σ of a contact point along the normal (m): encoder noise × ~1 m lever
SPEED = -0.15  # m/s along T = J N: clockwise over the ellipse, towards +x over the bump
FORCE = 2.0  # γ_d (N)


@dataclass
class Case:
    """One exploration: a curve, a contact mode, its parameter model and where to start."""

    name: str
    curve: object
    mode: str
    model: object
    truth: np.ndarray
    t0: float
    duration: float
    mu: float


@dataclass
class Run:
    """What one exploration produced."""

    case: Case
    sim: object
    times: np.ndarray
    betas: np.ndarray
    kappa_fit: np.ndarray
    kappa_dyn: np.ndarray
    kappa_filtered: np.ndarray
    fitted: object
    wall: float


def cases(quick: bool) -> list[Case]:
    """The four runs: ellipse and sine bump, each by rolling and by gliding."""
    ellipse = Ellipse(0.3, 0.2)
    bump = SineBump(amplitude=0.03, wavelength=0.35, offset=0.0, phase=0.4, x_range=(-0.5, 0.5))
    k = 2 * np.pi / 0.35
    scale = 0.5 if quick else 1.0
    out = []
    for mode, mu in (("roll", 0.5), ("glide", 0.3)):
        out.append(Case(f"ellipse, {mode}", ellipse, mode, ConicModel(),
                        ellipse.conic_parameters(), 2.9, 4.5 * scale, mu))
        out.append(Case(f"sine bump, {mode}", bump, mode,
                        GraphModel.sine(k, x_range=(-0.5, 0.5)), bump.params, -0.3,
                        4.0 * scale, mu))
    return out


def explore(case: Case, seed: int, dt: float, batch: float = 0.1) -> Run:
    """Simulate one exploration and run the estimator on its measurements as they come."""
    t_start = time.perf_counter()
    dyn = PlanarContactDynamics(ARM, case.curve, EFFECTOR, case.mode, mu=case.mu)
    q0, qd0 = dyn.place(case.t0, 0.0, speed=SPEED)
    dsm = DifferentialSurfaceModel(ARM, EFFECTOR)
    filt = CurvatureFilter(dsm, time_constant=0.05)
    filtered: list[float] = []

    def kappa(m):
        filtered.append(filt(m))
        return filtered[-1]

    ctrl = ContactController(ARM, EFFECTOR, case.mode, SPEED, FORCE, curvature=kappa)
    sim = dyn.simulate(q0, qd0, ctrl, case.duration, dt=dt,
                       sensors=ContactSensors(NOISE, seed=seed))
    if not sim.ok:
        raise RuntimeError(f"{case.name}: {sim.reason}")
    d = dsm.from_measurements(sim.measurements)
    est = SequentialSurfaceEstimator(case.model, POINT_STD, NOISE.normal_std)
    per = max(1, round(batch / dt))
    times, betas, kfit = [], [], []
    for k in range(0, len(sim.measurements), per):
        est.add(d.point[k : k + per], d.normal[k : k + per])
        try:
            beta = est.estimate()
            fit = case.model.curve(beta)
            j = min(k + per, len(sim.measurements)) - 1
            kf = float(fit.curvature(fit.closest_parameter(d.point[j])))
        except Exception:  # too few samples yet, or not an ellipse yet
            beta, kf = np.full(case.model.n_params, np.nan), np.nan
        times.append(sim.t[min(k + per, len(sim.t)) - 1])
        betas.append(beta)
        kfit.append(kf)
    return Run(case, sim, np.array(times), np.array(betas), np.array(kfit), d.curvature,
               np.array(filtered), case.model.curve(est.estimate()),
               time.perf_counter() - t_start)


def _errors(run: Run) -> str:
    case, beta = run.case, run.betas[-1]
    if isinstance(case.model, ConicModel):
        c, a, b, ang = case.model.ellipse_parameters(beta)
        return (f"semi-axes {a:.4f}, {b:.4f} m (true 0.3, 0.2: {100 * (a / 0.3 - 1):+.2f} %, "
                f"{100 * (b / 0.2 - 1):+.2f} %), centre off by {1e3 * np.linalg.norm(c):.2f} mm, "
                f"axis angle {np.degrees(ang):+.2f}°")
    e = beta - case.truth
    return (f"offset, a, b = {np.round(beta, 5).tolist()} (true "
            f"{np.round(case.truth, 5).tolist()}), errors {np.round(1e3 * e, 3).tolist()} mm")


def plot(runs: list[Run], path: Path) -> None:
    """The figure: one row per run (module doc)."""
    fig, axes = plt.subplots(len(runs), 4, figsize=(20, 4.2 * len(runs)))
    for row, run in zip(np.atleast_2d(axes), runs, strict=True):
        case, sim = run.case, run.sim
        # 1. True and estimated curve, the contacts, the arm at a few instants.
        ax = row[0]
        curve = case.curve
        if isinstance(curve, Ellipse):
            tt = np.linspace(0, 2 * np.pi, 400)
            ft = np.linspace(0, 2 * np.pi, 400)
        else:
            tt = ft = np.linspace(-0.45, 0.45, 400)
        P = curve.point(tt)
        F = run.fitted.point(ft)
        ax.plot(P[:, 0], P[:, 1], "k-", lw=2, label="true curve")
        ax.plot(F[:, 0], F[:, 1], "C3--", lw=1.5, label="estimate")
        ax.plot(sim.contact[:, 0], sim.contact[:, 1], "C0-", lw=4, alpha=0.35,
                label="explored")
        for k in np.linspace(0, sim.t.size - 1, 5).astype(int):
            q = sim.q[k]
            pts = np.array([ARM.base, ARM.elbow_position(q), ARM.effector_position(q)])
            ax.plot(pts[:, 0], pts[:, 1], "-o", color="0.5", lw=1, ms=3)
            circ = plt.Circle(ARM.effector_position(q), EFFECTOR.radius, fill=False,
                              color="C2", lw=1)
            ax.add_patch(circ)
        ax.set_aspect("equal")
        ax.set_title(f"{case.name}: curve (m)")
        ax.legend(loc="lower left", fontsize=8)
        # 2. Curvature at the contact.
        ax = row[1]
        ax.plot(sim.t, run.kappa_dyn, ".", color="0.7", ms=2, label="eq. 28 (raw)")
        ax.plot(sim.t[: run.kappa_filtered.size], run.kappa_filtered, "C1-", lw=1,
                label="eq. 28 filtered (controller)")
        ax.plot(run.times, run.kappa_fit, "C3o-", ms=3, lw=1, label="fitted curve")
        ax.plot(sim.t, sim.curvature, "k-", lw=1.5, label="true κ_u")
        lo, hi = sim.curvature.min(), sim.curvature.max()
        pad = 0.6 * (hi - lo) + 2.0
        ax.set_ylim(lo - pad, hi + pad)
        ax.set_xlabel("t (s)")
        ax.set_title("curvature at the contact κ_u (1/m)")
        ax.legend(fontsize=8)
        # 3. Forces and the friction cone.
        ax = row[2]
        ax.plot(sim.t, sim.gamma, "C0-", label="γ (normal)")
        ax.plot(sim.t, sim.lam, "C1-", label="λ (tangential)")
        ax.fill_between(sim.t, -sim.mu * sim.gamma, sim.mu * sim.gamma, color="C2",
                        alpha=0.15, label=f"friction cone |λ| ≤ μγ (μ = {sim.mu:g})")
        ax.axhline(FORCE, color="C0", ls=":", lw=1)
        ax.set_xlabel("t (s)")
        ax.set_title(f"contact forces (N), {case.mode}")
        ax.legend(fontsize=8, loc="lower right")
        # 4. Parameter error over time.
        ax = row[3]
        err = np.linalg.norm(run.betas - case.truth, axis=1) / np.linalg.norm(case.truth)
        ax.semilogy(run.times, err, "C3o-", ms=3)
        ax.set_xlabel("t (s)")
        ax.set_title("relative parameter error |β̂ − β|/|β|")
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle("Tactile exploration by rolling and gliding: a 3-link arm with a disk "
                 "effector on an unknown curve (seed 001)", fontsize=14)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv=None) -> list[Run]:
    """Run the four explorations, print the errors and save the figure."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path,
                    default=Path(__file__).resolve().parent / "figures" / "tactile_exploration.png")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--dt", type=float, default=4e-3, help="control period (s)")
    ap.add_argument("--quick", action="store_true", help="short runs (a smoke test)")
    args = ap.parse_args(argv)
    runs = []
    for i, case in enumerate(cases(args.quick)):
        run = explore(case, args.seed + i, args.dt)
        runs.append(run)
        sim = run.sim
        k_err = (run.kappa_dyn - sim.curvature)[np.isfinite(run.kappa_dyn)]
        print(f"{case.name:18s} {sim.t[-1]:.1f} s, {run.wall:.1f} s wall; {_errors(run)}")
        print(f"{'':18s} curvature from eq. 28: mean error {k_err.mean():+.3f}, rms "
              f"{np.sqrt(np.mean(k_err**2)):.3f} 1/m; γ ∈ [{sim.gamma.min():.2f}, "
              f"{sim.gamma.max():.2f}] N, min cone margin μγ − |λ| = "
              f"{sim.cone_margin.min():.3f} N")
    plot(runs, args.out)
    print(f"figure: {args.out}")
    return runs


if __name__ == "__main__":
    main()
