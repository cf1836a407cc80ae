"""A PlateRoll checkpoint on `plateroll-test` under the legacy env and under today's defaults.

The legacy env is today's code with the settings of the env the committed agents were trained
on: one fixed CF4 step per control step (``step_tolerance=None``), one F/T reading per step
(``sensor_rate=1/dt``) and a noise-free sensor.  It reproduces the committed evaluations (the
committed PlateRoll agent: 0.880, the figure of its ``eval-plateroll-test``); the defaults
are the step-controlled truth, 10 readings per step and the Nano17 noise.

    .venv/bin/python benchmarks/eval_env_versions.py \
        --checkpoint checkpoints/ablations/plateroll-mixed-seed0

prints one JSON line per env version with the agent's summary (mean action).
"""

from __future__ import annotations

import argparse
import json

from rollrl.evaluation.headtohead import run_contender, summarize
from rollrl.evaluation.suites import get_suite
from rollrl.training.checkpoint import load_agent

LEGACY = {"step_tolerance": None, "sensor_rate": 1 / 0.15, "sensor_noise": "noise-free"}
"""The env arguments that give the env of the committed PlateRoll agents."""


def main() -> None:
    """Evaluate the checkpoint on both env versions and print their summaries."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoint", default="checkpoints/ablations/plateroll-mixed-seed0")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--versions", nargs="*", default=["legacy", "default"],
                        choices=["legacy", "default"])
    args = parser.parse_args()
    agent = load_agent(args.checkpoint)
    own = agent.config.env.config
    for version in args.versions:
        config = type(own).from_kwargs(own, **LEGACY) if version == "legacy" else own
        records = run_contender("agent", get_suite("plateroll-test"), args.episodes, config,
                                agent=agent, progress=False)
        summary = summarize(records)
        summary.pop("per_body", None)
        print(json.dumps({"version": version, "checkpoint": args.checkpoint, **summary}))


if __name__ == "__main__":
    main()
