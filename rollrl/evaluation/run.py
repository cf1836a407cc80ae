"""``eval.py``'s work: a checkpoint and/or planners on a suite, written as results."""

from __future__ import annotations

from pathlib import Path

from rollrl._validation import integer
from rollrl.envs.task import TaskConfig
from rollrl.errors import InvalidInputError
from rollrl.evaluation.contenders import spec
from rollrl.evaluation.headtohead import run_contender, summarize, write_results
from rollrl.evaluation.output import check_output_folder, check_rerun_path
from rollrl.evaluation.suites import COMPATIBLE_ENVS, get_suite, object_suite

VIDEO_MARKER = ".rollrl-eval-videos"
"""The file that marks a folder of eval.py's videos (so a later --video may replace them)."""


def check_video_folder(folder: Path) -> None:
    """Refuse a ``--video`` folder that holds files eval.py did not write (before any work).

    A new or empty folder, or one marked by :data:`VIDEO_MARKER` whose files are all videos,
    may be written; its videos of the same names are then replaced.
    """
    if not folder.exists():
        return
    files = sorted(p.name for p in folder.iterdir())
    ours = (VIDEO_MARKER in files and all(
        n == VIDEO_MARKER or n.endswith((".mp4", ".gif")) for n in files))
    if files and not ours:
        shown = ", ".join(files[:5]) + (", ..." if len(files) > 5 else "")
        raise InvalidInputError(
            f"--video {str(folder)!r} holds files eval.py did not write ({shown}); choose a "
            "new or empty folder")


def write_videos(folder: Path, videos: dict[str, list], fps: float) -> list[Path]:
    """Each contender's episodes as mp4, and their first episodes side by side (mp4 + GIF)."""
    from rollrl.viz.video import side_by_side, write_gif, write_mp4

    folder.mkdir(parents=True, exist_ok=True)
    (folder / VIDEO_MARKER).touch()
    out = []
    for name, episodes in videos.items():
        for i, frames in enumerate(episodes):
            out.append(write_mp4(frames, folder / f"{name}-episode{i}.mp4", fps))
    names = [n for n, eps in videos.items() if eps]
    if names:
        both = side_by_side([videos[n][0] for n in names], labels=names)
        out.append(write_mp4(both, folder / "side_by_side.mp4", fps))
        out.append(write_gif(both, folder / "side_by_side.gif", fps, max_width=720))
    return out


