"""Reconstruction benchmark: spherical-harmonic fits (GCV) of known shapes from contact samples.

Run:  .venv/bin/python benchmarks/bench_reconstruction.py [--out PATH] [--n 2000] [--quick]

Shapes (body frame, m): an ellipsoid (50, 40, 30 mm), a superellipsoid |x/a|⁴ + |y/b|⁴ + |z/c|⁴
= 1 (45, 40, 30 mm; its truth is its radius function projected to degree 40, error printed),
and a smooth random star-shaped body (degree 8, strictly convex).  Samples: exploration-like
directions (80 % on six random great-circle bands 5° wide, the traces that rolling leaves,
20 % uniform) with radial noise ρ(1 + σε), σ = 0–2 % standing in for force noise (1 % force
noise gives roughly 1 % contact-point noise); and, when rollrl.sensing.explore is available,
real exploration data: sensing-only body-frame samples of the F/T sensor with 1 % force
noise, thinned to n contacts spread over the whole exploration.

Tables: the main one (degree 10, GCV), degree sweeps, λ sweeps against GCV, noise sweeps,
timings (one core: BLAS threads pinned to 1 before numpy is imported) and the side-by-side
comparison with pyshtools' SHExpandLSQ (optional; skipped with a note when not installed).
Errors are those of :func:`rollrl.reconstruction.shape_errors`.  The figure (--out) shows
reconstructions that are bumpy (high degree, λ ≈ 0), GCV-smoothed and over-rounded
(heavy λ), and the error curves against λ, degree and noise.
"""

from __future__ import annotations

import argparse
import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import matplotlib  # noqa: E402
import matplotlib.ticker  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from rollrl.geometry import Ellipsoid, StarSurface  # noqa: E402
from rollrl.geometry.harmonics import harmonic_indices, n_coefficients  # noqa: E402
from rollrl.geometry.mesh import icosphere  # noqa: E402
from rollrl.reconstruction import (  # noqa: E402
    ReconstructionWarning,
    SHStatistics,
    design_matrix,
    fit_harmonics,
    fit_quadric,
    shape_errors,
    to_spherical,
)

AXES = np.array([0.05, 0.04, 0.03])
SUPER_AXES = np.array([0.045, 0.04, 0.03])
DEGREE = 10
warnings.simplefilter("ignore", ReconstructionWarning)  # non-convex sweeps are reported below


# -- shapes and samples ---------------------------------------------------------------------------
def superellipsoid_rho(u, v, axes=SUPER_AXES, p=4.0):
    cv = np.cos(v)
    d = np.stack(np.broadcast_arrays(cv * np.cos(u), cv * np.sin(u), np.sin(v)), axis=-1)
    return np.sum(np.abs(d / axes) ** p, axis=-1) ** (-1.0 / p)


def shapes():
    sup = StarSurface.from_function(superellipsoid_rho, 40, name="superellipsoid")
    rng = np.random.default_rng(0)
    u, v = rng.uniform(-np.pi, np.pi, 4000), np.arcsin(rng.uniform(-1, 1, 4000))
    trunc = np.abs(sup.radius(u, v) - superellipsoid_rho(u, v)).max() / SUPER_AXES.mean()
    print(f"superellipsoid truth: degree-40 projection, max radius error {100 * trunc:.2g} %")
    ell = Ellipsoid(AXES)
    ell.name = "ellipsoid"
    star = StarSurface.random(8, seed=4, radius=0.04, amplitude=0.25, name="random star")
    assert star.is_convex
    return {"ellipsoid": ell, "superellipsoid": sup, "random star": star}


def true_radius(surface, d):
    """ρ(d) of a truth about its origin, for unit d [n, 3]."""
    if isinstance(surface, Ellipsoid):
        return 1.0 / np.sqrt(np.sum((d / surface.semi_axes) ** 2, axis=-1))
    u, v = np.arctan2(d[:, 1], d[:, 0]), np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1]))
    return surface.radius(u, v)


