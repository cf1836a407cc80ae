"""Can the reconstruction's shape representation hold the bodies where shape matters?

The streaming reconstruction (docs/design.md §3.7) fits the radial function ρ(d) of the body in
real spherical harmonics of degree N (4 by default), and every plates model and planner needs
that fit strictly convex (a non-convex fit is replaced by a sphere, ``SensingEstimate.surface``).
For each body of an object set this prints, per degree, the best any fit of that degree could
do — the least-squares projection of the *true* ρ on ≈ 10,000 near-uniform directions (an
icosphere) — as its largest radial error relative to the mean radius, and whether that
projection is convex (``StarSurface.is_convex``, the planners' check); and, for comparison, the
same projection of the body's support function h(n) = max ⟨x, n⟩, which the plates measure
directly (the plate gap along n is h(n) + h(−n)), with its own convexity test
(:func:`~rollrl.geometry.support_harmonics.support_is_convex`).

``--stream RUN`` asks the same of the contacts a gripper actually collects: RUN's agent rolls
each of ``plateroll-test``'s bodies of aspect ≥ ``--min-aspect`` (its suite's tasks, analytic
env), the true contacts after every step are put in the body frame with the true pose (noise-
and drift-free: this isolates the representation from the sensing), and after k steps both
representations are fitted at ``--fit-degree`` to what was touched (ridge λ·n·D as the env's
fit, λ = ``--lam``): their largest error over the whole sphere and their convexity.  Four fits
per cell: ρ from the points; h from the heights ⟨x, n⟩ alone; h from the heights and the
contacts' offsets (:func:`~rollrl.reconstruction.support_fit.fit_support`); and the ellipsoid
whose support map passes through the contacts
(:func:`~rollrl.reconstruction.ellipsoid_fit.fit_ellipsoid`, prior ``--prior``; always convex).

    PYTHONPATH=. .venv/bin/python benchmarks/diagnose_shape_representation.py
    PYTHONPATH=. .venv/bin/python benchmarks/diagnose_shape_representation.py --set hard
    PYTHONPATH=. .venv/bin/python benchmarks/diagnose_shape_representation.py \
        --stream checkpoints/plateroll-seed0
"""

from __future__ import annotations

import argparse

import numpy as np

from rollrl.envs.objects import aspect_ratio, object_set
from rollrl.geometry.analytic import ellipsoid_radius
from rollrl.geometry.mesh import icosphere
from rollrl.geometry.star import StarSurface
from rollrl.geometry.support_harmonics import support_is_convex
from rollrl.reconstruction.ellipsoid_fit import fit_ellipsoid
from rollrl.reconstruction.harmonic_fit import design_matrix, penalty_weights
from rollrl.reconstruction.support_fit import fit_support


