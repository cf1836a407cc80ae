"""Evaluate checkpoints and planners head-to-head on seeded suites.

Example: ``python eval.py --checkpoint runs/quickstart-seed0``.

Thin entry point; everything lives in :mod:`rollrl.evaluation`.
"""

from __future__ import annotations

import argparse
import os
import sys


def main(argv: list[str] | None = None) -> int:
    """Parse arguments, evaluate, print the table; returns the exit code.

    Exit codes: 0 done, 2 a bad argument or input (one line on stderr), 130 interrupted
    (Ctrl-C; nothing is written and an existing output folder is left as it was).
    """
    try:
        return _main(argv)
    except KeyboardInterrupt:
        print("eval.py: interrupted; no results written (an existing --out is unchanged)",
              file=sys.stderr)
        return 130


def _main(argv: list[str] | None) -> int:
    from rollrl.evaluation import CONTENDERS, SUITES

    suites = "\n".join(f"  {n}: {s.description}" for n, s in SUITES.items())
    parser = argparse.ArgumentParser(
        description=(
            "Run a trained checkpoint and/or analytic contenders through the same loop on the "
            "same seeded task suite; write results.json, results.md (table), results.png "
            "(success and error distribution), episodes.json, episodes.csv and "
            "eval-manifest.json into a new folder, or replace a previous output of eval.py "
            "whole (a folder holding anything else is refused: eval.py never deletes a file it "
            "did not write)."
        ),
        epilog=f"suites:\n{suites}\ncontenders: {', '.join(CONTENDERS)}",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--checkpoint",
        metavar="DIR",
        help="a run folder written by train.py, or one of its training checkpoints "
        "RUN/checkpoints/step_N (the policy after N steps; needs --out)",
    )
    parser.add_argument(
        "--episodes",
        type=int,
        help="episodes (default: the config's eval.episodes on its own suite, else the suite's)",
    )
    parser.add_argument("--suite", help="task suite (default: the checkpoint config's)")
    parser.add_argument(
        "--compare",
        nargs="*",
        metavar="NAME",
        help="contenders beside the agent (default: the config's eval.compare)",
    )
    parser.add_argument(
        "--out",
        metavar="DIR",
        help="output folder: new, empty or a previous eval.py output (default: "
        "CHECKPOINT/eval-SUITE, or results/SUITE without --checkpoint)",
    )
    parser.add_argument(
        "--rerun",
        metavar="FILE.rrd",
        help="record the first episode of each contender for the rerun viewer (a new file, or "
        "an existing recording to replace; not inside --out)",
    )
    parser.add_argument("--best", action="store_true", help="use the best periodic-eval weights")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of random contenders/planners and of --stochastic actions")
    parser.add_argument(
        "--stochastic",
        action="store_true",
        help="sample the agent's actions from its policy (default: its mean action)",
    )
    parser.add_argument(
        "--objects",
        metavar="FILE.yaml",
        help="evaluate on your own bodies (an object file: ellipsoids, superellipsoids, "
        "harmonics or meshes; see examples/objects/objects.yaml) with the suite's tasks; "
        "results.md gets a per-body table",
    )
    parser.add_argument(
        "--video",
        metavar="DIR",
        help="write mp4 videos of each contender's first episode(s) to DIR, and all contenders' "
        "first episode side by side (side_by_side.mp4 and .gif); combines with --rerun",
    )
    parser.add_argument("--video-episodes", type=int, default=1, metavar="N",
                        help="episodes per contender in --video (default 1)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument("--env", action="append", default=[], metavar="KEY=VALUE",
                        help="an env argument replacing the checkpoint's own for every "
                             "contender (YAML value; repeatable), e.g. --env "
                             "max_lift_change=0.03; the suite's task fields are refused")
    args = parser.parse_args(argv)
    from rollrl.training.config import ConfigError, parse_assignment

    try:
        env = dict(parse_assignment(item, "--env", "KEY=VALUE, e.g. max_lift_change=0.03")
                   for item in args.env)
    except ConfigError as exc:
        parser.error(str(exc))

    from rollrl.errors import RollrlError
    from rollrl.evaluation import evaluate, markdown_table

    if args.checkpoint is None and not args.compare:
        parser.error("give --checkpoint DIR and/or --compare NAMES")
    try:
        results, out = evaluate(
            checkpoint=args.checkpoint,
            suite=args.suite,
            compare=args.compare,
            episodes=args.episodes,
            out=args.out,
            rerun=args.rerun,
            best=args.best,
            seed=args.seed,
            progress=not args.no_progress,
            stochastic=args.stochastic,
            objects=args.objects,
            video=args.video,
            video_episodes=args.video_episodes,
            env=env,
        )
    except RollrlError as exc:
        print(f"eval.py: error: {exc}", file=sys.stderr)
        return 2
    print(markdown_table(results))
    print(f"results: {out}/results.json, results.md, results.png, episodes.csv")
    if args.video:
        print(f"videos: {args.video}/side_by_side.mp4, side_by_side.gif and one mp4 per contender")
    return 0


if __name__ == "__main__":
    code = main()
    if code == 130:
        # Interrupted: the recording and any temporary output are deleted already and nothing
        # is left to write, so leave without the libraries' exit hooks.  rerun's (rerun_shutdown:
        # flush every recording stream, join its threads) is the one that waits on other
        # threads; a CI run once saw this path not end within 60 s (not reproduced in 290
        # tries on a loaded machine here).
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)
