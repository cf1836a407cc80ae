"""Why the env's own map is millimetres off at the contacts: degree, pose or λ (issue 19, item 3).

Run:  .venv/bin/python benchmarks/diagnose_map_error.py [--envs 8] [--steps 100]

The pose correction (:func:`~rollrl.sensing.correct_pose`) needs the map within ≈ 1 mm at the
contacts (benchmarks/diagnose_pose_correction.py); the env's degree-4 streaming fit is ≈ 5 mm
off there.  Three hypotheses, each measured as the map's error *at the contacts* — the radial
error |ρ̂(x̂) − |x|| and the normal error ρ̄·|N̂(x) − n| at true contact points x with true
outward normal n, the two halves of the correction's residual (:func:`contact_residual`):

1. **The degree.**  The best degree-N approximation in L² of the true radial function (the L²
   projection by a Gauss–Legendre × uniform product rule, on which the harmonics are exactly
   orthonormal: :meth:`StarSurface.from_function`, checked against a rule of twice the nodes),
   evaluated at the support points s(n) = A n / √(nᵀAn) (A = diag(a², b², c²)) of 4000
   uniformly random plate normals n: for the 12.5/15/45 mm cigar (aspect 3.6) and the aspect-3
   ellipsoid 15/26/45 mm, N = 4 … 12.  No samples, no pose: the floor of any degree-N map.
2. **The samples' positions.**  Env episodes (the cigar, Nano17 noise, random actions, one
   reading per step and the default 66.7 Hz, correction off): the located contacts of every
   step (the samples the env's reconstruction takes), placed in the estimate's frame once with
   the estimated pose (R̂, ô), as the env does, and once with the true pose (R R₀ᵀ,
   o − R R₀ᵀ(o₀ − ô₀)); each set fitted at degree N and λ, the error taken at the episode's
   true contacts in the estimate's frame.
3. **The regularization λ**: the same fits at λ = 0 (least squares, minimum norm), 1e-7 (the
   env's default), 1e-5 and 1e-4, penalty D = diag([l(l+1)]²).

   Both at the samples' own contacts (in-sample), and *held out* as the correction uses the
   map: fitted from the first half of the episode's samples (true poses), evaluated at the
   true contacts of the second half's steps ≥ 10 steps later whose body directions lie within
   15° of a first-half sample (the correction's revisit rule); also with each sample's
   normal (± the plate normal in the body frame) fitted as well (:func:`hermite_design`).

4. **The joint estimate** (:class:`~rollrl.reconstruction.joint.RollingSLAM`, which the
   figures above point to: a degree-12 map, samples re-located with the updates), fed from the
   same episodes at one reading per step: the rotation error against the true pose at the end
   for dead reckoning; the joint estimate with its own map (degree 12 and 8, with and without
   re-location); the same fed with the *true* poses (is the self-built map good enough not to
   spoil a perfect estimate?); and against a known degree-12 map of the body (the filter
   alone).  Also its cost per step (wall-clock, this machine).
"""

from __future__ import annotations

import argparse
import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import numpy as np  # noqa: E402

from rollrl.envs import AnalyticPhysics, RollingCore, RollingObject, SensingConfig  # noqa: E402
from rollrl.envs.task import TaskConfig  # noqa: E402
from rollrl.geometry import Ellipsoid, StarSurface, ellipsoid_radius  # noqa: E402
from rollrl.geometry.harmonics import real_sph_harm  # noqa: E402
from rollrl.geometry.so3 import rotation_angle_between  # noqa: E402
from rollrl.reconstruction.harmonic_fit import penalty_weights  # noqa: E402
from rollrl.reconstruction.joint import RollingSLAM, hermite_design  # noqa: E402
from rollrl.sensing import noise_model  # noqa: E402
from rollrl.sensing.correction import surface_residual_and_normal  # noqa: E402

