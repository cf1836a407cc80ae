"""Training PPO agents from configs: run folders, callbacks, checkpoints, resume.

A run folder (``OUT/NAME-seedS``) holds:

- ``config.yaml`` (the resolved config), ``command.txt``, ``metadata.json`` (package versions,
  seed, git revision, start/end time, status);
- ``policy.pt`` (final network weights as a plain tensor state dict, loadable with
  ``torch.load(weights_only=True)``: no pickled code) and ``normalization.npz`` (observation
  running mean/var/count), ``best_policy.pt`` + ``best_normalization.npz`` (best periodic
  evaluation);
- ``metrics.csv`` (one row per periodic evaluation), ``tb/`` (TensorBoard);
- ``checkpoints/`` (``step_N.zip``: SB3's full save incl. optimizer, for ``--resume``; loading
  one unpickles SB3's data, so only resume runs you trust).

While training the folder is named ``….partial``; it is renamed when the run completes, so a
folder without the suffix is whole.  ``--resume`` continues a ``.partial`` (or finished) run from
its last checkpoint.  With the same seed on the CPU, the learning curve is identical.
"""

from __future__ import annotations

import csv
import dataclasses
import json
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

from rollrl.errors import RollrlError
from rollrl.training.config import ExperimentConfig, config_from_dict

ACTIVATIONS = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}
EVAL_SEED_OFFSET = 1_000_003  # held-out goals: a seed stream training never draws from


class RunError(RollrlError, RuntimeError):
    """A run folder is missing, incomplete or inconsistent."""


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
    """The batched vector env of a config, wrapped in VecNormalize if the config asks."""
    from rollrl.envs import make_vec_env

    venv = make_vec_env(cfg.env.id, n_envs or cfg.train.n_envs, seed=seed, **cfg.env.kwargs)
    if cfg.train.normalize_observations:
        venv = VecNormalize(venv, norm_obs=True, norm_reward=False, clip_obs=10.0)
    return venv


def save_normalization(venv, path: Path) -> None:
    """Observation statistics as plain arrays (no pickle)."""
    if isinstance(venv, VecNormalize):
        rms = venv.obs_rms
        np.savez(
            path,
            mean=rms.mean,
            var=rms.var,
            count=rms.count,
            clip_obs=venv.clip_obs,
            epsilon=venv.epsilon,
        )


