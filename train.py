"""Train a PPO agent from a config: ``python train.py --config configs/quickstart.yaml``.

Thin entry point; everything lives in :mod:`rollrl.training`.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys


def main(argv: list[str] | None = None) -> int:
    """Parse arguments, train, print the run folder; returns the exit code."""
    parser = argparse.ArgumentParser(
        description=(
            "Train a PPO agent (stable-baselines3) on a rollrl environment from a YAML config. "
            "Writes a run folder OUT/NAME-seedS with the resolved config, the model "
            "(policy.pt, normalization.npz), metrics.csv, TensorBoard logs (tb/), checkpoints "
            "and metadata.json; while training it is named ….partial."
        ),
        epilog="Example: python train.py --config configs/quickstart.yaml --seed 1 --out runs",
    )
    parser.add_argument("--config", help="YAML experiment config (see configs/)")
    parser.add_argument("--seed", type=int, help="override train.seed")
    parser.add_argument("--out", default="runs", help="parent folder of the run (default: runs)")
    parser.add_argument("--resume", metavar="DIR", help="continue an interrupted run folder")
    parser.add_argument("--timesteps", type=int, help="override train.total_timesteps")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)

    from rollrl.errors import RollrlError
    from rollrl.training import load_config, train

    if not args.config and not args.resume:
        parser.error("give --config FILE (or --resume DIR)")
    try:
        cfg = load_config(args.config) if args.config else None
        if cfg is not None and (args.seed is not None or args.timesteps is not None):
            t = cfg.train
            t = dataclasses.replace(
                t,
                seed=t.seed if args.seed is None else args.seed,
                total_timesteps=t.total_timesteps if args.timesteps is None else args.timesteps,
            )
            cfg = cfg.replace(train=t)
        run = train(
            cfg,
            args.out,
            resume=args.resume,
            progress=not args.no_progress,
            command=" ".join(["python", "train.py", *(argv or sys.argv[1:])]),
        )
    except RollrlError as exc:
        print(f"train.py: error: {exc}", file=sys.stderr)
        return 2
    print(f"run folder: {run}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
