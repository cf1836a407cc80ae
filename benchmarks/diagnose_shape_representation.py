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

    PYTHONPATH=. .venv/bin/python benchmarks/diagnose_shape_representation.py
    PYTHONPATH=. .venv/bin/python benchmarks/diagnose_shape_representation.py --set hard
"""

from __future__ import annotations

import argparse

import numpy as np

from rollrl.envs.objects import aspect_ratio, object_set
from rollrl.geometry.analytic import ellipsoid_radius
from rollrl.geometry.mesh import icosphere
from rollrl.geometry.star import StarSurface
from rollrl.geometry.support_harmonics import support_is_convex
from rollrl.reconstruction.harmonic_fit import design_matrix


def radius_and_support(obj, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The true ρ(d) and h(d) at unit directions d [n, 3] (closed forms for ellipsoids)."""
    if obj.semi_axes is not None:
        a = np.asarray(obj.semi_axes, dtype=np.float64)
        return ellipsoid_radius(a, d), np.sqrt(((d * a) ** 2).sum(axis=1))
    s = obj.surface
    rho = s.radius(np.arctan2(d[:, 1], d[:, 0]), np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1])))
    return rho, np.sum(s.support_point(d) * d, axis=1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--set", default="mixed", help="object set (default mixed: plateroll-test's)")
    ap.add_argument("--split", default="test", choices=("train", "test"))
    ap.add_argument("--per-family", type=int, default=None,
                    help="bodies per family (default: the set's own count)")
    ap.add_argument("--degrees", type=int, nargs="+", default=[2, 4, 6, 8])
    ap.add_argument("--subdivisions", type=int, default=5,
                    help="icosphere subdivisions of the directions (5: 10,242)")
    args = ap.parse_args()
    if any(n < 0 for n in args.degrees):
        ap.error(f"--degrees must be ≥ 0, got {args.degrees}")
    d = icosphere(args.subdivisions).vertices
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    X = {n: design_matrix(n, d) for n in args.degrees}
    bodies = object_set(args.set, args.split, args.per_family)
    print(f"{args.set}/{args.split}: {len(bodies)} bodies, {len(d)} directions; per degree N: "
          "the largest error of the best degree-N fit of ρ / of h, relative to the mean, each "
          "with c (a convex body) or N (not)")
    print(f"{'body':28s} {'aspect':>6s}  " + "  ".join(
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
        print(f"{obj.name:28s} {aspect_ratio(obj):6.2f}  " + "  ".join(
            f"{c:>22s}" for c in cells), flush=True)


if __name__ == "__main__":
    main()