def load_normalization(venv: VecEnv, path: Path) -> VecEnv:
    """Wrap venv in a frozen VecNormalize with statistics from ``path`` (if it exists)."""
    if not path.exists():
        return venv
    data = np.load(path, allow_pickle=False)
    norm = VecNormalize(
        venv,
        norm_obs=True,
        norm_reward=False,
        clip_obs=float(data["clip_obs"]),
        epsilon=float(data["epsilon"]),
        training=False,
    )
    if norm.obs_rms.mean.shape != data["mean"].shape:
        raise RunError(
            f"{path}: normalization statistics have shape {data['mean'].shape}, the env's "
            f"observation has {norm.obs_rms.mean.shape}: checkpoint and env do not match"
        )
    norm.obs_rms.mean = data["mean"]
    norm.obs_rms.var = data["var"]
    norm.obs_rms.count = float(data["count"])
    return norm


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
    return algorithm(cfg)(
        "MlpLstmPolicy" if cfg.policy.recurrent else "MlpPolicy",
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

    ``predict(obs [B, obs_dim], state, episode_start [B] bool) -> (actions, state)`` is SB3's
    ``predict`` convention (the state is the recurrent policies' memory; None otherwise).
    Sub-env b contributes its first ⌊(episodes + b)/B⌋ episodes (as SB3's ``evaluate_policy``
    does), so the set of episodes does not depend on how long they take: keeping the first
    ``episodes`` to *finish* would favour short, successful ones.  Returns success rate,
    median final error (``info["final_error"]`` where the env has it, else the orientation
    error, rad), median plate travel (m) and mean return.
    """
    obs = venv.reset()
    n = venv.num_envs
    targets = np.array([(episodes + b) // n for b in range(n)])
    counts = np.zeros(n, dtype=int)
    ret = np.zeros(n)
    state, episode_start = None, np.ones(n, dtype=bool)
    done_eps: list[tuple[float, float, float, float]] = []
    while np.any(counts < targets):
        actions, state = predict(obs, state, episode_start)
        obs, rewards, dones, infos = venv.step(actions)
        episode_start = dones
        ret += rewards
        for i in np.flatnonzero(dones):
            if counts[i] < targets[i]:
                info = infos[i]
                done_eps.append(
                    (
                        float(info.get("is_success", False)),
                        float(info.get("final_error", info.get("orientation_error", np.nan))),
                        float(info.get("plate_travel", np.nan)),
                        float(ret[i]),
                    )
                )
                counts[i] += 1
            ret[i] = 0.0
    a = np.array(done_eps)
    return {
        "success_rate": float(a[:, 0].mean()),
        "final_error_median": float(np.median(a[:, 1])),
        "plate_travel_median": float(np.median(a[:, 2])),
        "return_mean": float(a[:, 3].mean()),
        "episodes": len(a),
    }


def _evaluation_env(cfg: ExperimentConfig) -> VecEnv:
    """The held-out-goals env of periodic evaluation (raw observations)."""
    raw = cfg.replace(train=dataclasses.replace(cfg.train, normalize_observations=False))
    return make_training_env(
        raw, seed=cfg.train.seed + EVAL_SEED_OFFSET, n_envs=min(64, cfg.train.eval_episodes)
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
    """Evaluate the deterministic policy on held-out goals; keep the best weights; log."""

    def __init__(
        self,
        cfg: ExperimentConfig,
        run: Path,
        every: int,
        on_evaluation: Callable[[dict[str, float]], None] | None = None,
    ):
        super().__init__()
        self.cfg, self.run, self.every = cfg, run, int(every)
        self.on_evaluation = on_evaluation
        self.next_at = self.every
        self.best = -np.inf
        self.eval_env: VecEnv | None = None
        self.metrics_path = run / "metrics.csv"

    def _init_callback(self) -> None:
        self.eval_env = _evaluation_env(self.cfg)
        if self.metrics_path.exists():
            with open(self.metrics_path) as fh:
                rows = list(csv.DictReader(fh))
            if rows:
                self.best = max(float(r["success_rate"]) for r in rows)
                self.next_at = int(rows[-1]["timesteps"]) + self.every

    def evaluate(self) -> dict[str, float]:
        """One evaluation now; appends to metrics.csv."""
        train_env = self.model.get_env()

        def predict(obs, state, episode_start):
            if isinstance(train_env, VecNormalize):
                obs = train_env.normalize_obs(obs)
            return self.model.predict(
                obs, state=state, episode_start=episode_start, deterministic=True
            )

        res = evaluate_policy_batched(predict, self.eval_env, self.cfg.train.eval_episodes)
        res = {"timesteps": int(self.num_timesteps), **res}
        new = not self.metrics_path.exists()
        with open(self.metrics_path, "a", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(res))
            if new:
                w.writeheader()
            w.writerow(res)
        for k, v in res.items():
            if k != "timesteps":
                self.logger.record(f"eval/{k}", v)
        if res["success_rate"] > self.best:
            self.best = res["success_rate"]
            torch.save(self.model.policy.state_dict(), self.run / "best_policy.pt")
            save_normalization(train_env, self.run / "best_normalization.npz")
        if self.on_evaluation is not None:
            self.on_evaluation(res)
        return res

    def _on_step(self) -> bool:
        if self.every and self.num_timesteps >= self.next_at:
            self.evaluate()
            self.next_at += self.every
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
    """Save SB3's full model (for resume) and the normalization stats every ``every`` steps."""

    def __init__(self, run: Path, every: int):
        super().__init__()
        self.dir = run / "checkpoints"
        self.every = int(every)
        self.next_at = self.every

    def _init_callback(self) -> None:
        self.dir.mkdir(parents=True, exist_ok=True)
        if self.every:
            self.next_at = (self.model.num_timesteps // self.every + 1) * self.every

    def save(self) -> Path:
        """Checkpoint now; returns the zip's path."""
        path = self.dir / f"step_{self.num_timesteps}.zip"
        tmp = path.with_suffix(".tmp.zip")
        self.model.save(tmp)
        tmp.rename(path)
        save_normalization(self.model.get_env(), self.dir / f"step_{self.num_timesteps}.npz")
        return path

    def _on_step(self) -> bool:
        if self.every and self.num_timesteps >= self.next_at:
            self.save()
            self.next_at += self.every
        return True


def _latest_checkpoint(run: Path) -> Path | None:
    zips = sorted(
        (run / "checkpoints").glob("step_*.zip"),
        key=lambda p: int(p.stem.split("_")[1]) if p.stem.split("_")[1].isdigit() else -1,
    )
    zips = [z for z in zips if z.stem.split("_")[1].isdigit()]
    return zips[-1] if zips else None


def train(
    cfg: ExperimentConfig,
    out: str | Path = "runs",
    *,
    resume: str | Path | None = None,
    progress: bool = True,
    command: str | None = None,
    on_evaluation: Callable[[dict[str, float]], None] | None = None,
) -> Path:
    """Train a PPO agent; returns the finished run folder.

    Args:
        cfg: the experiment.
        out: parent folder of the run folder.
        resume: a run folder (``.partial`` or finished) to continue from its last checkpoint;
            its own config is used, ``cfg`` is ignored.
        progress: show a progress bar.
        command: the command line to record.
        on_evaluation: called with each evaluation's metrics (periodic and final; the row
            appended to metrics.csv), e.g. to report them to a sweep scheduler.

    Raises:
        RunError: a resume folder without a config or checkpoint.
    """
    if resume is not None:
        run = Path(resume)
        if not (run / "config.yaml").exists():
            raise RunError(f"--resume {run}: no config.yaml there; not a rollrl run folder")
        cfg = config_from_dict(
            yaml.safe_load((run / "config.yaml").read_text()), source=str(run / "config.yaml")
        )
        if run.suffix != ".partial":
            final = run
            run = run.with_name(run.name + ".partial")
            final.rename(run)
        ckpt = _latest_checkpoint(run)
        if ckpt is None:
            raise RunError(f"--resume {run}: no checkpoint in {run / 'checkpoints'} to resume from")
    else:
        final = Path(out) / f"{cfg.name}-seed{cfg.train.seed}"
        if final.exists():
            raise RunError(
                f"{final} exists already: choose another --out or --seed, or --resume it"
            )
        run = final.with_name(final.name + ".partial")
        if run.exists():
            shutil.rmtree(run)
        run.mkdir(parents=True)
        (run / "config.yaml").write_text(yaml.safe_dump(cfg.to_dict(), sort_keys=False))
        ckpt = None
    final = run.with_name(run.name.removesuffix(".partial"))
    (run / "command.txt").write_text((command or " ".join(sys.argv)) + "\n")
    meta = {
        "seed": cfg.train.seed,
        "git_revision": git_revision(),
        "versions": package_versions(),
        "started": time.strftime("%Y-%m-%dT%H:%M:%S"),
        "status": "running",
        "resumed_from": str(ckpt) if ckpt else None,
    }
    (run / "metadata.json").write_text(json.dumps(meta, indent=2))

    torch.set_num_threads(cfg.train.torch_threads)
    venv = make_training_env(cfg, seed=cfg.train.seed)
    if ckpt is not None:
        norm = ckpt.with_suffix(".npz")
        if isinstance(venv, VecNormalize) and norm.exists():
            stats = np.load(norm, allow_pickle=False)
            venv.obs_rms.mean, venv.obs_rms.var = stats["mean"], stats["var"]
            venv.obs_rms.count = float(stats["count"])
        # Unpickles SB3 data: only a run folder this user's training wrote.
        model = algorithm(cfg).load(ckpt, env=venv, device="cpu")
        model.tensorboard_log = str(run / "tb")
    else:
        model = build_model(cfg, venv, run / "tb")
        if cfg.imitation.demo_steps and cfg.policy.recurrent:
            raise RunError("imitation with policy.recurrent is not supported: clone a "
                           "feed-forward policy (policy.recurrent: false)")
        if cfg.imitation.demo_steps:
            from rollrl.training.imitation import pretrain

            meta["imitation"] = pretrain(model, cfg, cfg.train.seed)
            meta["imitation"]["cloned_policy_eval"] = _evaluate_model(model, cfg)
            (run / "metadata.json").write_text(json.dumps(meta, indent=2))
    ckpt_cb = Checkpoints(run, cfg.train.checkpoint_every)
    eval_cb = PeriodicEvaluation(cfg, run, cfg.train.eval_every, on_evaluation)
    callbacks: list[BaseCallback] = [ckpt_cb, eval_cb]
    if cfg.curriculum.field:
        callbacks.append(Curriculum(cfg))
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
    # Final evaluation, weights and statistics.
    eval_cb.evaluate()
    ckpt_cb.save()
    torch.save(model.policy.state_dict(), run / "policy.pt")
    save_normalization(venv, run / "normalization.npz")
    meta.update(
        status="complete",
        finished=time.strftime("%Y-%m-%dT%H:%M:%S"),
        timesteps=int(model.num_timesteps),
    )
    (run / "metadata.json").write_text(json.dumps(meta, indent=2))
    venv.close()
    run.rename(final)
    return final
