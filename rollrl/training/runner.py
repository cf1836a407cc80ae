"""Training PPO agents from configs: run folders, callbacks, checkpoints, resume.

A run folder (``OUT/NAME-seedS``) holds:

- ``config.yaml`` (the resolved config), ``command.txt``, ``metadata.json`` (package versions,
  seed, git revision, start/end time, status: running, interrupted, failed or complete, the
  resumes, the best evaluation);
- ``policy.pt`` (final network weights as a plain tensor state dict, loadable with
  ``torch.load(weights_only=True)``: no pickled code) and ``normalization.npz`` (observation
  running mean/var/count), ``best_policy.pt`` + ``best_normalization.npz`` (best periodic
  evaluation);
- ``metrics.csv`` (one row per evaluated step: the periodic evaluations, then the final one),
  ``tb/`` (TensorBoard);
- ``checkpoints/step_N/`` (:mod:`rollrl.training.state`: plain tensors, arrays and JSON for
  ``--resume``; nothing in a run folder is ever unpickled).

Life of a run folder (:mod:`rollrl.training.runfolder`): created as ``….partial`` (refused if
the run exists in any state, never deleted), locked by the process that trains in it, renamed
when the run is complete.  ``--resume`` continues a ``.partial`` from its latest checkpoint:
metrics.csv and the best model are cut back to that step, the PPO model is rebuilt from the
config and the checkpoint's states are loaded into it.

Evaluations and checkpoints happen at rollout boundaries (the first rollout start at or after
each multiple of ``eval_every`` / ``checkpoint_every``), in that order; after a checkpoint the
training envs are re-seeded from (seed, step) and reset.  A resume does the same reset, so a
run resumed from checkpoint N continues exactly as the uninterrupted run did after N (on the
CPU, same versions): the same metrics.csv and the same weights.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
import yaml
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, ProgressBarCallback
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from rollrl.evaluation.episodes import run_episodes
from rollrl.training.config import (
    ExperimentConfig,
    config_from_dict,
    validate_config,
    with_overrides,
)
from rollrl.training.normalization import load_normalization, save_normalization
from rollrl.training.runfolder import (
    RunError,
    RunInterrupted,
    RunLock,
    create_run_folder,
    truncate_metrics,
    write_atomic,
)
from rollrl.training.state import (
    BEST_FILES,
    Checkpoint,
    checkpoint_steps,
    load_checkpoint,
    restore,
    save_checkpoint,
)

ACTIVATIONS = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}
EVAL_SEED_OFFSET = 1_000_003  # held-out goals: a seed stream training never draws from


def git_revision() -> str:
    """The git revision of the rollrl checkout (or 'unknown')."""
    try:
        root = Path(__file__).resolve().parents[2]
        rev = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5
        )
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain"],
            capture_output=True,
            text=True,
            timeout=5,
        )
        return rev.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "") or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def package_versions() -> dict[str, str]:
    """Versions of the packages a run depends on."""
    import gymnasium
    import mujoco
    import stable_baselines3

    import rollrl

    return {
        "python": platform.python_version(),
        "rollrl": rollrl.__version__,
        "numpy": np.__version__,
        "torch": torch.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "gymnasium": gymnasium.__version__,
        "mujoco": mujoco.__version__,
    }


def make_training_env(cfg: ExperimentConfig, seed: int, n_envs: int | None = None) -> VecEnv:
    """The vector env of a config, wrapped in VecNormalize if the config asks.

    The batched form where the env has one; else (PlateRollMuJoCo-v0) single envs in worker
    processes (:func:`rollrl.envs.make_vec_env` with ``processes``).
    """
    from rollrl.envs import make_vec_env

    venv = make_vec_env(cfg.env.id, n_envs or cfg.train.n_envs, seed=seed, processes=True,
                        **cfg.env.kwargs)
    if cfg.train.normalize_observations:
        venv = VecNormalize(venv, norm_obs=True, norm_reward=False, clip_obs=10.0)
    return venv


def algorithm(cfg: ExperimentConfig) -> type[PPO]:
    """PPO, or sb3-contrib's RecurrentPPO (an LSTM policy) when ``policy.recurrent``."""
    if not cfg.policy.recurrent:
        return PPO
    try:
        from sb3_contrib import RecurrentPPO
    except ImportError as exc:
        raise RunError(
            "policy.recurrent needs sb3-contrib: `pip install sb3-contrib` (or -e .[dev])"
        ) from exc
    return RecurrentPPO