def evaluate(
    checkpoint: str | Path | None = None,
    suite: str | None = None,
    compare: list[str] | None = None,
    episodes: int | None = None,
    out: str | Path | None = None,
    rerun: str | Path | None = None,
    best: bool = False,
    seed: int = 0,
    progress: bool = True,
    stochastic: bool = False,
    objects: str | Path | None = None,
    video: str | Path | None = None,
    video_episodes: int = 1,
    env: dict | None = None,
) -> tuple[dict, Path]:
    """Run the contenders on a suite and write results.json, results.md, results.png.

    Args:
        checkpoint: a run folder; its agent is the contender ``agent``.
        suite: suite name; default the checkpoint config's ``eval.suite`` (or plateball-test).
        compare: other contenders; default the config's ``eval.compare``.
        episodes: episodes of the suite (≥ 1); default the config's ``eval.episodes`` on the
            config's suite, the suite's own number on any other.
        out: output folder; default ``CHECKPOINT/eval-SUITE`` or ``results/SUITE``.  It must
            be absent, empty or a previous output of eval.py, which is replaced whole
            (:mod:`rollrl.evaluation.output`); anything else is refused before any work.
        rerun: write the first episode of each contender to this .rrd file (new, or an
            existing rerun recording, which is replaced).
        best: evaluate the best periodic-evaluation weights of the checkpoint.
        seed: seed of random contenders and planners (and of the agent's sampled actions).
        progress: progress bars.
        stochastic: sample the agent's actions from its policy instead of taking the mean
            (SB3's ``deterministic=False``; reproducible with ``seed``).
        objects: an object file (:mod:`rollrl.envs.object_files`): the suite's tasks (time
            limit, tolerance, goals, seeds) on these bodies instead of its own, episode i on
            body i mod n; results.md gets a per-body table.  Default out:
            ``CHECKPOINT/eval-SUITE-FILESTEM``.
        video: a folder for videos of the first ``video_episodes`` episode(s):
            ``CONTENDER-episodeI.mp4`` for each contender, and ``side_by_side.mp4`` /
            ``side_by_side.gif`` of every contender's first episode (same task, side by side).
        video_episodes: how many episodes of each contender ``video`` records (≥ 1).
        env: flat env arguments that replace the checkpoint's own (or the suite's) for every
            contender, e.g. ``{"max_lift_change": 0.03}``; the suite's pinned (task) fields are
            refused (:meth:`~rollrl.evaluation.suites.Suite.override`).  Recorded in
            results.json as ``env_overrides``.

    Returns:
        (results dict, output folder).

    Raises:
        InvalidInputError: a bad argument, an output folder or recording that may not be
            written (checked before any episode runs).
        RunError: a missing, incomplete or corrupt checkpoint (the message names the file).
    """
    if episodes is not None:
        episodes = integer("episodes", episodes, 1)
    seed = integer("seed", seed, 0)
    if out is not None:
        out = check_output_folder(out)
    agent = None
    own = None  # the checkpoint's own typed env config
    if checkpoint is not None:
        from rollrl.training.checkpoint import load_agent

        agent = load_agent(checkpoint, best=best)
        cfg = agent.config
        if suite is None or suite == cfg.eval.suite:  # the config's episodes are for its suite
            episodes = cfg.eval.episodes if episodes is None else episodes
        suite = suite or cfg.eval.suite
        compare = cfg.eval.compare if compare is None else compare
        own = cfg.env.config
    if suite is None:
        suite = "plateball-test"
    s = get_suite(suite)
    if objects is not None:
        s = object_suite(s, objects)
    if agent is not None and s.env_id not in COMPATIBLE_ENVS.get(
        agent.config.env.id, (agent.config.env.id,)
    ):
        raise InvalidInputError(
            f"the checkpoint was trained on {agent.config.env.id}, suite {s.name!r} is for "
            f"{s.env_id}: choose a suite of that env"
        )
    names = (["agent"] if agent is not None else []) + [c for c in (compare or []) if c != "agent"]
    if not names:
        raise InvalidInputError("nothing to evaluate: give --checkpoint and/or --compare NAMES")
    for n in names:
        spec(n)  # unknown names fail before any work
    if env:
        own = s.override(own, env)
    episodes = s.episodes if episodes is None else episodes
    if out is None and checkpoint and Path(checkpoint).parent.name == "checkpoints":
        raise InvalidInputError(
            f"--checkpoint {checkpoint} is a training checkpoint: give --out DIR (eval.py "
            "writes nothing into a run's checkpoints)")
    if out is None:
        out = Path(checkpoint) / f"eval-{s.name}" if checkpoint else Path("results") / s.name
    out = check_output_folder(out)
    recorder = None
    if rerun is not None and not s.recordable:
        raise InvalidInputError(f"--rerun: episodes of suite {s.name!r} cannot be recorded")
    if rerun is not None:
        from rollrl.viz import RolloutRecorder

        rerun = check_rerun_path(rerun, out)
    if video is not None:
        from rollrl.viz.video import _target

        _target(Path(video) / "side_by_side.mp4")  # an unwritable folder fails before any work
        check_video_folder(Path(video))
        if Path(video).resolve().is_relative_to(Path(out).resolve()):
            raise InvalidInputError(
                f"--video {str(video)!r} lies inside the output folder {str(out)!r}, which "
                "eval.py replaces as a whole: choose a folder beside it")
        if isinstance(video_episodes, bool) or not isinstance(video_episodes, int) \
                or video_episodes < 1:
            raise InvalidInputError(f"video_episodes must be an integer ≥ 1, got "
                                    f"{video_episodes!r}")
    videos: dict[str, list] = {}
    records = {}
    try:
        if rerun is not None:
            recorder = RolloutRecorder(rerun)
        for name in names:
            records[name] = run_contender(
                name,
                s,
                episodes,
                own,
                agent=agent,
                seed=seed,
                recorder=recorder,
                record_episodes=1,
                progress=progress,
                deterministic=not stochastic,
                video=videos.setdefault(name, []) if video is not None else None,
                video_episodes=video_episodes,
            )
    except BaseException:  # an error or Ctrl-C: no half-written recording is left behind
        if recorder is not None:
            recorder.discard()
        raise
    if recorder is not None:
        recorder.close()
    task = s.env_config(own).task
    threshold = float(task.success_threshold)
    if video is not None:
        write_videos(Path(video), videos, fps=1.0 / float(getattr(task, "dt", TaskConfig.dt)))
    results = {
        "suite": s.name,
        "description": s.description,
        "env_id": s.env_id,
        "episodes": episodes,
        "success_threshold": threshold,
        "error_unit": s.error_unit,
        "error_label": f"final {s.error_key.removeprefix('final_').replace('_', ' ')} "
        f"({s.error_unit})",
        "checkpoint": str(checkpoint) if checkpoint else None,
        "deterministic": not stochastic,
        "seed": seed,
        "contenders": {n: summarize(r) for n, r in records.items()},
        "objects": str(objects) if objects is not None else None,
        "env_overrides": dict(env) if env else {},
    }
    return results, write_results(out, results, records)