def radius_and_support(obj, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The true ρ(d) and h(d) at unit directions d [n, 3] (closed forms for ellipsoids)."""
    if obj.semi_axes is not None:
        a = np.asarray(obj.semi_axes, dtype=np.float64)
        return ellipsoid_radius(a, d), np.sqrt(((d * a) ** 2).sum(axis=1))
    s = obj.surface
    rho = s.radius(np.arctan2(d[:, 1], d[:, 0]), np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1])))
    return rho, np.sum(s.support_point(d) * d, axis=1)


def _ridge(X: np.ndarray, y: np.ndarray, lam: float, degree: int) -> np.ndarray:
    D = penalty_weights(degree)
    return np.linalg.solve(X.T @ X + len(y) * lam * np.diag(D), X.T @ y)


def stream(run: str, min_aspect: float, degree: int, lam: float, steps: list[int],
           episodes: int, prior: float = 0.1) -> None:
    """The ``--stream`` table (module doc)."""
    import os
    import sys
    from pathlib import Path

    from rollrl.training.checkpoint import load_agent

    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from diagnose_mujoco_gap import make_env  # the run's env on the suite's tasks

    env, suite = make_env("plateroll-test", Path(run))
    agent = load_agent(run)
    core = env.unwrapped.core
    objs = core.objects
    d = icosphere(4).vertices
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    print(f"--stream {run}: per body of aspect ≥ {min_aspect}, after k steps of the agent's own "
          f"rolling (true contacts and pose), fits of degree {degree} (λ = {lam:g}): the "
          "largest error over the sphere, relative to the mean, of ρ / of h from the heights / "
          "of h from heights and offsets (each with the count of convex fits) / of the "
          f"ellipsoid (prior {prior:g}); medians over the episodes")
    print(f"{'body':22s} {'episodes':>8s}  " + "  ".join(f"{'k=' + str(k):>36s}" for k in steps))
    for j, obj in enumerate(objs):
        if aspect_ratio(obj) < min_aspect:
            continue
        rho_true, h_true = radius_and_support(obj, d)
        cells: dict[int, list[tuple[float, bool, float, bool]]] = {k: [] for k in steps}
        i, done = j, 0
        while done < episodes:
            seed, options = suite.episode(i, len(objs))
            i += len(objs)
            obs, _ = env.reset(seed=seed, options=options)
            pts, normals = [], []
            for t in range(max(steps)):
                R, o = core.physics.rotation()[0], core.physics.position()[0]
                top, bot = core.physics.contacts()
                n = R.T @ np.array([0.0, 0.0, 1.0])
                pts += [R.T @ (top[0] - o), R.T @ (bot[0] - o)]
                normals += [n, -n]
                if t + 1 in cells:
                    P, N = np.array(pts), np.array(normals)
                    r = np.linalg.norm(P, axis=1)
                    f = _ridge(design_matrix(degree, P / r[:, None]), r, lam, degree)
                    g = fit_support(P, N, degree, lam, tangent_weight=0.0)  # heights only
                    q = fit_support(P, N, degree, lam)  # heights and the contacts' offsets
                    e = fit_ellipsoid(P[None], N[None], prior_weight=prior)
                    h_e = d @ e.center[0] + np.sqrt(np.einsum("ki,ij,kj->k", d, e.shape[0], d))
                    X = design_matrix(degree, d)
                    cells[t + 1].append((
                        np.abs(X @ f - rho_true).max() / rho_true.mean(),
                        StarSurface(f, degree).is_convex,
                        np.abs(X @ g - h_true).max() / h_true.mean(), support_is_convex(g),
                        np.abs(X @ q - h_true).max() / h_true.mean(), support_is_convex(q),
                        np.abs(h_e - h_true).max() / h_true.mean()))
                action, _ = agent.predict(obs, deterministic=True)
                obs, _, term, trunc, _ = env.step(action)
                if term or trunc:
                    break
            done += 1
        row = []
        for k in steps:
            c = cells[k]
            if not c:
                row.append(f"{'–':>36s}")
                continue
            e = np.array(c, dtype=float)
            row.append(f"{np.median(e[:, 0]):6.1%} {int(e[:, 1].sum())}c / "
                       f"{np.median(e[:, 2]):5.1%} {int(e[:, 3].sum())}c / "
                       f"{np.median(e[:, 4]):5.1%} {int(e[:, 5].sum())}c / "
                       f"{np.median(e[:, 6]):5.1%}")
        print(f"{obj.name:22s} {done:8d}  " + "  ".join(f"{x:>36s}" for x in row), flush=True)
    print("(nc: how many of the episodes that lasted k steps gave a convex fit)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--set", default="mixed", help="object set (default mixed: plateroll-test's)")
    ap.add_argument("--split", default="test", choices=("train", "test"))
    ap.add_argument("--per-family", type=int, default=None,
                    help="bodies per family (default: the set's own count)")
    ap.add_argument("--degrees", type=int, nargs="+", default=[2, 4, 6, 8])
    ap.add_argument("--subdivisions", type=int, default=5,
                    help="icosphere subdivisions of the directions (5: 10,242)")
    ap.add_argument("--stream", metavar="RUN", default=None,
                    help="fit what RUN's agent touches on plateroll-test's long bodies instead")
    ap.add_argument("--min-aspect", type=float, default=2.0)
    ap.add_argument("--fit-degree", type=int, default=4)
    ap.add_argument("--lam", type=float, default=1e-7, help="ridge λ (the env's default)")
    ap.add_argument("--steps", type=int, nargs="+", default=[4, 8, 12, 20, 40])
    ap.add_argument("--episodes", type=int, default=3, help="episodes per body (--stream)")
    ap.add_argument("--prior", type=float, default=0.1,
                    help="the ellipsoid fit's prior weight (--stream; default the env's, 0.1)")
    args = ap.parse_args()
    if args.stream is not None:
        if args.fit_degree < 0 or args.lam < 0 or args.episodes < 1 or min(args.steps) < 1:
            ap.error(f"--fit-degree, --lam ≥ 0, --episodes, --steps ≥ 1, got {args.fit_degree}, "
                     f"{args.lam}, {args.episodes}, {args.steps}")
        stream(args.stream, args.min_aspect, args.fit_degree, args.lam, sorted(args.steps),
               args.episodes, args.prior)
        return
    if any(n < 0 for n in args.degrees):
        ap.error(f"--degrees must be ≥ 0, got {args.degrees}")
    d = icosphere(args.subdivisions).vertices
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    X = {n: design_matrix(n, d) for n in args.degrees}
    bodies = object_set(args.set, args.split, args.per_family)
    print(f"{args.set}/{args.split}: {len(bodies)} bodies, {len(d)} directions; per degree N: "
          "the largest error of the best degree-N fit of ρ / of h, relative to the mean, each "
          "with c (a convex body) or N (not)")
    print(f"{'body':36s} {'aspect':>6s}  " + "  ".join(
        f"{'N=' + str(n):>22s}" for n in args.degrees))
    for i in range(len(bodies)):
        obj = bodies[i]
        rho, h = radius_and_support(obj, d)
        cells = []
        for n in args.degrees:
            f = np.linalg.lstsq(X[n], rho, rcond=None)[0]
            g = np.linalg.lstsq(X[n], h, rcond=None)[0]
            e_rho = np.abs(X[n] @ f - rho).max() / rho.mean()
            e_h = np.abs(X[n] @ g - h).max() / h.mean()
            convex = StarSurface(f, n).is_convex
            cells.append(f"{e_rho:6.1%} {'c' if convex else 'N'} / {e_h:5.1%} "
                         f"{'c' if support_is_convex(g) else 'N'}")
        print(f"{obj.name:36s} {aspect_ratio(obj):6.2f}  " + "  ".join(
            f"{c:>22s}" for c in cells), flush=True)


if __name__ == "__main__":
    main()