def _rolling_core(venv: VecEnv):
    """The RollingCore under SB3 wrappers (VecNormalize, VecMonitor keep theirs in .venv)."""
    while not hasattr(venv, "core"):
        if not hasattr(venv, "venv"):
            raise RunError("policy.asymmetric needs a rollrl rolling env (PlateRoll-v0)")
        venv = venv.venv
    return venv.core


def build_model(cfg: ExperimentConfig, venv: VecEnv, tb_dir: Path | None) -> PPO:
    """A fresh PPO (or RecurrentPPO) model for the config."""
    p = cfg.ppo
    policy_kwargs: dict = {
        "net_arch": list(cfg.policy.net_arch),
        "activation_fn": ACTIVATIONS[cfg.policy.activation],
    }
    if cfg.policy.log_std_init != 0.0:  # only when set, so older runs rebuild as they were
        policy_kwargs["log_std_init"] = cfg.policy.log_std_init
    if cfg.policy.recurrent:
        policy_kwargs.update(
            lstm_hidden_size=cfg.policy.lstm_hidden_size, n_lstm_layers=1, enable_critic_lstm=True
        )
    policy: str | type = "MlpLstmPolicy" if cfg.policy.recurrent else "MlpPolicy"
    if cfg.policy.asymmetric:  # the actor drops the env's trailing critic_state columns
        from rollrl.training.policies import AsymmetricActorCriticPolicy

        policy = AsymmetricActorCriticPolicy
        policy_kwargs["actor_size"] = _rolling_core(venv).actor_size
    return algorithm(cfg)(
        policy,
        venv,
        learning_rate=p.learning_rate,
        n_steps=p.n_steps,
        batch_size=p.batch_size,
        n_epochs=p.n_epochs,
        gamma=p.gamma,
        gae_lambda=p.gae_lambda,
        clip_range=p.clip_range,
        ent_coef=p.ent_coef,
        vf_coef=p.vf_coef,
        max_grad_norm=p.max_grad_norm,
        policy_kwargs=policy_kwargs,
        tensorboard_log=str(tb_dir) if tb_dir else None,
        seed=cfg.train.seed,
        device="cpu",
        verbose=0,
    )


def evaluate_policy_batched(predict, venv: VecEnv, episodes: int) -> dict[str, float]:
    """Run a policy on a vector env for ``episodes`` episodes, a fixed number per sub-env.

    The episodes are those of :func:`rollrl.evaluation.episodes.run_episodes` (sub-env b
    contributes its first ⌊(episodes + b)/B⌋, so the set does not favour short, successful
    ones); ``predict(obs [B, obs_dim], state, episode_start [B] bool) -> (actions, state)`` is
    SB3's ``predict`` convention.  Returns success rate, median final error
    (:func:`~rollrl.evaluation.episodes.episode_error`: ``info["final_error"]`` where the env
    has it, else the orientation error, rad), median plate travel (m), mean return and the
    number of episodes: one row of metrics.csv.
    """
    records = run_episodes(predict, venv, episodes)
    a = np.array([(float(r.success), r.final_error, r.plate_travel, r.episode_return)
                  for r in records])
    return {
        "success_rate": float(a[:, 0].mean()),
        "final_error_median": float(np.median(a[:, 1])),
        "plate_travel_median": float(np.median(a[:, 2])),
        "return_mean": float(a[:, 3].mean()),
        "episodes": len(a),
    }


def _evaluation_env(cfg: ExperimentConfig) -> VecEnv:
    """The held-out-goals env of periodic evaluation (raw observations)."""
    from rollrl.envs.vector import ENV_CLASSES

    raw = cfg.replace(train=dataclasses.replace(cfg.train, normalize_observations=False))
    # An env without a batched form runs a worker process per sub-env: as many as in training.
    most = 64 if cfg.env.id in ENV_CLASSES else cfg.train.n_envs
    return make_training_env(
        raw, seed=cfg.train.seed + EVAL_SEED_OFFSET, n_envs=min(most, cfg.train.eval_episodes)
    )