DT = 0.15
CIGAR = (0.0125, 0.015, 0.045)
ASPECT3 = (0.015, 0.045 / np.sqrt(3.0), 0.045)
DEGREES = (4, 6, 8, 10, 12)
LAMBDAS = (0.0, 1e-7, 1e-5, 1e-4)


def ellipsoid_rho(axes):
    """ρ(u, v) of the ellipsoid of semi-axes ``axes`` centred at the origin."""
    a, b, c = axes

    def rho(u, v):
        d = np.stack([np.cos(v) * np.cos(u), np.cos(v) * np.sin(u), np.sin(v)])
        return 1.0 / np.sqrt((d[0] / a) ** 2 + (d[1] / b) ** 2 + (d[2] / c) ** 2)

    return rho


def map_error(f: np.ndarray, x: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """|ρ̂(x̂) − |x|| and ρ̄·|N̂ − n| (m) of fits f [k, p] at points x [k, m, 3], normals n."""
    radial, normal = surface_residual_and_normal(f, x)
    scale = np.abs(f[:, 0]) / np.sqrt(4 * np.pi)
    return np.abs(radial), scale[:, None] * np.linalg.norm(normal - n, axis=-1)


def degree_floor(n_points: int = 4000, seed: int = 0) -> None:
    """Hypothesis 1 of the module doc."""
    rng = np.random.default_rng(seed)
    nrm = rng.normal(size=(n_points, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    print("1. The degree: best L² degree-N fit of the true ρ, error at the support points of "
          f"{n_points} random plate normals (mm), median / p95 / max")
    print("| body | N | radial | ρ̄·normal | quadrature check (mm) |")
    print("|---|---|---|---|---|")
    for name, axes in (("cigar 12.5/15/45", CIGAR), ("aspect 3, 15/26/45", ASPECT3)):
        A = np.diag(np.square(axes))
        s = nrm @ A / np.sqrt(np.einsum("ni,ij,nj->n", nrm, A, nrm))[:, None]
        for N in DEGREES:
            f = StarSurface.from_function(ellipsoid_rho(axes), N).coefficients[None]
            f2 = StarSurface.from_function(ellipsoid_rho(axes), N,
                                           n_quad=4 * (N + 1) + 16).coefficients[None]
            rad, nor = map_error(f, s[None], nrm[None])
            chk = np.abs(map_error(f2, s[None], nrm[None])[0] - rad).max()
            print(f"| {name} | {N} | {1e3 * np.median(rad):.3f} / {1e3 * np.quantile(rad, .95):.3f}"
                  f" / {1e3 * rad.max():.3f} | {1e3 * np.median(nor):.3f} / "
                  f"{1e3 * np.quantile(nor, .95):.3f} / {1e3 * nor.max():.3f} | {1e3 * chk:.1e} |",
                  flush=True)


def record(rate: float, n_envs: int, steps: int, seed: int = 0) -> dict[str, np.ndarray]:
    """One batch of cigar episodes: per step the located contacts, both poses, true contacts.

    Returns arrays [B, T, 2, 3] of samples placed with the estimated and with the true pose,
    true contacts and their outward normals in the estimate's frame, and a validity [B, T].
    """
    surface = Ellipsoid(CIGAR)
    f6 = StarSurface.from_function(ellipsoid_rho(CIGAR), 6).coefficients.copy()
    obj = RollingObject("cigar", "ellipsoids", surface, CIGAR, f6, max(CIGAR), True)
    sensing = SensingConfig(sensor_rate=rate)
    physics = AnalyticPhysics(n_envs, [obj])
    core = RollingCore(TaskConfig(dt=DT, max_steps=steps + 1), physics, objects_named=True,
                       privileged=False, sensing=sensing, shape_degree=4,
                       sensor_noise=noise_model("nano17"))
    rows = np.arange(n_envs)
    core.seed(rows, seed + rows)
    core.reset(rows)
    s = core.sensing
    R0 = physics.rotation().copy()
    shift = physics.position() - s.pose.o  # x_est = R0 x_body + shift
    rng = np.random.default_rng(seed)
    est, tru, x, n, ok, n_est = [], [], [], [], [], []
    for _ in range(steps):
        count = s.stats.count.copy()
        core.step(rng.uniform(-1, 1, (n_envs, 2)))
        ok.append((s.stats.count > count) & ~physics.singular())
        c = np.stack([s.upper, s.lower], axis=1)  # this step's located contacts, world
        est.append(np.einsum("bji,bkj->bki", s.pose.R, c - s.pose.o[:, None]))
        R = physics.rotation()
        Re = R @ np.swapaxes(R0, 1, 2)  # the true pose in the estimate's frame
        oe = physics.position() - np.einsum("bij,bj->bi", Re, shift)
        tru.append(np.einsum("bji,bkj->bki", Re, c - oe[:, None]))
        ct = np.stack(physics.contacts(), axis=1)
        x.append(np.einsum("bji,bkj->bki", Re, ct - oe[:, None]))
        nz = np.einsum("bji,j->bi", Re, np.array([0.0, 0.0, 1.0]))
        n.append(np.stack([nz, -nz], axis=1))
        nz = np.einsum("bji,j->bi", s.pose.R, np.array([0.0, 0.0, 1.0]))
        n_est.append(np.stack([nz, -nz], axis=1))
    return {k: np.stack(v, axis=1) for k, v in
            (("est", est), ("true", tru), ("x", x), ("n", n), ("ok", ok), ("n_est", n_est))}


def fit(points: np.ndarray, mask: np.ndarray, N: int, lam: float) -> np.ndarray:
    """Penalized LS fits (docs/design.md §3.7) of body-frame samples [B, m, 3] -> [B, p]."""
    r = np.linalg.norm(points, axis=-1)
    u = np.arctan2(points[..., 1], points[..., 0])
    v = np.arctan2(points[..., 2], np.hypot(points[..., 0], points[..., 1]))
    X = real_sph_harm(N, u, v).value * mask[..., None]
    y = r * mask
    out = []
    for b in range(len(X)):  # a diagnosis, not a hot path
        if lam == 0:
            out.append(np.linalg.lstsq(X[b], y[b], rcond=None)[0])
        else:
            A = X[b].T @ X[b] + mask[b].sum() * lam * np.diag(penalty_weights(N))
            out.append(np.linalg.solve(A, X[b].T @ y[b]))
    return np.array(out)


def fit_hermite(points, normals, mask, N: int, lam: float) -> np.ndarray:
    """The fit of :func:`fit` with each sample's normal fitted too (:func:`hermite_design`)."""
    X, y = hermite_design(points, normals, N)  # [B, m, 3, p], [B, m, 3]
    X = X * mask[..., None, None]
    y = y * mask[..., None]
    B, m, _, p = X.shape
    X, y = X.reshape(B, 3 * m, p), y.reshape(B, 3 * m)
    A = np.einsum("bmi,bmj->bij", X, X) + (mask.sum(1) * lam)[:, None, None] * np.diag(
        penalty_weights(N))
    return np.linalg.solve(A, np.einsum("bmi,bm->bi", X, y)[..., None])[..., 0]


def samples_and_lambda(rate: float, label: str, n_envs: int, steps: int) -> None:
    """Hypotheses 2 and 3 of the module doc."""
    d = record(rate, n_envs, steps)
    B, T = d["ok"].shape
    mask = np.repeat(d["ok"], 2, axis=1).reshape(B, 2 * T)
    x, n = d["x"].reshape(B, 2 * T, 3), d["n"].reshape(B, 2 * T, 3)
    loc = np.linalg.norm(d["est"] - d["true"], axis=-1)[d["ok"]]
    print(f"\n2–3. {label}: cigar, {n_envs} episodes × {steps} steps, Nano17, 2 samples per step; "
          f"samples' displacement by the estimated pose: median {1e3 * np.median(loc):.2f} mm, "
          f"max {1e3 * loc.max():.2f} mm. Map error at the episode's true contacts (mm), "
          "radial / ρ̄·normal, median over all contacts")
    print("| samples placed with | N | " + " | ".join(f"λ = {lam:g}" for lam in LAMBDAS) + " |")
    print("|---|---|" + "---|" * len(LAMBDAS))
    for which in ("est", "true"):
        pts = d[which].reshape(B, 2 * T, 3)
        for N in (4, 8, 12):
            cells = []
            for lam in LAMBDAS:
                f = fit(pts, mask, N, lam)
                rad, nor = map_error(f, x, n)
                cells.append(f"{1e3 * np.median(rad[mask]):.2f} / {1e3 * np.median(nor[mask]):.2f}")
            name = "estimated pose" if which == "est" else "true pose"
            print(f"| {name} | {N} | " + " | ".join(cells) + " |", flush=True)
    # Held out: the first half's true-pose samples, the revisited contacts of steps ≥ T/2 + 10.
    half = T // 2
    first = mask.copy()
    first[:, 2 * half:] = False
    pts = d["true"].reshape(B, 2 * T, 3)
    q = pts / np.linalg.norm(pts, axis=-1, keepdims=True)
    xd = x / np.linalg.norm(x, axis=-1, keepdims=True)
    near = np.einsum("bmi,bki->bmk", xd, q) >= np.cos(np.deg2rad(15.0))
    later = np.zeros_like(mask)
    later[:, 2 * (half + 10):] = True
    test = later & mask & np.any(near & first[:, None, :], axis=2)
    print(f"held out: fit from steps < {half} (true poses), error at {test.sum()} revisited "
          f"contacts of steps ≥ {half + 10} (mm), radial / ρ̄·normal, median / p90")
    print("| N | " + " | ".join(f"λ = {lam:g}" for lam in LAMBDAS[1:]) + " |")
    print("|---|" + "---|" * (len(LAMBDAS) - 1))
    nt = d["n"].reshape(B, 2 * T, 3)
    for N, hermite in ((4, False), (8, False), (12, False), (4, True), (8, True), (12, True)):
        cells = []
        for lam in LAMBDAS[1:]:
            f = fit_hermite(pts, nt, first, N, lam) if hermite else fit(pts, first, N, lam)
            rad, nor = map_error(f, x, n)
            cells.append(f"{1e3 * np.median(rad[test]):.2f} / {1e3 * np.median(nor[test]):.2f} "
                         f"({1e3 * np.quantile(rad[test], .9):.2f} / "
                         f"{1e3 * np.quantile(nor[test], .9):.2f})")
        print(f"| {N}{' + normals' if hermite else ''} | " + " | ".join(cells) + " |",
              flush=True)


_LOOSE = {"weighted": False, "min_samples": 100, "lam": 1e-5, "min_sigma": 2e-3}
JOINT_ROWS = {
    "own map, radii only, re-located": ("est", {"normals": False}),
    "own map (defaults), re-located": ("est", {}),
    "own map (defaults), not re-located": ("est", {"relocate": False}),
    "own map, unweighted, re-located": ("est", {"weighted": False}),
    "own map, unweighted, not re-located": ("est", {"weighted": False, "relocate": False}),
    "own map, unweighted, ≥ 100 samples, λ 1e-5, σ ≥ 2 mm, re-located": ("est", _LOOSE),
    "the same, not re-located": ("est", _LOOSE | {"relocate": False}),
    "own map (defaults), fed the true poses": ("true", {}),
    "own map, unweighted, fed the true poses": ("true", {"weighted": False}),
    "own map, unweighted, ≥ 100 samples, λ 1e-5, σ ≥ 2 mm, fed the true poses": ("true", _LOOSE),
    "known degree-12 map (σ 1 mm)": ("known", {"revisit": 1}),
}


def joint(n_envs: int, steps: int, seed: int = 0) -> None:
    """Part 4 of the module doc."""
    import time

    surface = Ellipsoid(CIGAR)
    f6 = StarSurface.from_function(ellipsoid_rho(CIGAR), 6).coefficients.copy()
    obj = RollingObject("cigar", "ellipsoids", surface, CIGAR, f6, max(CIGAR), True)
    physics = AnalyticPhysics(n_envs, [obj])
    core = RollingCore(TaskConfig(dt=DT, max_steps=steps + 1), physics, objects_named=True,
                       privileged=False, sensing=SensingConfig(sensor_rate=1 / DT),
                       shape_degree=4, sensor_noise=noise_model("nano17"))
    rows = np.arange(n_envs)
    core.seed(rows, seed + rows)
    core.reset(rows)
    s = core.sensing
    R0 = physics.rotation().copy()
    shift = physics.position() - s.pose.o

    def truth():  # the true pose in the estimate's frame
        Re = physics.rotation() @ np.swapaxes(R0, 1, 2)
        return Re, physics.position() - np.einsum("bij,bj->bi", Re, shift)

    def feed(which):
        return truth() if which == "true" else (s.pose.R, s.pose.o)

    est = {k: RollingSLAM(n_envs, steps, **kw) for k, (_, kw) in JOINT_ROWS.items()}
    for k, e in est.items():
        which = JOINT_ROWS[k][0]
        e.reset(np.ones(n_envs, dtype=bool), *feed(which))
        if which == "known":  # the L² fit of the placed body: x_est = R0 x_body + shift
            def rho(u, v, b):
                d = np.stack([np.cos(v) * np.cos(u), np.cos(v) * np.sin(u), np.sin(v)], -1)
                return ellipsoid_radius(CIGAR, d, R0[b], shift[b])
            e.f[:] = [StarSurface.from_function(lambda u, v, b=b: rho(u, v, b), 12).coefficients
                      for b in rows]
            e.has_map[:] = True
            e.every = 10**9
    cost = dict.fromkeys(est, 0.0)
    env_cost = 0.0
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        count = s.stats.count.copy()
        t0 = time.perf_counter()
        core.step(rng.uniform(-1, 1, (n_envs, 2)))
        env_cost += time.perf_counter() - t0
        valid = (s.stats.count > count) & ~physics.singular()
        for k, e in est.items():
            t0 = time.perf_counter()
            e.update(*feed(JOINT_ROWS[k][0]), s.upper, s.lower, valid)
            cost[k] += time.perf_counter() - t0
    Rt = truth()[0]
    print(f"\n4. The joint estimate: cigar, one reading per step, {n_envs} episodes × {steps} "
          "steps, Nano17; rotation error against the true pose at the end (rad)")
    print(f"(the env's own step: {1e3 * env_cost / steps:.1f} ms for the {n_envs} sub-envs)")
    print("| estimate | median | mean | max | updates | ms per step (all rows) |")
    print("|---|---|---|---|---|---|")
    e0 = rotation_angle_between(s.pose.R, Rt)
    print(f"| dead reckoning | {np.median(e0):.3f} | {e0.mean():.3f} | {e0.max():.3f} | 0 | |")
    for k, e in est.items():
        err = rotation_angle_between(e.R, Rt)
        print(f"| {k} | {np.median(err):.3f} | {err.mean():.3f} | {err.max():.3f} | "
              f"{e.corrections.sum()} | {1e3 * cost[k] / steps:.1f} |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--envs", type=int, default=8, help="episodes (parts 2–3)")
    ap.add_argument("--steps", type=int, default=100, help="steps per episode")
    args = ap.parse_args()
    degree_floor()
    samples_and_lambda(1 / DT, "one reading per step", args.envs, args.steps)
    samples_and_lambda(200 / 3, "66.7 Hz (the default)", args.envs, args.steps)
    joint(args.envs, args.steps)


if __name__ == "__main__":
    main()
