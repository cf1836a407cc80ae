"""PPO training throughput (env-steps/s) and where its time goes: env stepping, policy, update.

Run:  PYTHONPATH=. .venv/bin/python benchmarks/bench_train.py [--configs configs/plateball.yaml
      configs/plateroll_mixed.yaml configs/plateroll_wide.yaml] [--warmup 1] [--rollouts 3]

Each config goes through the runner's own path (:func:`rollrl.training.config.load_config`,
:func:`~rollrl.training.config.with_overrides` for ``total_timesteps``,
:func:`~rollrl.training.runner.make_training_env` with its VecNormalize,
:func:`~rollrl.training.runner.build_model`, ``model.learn``) with what a run adds on top left
out: no periodic evaluation, no checkpoints, no TensorBoard, no run folder (nothing is
written).  ``total_timesteps`` is (warm-up + measured) rollouts of ``n_envs × n_steps`` steps
(128 × 64 = 8,192 with the base config); the first ``--warmup`` rollouts and their updates are
not counted (compilation, caches, the first resets).  Per measured rollout the script times:

- ``env``: the vector env's ``step`` (physics, sensing, reward, auto-reset, VecNormalize);
- ``policy``: the rest of ``collect_rollouts`` (the policy's forward pass, the rollout buffer,
  callbacks, GAE);
- ``update``: ``PPO.train`` (``n_epochs`` passes of minibatch gradient steps).

and prints env-steps/s over the whole (collect + update), each share, and each config's rate
as a fraction of the first config's (PlateBall by default: the in-process baseline).  The
configs run one after another in this process, each for the same number of rollouts, so
compare them within one run; one thread (BLAS pinned, ``train.torch_threads`` as configured).
"""

from __future__ import annotations

import argparse
import os
import time

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import numpy as np  # noqa: E402
import torch  # noqa: E402

from rollrl.training.config import load_config, with_overrides  # noqa: E402
from rollrl.training.runner import build_model, make_training_env  # noqa: E402

DEFAULT_CONFIGS = ["configs/plateball.yaml", "configs/plateroll_mixed.yaml",
                   "configs/plateroll_wide.yaml"]


def _timed(fn, totals: dict, key: str):
    """``fn`` wrapped so that its wall time is added to ``totals[key]``."""
    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            totals[key] += time.perf_counter() - t0
    return wrapper


def measure(config: str, warmup: int, rollouts: int) -> dict:
    """Train ``warmup + rollouts`` rollouts of a config; timings of the last ``rollouts``.

    Returns:
        dict with ``steps`` (measured env steps) and the summed seconds ``env``, ``collect``
        (the whole ``collect_rollouts``, env included) and ``update``, and ``per_rollout``
        (env, collect, update) seconds of each measured rollout.
    """
    cfg = load_config(config)
    per = cfg.train.n_envs * cfg.ppo.n_steps
    cfg = with_overrides(cfg, total_timesteps=(warmup + rollouts) * per)
    torch.set_num_threads(cfg.train.torch_threads)
    venv = make_training_env(cfg, seed=cfg.train.seed)
    model = build_model(cfg, venv, tb_dir=None)
    totals = {"env": 0.0, "collect": 0.0, "update": 0.0}
    rows: list[tuple[float, float, float]] = []
    last = dict(totals)

    model.env.step = _timed(model.env.step, totals, "env")
    collect = _timed(model.collect_rollouts, totals, "collect")
    update = _timed(model.train, totals, "update")

    def train_and_record():
        update()
        rows.append(tuple(totals[k] - last[k] for k in ("env", "collect", "update")))
        last.update(totals)

    model.collect_rollouts = collect
    model.train = train_and_record
    model.learn(total_timesteps=cfg.train.total_timesteps)
    venv.close()
    if len(rows) != warmup + rollouts:
        raise RuntimeError(f"{config}: expected {warmup + rollouts} updates, got {len(rows)}")
    m = np.array(rows[warmup:])
    return {"steps": rollouts * per, "env": m[:, 0].sum(), "collect": m[:, 1].sum(),
            "update": m[:, 2].sum(), "per_rollout": m, "n_envs": cfg.train.n_envs,
            "env_id": cfg.env.id, "object_set": cfg.env.kwargs.get("object_set", "-")}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--configs", nargs="+", default=DEFAULT_CONFIGS,
                   help="configs to measure; the first is the baseline of the ratio column")
    p.add_argument("--warmup", type=int, default=1, help="rollouts (and updates) not counted")
    p.add_argument("--rollouts", type=int, default=3, help="measured rollouts per config")
    args = p.parse_args(argv)
    if args.warmup < 0 or args.rollouts < 1:
        raise SystemExit(f"--warmup must be ≥ 0 and --rollouts ≥ 1, got {args.warmup}, "
                         f"{args.rollouts}")
    results = {}
    for c in args.configs:
        t0 = time.perf_counter()
        results[c] = measure(c, args.warmup, args.rollouts)
        print(f"# {c}: {time.perf_counter() - t0:.1f} s wall incl. warm-up", flush=True)
    print(f"\nPPO throughput, {args.rollouts} measured rollouts after {args.warmup} warm-up; "
          f"env-steps/s over collect + update; shares of that time")
    print(f"{'config':<30} {'env':<22} {'n_envs':>6} {'steps/s':>9} {'env %':>6} "
          f"{'policy %':>8} {'update %':>8} {'env-only/s':>10} {'vs first':>8}")
    base = None
    for c, r in results.items():
        total = r["collect"] + r["update"]
        rate = r["steps"] / total
        base = base or rate
        env_name = f"{r['env_id'].split('/')[-1]} {r['object_set']}"
        print(f"{os.path.basename(c):<30} {env_name:<22} {r['n_envs']:>6} {rate:>9,.0f} "
              f"{100 * r['env'] / total:>5.1f}% {100 * (r['collect'] - r['env']) / total:>7.1f}% "
              f"{100 * r['update'] / total:>7.1f}% {r['steps'] / r['env']:>10,.0f} "
              f"{rate / base:>7.3f}×")
    print("\nper measured rollout, seconds (env / collect / update):")
    for c, r in results.items():
        cells = ", ".join(f"{e:.2f}/{co:.2f}/{u:.2f}" for e, co, u in r["per_rollout"])
        print(f"  {os.path.basename(c)}: {cells}")


if __name__ == "__main__":
    main()