def _evaluate_model(model: PPO, cfg: ExperimentConfig) -> dict[str, float]:
    """Evaluate the model's deterministic policy as the periodic evaluation does."""
    train_env = model.get_env()
    eval_env = _evaluation_env(cfg)

    def predict(obs, state, episode_start):
        if isinstance(train_env, VecNormalize):
            obs = train_env.normalize_obs(obs)
        return model.predict(
            obs, state=state, episode_start=episode_start, deterministic=True
        )

    try:
        return evaluate_policy_batched(predict, eval_env, cfg.train.eval_episodes)
    finally:
        eval_env.close()


class PeriodicEvaluation(BaseCallback):
    """Evaluate the deterministic policy on held-out goals at rollout boundaries; keep the best.

    Every evaluation runs on a fresh evaluation env, so it sees the same held-out goals each
    time: evaluations of a run compare like with like, and none depends on the ones before
    (which a resume would not repeat).  Each appends one row to metrics.csv; the best one's
    weights go to ``best_policy.pt`` / ``best_normalization.npz`` (replaced atomically).

    Args:
        cfg: the experiment.
        run: the run folder.
        every: evaluate at the first rollout start at or after each multiple of this (0: never).
        on_evaluation: called with each row.
        best: the best evaluation so far (``{"timesteps", "success_rate"}``; a resume's).
        last_step: the step of the last row of metrics.csv (-1: none).
    """

    def __init__(
        self,
        cfg: ExperimentConfig,
        run: Path,
        every: int,
        on_evaluation: Callable[[dict[str, float]], None] | None = None,
        *,
        best: dict | None = None,
        last_step: int = -1,
    ):
        super().__init__()
        self.cfg, self.run, self.every = cfg, run, int(every)
        self.on_evaluation = on_evaluation
        self.best = best
        self.last_step = last_step
        self.next_at = self.every
        self.metrics_path = run / "metrics.csv"

    def _init_callback(self) -> None:
        if self.every:
            self.next_at = (self.model.num_timesteps // self.every + 1) * self.every

    def evaluate(self, model: PPO) -> dict[str, float]:
        """Evaluate ``model`` now; appends a row to metrics.csv and returns it."""
        res = {"timesteps": int(model.num_timesteps), **_evaluate_model(model, self.cfg)}
        new = not self.metrics_path.exists()
        with open(self.metrics_path, "a", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(res))
            if new:
                w.writeheader()
            w.writerow(res)
        self.last_step = res["timesteps"]
        if getattr(model, "_logger", None) is not None:  # set up by learn()
            for k, v in res.items():
                if k != "timesteps":
                    model.logger.record(f"eval/{k}", v)
        if self.best is None or res["success_rate"] > self.best["success_rate"]:
            self.best = {"timesteps": res["timesteps"], "success_rate": res["success_rate"]}
            _save_weights(model, self.run / "best_policy.pt", self.run / "best_normalization.npz")
        if self.on_evaluation is not None:
            self.on_evaluation(res)
        return res

    def _on_rollout_start(self) -> None:
        if self.every and self.num_timesteps >= self.next_at:
            self.evaluate(self.model)
            self.next_at = (self.num_timesteps // self.every + 1) * self.every

    def _on_step(self) -> bool:
        return True

class Curriculum(BaseCallback):
    """Schedules one task setting of the training envs (:class:`CurriculumConfig`).

    Set before every rollout from the step count alone, so a resumed run continues the schedule.
    """

    def __init__(self, cfg: ExperimentConfig):
        super().__init__()
        self.schedule = cfg.curriculum
        self.configured = None
        self.current = None

    def _init_callback(self) -> None:
        env = self.training_env.unwrapped
        if not hasattr(env, "set_task"):
            raise RunError(
                f"curriculum.field {self.schedule.field!r}: the training env "
                f"{type(env).__name__} has no task to schedule (only the rolling envs do)"
            )
        self.configured = getattr(env.core.task, self.schedule.field)
        self._apply()

    def _apply(self) -> None:
        value = self.schedule.value(self.num_timesteps, self.configured)
        if value != self.current:
            self.training_env.unwrapped.set_task(**{self.schedule.field: value})
            self.current = value
        self.logger.record(
            f"curriculum/{self.schedule.field}", np.nan if value is None else float(value)
        )

    def _on_rollout_start(self) -> None:
        self._apply()

    def _on_step(self) -> bool:
        return True


class Checkpoints(BaseCallback):
    """Save the training state (:mod:`rollrl.training.state`) at rollout boundaries.

    At the first rollout start at or after each multiple of ``every``: save
    ``checkpoints/step_N/``, then restart the training envs (:func:`restart_envs`).  A resumed
    run restarts them before its first rollout (``restart_first``), as the run it continues did
    right after saving that checkpoint.

    Args:
        run: the run folder.
        cfg: the experiment.
        every: checkpoint period in env steps (0: only the final checkpoint).
        best: returns the best evaluation so far (recorded in the checkpoint).
        restart_first: restart the envs before the first rollout (a resume).
    """

    def __init__(
        self,
        run: Path,
        cfg: ExperimentConfig,
        every: int,
        best: Callable[[], dict | None],
        *,
        restart_first: bool = False,
    ):
        super().__init__()
        self.run, self.cfg, self.every = run, cfg, int(every)
        self.best = best
        self.restart_first = restart_first
        self.next_at = self.every

    def _init_callback(self) -> None:
        (self.run / "checkpoints").mkdir(exist_ok=True)
        if self.every:
            self.next_at = (self.model.num_timesteps // self.every + 1) * self.every

    def _on_rollout_start(self) -> None:
        if self.every and self.num_timesteps >= self.next_at:
            save_checkpoint(self.model, self.run, self.best())
            self.next_at = (self.num_timesteps // self.every + 1) * self.every
            self.restart_first = True
        if self.restart_first:
            restart_envs(self.model, self.cfg)
            self.restart_first = False

    def _on_step(self) -> bool:
        return True


def restart_envs(model: PPO, cfg: ExperimentConfig) -> None:
    """Re-seed the training envs from (train.seed, step) and start new episodes.

    This is where an uninterrupted run and a run resumed from a checkpoint meet: the env state
    is not part of a checkpoint, so both restart the envs here, at the checkpoint's step.
    """
    env = model.get_env()
    seq = np.random.SeedSequence([cfg.train.seed, int(model.num_timesteps)])
    env.seed(int(seq.generate_state(1)[0]))
    model._last_obs = env.reset()
    model._last_episode_starts = np.ones(env.num_envs, dtype=bool)
    lstm = getattr(model, "_last_lstm_states", None)  # RecurrentPPO: fresh memory
    if lstm is not None:
        model._last_lstm_states = lstm._replace(
            pi=tuple(torch.zeros_like(t) for t in lstm.pi),
            vf=tuple(torch.zeros_like(t) for t in lstm.vf),
        )


def initialize_from(model: PPO, run: Path) -> dict:
    """Start ``model`` from a finished run's final policy and observation statistics.

    The policy's state dict (actor, critic, exploration noise) replaces the fresh network's and
    the run's statistics the VecNormalize env's (they go on updating as in any run); the
    optimizer, the counters and the RNGs stay the fresh model's.  Returns what metadata.json
    records: the run folder and the SHA-256 of its policy.pt.

    Raises:
        RunError: the run is not a finished rollrl run folder, or its weights or statistics do
            not fit ``model`` (the message names the file).
    """
    try:
        state = torch.load(run / "policy.pt", map_location="cpu", weights_only=True)
        model.policy.load_state_dict(state)
    except Exception as exc:  # a missing, corrupt or pickled file, or weights of another shape
        raise RunError(f"train.init_from {run}: its policy.pt does not load into this run's "
                       f"network ({type(exc).__name__}: {exc})") from None
    env = model.get_env()
    if isinstance(env, VecNormalize):
        norm = load_normalization(run / "normalization.npz", shape=env.obs_rms.mean.shape)
        env.obs_rms.mean = norm.mean.astype(np.float64)
        env.obs_rms.var = norm.var.astype(np.float64)
        env.obs_rms.count = norm.count
    digest = hashlib.sha256((run / "policy.pt").read_bytes()).hexdigest()
    return {"run": str(run), "policy_sha256": digest}


def _save_weights(model: PPO, policy_path: Path, norm_path: Path) -> None:
    """The policy's state dict and the env's normalization, each replaced atomically."""
    tmp = policy_path.with_name(f".{policy_path.name}.tmp")
    torch.save(model.policy.state_dict(), tmp)
    os.replace(tmp, policy_path)
    env = model.get_env()
    if isinstance(env, VecNormalize):
        tmp = norm_path.with_name(f".{norm_path.stem}.tmp.npz")
        save_normalization(env, tmp)
        os.replace(tmp, norm_path)


def _read_metadata(run: Path) -> dict:
    try:
        meta = json.loads((run / "metadata.json").read_text())
    except (OSError, ValueError):
        return {}
    return meta if isinstance(meta, dict) else {}


def _finished_steps(run: Path) -> int:
    """Steps of a finished run: metadata.json's, else its latest checkpoint's."""
    steps = _read_metadata(run).get("timesteps")
    if isinstance(steps, int):
        return steps
    return max(checkpoint_steps(run), default=0)


def resume_is_noop(run: str | Path, total_timesteps: int | None = None) -> bool:
    """Whether ``--resume run`` has nothing to do: a finished run, not asked to train longer.

    A finished run is a folder without the ``.partial`` suffix that has ``checkpoints/``; a
    folder without it (a committed agent) has nothing to resume from, which ``train`` reports.
    """
    run = Path(run)
    if run.name.endswith(".partial") or not (run / "checkpoints").is_dir():
        return False
    return total_timesteps is None or total_timesteps <= _finished_steps(run)


def train(
    cfg: ExperimentConfig | None,
    out: str | Path = "runs",
    *,
    resume: str | Path | None = None,
    total_timesteps: int | None = None,
    progress: bool = True,
    command: str | None = None,
    on_evaluation: Callable[[dict[str, float]], None] | None = None,
) -> Path:
    """Train a PPO agent; returns the finished run folder.

    Args:
        cfg: the experiment (None with ``resume``: a resume always uses the run's own config).
        out: parent folder of the run folder ``NAME-seedS``.
        resume: a run folder to continue from its latest checkpoint: a ``.partial`` one, or a
            finished one with a larger ``total_timesteps`` (a finished run with nothing more to
            do is returned untouched, see :func:`resume_is_noop`).
        total_timesteps: replaces ``train.total_timesteps`` (of ``cfg``, or of the resumed run:
            train it longer, or stop it earlier than configured; recorded in its config.yaml).
        progress: show a progress bar.
        command: the command line to record.
        on_evaluation: called with each evaluation's metrics (periodic and final; the row
            appended to metrics.csv), e.g. to report them to a sweep scheduler.

    Raises:
        ConfigError: an invalid config (checked before any folder is made).
        RunError: the run folder exists already (new run), or a resume folder without a config
            or a checkpoint, in use by another process, or with unreadable files; nothing of
            the folder is deleted.
        RunInterrupted: SIGINT (or SIGTERM via ``train.py``); metadata.json says
            "interrupted" and the folder can be resumed.
    """
    if resume is not None:
        if cfg is not None:
            raise RunError("a resume continues with the run's own config.yaml: pass cfg=None")
        return _resume(Path(resume), total_timesteps, progress, command, on_evaluation)
    if total_timesteps is not None:
        cfg = with_overrides(cfg, total_timesteps=total_timesteps)
    validate_config(cfg, source=f"config {cfg.name!r}")
    run = create_run_folder(Path(out), f"{cfg.name}-seed{cfg.train.seed}")
    lock = RunLock(run)
    try:
        write_atomic(run / "config.yaml", yaml.safe_dump(cfg.to_dict(), sort_keys=False))
        meta = {
            "seed": cfg.train.seed,
            "git_revision": git_revision(),
            "versions": package_versions(),
            "started": time.strftime("%Y-%m-%dT%H:%M:%S"),
            "status": "running",
            "resumed_from": None,
        }
        (run / "command.txt").write_text((command or " ".join(sys.argv)) + "\n")
        return _train_in(run, lock, cfg, None, meta, progress, on_evaluation)
    finally:
        lock.release()


def _resume(run: Path, total_timesteps, progress, command, on_evaluation) -> Path:
    if not run.is_dir():
        raise RunError(f"--resume {run}: no such folder")
    if not (run / "config.yaml").is_file():
        raise RunError(f"--resume {run}: no config.yaml there; not a rollrl run folder")
    if not (run / "checkpoints").is_dir():
        raise RunError(
            f"--resume {run}: it has no checkpoints/ folder, so there is nothing to resume from "
            f"(a committed agent keeps only its final weights: evaluate it with `python eval.py "
            f"--checkpoint {run}`); the folder is left as it is"
        )
    if resume_is_noop(run, total_timesteps):
        return run
    try:
        cfg = config_from_dict(yaml.safe_load((run / "config.yaml").read_text()),
                               source=str(run / "config.yaml"))
    except yaml.YAMLError as exc:
        raise RunError(f"{run / 'config.yaml'}: not valid YAML ({exc})") from None
    if total_timesteps is not None:
        cfg = with_overrides(cfg, total_timesteps=total_timesteps)
    validate_config(cfg, source=str(run / "config.yaml"))
    finished = not run.name.endswith(".partial")
    made_lock = not (run / ".lock").exists()
    lock = RunLock(run)
    try:
        try:
            ckpt = _latest_checkpoint(run)
            if cfg.train.total_timesteps < ckpt.step:
                raise RunError(
                    f"--timesteps {cfg.train.total_timesteps}: the run's latest checkpoint "
                    f"({ckpt.path}) is at {ckpt.step} steps already"
                )
            if finished:  # trained longer: a .partial again until it completes
                partial = run.with_name(run.name + ".partial")
                if partial.exists():
                    raise RunError(f"--resume {run}: {partial} exists too; resume that one, or "
                                   "move one of them")
                run.rename(partial)
                lock.move(partial)
                run, finished = partial, False
                ckpt = dataclasses.replace(ckpt, path=run / "checkpoints" / ckpt.path.name)
        except BaseException:
            if finished and made_lock:
                lock.complete()  # the finished folder is left exactly as it was
            raise
        rows = truncate_metrics(run / "metrics.csv", ckpt.step)
        for name in BEST_FILES:  # the best model as of the checkpoint, not of a discarded run
            if ckpt.best is not None and (ckpt.path / name).is_file():
                tmp = run / f".{name}.tmp"
                shutil.copyfile(ckpt.path / name, tmp)
                os.replace(tmp, run / name)
            else:
                (run / name).unlink(missing_ok=True)
        for stale in (run / "checkpoints").glob(".step_*.tmp"):  # saves of ours killed midway
            shutil.rmtree(stale)
        if total_timesteps is not None:
            write_atomic(run / "config.yaml", yaml.safe_dump(cfg.to_dict(), sort_keys=False))
        meta = _read_metadata(run)
        meta.update(status="running", resumed_from=str(ckpt.path.relative_to(run)))
        meta.setdefault("resumes", []).append(
            {"from_step": ckpt.step, "at": time.strftime("%Y-%m-%dT%H:%M:%S"),
             "git_revision": git_revision()}
        )
        with open(run / "command.txt", "a") as fh:
            fh.write((command or " ".join(sys.argv)) + "\n")
        ckpt_rows = int(rows[-1]["timesteps"]) if rows else -1
        return _train_in(run, lock, cfg, ckpt, meta, progress, on_evaluation, ckpt_rows)
    finally:
        lock.release()


def _latest_checkpoint(run: Path) -> Checkpoint:
    steps = checkpoint_steps(run)
    if steps:
        return load_checkpoint(run / "checkpoints" / f"step_{steps[-1]}")
    if list((run / "checkpoints").glob("step_*.zip")):
        raise RunError(
            f"--resume {run}: its checkpoints are SB3 .zip files (from a rollrl before plain-data "
            "checkpoints); loading one unpickles whatever it holds, so train.py refuses them. "
            "Train the run afresh (another --out or --seed); its policy.pt, if any, still "
            "evaluates"
        )
    raise RunError(
        f"--resume {run}: no complete checkpoint in {run / 'checkpoints'} (it stopped before its "
        "first one): start it afresh with another --out or --seed, or delete the folder yourself "
        "(nothing in it can be resumed); it is left as it is"
    )


def _train_in(
    run: Path,
    lock: RunLock,
    cfg: ExperimentConfig,
    ckpt: Checkpoint | None,
    meta: dict,
    progress: bool,
    on_evaluation,
    last_row: int = -1,
) -> Path:
    """Train in a locked ``.partial`` run folder (from ``ckpt`` if given) and complete it."""
    write_atomic(run / "metadata.json", json.dumps(meta, indent=2))
    torch.set_num_threads(cfg.train.torch_threads)
    venv = make_training_env(cfg, seed=cfg.train.seed)
    model = None
    try:
        model = build_model(cfg, venv, run / "tb")
        if ckpt is not None:
            restore(model, ckpt)
            # A placeholder for SB3's check; Checkpoints restarts the envs before it is read.
            model._last_obs = np.zeros((venv.num_envs, *venv.observation_space.shape),
                                       venv.observation_space.dtype)
        elif cfg.train.init_from:
            meta["init_from"] = initialize_from(model, Path(cfg.train.init_from))
            write_atomic(run / "metadata.json", json.dumps(meta, indent=2))
        elif cfg.imitation.demo_steps:
            from rollrl.training.imitation import pretrain

            meta["imitation"] = pretrain(model, cfg, cfg.train.seed)
            meta["imitation"]["cloned_policy_eval"] = _evaluate_model(model, cfg)
            write_atomic(run / "metadata.json", json.dumps(meta, indent=2))
        eval_cb = PeriodicEvaluation(cfg, run, cfg.train.eval_every, on_evaluation,
                                     best=ckpt.best if ckpt else None, last_step=last_row)
        ckpt_cb = Checkpoints(run, cfg, cfg.train.checkpoint_every, lambda: eval_cb.best,
                              restart_first=ckpt is not None)
        # Order at a rollout start: the task schedule, the evaluation, then the checkpoint.
        callbacks: list[BaseCallback] = [eval_cb, ckpt_cb]
        if cfg.curriculum.field:
            callbacks.insert(0, Curriculum(cfg))
        if progress:
            callbacks.append(ProgressBarCallback())
        remaining = cfg.train.total_timesteps - model.num_timesteps
        if remaining > 0:
            model.learn(
                total_timesteps=remaining,
                callback=CallbackList(callbacks),
                reset_num_timesteps=ckpt is None,
                tb_log_name="ppo",
            )
        # The final evaluation (unless this step was evaluated), checkpoint and weights.
        if eval_cb.last_step != model.num_timesteps:
            eval_cb.evaluate(model)
        (run / "checkpoints").mkdir(exist_ok=True)
        save_checkpoint(model, run, eval_cb.best)
        _save_weights(model, run / "policy.pt", run / "normalization.npz")
        meta.update(
            status="complete",
            finished=time.strftime("%Y-%m-%dT%H:%M:%S"),
            timesteps=int(model.num_timesteps),
            best=eval_cb.best,
        )
        write_atomic(run / "metadata.json", json.dumps(meta, indent=2))
        final = run.with_name(run.name.removesuffix(".partial"))
        if final.exists():
            raise RunError(f"{run} is complete but {final} exists (made meanwhile by someone "
                           f"else): the run stays in {run}")
        lock.complete()
        run.rename(final)
        lock.move(final)
        return final
    except KeyboardInterrupt:
        steps = int(model.num_timesteps) if model is not None else 0
        meta.update(status="interrupted", interrupted_at=steps,
                    stopped=time.strftime("%Y-%m-%dT%H:%M:%S"))
        write_atomic(run / "metadata.json", json.dumps(meta, indent=2))
        raise RunInterrupted(
            f"interrupted at {steps} steps; the run is kept in {run}: continue it with "
            f"`python train.py --resume {run}`"
        ) from None
    except BaseException as exc:
        meta.update(status="failed", error=f"{type(exc).__name__}: {exc}",
                    stopped=time.strftime("%Y-%m-%dT%H:%M:%S"))
        if run.exists():
            write_atomic(run / "metadata.json", json.dumps(meta, indent=2))
        raise
    finally:
        venv.close()
