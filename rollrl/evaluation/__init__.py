"""Evaluation: seeded task suites, contenders (agents, planners, baselines), reports."""

from rollrl.evaluation.contenders import CONTENDERS, make_contender
from rollrl.evaluation.episodes import EpisodeRecord, run_episodes
from rollrl.evaluation.headtohead import (
    markdown_table,
    run_contender,
    summarize,
    write_results,
)
from rollrl.evaluation.run import evaluate
from rollrl.evaluation.suites import SUITES, Suite, get_suite

__all__ = [
    "CONTENDERS",
    "SUITES",
    "EpisodeRecord",
    "Suite",
    "evaluate",
    "get_suite",
    "make_contender",
    "markdown_table",
    "run_contender",
    "run_episodes",
    "summarize",
    "write_results",
]
