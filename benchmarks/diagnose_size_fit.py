"""How well the observed size (the fit's constant coefficient) tracks the true body, by fit degree.

The headline (``configs/plateroll.yaml``) fits the reconstruction at degree 0; ``plateroll_fit4``
fits at degree 4 and observes the same leading coefficient (``shape_observed_degree: 0``), and
trained a worse agent on plateroll-test-hard (docs/results.md, issue 13).  Is its size input
worse?  Both envs run the same bodies, starts and actions (a smooth random walk, seeded; the
truth does not depend on the fit), and the script prints, at chosen steps, the relative error
|c₀₀ − c₀₀(true)|/c₀₀(true) of the fit's constant against the true body's radial function and the
relative change of the observed constant over the last step (it moves at refits, every
``shape_every`` steps).

    PYTHONPATH=. .venv/bin/python benchmarks/diagnose_size_fit.py --envs 128 --steps 40
"""

from __future__ import annotations

import argparse

import numpy as np

from rollrl.envs import make_vec_env
from rollrl.training.config import load_config

VARIANTS = (("degree 0 (the headline)", {}),
            ("degree 4, its constant observed (plateroll_fit4.yaml)",
             {"shape_degree": 4, "shape_observed_degree": 0}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default="configs/plateroll.yaml", help="env settings to start from")
    ap.add_argument("--envs", type=int, default=128, help="sub-envs (bodies × starts)")
    ap.add_argument("--steps", type=int, default=40, help="control steps")
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args()
    if args.envs < 1 or args.steps < 2:
        raise SystemExit(f"--envs must be ≥ 1 and --steps ≥ 2, got {args.envs}, {args.steps}")
    shown = sorted({s for s in (1, 5, 10, 11, 20, 21, 30, 31, args.steps) if s <= args.steps})
    for name, extra in VARIANTS:
        kwargs = {**load_config(args.config).env.kwargs, **extra}
        venv = make_vec_env("rollrl/PlateRoll-v0", args.envs, seed=args.seed, **kwargs)
        core = venv.core
        venv.reset()
        rng = np.random.default_rng(args.seed)
        a = rng.uniform(-1, 1, (args.envs, 2))
        err, fits = [], []
        for _ in range(args.steps):
            a = np.clip(0.7 * a + 0.6 * rng.uniform(-1, 1, a.shape), -1, 1)
            _, _, done, _ = venv.step(a)
            true = np.array([core.objects[i].coefficients[0] for i in core.physics.object_index])
            fit = core.sensing.coefficients[:, 0].copy()
            e = np.abs(fit - true) / true
            e[done] = np.nan  # a reset row holds the next episode's body
            err.append(e)
            fits.append(np.where(done, np.nan, fit))
        err, fits = np.array(err), np.array(fits)
        change = np.abs(np.diff(fits, axis=0)) / fits[1:]
        print(name)
        for s in shown:
            line = (f"  step {s:3d}: |size error| median {np.nanmedian(err[s - 1]):.4f}, "
                    f"p90 {np.nanpercentile(err[s - 1], 90):.4f}")
            if s > 1:
                line += (f"; |change over the step| median {np.nanmedian(change[s - 2]):.4f}, "
                         f"p90 {np.nanpercentile(change[s - 2], 90):.4f}")
            print(line)


if __name__ == "__main__":
    main()
