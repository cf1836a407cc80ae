"""The one episode loop: a policy runs a fixed set of episodes and each becomes a record.

Training's periodic evaluation (:func:`rollrl.training.runner.evaluate_policy_batched`, on a
batched vector env of B sub-envs) and eval.py's head-to-head
(:func:`rollrl.evaluation.headtohead.run_contender`, the suite's episodes in one env) both run
:func:`run_episodes`, so what an episode's success, final error, plate travel, steps and
return are is written here once (:class:`EpisodeLog`).

The env is anything with SB3's ``VecEnv`` interface: ``num_envs``, ``reset() -> obs [B, ...]``
and ``step(actions) -> (obs [B, ...], rewards [B], dones [B] bool, infos)``, a finished
sub-env starting its next episode inside ``step`` (``infos[b]`` is then the last step's info,
``info["TimeLimit.truncated"]`` true when the time limit ended it), and ``reset_infos``
(the first info of each sub-env's current episode) where it has them.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

Predict = Callable[[np.ndarray, object, np.ndarray], tuple[object, object]]
"""``predict(obs [B, ...], state, episode_start [B] bool) -> (actions [B, ...], state)``: SB3's
``predict`` convention (the state is a recurrent policy's memory, None otherwise)."""

END_REASONS = ("success", "time-out", "singular")
"""The values of :attr:`EpisodeRecord.end`."""


@dataclass
class EpisodeRecord:
    """One finished episode."""

    success: bool
    """``info["is_success"]`` of its last step."""
    final_error: float
    """:func:`episode_error` of its last step (rad, or PolyRoll's task distance in m)."""
    plate_travel: float
    """``info["plate_travel"]`` of its last step (m)."""
    steps: int
    """Env steps it took."""
    decision_ms: float
    """Mean wall time of the policy's decisions (ms; a batched decision for all sub-envs)."""
    decision_ms_max: float
    """The slowest decision (ms)."""
    episode_s: float
    """Wall time from its first observation to the return of its last step (s); where the env
    starts the next episode inside that step (the module doc), that start is included."""
    errors: list[float] = field(default_factory=list)
    """:func:`episode_error` at the start (where the env gives reset infos) and after each step."""
    object: str = ""
    """The body's name (PlateRoll, PolyRoll), "" for the sphere."""
    initial_orientation: list[float] = field(default_factory=list)
    """q₀ = (w, x, y, z) of the episode's start (the plate envs)."""
    goal_orientation: list[float] = field(default_factory=list)
    """q_g = (w, x, y, z) of its goal (the plate envs)."""
    end: str = ""
    """How it ended: "success", "time-out" or "singular" (the singularity rule)."""
    episode_return: float = 0.0
    """Sum of its rewards."""


def episode_error(info: Mapping) -> float:
    """An info's task error (the one definition of an episode's final error).

    ``final_error`` where the env has it (PolyRoll's task distance D, m), else
    ``orientation_error`` (rad); NaN for an env with neither.
    """
    return float(info.get("final_error", info.get("orientation_error", np.nan)))


def end_reason(info: Mapping, terminated: bool) -> str:
    """How an episode ended (one of :data:`END_REASONS`)."""
    if info.get("is_success"):
        return "success"
    if terminated and info.get("singular", False):
        return "singular"
    return "time-out"


class EpisodeLog:
    """A running episode: its steps, rewards and decision times until it ends.

    Args:
        info: the first info of the episode (reset info), or None where the env gives none.
        object_names: the env's body names, indexed by ``info["object"]`` (None: no bodies).
    """

    def __init__(self, info: Mapping | None, object_names: Sequence[str] | None = None):
        self.object_names = object_names
        self.errors = [] if info is None else [episode_error(info)]
        info = info or {}
        self.initial_orientation = [float(x) for x in info.get("orientation", ())]
        self.goal_orientation = [float(x) for x in info.get("goal_orientation", ())]
        self.steps, self.episode_return = 0, 0.0
        self.decision_s, self.worst_s = 0.0, 0.0
        self.started = time.perf_counter()

    def step(self, reward: float, info: Mapping, decision_s: float) -> None:
        """One env step: its reward, its info and the decision time before it."""
        self.steps += 1
        self.episode_return += reward
        self.errors.append(episode_error(info))
        self.decision_s += decision_s
        self.worst_s = max(self.worst_s, decision_s)

    def finish(self, info: Mapping) -> EpisodeRecord:
        """The record of the episode that ``info`` (its last step's) ended."""
        terminated = not info.get("TimeLimit.truncated", False)
        name = ""
        if self.object_names is not None and "object" in info:
            name = str(self.object_names[int(info["object"])])
        return EpisodeRecord(
            success=bool(info.get("is_success", False)),
            final_error=episode_error(info),
            plate_travel=float(info.get("plate_travel", np.nan)),
            steps=self.steps,
            decision_ms=1e3 * self.decision_s / max(self.steps, 1),
            decision_ms_max=1e3 * self.worst_s,
            episode_s=time.perf_counter() - self.started,
            errors=self.errors,
            object=name,
            initial_orientation=self.initial_orientation,
            goal_orientation=self.goal_orientation,
            end=end_reason(info, terminated),
            episode_return=self.episode_return,
        )


def run_episodes(
    predict: Predict,
    venv,
    episodes: int,
    *,
    object_names: Sequence[str] | None = None,
    progress: Callable[[], None] | None = None,
) -> list[EpisodeRecord]:
    """Run ``predict`` on ``venv`` for ``episodes`` episodes, a fixed number per sub-env.

    Sub-env b contributes its first ⌊(episodes + b)/B⌋ episodes (as SB3's ``evaluate_policy``
    does), so the set of episodes does not depend on how long they take: keeping the first
    ``episodes`` to *finish* would favour short, successful ones.  With B = 1 these are simply
    the env's first ``episodes`` episodes.

    Args:
        predict: the policy (:data:`Predict`); ``episode_start`` is true at each sub-env's
            first step of an episode.
        venv: the env (module doc).
        episodes: how many episodes in all.
        object_names: the env's body names (for :attr:`EpisodeRecord.object`).
        progress: called once per recorded episode.

    Returns:
        The records, in the order the episodes finished.
    """
    obs = venv.reset()
    n = venv.num_envs
    targets = np.array([(episodes + b) // n for b in range(n)])
    counts = np.zeros(n, dtype=int)
    reset_infos = getattr(venv, "reset_infos", None)
    logs = [EpisodeLog(reset_infos[b] if reset_infos else None, object_names) for b in range(n)]
    state, episode_start = None, np.ones(n, dtype=bool)
    out: list[EpisodeRecord] = []
    while np.any(counts < targets):
        t0 = time.perf_counter()
        actions, state = predict(obs, state, episode_start)
        decision_s = time.perf_counter() - t0
        obs, rewards, dones, infos = venv.step(actions)
        episode_start = dones
        for b in np.flatnonzero(counts < targets):
            logs[b].step(float(rewards[b]), infos[b], decision_s)
        for b in np.flatnonzero(dones):
            if counts[b] < targets[b]:
                out.append(logs[b].finish(infos[b]))
                counts[b] += 1
                if progress is not None:
                    progress()
            reset_infos = getattr(venv, "reset_infos", None)
            logs[b] = EpisodeLog(reset_infos[b] if reset_infos else None, object_names)
    return out