BAND_WIDTH = np.radians(5.0)
"""Angular standard deviation of the sample bands about their great circles (rad)."""


def exploration_like_directions(n, rng, bands=6, width=BAND_WIDTH, uniform=0.2):
    """Directions on random great-circle bands (rolling traces) plus a uniform share, [n, 3]."""
    nu = round(uniform * n)
    nb = n - nu
    normals = rng.normal(size=(bands, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    k = rng.integers(0, bands, nb)
    a = np.cross(normals[k], rng.normal(size=(nb, 3)))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b = np.cross(normals[k], a)
    t = rng.uniform(0, 2 * np.pi, nb)[:, None]
    off = width * rng.normal(size=(nb, 1))
    d = np.concatenate(
        [
            np.cos(off) * (np.cos(t) * a + np.sin(t) * b) + np.sin(off) * normals[k],
            rng.normal(size=(nu, 3)),
        ]
    )
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def samples(surface, n, noise, rng):
    d = exploration_like_directions(n, rng)
    return (true_radius(surface, d) * (1 + noise * rng.normal(size=n)))[:, None] * d


def explored_samples(surface, n, duration, seed):
    """Sensing-only samples of an exploration, thinned to n spread over it; None if unavailable."""
    try:
        from rollrl.sensing import SensorNoise, explore
    except ImportError:
        return None
    if not surface.is_convex:
        return "not strictly convex: the plates cannot roll it"
    ex = explore(surface, duration=duration, noise=SensorNoise(force_rel_std=0.01), seed=seed)
    idx = np.linspace(0, ex.points.shape[0] - 1, min(n, ex.points.shape[0])).round().astype(int)
    return ex.points[idx], (ex.reference_rotation, ex.reference_offset), ex


# -- measurements ---------------------------------------------------------------------------------
def timed(fn, repeat=7):
    fn()
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return out, float(np.median(ts))


def evaluate(pts, truth, degree, lam, pose=None, subdivisions=4):
    """Fit (λ given, "gcv" or "blockcv"), time and score; returns a row dict."""
    s = to_spherical(pts)
    chosen, t_sel = None, np.nan
    if isinstance(lam, str):
        chosen, t_sel = timed(lambda: fit_harmonics(s.rho, s.u, s.v, degree, lam=lam), repeat=3)
    lam_used = chosen.lam if chosen is not None else lam
    fit, t_fit = timed(lambda: fit_harmonics(s.rho, s.u, s.v, degree, lam=lam_used))
    fit = chosen or fit
    try:
        surf = fit.surface(convexity="off", extrapolation="off")
    except Exception as exc:  # ρ ≤ 0 somewhere: not a surface
        return {"degree": degree, "lam": lam_used, "error": str(exc).split(";")[0][:60]}
    e = shape_errors(surf, truth, truth_pose=pose, subdivisions=subdivisions)
    flags = ("" if surf.is_convex else "nonconvex ") + (
        "extrap" if surf.extrapolation_excess > 0.1 else ""
    )
    return {
        "degree": degree,
        "lam": lam_used,
        "method": fit.lam_method,
        "rms": 100 * e.rms_radial_rel,
        "max": 100 * e.max_radial_rel,
        "chamfer": 1e3 * e.chamfer,
        "normal": np.degrees(e.rms_normal_angle),
        "curv": 100 * e.rms_curvature_rel,
        "dof": fit.dof,
        "flags": flags.strip() or "ok",
        "t_fit": 1e3 * t_fit,
        "t_sel": 1e3 * t_sel,
        "surface": surf,
        "fit": fit,
    }


HEAD = (
    f"{'shape':<15}{'data':<12}{'N':>3}{'λ':>10}{'dof':>7}{'RMS %':>8}{'max %':>8}"
    f"{'Chamfer mm':>11}{'normal °':>9}{'κ err %':>9}{'fit ms':>8}{'select ms':>10}  flags"
)
MARK = {"gcv": "g", "blockcv": "b", "given": " "}


def show(shape, data, r):
    if "error" in r:
        print(f"{shape:<15}{data:<12}{r['degree']:>3}{r['lam']:>10.1e}   {r['error']}")
        return
    lam = f"{r['lam']:.1e}" + MARK[r["method"]]
    sel = f"{r['t_sel']:>10.1f}" if np.isfinite(r["t_sel"]) else f"{'—':>10}"
    print(
        f"{shape:<15}{data:<12}{r['degree']:>3}{lam:>10}{r['dof']:>7.1f}{r['rms']:>8.3f}"
        f"{r['max']:>8.2f}{r['chamfer']:>11.4f}{r['normal']:>9.3f}{r['curv']:>9.1f}"
        f"{r['t_fit']:>8.2f}{sel}  {r['flags']}"
    )


def streaming_timings(B=1024):
    rng = np.random.default_rng(1)
    pts = rng.normal(size=(B, 2, 3))
    pts *= 0.04 / np.linalg.norm(pts, axis=-1, keepdims=True)
    mask = rng.random((B, 2)) < 0.95
    print(f"\nstreaming statistics, {B} environments × 2 contacts per step (one core):")
    for N in (6, 8):
        stats = SHStatistics(B, N)
        _, t_add = timed(lambda stats=stats: stats.add(pts, mask), repeat=50)
        for _ in range(100):
            stats.add(pts @ np.linalg.qr(rng.normal(size=(3, 3)))[0], mask)
        _, t_solve32 = timed(lambda stats=stats: stats.solve(envs=np.arange(32)), repeat=3)
        _, t_solve = timed(lambda stats=stats: stats.solve(), repeat=1)
        # The textbook alternative: a rank-2 update of XᵀX [B, p, p] per step.
        p = n_coefficients(N)
        G = np.zeros((B, p, p))
        X = design_matrix(N, pts.reshape(-1, 3) / 0.04).reshape(B, 2, p)

        def rank_update(G=G, X=X):
            G += np.matmul(np.swapaxes(X, 1, 2), X)

        _, t_rank = timed(rank_update, repeat=10)
        print(
            f"  degree {N} (p = {p}, summary {(2 * N + 1) ** 2 + p + 4} numbers/env): add "
            f"{1e3 * t_add:.2f} ms/step ({1e9 * t_add / (2 * B):.0f} ns/contact; a rank-2 "
            f"update of XᵀX [B, p, p] instead: {1e3 * t_rank:.1f} ms); GCV solve of 32 envs "
            f"{1e3 * t_solve32:.0f} ms, of all {B} {1e3 * t_solve:.0f} ms"
        )


def pyshtools_comparison(pts, truth, degree):
    try:
        from pyshtools.expand import SHExpandLSQ
    except ImportError:
        print("\npyshtools not installed (pip install pyshtools): comparison skipped")
        return
    s = to_spherical(pts)
    lat, lon = np.degrees(s.v), np.degrees(s.u)  # pyshtools: latitude/longitude in degrees

    def shtools():
        # norm=4: orthonormal; csphase=1: no Condon–Shortley phase (rollrl's convention).
        return SHExpandLSQ(s.rho, lat, lon, degree, norm=4, csphase=1)

    (cilm, _), t_sh = timed(shtools, repeat=5)
    l, m = harmonic_indices(degree)
    f = np.where(m >= 0, cilm[0, l, np.abs(m)], cilm[1, l, np.abs(m)])
    ours, t_ours = timed(lambda: fit_harmonics(s.rho, s.u, s.v, degree, lam=0.0))
    gcv, t_gcv = timed(lambda: fit_harmonics(s.rho, s.u, s.v, degree), repeat=3)
    print(f"\npyshtools SHExpandLSQ vs rollrl, {s.n} samples, degree {degree} (one core):")
    print(
        "  coefficients, max |f_shtools − f_rollrl(λ = 0)| = "
        f"{np.abs(f - ours.coefficients).max():.2e}"
    )
    for name, coef, t in (
        ("pyshtools SHExpandLSQ (λ = 0)", f, t_sh),
        ("rollrl fit, λ = 0", ours.coefficients, t_ours),
        ("rollrl fit, GCV", gcv.coefficients, t_gcv),
    ):
        try:
            surf = StarSurface(coef, degree)
            e = shape_errors(surf, truth, subdivisions=4)
            acc = f"RMS {100 * e.rms_radial_rel:.3f} %, max {100 * e.max_radial_rel:.2f} %"
        except Exception as exc:
            acc = f"not a surface ({str(exc)[:50]})"
        print(f"  {name:<32}{1e3 * t:>8.2f} ms   {acc}")


# -- figure ---------------------------------------------------------------------------------------
def render(ax, surf, truth, title, vmax):
    ico = icosphere(4)
    d = ico.vertices
    u, v = np.arctan2(d[:, 1], d[:, 0]), np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1]))
    rho, rho_true = surf.radius(u, v), true_radius(truth, d)
    err = 100 * (rho - rho_true) / rho_true.mean()
    P = 1e3 * rho[:, None] * d
    coll = ax.plot_trisurf(
        P[:, 0], P[:, 1], P[:, 2], triangles=ico.faces, cmap="coolwarm", linewidth=0,
        antialiased=False, shade=False,
    )  # fmt: skip
    coll.set_array(err[ico.faces].mean(axis=1))
    coll.set_clim(-vmax, vmax)
    ax.set_title(title, fontsize=9)
    lim = 1e3 * 0.041
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_zlim(-lim, lim)
    ax.set_box_aspect((1, 1, 1), zoom=1.3)
    ax.view_init(elev=22, azim=35)
    ax.set_axis_off()
    return coll


