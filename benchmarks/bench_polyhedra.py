"""Rolling polyhedra benchmark: Theorem 4, lattices, reachable sets, covering radius, planning.

Run:  .venv/bin/python benchmarks/bench_polyhedra.py [--depth 18] [--plans 40] [--json FILE]
      [--figure benchmarks/figures/polyhedra.png]

Prints, for the regular solids, two boxes, the 3-4-5 prism and an irregular random polyhedron
(``Polyhedron.random(default_rng(0))``, 8 points, mean edge 1): the vertex curvatures κ/π, the
Theorem 4 verdict, the Gauss–Bonnet residual and the lattice structure (headings 2π/N,
translation mesh, covering radius).  Then the breadth-first enumeration of the cube and of the
irregular polyhedron to ``--depth`` rolls (configurations and time per depth), the covering
radius of the region {face 0, |p| ≤ ℓ, all headings} (15 × 15 positions × 16 headings) against
depth in the metric d = sqrt(|Δp|² + (ℓ·Δθ)²), and the tipping planner's sequence lengths and
times on seeded targets (exact lattice targets for the cube, arbitrary targets within 1.5ℓ with
tolerance 0.3ℓ for the irregular polyhedron).  The figure shows the cube's lattice, the
irregular polyhedron's reached set and the covering radius against depth.  One thread.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import numpy as np  # noqa: E402

from rollrl.polyhedra import (  # noqa: E402
    Configuration,
    Polyhedron,
    RollingPolyhedron,
    covering_radius,
    density_report,
    enumerate_reachable,
    lattice_structure,
    plan_rolls,
    target_grid,
)

FIGURE = Path(__file__).resolve().parent / "figures" / "polyhedra.png"


def prism_345() -> Polyhedron:
    tri = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 0.75]])
    return Polyhedron.from_vertices(np.concatenate([np.column_stack([tri, np.zeros(3)]),
                                                    np.column_stack([tri, np.ones(3)])]))


def solids() -> dict[str, Polyhedron]:
    return {
        "tetrahedron": Polyhedron.tetrahedron(1.0),
        "cube": Polyhedron.cube(1.0),
        "octahedron": Polyhedron.octahedron(1.0),
        "icosahedron": Polyhedron.icosahedron(1.0),
        "dodecahedron": Polyhedron.dodecahedron(1.0),
        "box 1×1.5×0.75": Polyhedron.cuboid(1.0, 1.5, 0.75),
        "box 1×√2×π/3": Polyhedron.cuboid(1.0, math.sqrt(2), math.pi / 3),
        "prism 3-4-5": prism_345(),
        "irregular (8 points)": Polyhedron.random(np.random.default_rng(0)),
    }


def structure_table() -> list[dict]:
    rows = []
    print("| polyhedron | V | κ/π at the vertices | Σκ − 4π | Theorem 4 | headings N | "
          "translation mesh (ℓ) | covering radius (ℓ) | position mesh (ℓ) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, P in solids().items():
        rep = density_report(P)
        L = lattice_structure(RollingPolyhedron(P))
        ell = P.length_scale
        kappas = sorted({str(r) if r is not None else f"{k / math.pi:.4f}…"
                         for r, k in zip(rep.ratios, rep.curvatures, strict=True)})
        row = {
            "polyhedron": name, "V": P.n_vertices, "kappa_over_pi": kappas,
            "gauss_bonnet": P.gauss_bonnet_residual(), "dense": rep.dense,
            "heading_order": L.heading_order, "lattice": L.is_lattice,
            "translation_mesh": L.translation_mesh / ell if L.is_lattice else None,
            "covering_radius": L.translation_covering_radius / ell if L.is_lattice else None,
            "position_mesh": L.position_mesh(0) / ell if L.is_lattice else None,
        }
        rows.append(row)
        fmt = lambda x: f"{x:.4g}" if x is not None else "–"  # noqa: E731
        verdict = "dense" if rep.dense else ("lattice" if L.is_lattice else
                                             "finite headings, dense positions")
        shown = ", ".join(kappas[:4]) + (", …" if len(kappas) > 4 else "")
        print(f"| {name} | {P.n_vertices} | {shown} | {row['gauss_bonnet']:.1e} | {verdict} | "
              f"{L.heading_order or '∞'} | {fmt(row['translation_mesh'])} | "
              f"{fmt(row['covering_radius'])} | {fmt(row['position_mesh'])} |")
    return rows


def enumerate_and_cover(depth: int) -> dict:
    targets = target_grid([0.0, 0.0], 1.0, 15, 16)
    out = {}
    bodies = {"cube": Polyhedron.cube(1.0), "tetrahedron": Polyhedron.tetrahedron(1.0),
              "octahedron": Polyhedron.octahedron(1.0),
              "irregular": Polyhedron.random(np.random.default_rng(0))}
    print(f"\nReachable sets to depth {depth}; covering radius of face 0, |p| ≤ ℓ, "
          f"{len(targets)} targets (ℓ = mean edge = 1)")
    for name, P in bodies.items():
        rp = RollingPolyhedron(P)
        d = depth if name == "irregular" else min(depth, 14)
        t0 = time.perf_counter()
        R = enumerate_reachable(rp, depth=d)
        t_enum = time.perf_counter() - t0
        t0 = time.perf_counter()
        radii = covering_radius(R, 0, targets, by_depth=True)
        t_cover = time.perf_counter() - t0
        L = lattice_structure(rp)
        exact = (max(L.nearest(Configuration.from_pose2d(0, t)).distance for t in targets)
                 if L.is_lattice else None)
        out[name] = {"depth": d, "configurations": len(R), "counts": R.counts().tolist(),
                     "enumerate_s": t_enum, "cover_s": t_cover, "covering_radius": radii.tolist(),
                     "lattice_covering_radius": exact, "reach": R}
        lat = f", lattice value {exact:.4g}" if exact is not None else ""
        print(f"- {name}: {len(R)} configurations in {t_enum:.2f} s (covering {t_cover:.2f} s); "
              f"covering radius by depth: "
              + " ".join(f"{r:.3g}" for r in radii[::2]) + f" (every 2nd depth){lat}")
    return out


def planning(n: int) -> dict:
    rng = np.random.default_rng(0)
    res = {}
    cube = RollingPolyhedron(Polyhedron.cube(1.0))
    lengths, times = [], []
    for _ in range(n):
        walk = [int(rng.integers(4)) for _ in range(int(rng.integers(2, 11)))]
        target = cube.reach(cube.start(), walk)
        t0 = time.perf_counter()
        plan = plan_rolls(cube, cube.start(), target, 1e-9)
        times.append(time.perf_counter() - t0)
        lengths.append(len(plan))
        assert plan.error <= 1e-9
    res["cube"] = {"rolls_median": float(np.median(lengths)), "time_ms_median":
                   1e3 * float(np.median(times)), "time_ms_max": 1e3 * max(times)}
    rp = RollingPolyhedron(Polyhedron.random(np.random.default_rng(0)))
    lengths, times, errors = [], [], []
    for _ in range(n):
        target = Configuration(int(rng.integers(rp.n_faces)), *rng.uniform(-1.06, 1.06, 2),
                               rng.uniform(-math.pi, math.pi))
        t0 = time.perf_counter()
        plan = plan_rolls(rp, rp.start(), target, 0.3, max_depth=18, max_nodes=3_000_000)
        times.append(time.perf_counter() - t0)
        lengths.append(len(plan))
        errors.append(plan.error)
    res["irregular"] = {"rolls_median": float(np.median(lengths)),
                        "time_ms_median": 1e3 * float(np.median(times)),
                        "time_ms_max": 1e3 * max(times), "error_max": max(errors)}
    print(f"\nTipping planner, {n} seeded targets each:")
    c = res["cube"]
    print(f"- cube, exact lattice targets (2–10-roll walks): median {c['rolls_median']:.0f}"
          f" rolls, {c['time_ms_median']:.2f} ms median, {c['time_ms_max']:.1f} ms max")
    print(f"- irregular, arbitrary targets within 1.5ℓ, tolerance 0.3ℓ: median "
          f"{res['irregular']['rolls_median']:.0f} rolls, {res['irregular']['time_ms_median']:.1f}"
          f" ms median, {res['irregular']['time_ms_max']:.0f} ms max, worst error "
          f"{res['irregular']['error_max']:.3f}ℓ")
    return res


def figure(cover: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.8))
    for ax, name, title in ((axes[0], "cube", "cube: a lattice"),
                            (axes[1], "irregular", "irregular polyhedron: dense")):
        R = cover[name]["reach"]
        sel = (R.faces == 0) & (np.hypot(R.poses[:, 0], R.poses[:, 1]) <= 3.2)
        p = R.poses[sel]
        heading = np.mod(p[:, 2], 2 * np.pi)
        if name == "cube":  # two headings per lattice point: arrows
            ax.scatter(p[:, 0], p[:, 1], c="k", s=8)
            ax.quiver(p[:, 0], p[:, 1], 0.4 * np.cos(p[:, 2]), 0.4 * np.sin(p[:, 2]), heading,
                      cmap="hsv", clim=(0, 2 * np.pi), angles="xy", scale_units="xy", scale=1,
                      width=0.006)
        else:
            sc = ax.scatter(p[:, 0], p[:, 1], c=heading, cmap="hsv", vmin=0, vmax=2 * np.pi,
                            s=3, alpha=0.85)
        ax.add_patch(plt.Circle((0, 0), 1.0, fill=False, ls="--", color="k", lw=1))
        ax.set_aspect("equal")
        ax.set_xlim(-3.2, 3.2)
        ax.set_ylim(-3.2, 3.2)
        ax.set_xlabel("x / ℓ")
        ax.set_ylabel("y / ℓ")
        ax.set_title(f"{title}\nface 0 within {cover[name]['depth']} rolls, colour: heading",
                     fontsize=10)
    fig.colorbar(sc, ax=axes[1], label="heading θ (rad)")
    ax = axes[2]
    styles = {"cube": "s-", "tetrahedron": "^-", "octahedron": "D-", "irregular": "o-"}
    for name, c in cover.items():
        r = np.array(c["covering_radius"])
        d = np.arange(len(r))
        ok = np.isfinite(r)
        line, = ax.plot(d[ok], r[ok], styles[name], ms=4, label=name)
        if c["lattice_covering_radius"] is not None:
            ax.axhline(c["lattice_covering_radius"], color=line.get_color(), ls=":", lw=1)
    ax.set_yscale("log")
    ax.set_xlabel("depth (rolls)")
    ax.set_ylabel("covering radius / ℓ  (d = √(|Δp|² + ℓ²Δθ²))")
    ax.set_title("covering radius of {face 0, |p| ≤ ℓ (dashed circles), all θ}\n"
                 "dotted: the lattice's own covering radius", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"\nfigure: {path}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--depth", type=int, default=18, help="enumeration depth (irregular)")
    parser.add_argument("--plans", type=int, default=40, help="planner targets per polyhedron")
    parser.add_argument("--json", help="write the numbers to this file")
    parser.add_argument("--figure", default=str(FIGURE), help="figure path")
    args = parser.parse_args()
    rows = structure_table()
    cover = enumerate_and_cover(args.depth)
    plans = planning(args.plans)
    figure(cover, Path(args.figure))
    if args.json:
        for c in cover.values():
            c.pop("reach")
        Path(args.json).write_text(json.dumps({"structure": rows, "reachable": cover,
                                               "planning": plans}, indent=2))


if __name__ == "__main__":
    main()
