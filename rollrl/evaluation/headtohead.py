"""Head-to-head evaluation: every contender through the same loop on the same seeded suite.

For each contender and each episode i of the suite: ``env.reset(seed, options)`` with the
suite's episode i, then ``predict`` → ``env.step`` until the episode ends, through
:func:`rollrl.evaluation.episodes.run_episodes` (the loop training's periodic evaluation runs
too).  Recorded per episode (:class:`~rollrl.evaluation.episodes.EpisodeRecord`): success,
final error (the orientation error in rad, PolyRoll's task distance in m), plate travel (m),
steps, return, wall time per decision (ms) and per episode (s).  Summaries: success rate,
medians, and the 90th percentile error.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import rollrl  # noqa: F401  (registers the envs)
from rollrl.envs.plate_roll import PlateRollConfig
from rollrl.envs.sensing_estimate import SensingConfig
from rollrl.envs.task import EnvConfig
from rollrl.evaluation.contenders import make_contender, spec
from rollrl.evaluation.episodes import EpisodeRecord, run_episodes
from rollrl.evaluation.output import write_output_folder
from rollrl.evaluation.suites import Suite

CSV_COLUMNS = ("contender", "episode", "object", "initial_orientation", "goal_orientation",
               "success", "final_error", "plate_travel", "steps", "decision_ms",
               "decision_ms_max", "episode_s", "end")
"""The columns of ``episodes.csv`` (orientations as "w x y z")."""


def summarize(records: list[EpisodeRecord]) -> dict[str, float]:
    """The table row of a contender."""
    a = lambda key: np.array([getattr(r, key) for r in records], dtype=float)  # noqa: E731
    return {
        "success_rate": float(a("success").mean()),
        "final_error_median": float(np.median(a("final_error"))),
        "final_error_p90": float(np.percentile(a("final_error"), 90)),
        "plate_travel_median": float(np.median(a("plate_travel"))),
        "steps_median": float(np.median(a("steps"))),
        "decision_time_ms_median": float(np.median(a("decision_ms"))),
        "decision_time_ms_max_median": float(np.median(a("decision_ms_max"))),
        "episode_time_s_median": float(np.median(a("episode_s"))),
        "episodes": len(records),
        **({"per_body": per_body(records)} if any(r.object for r in records) else {}),
    }


def contender_config(suite: Suite, contender: str, own: EnvConfig | None = None) -> EnvConfig:
    """The typed env config a contender runs the suite's episodes in.

    The suite's config over ``own`` (a checkpoint's own env config,
    :meth:`~rollrl.evaluation.suites.Suite.env_config`).  The agent sees what it was trained
    on; a planner or baseline drives the plates alone (a residual agent's in-env planner is
    dropped), a privileged one sees the truth, and one on the reconstruction plans on the
    reconstructor's default degree (not the agent's observed ``shape_degree``).
    """
    config = suite.env_config(own)
    if spec(contender).name == "agent":
        return config
    if hasattr(config, "planner"):
        config = replace(config, planner=None, residual=False)
    if isinstance(config, PlateRollConfig):
        if spec(contender).privileged:
            config = replace(config, observation=replace(config.observation, privileged=True))
        # shape_degree is the agent's observation (the headline observes the size only); a
        # planner on the reconstruction plans on the reconstructor's default degree.
        config = replace(config, sensing=replace(config.sensing,
                                                 shape_degree=SensingConfig.shape_degree))
    return config


class SuiteEpisodes:
    """The suite's episodes 0, 1, … in one env, as a vector env of one sub-env.

    The interface of :func:`~rollrl.evaluation.episodes.run_episodes` (SB3's ``VecEnv``
    convention): ``reset`` starts episode 0 with the suite's (seed, options), and the step that
    ends episode i starts episode i + 1 (up to ``episodes``).  Episodes below
    ``record_episodes`` go to ``recorder``; with a list ``video`` the frames [T, H, W, 3] of
    each of the first ``video_episodes`` episodes are appended to it.
    """

    num_envs = 1

    def __init__(self, env, suite: Suite, episodes: int, n_objects: int | None, *,
                 recorder=None, record_episodes: int = 0, name: str = "",
                 video: list | None = None, video_episodes: int = 1):
        self.env, self.suite, self.episodes, self.n_objects = env, suite, episodes, n_objects
        self.recorder, self.record_episodes, self.name = recorder, record_episodes, name
        self.video, self.video_episodes = video, video_episodes
        self.i = 0
        self.reset_infos: list = [None]

    def reset(self) -> np.ndarray:
        """Start episode 0; its observation as a batch of one."""
        self.i = 0
        return self._start()

    def _start(self) -> np.ndarray:
        reset_seed, options = self.suite.episode(self.i, self.n_objects)
        obs, info = self.env.reset(seed=reset_seed, options=options)
        self.reset_infos = [info]
        self.recording = self.recorder is not None and self.i < self.record_episodes
        if self.recording:
            _start_recording(self.recorder, self.env, info, self.name, self.i)
        self.frames = ([self.env.render()] if self.video is not None
                       and self.i < self.video_episodes else None)
        self.steps = 0
        return np.asarray(obs)[None]

    def step(self, actions):
        """Step with ``actions[0]``; (obs [1, ...], rewards [1], dones [1], infos [1])."""
        obs, reward, terminated, truncated, info = self.env.step(actions[0])
        self.steps += 1
        if self.recording:
            _record_step(self.recorder, self.env, info, self.steps)
        if self.frames is not None:
            self.frames.append(self.env.render())
        done = bool(terminated or truncated)
        info = {**info, "TimeLimit.truncated": bool(truncated and not terminated)}
        if done:
            info["terminal_observation"] = obs
            if self.frames is not None:
                self.video.append(np.stack(self.frames))
            self.i += 1
            if self.i < self.episodes:
                obs = self._start()[0]
        return np.asarray(obs)[None], np.array([float(reward)]), np.array([done]), [info]


def run_contender(
    name: str,
    suite: Suite,
    episodes: int,
    own: EnvConfig | None = None,
    agent=None,
    seed: int = 0,
    recorder=None,
    record_episodes: int = 0,
    progress: bool = True,
    deterministic: bool = True,
    video: list | None = None,
    video_episodes: int = 1,
) -> list[EpisodeRecord]:
    """Run one contender on the first ``episodes`` episodes of the suite.

    The env is :func:`contender_config` of the suite over ``own``, a checkpoint's own typed env
    config (None: the env's defaults).
    The episodes run through :func:`~rollrl.evaluation.episodes.run_episodes` (the loop of
    training's periodic evaluation) over :class:`SuiteEpisodes`.  ``deterministic=False``
    samples the agent's actions from its policy distribution (torch's generator seeded with
    ``seed`` first, so a run is reproducible); planners and baselines ignore it.  With a list
    ``video``, the env renders (``render_mode="rgb_array"``) and the frames [T, H, W, 3] of
    each of the first ``video_episodes`` episodes are appended to it.
    """
    render = {"render_mode": "rgb_array"} if video is not None else {}
    env = gym.make(suite.env_id, config=contender_config(suite, name, own), **render)
    if not deterministic and spec(name).name == "agent":
        import torch

        torch.manual_seed(seed)
    u = env.unwrapped
    core = getattr(u, "core", None)
    if core is not None and core.objects_named:  # a set of bodies (PlateRoll)
        n_objects = len(core.objects)
    else:  # PolyRoll's parts; None for the sphere
        n_objects = len(u.objects) if hasattr(u, "objects") else None
    objects = core.objects if core is not None else getattr(u, "objects", None)
    names = None if objects is None else [o.name for o in objects]
    policy = make_contender(name, env, agent=agent, seed=seed)

    def predict(obs, state, episode_start):
        # One observation, not a batch; a new episode starts with no memory.
        action, state = policy.predict(
            obs[0], state=None if episode_start[0] else state, episode_start=episode_start,
            deterministic=deterministic)
        return [action], state

    source = SuiteEpisodes(env, suite, episodes, n_objects, recorder=recorder,
                           record_episodes=record_episodes, name=name, video=video,
                           video_episodes=video_episodes)
    try:
        with tqdm(total=episodes, desc=name, disable=not progress, leave=False) as bar:
            return run_episodes(predict, source, episodes, object_names=names,
                                progress=bar.update)
    finally:
        env.close()


def _start_recording(recorder, env, info, name, i):
    from rollrl.geometry.mesh import surface_mesh

    core = env.unwrapped.core
    obj = (
        core.objects[int(core.physics.object_index[0])]
        if hasattr(core.physics, "object_index")
        else core.objects[0]
    )
    recorder.start_episode(
        surface_mesh(obj.surface, 3), info["goal_orientation"], label=f"{name}/episode_{i}"
    )


def _record_step(recorder, env, info, step):
    core = env.unwrapped.core
    c_top, c_bot = core.physics.contacts()
    recorder.log_step(
        step,
        step * core.task.dt,
        info["orientation"],
        info["object_position"],
        core.physics.plate_position()[0],
        [c_top[0], c_bot[0]],
        info["orientation_error"],
    )


def per_body(records: list[EpisodeRecord]) -> dict[str, dict[str, float]]:
    """Success rate, median final error and episodes of each body (in first-seen order)."""
    out: dict[str, dict[str, float]] = {}
    for name in dict.fromkeys(r.object for r in records):
        rs = [r for r in records if r.object == name]
        out[name] = {
            "success_rate": float(np.mean([r.success for r in rs])),
            "final_error_median": float(np.median([r.final_error for r in rs])),
            "episodes": len(rs),
        }
    return out


def episodes_csv(records: dict[str, list[EpisodeRecord]]) -> str:
    """Every episode of every contender as CSV text (columns :data:`CSV_COLUMNS`)."""
    import csv
    import io

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for name, recs in records.items():
        for i, r in enumerate(recs):
            w.writerow([
                name, i, r.object, " ".join(f"{x:.17g}" for x in r.initial_orientation),
                " ".join(f"{x:.17g}" for x in r.goal_orientation), int(r.success),
                f"{r.final_error:.17g}", f"{r.plate_travel:.17g}", r.steps,
                f"{r.decision_ms:.6g}", f"{r.decision_ms_max:.6g}", f"{r.episode_s:.6g}", r.end,
            ])
    return buf.getvalue()


def per_body_table(results: dict) -> str:
    """The per-body table (success and median error per contender and body), markdown."""
    names = [n for n, r in results["contenders"].items() if "per_body" in r]
    if not names:
        return ""
    bodies = list(dict.fromkeys(b for n in names for b in results["contenders"][n]["per_body"]))
    unit = results.get("error_unit", "rad")
    lines = ["", f"Per body (success / median final error, {unit}):", "",
             "| body | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for b in bodies:
        cells = []
        for n in names:
            r = results["contenders"][n]["per_body"].get(b)
            cells.append("–" if r is None else
                         f"{r['success_rate']:.2f} / {r['final_error_median']:.3g}")
        lines.append(f"| {b} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


PER_BODY_ROWS = 64
"""Suites with at most this many bodies get the per-body table in results.md (object files
always)."""


def per_family_table(results: dict) -> str:
    """Success per body family (the name's part before its first "/"), markdown.

    "" if the bodies have no family (object files) or there is only one family.
    """
    names = [n for n, r in results["contenders"].items() if "per_body" in r]
    if not names:
        return ""
    first = results["contenders"][names[0]]["per_body"]
    if not all("/" in b for b in first):
        return ""
    families = list(dict.fromkeys(b.split("/")[0] for b in first))
    if len(families) < 2:
        return ""
    lines = ["", "Per family (success rate, episodes weighted; bodies):", "",
             "| family | bodies | " + " | ".join(names) + " |",
             "|---|---|" + "---|" * len(names)]
    for fam in families:
        cells = []
        for n in names:
            rows = [r for b, r in results["contenders"][n]["per_body"].items()
                    if b.split("/")[0] == fam]
            eps = sum(r["episodes"] for r in rows)
            cells.append(f"{sum(r['success_rate'] * r['episodes'] for r in rows) / eps:.3f}")
        count = sum(1 for b in first if b.split("/")[0] == fam)
        lines.append(f"| {fam} | {count} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def markdown_table(results: dict) -> str:
    """The results as a markdown table."""
    unit = results.get("error_unit", "rad")
    actions = "" if results.get("deterministic", True) else (
        f"; the agent's actions sampled from its policy (seed {results.get('seed', 0)})")
    lines = [
        f"Suite `{results['suite']}` ({results['episodes']} episodes): {results['description']}"
        f"{actions}",
        "",
        f"| contender | success | final error median ({unit}) | p90 ({unit}) | plate travel "
        "median (m)"
        " | steps median | decision ms (mean per step) | slowest decision ms | episode s |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in results["contenders"].items():
        lines.append(
            f"| {name} | {r['success_rate']:.3f} | {r['final_error_median']:.3g} | "
            f"{r['final_error_p90']:.3g} | {r['plate_travel_median']:.3f} | "
            f"{r['steps_median']:.0f} | {r['decision_time_ms_median']:.3g} | "
            f"{r['decision_time_ms_max_median']:.3g} | {r['episode_time_s_median']:.3g} |"
        )
    table = "\n".join(lines) + "\n" + per_family_table(results)
    bodies = {b for r in results["contenders"].values() for b in r.get("per_body", {})}
    if results.get("objects") or len(bodies) <= PER_BODY_ROWS:
        table += per_body_table(results)
    return table


def plot_results(results: dict, records: dict[str, list[EpisodeRecord]], path: Path) -> None:
    """Success rates and the distribution of final errors, side by side."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(results["contenders"])
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    rates = [results["contenders"][n]["success_rate"] for n in names]
    ax1.bar(range(len(names)), rates, color="tab:blue")
    ax1.set_xticks(range(len(names)), names, rotation=30, ha="right")
    ax1.set_ylim(0, 1.05)
    ax1.set_ylabel("success rate")
    ax1.set_title(f"{results['suite']}: success")
    for name in names:
        err = np.sort([r.final_error for r in records[name]])
        ax2.step(
            np.maximum(err, 1e-9), np.arange(1, len(err) + 1) / len(err), where="post", label=name
        )
    ax2.axvline(results["success_threshold"], color="k", ls=":", lw=1, label="threshold")
    ax2.set_xscale("log")
    ax2.set_xlabel(results.get("error_label", "final orientation error (rad)"))
    ax2.set_ylabel("fraction of episodes ≤ error")
    ax2.set_title("final error distribution")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_results(out: Path, results: dict, records: dict[str, list[EpisodeRecord]]) -> Path:
    """results.json, results.md, results.png, episodes.json and episodes.csv into ``out``.

    Written whole or not at all: ``out`` must be absent, empty or a previous output of
    eval.py, and is replaced atomically (:func:`~rollrl.evaluation.output.write_output_folder`,
    which also writes the manifest).

    Raises:
        InvalidInputError: ``out`` holds files eval.py did not write, or cannot be written.
    """

    def write(folder: Path) -> None:
        (folder / "results.json").write_text(json.dumps(results, indent=2))
        (folder / "results.md").write_text(markdown_table(results))
        plot_results(results, records, folder / "results.png")
        episodes = {n: [r.__dict__ for r in recs] for n, recs in records.items()}
        (folder / "episodes.json").write_text(json.dumps(episodes))
        (folder / "episodes.csv").write_text(episodes_csv(records))

    return write_output_folder(out, write)