def log_ticks(ax):
    """Plain-number ticks on a logarithmic error axis (0.2, 0.5, 1, 2, 5, ...)."""
    ax.yaxis.set_major_locator(matplotlib.ticker.LogLocator(subs=(1.0, 2.0, 5.0)))
    ax.yaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
    ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())


COLORS = {"ellipsoid": "C0", "superellipsoid": "C1", "random star": "C2"}


def figure(out, demo, sweeps, degrees, noises, n):
    fig = plt.figure(figsize=(14, 9.5))
    gs = fig.add_gridspec(2, 12, height_ratios=[1.0, 1.0], hspace=0.18, wspace=1.2)
    truth, variants = demo
    vmax = 3.0
    for i, (title, surf) in enumerate(variants):
        ax = fig.add_subplot(gs[0, 3 * i : 3 * i + 3], projection="3d")
        coll = render(ax, surf, truth, title, vmax)
    cax = fig.add_axes([0.925, 0.56, 0.01, 0.3])
    cb = fig.colorbar(coll, cax=cax)
    cb.set_label("radial error ρ̂ − ρ, % of mean radius", fontsize=8)

    ax = fig.add_subplot(gs[1, 0:4])
    for shape, (lams, rms, sel) in sweeps.items():
        ax.loglog(lams, rms, "-", color=COLORS[shape], label=shape)
        ax.plot(
            lams[int(np.nanargmin(rms))],
            np.nanmin(rms),
            "o",
            mfc="none",
            ms=10,
            color=COLORS[shape],
        )
        ax.plot(sel["lam"], sel["rms"], "*", ms=13, color=COLORS[shape], mec="k")
    log_ticks(ax)
    ax.set_xlabel("λ")
    ax.set_ylabel("RMS radial error, % of mean radius")
    ax.set_title(
        f"error vs λ (N = {DEGREE}, 1 % noise, n = {n})\n★ GCV's λ   ○ best λ of the sweep",
        fontsize=9,
    )
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(True, which="both", alpha=0.3)

    ax = fig.add_subplot(gs[1, 4:8])
    for shape, (Ns, gcv_rms, raw_rms) in degrees.items():
        ax.semilogy(Ns, gcv_rms, "-o", ms=4, color=COLORS[shape], label=f"{shape}, GCV")
        ax.semilogy(Ns, raw_rms, ":x", ms=5, color=COLORS[shape], label=f"{shape}, λ = 10⁻¹²")
    log_ticks(ax)
    ax.set_xlabel("degree N (p = (N + 1)² harmonics)")
    ax.set_ylabel("RMS radial error, %")
    ax.set_title(f"error vs number of harmonics (1 % noise, n = {n})", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(True, which="both", alpha=0.3)

    ax = fig.add_subplot(gs[1, 8:12])
    for shape, (sig, rms) in noises.items():
        ax.plot(100 * np.asarray(sig), rms, "-o", ms=4, color=COLORS[shape], label=shape)
    ax.axhline(1.0, color="k", lw=0.8, ls="--")
    ax.text(1.98, 0.96, "aim: 1 % at 1 % noise", fontsize=8, ha="right", va="top")
    ax.set_ylim(0, 1.1)
    ax.set_xlabel("radial noise σ, % of radius")
    ax.set_ylabel("RMS radial error, %")
    ax.set_title(f"error vs sensor noise (N = {DEGREE}, GCV, n = {n})", fontsize=9)
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(True, alpha=0.3)
    fig.suptitle(
        "Spherical-harmonic reconstruction from contact samples: few harmonics or small λ are "
        "bumpy, heavy λ over-rounds, GCV lands near the best λ",
        fontsize=11,
        y=0.96,
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=130, bbox_inches="tight")
    print(f"\nfigure written to {out}")


# -- main -----------------------------------------------------------------------------------------
def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("benchmarks/figures/reconstruction.png"))
    ap.add_argument("--n", type=int, default=2000, help="contacts per reconstruction")
    ap.add_argument("--noise", type=float, default=0.01, help="radial noise of the main table")
    ap.add_argument("--explore-duration", type=float, default=60.0, help="s of exploration")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="fewer sweep points (smoke run)")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    print(
        f"one BLAS thread; {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} at the "
        "start (timings on a shared machine scale with it)"
    )
    truths = shapes()
    n = args.n
    data = {k: samples(s, n, args.noise, rng) for k, s in truths.items()}

    print(f"\nMain table: n = {n} contacts, {100 * args.noise:g} % radial noise, degree {DEGREE}")
    print(
        "λ marked g: chosen by GCV, b: by block CV.  fit ms: the fit at that λ, given; select "
        "ms: the whole fit with the choice of λ.  flags: nonconvex (κ₁ < 0 somewhere), extrap "
        "(fit > 10 % of ρ̄ outside the sampled radii).  The superellipsoid itself is not "
        "strictly convex (κ = 0 at its face centres)."
    )
    print(HEAD)
    for shape, truth in truths.items():
        show(shape, "bands", evaluate(data[shape], truth, DEGREE, "gcv", subdivisions=5))
        if shape == "ellipsoid":
            q, tq = timed(lambda shape=shape: fit_quadric(data[shape]))
            e = shape_errors(q.surface(), truth, subdivisions=5)
            print(
                f"{'':<15}{'quadric':<12}{'—':>3}{'—':>10}{9:>7}{100 * e.rms_radial_rel:>8.3f}"
                f"{100 * e.max_radial_rel:>8.2f}{1e3 * e.chamfer:>11.4f}"
                f"{np.degrees(e.rms_normal_angle):>9.3f}{100 * e.rms_curvature_rel:>9.1f}"
                f"{1e3 * tq:>8.2f}{'—':>10}  ok"
            )
        ex = explored_samples(truth, n, args.explore_duration, args.seed)
        if isinstance(ex, tuple):
            pts, pose, res = ex
            for N in (6, DEGREE):
                for lam in ("gcv", "blockcv"):
                    show(shape, "explore", evaluate(pts, truth, N, lam, pose=pose, subdivisions=5))
            print(
                f"{'':<27}explore: {args.explore_duration:g} s, 1 % force noise, "
                f"{res.points.shape[0]} contacts thinned to {pts.shape[0]}, direction coverage "
                f"{100 * res.coverage[-1]:.0f} %, orientation drift "
                f"{np.degrees(res.orientation_drift[-1]):.2f}°"
            )
        elif isinstance(ex, str):
            print(f"{'':<27}explore skipped: {ex}")

    lams = np.logspace(-11, -1, 8 if args.quick else 21)
    sweeps = {}
    print(f"\nλ sweep, degree {DEGREE}, {100 * args.noise:g} % noise, banded samples:")
    print(HEAD)
    for shape, truth in truths.items():
        rows = [evaluate(data[shape], truth, DEGREE, lam) for lam in lams]
        rms = np.array([r.get("rms", np.nan) for r in rows])
        best = int(np.nanargmin(rms))
        for i, r in enumerate(rows):
            if args.quick or i % 2 == 0 or i == best:
                show(shape, "best λ" if i == best else "bands", r)
        g = evaluate(data[shape], truth, DEGREE, "gcv")
        show(shape, "GCV", g)
        print(f"{'':<27}GCV's error / best error of the sweep = {g['rms'] / rms[best]:.3f}")
        sweeps[shape] = (lams, rms, g)

    Ns = [2, 4, 6, 8, 10, 12] if args.quick else [2, 3, 4, 6, 8, 10, 12, 14]
    degrees = {}
    print(f"\ndegree sweep, {100 * args.noise:g} % noise, GCV λ (figure: also λ = 1e-12 ≈ none):")
    print(HEAD)
    for shape, truth in truths.items():
        g_rows = [evaluate(data[shape], truth, N, "gcv") for N in Ns]
        r_rows = [evaluate(data[shape], truth, N, 1e-12) for N in Ns]
        for r in g_rows:
            show(shape, "bands", r)
        degrees[shape] = (
            Ns, [r.get("rms", np.nan) for r in g_rows], [r.get("rms", np.nan) for r in r_rows]
        )  # fmt: skip

    sigmas = [0.0, 0.005, 0.01, 0.02]
    noises = {}
    print(f"\nnoise sweep, degree {DEGREE}, GCV λ:")
    print(HEAD)
    for shape, truth in truths.items():
        rms = []
        for sig in sigmas:
            pts = samples(truth, n, sig, np.random.default_rng(args.seed + 1))
            r = evaluate(pts, truth, DEGREE, "gcv")
            show(shape, f"σ = {100 * sig:g} %", r)
            rms.append(r.get("rms", np.nan))
        noises[shape] = (sigmas, rms)

    print(f"\nload average now {os.getloadavg()[0]:.2f}")
    streaming_timings()
    pyshtools_comparison(data["ellipsoid"], truths["ellipsoid"], DEGREE)

    # Top row of the figure: the superellipsoid from the same 2000 samples (1 % noise).
    truth = truths["superellipsoid"]
    s = to_spherical(data["superellipsoid"])
    gcv = fit_harmonics(s.rho, s.u, s.v, DEGREE)
    variants = []
    for title, fit in (
        ("N = 4 (GCV λ): too few harmonics", fit_harmonics(s.rho, s.u, s.v, 4)),
        ("N = 14, λ = 10⁻¹²: bumpy", fit_harmonics(s.rho, s.u, s.v, 14, lam=1e-12)),
        (f"N = {DEGREE}, λ = {gcv.lam:.1e} by GCV", gcv),
        (f"N = {DEGREE}, λ = 10⁻³: over-rounded", fit_harmonics(s.rho, s.u, s.v, DEGREE, lam=1e-3)),
    ):
        surf = fit.surface(convexity="off", extrapolation="off")
        e = shape_errors(surf, truth, subdivisions=4)
        variants.append((f"{title}\nRMS error {100 * e.rms_radial_rel:.2f} %", surf))
    figure(args.out, (truth, variants), sweeps, degrees, noises, n)


if __name__ == "__main__":
    main()
