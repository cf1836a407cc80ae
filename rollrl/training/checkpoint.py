"""Loading a trained agent from a run folder as a policy with SB3's ``predict``.

Only plain data is read: ``config.yaml`` (YAML, safe loader), ``policy.pt`` (a tensor state dict
loaded with ``torch.load(weights_only=True)``, which refuses pickled code) and
``normalization.npz`` (:func:`~rollrl.training.normalization.load_normalization`,
``allow_pickle=False``).  Nothing reads SB3's ``.zip`` files, which
unpickle: ``--resume`` has its own plain-data checkpoints (:mod:`rollrl.training.state`).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import torch
import yaml

from rollrl.training.config import ConfigError, ExperimentConfig, config_from_dict
from rollrl.training.normalization import Normalization, load_normalization
from rollrl.training.runner import RunError, build_model


class AgentPolicy:
    """A trained PPO policy with its observation normalization.

    Attributes:
        normalization: the run's observation statistics (None: it does not normalize).
        config: the run's resolved config.
        run: the run folder.
    """

    name = "agent"

    def __init__(self, model, normalization: Normalization | None, config: ExperimentConfig,
                 run: Path):
        self.model = model
        self.normalization = normalization
        self.config = config
        self.run = run

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        """Apply the saved running normalization (identity when none was saved)."""
        if self.normalization is None:
            return obs
        return self.normalization.normalize(obs)

    @property
    def recurrent(self) -> bool:
        """Whether the policy has memory (pass ``state`` and ``episode_start`` on)."""
        return self.config.policy.recurrent

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """Action(s) for an observation [obs_dim] or a batch [B, obs_dim]; SB3's signature.

        ``state`` is the LSTM state of a recurrent policy (None at the first step: SB3 starts it
        at zero) and ``episode_start`` ([B] bool) resets it; feed-forward policies ignore both.
        """
        obs = self.normalize(np.asarray(observation, dtype=np.float32))
        return self.model.predict(
            obs, state=state, episode_start=episode_start, deterministic=deterministic
        )


def _is_training_checkpoint(path: Path) -> bool:
    return path.parent.name == "checkpoints" and path.name.startswith("step_")


def load_agent(run_dir: str | Path, *, best: bool = False) -> AgentPolicy:
    """Load the agent of a finished run folder, or of one of its training checkpoints.

    Args:
        run_dir: the run folder (``train.py``'s output), or a checkpoint in it,
            ``RUN/checkpoints/step_N`` (the policy as it was after N steps; the run may still
            be training: a checkpoint folder is complete once it has its name).
        best: load the best periodic-evaluation weights instead of the final ones (run
            folders only).

    Raises:
        RunError: a missing, incomplete or corrupt run folder, or weights that do not fit the
            config's environment (the message says which file and what to do).
    """
    run = Path(run_dir)
    if not run.exists():
        raise RunError(f"checkpoint {run} does not exist")
    if _is_training_checkpoint(run):
        if best:
            raise RunError(f"{run} is a training checkpoint: --best is for a finished run "
                           "folder (its best_policy.pt)")
        from rollrl.training.state import load_checkpoint

        ckpt = load_checkpoint(run)
        return _build_agent(run, run.parent.parent / "config.yaml", ckpt.tensors["policy"],
                            run / "model.pt", run / "normalization.npz")
    if run.name.endswith(".partial"):
        raise RunError(
            f"{run} is an incomplete run (still training, or interrupted): finish it with "
            f"`python train.py --resume {run}`"
        )
    cfg_path = run / "config.yaml"
    weights = run / ("best_policy.pt" if best else "policy.pt")
    for path in (cfg_path, weights):
        if not path.is_file():
            raise RunError(f"{run} is not a complete rollrl run folder: {path.name} is missing")
    try:
        state = torch.load(weights, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise RunError(f"{weights}: cannot read the weights ({exc}); the file is corrupt") from exc
    norm_path = run / ("best_normalization.npz" if best else "normalization.npz")
    return _build_agent(run, cfg_path, state, weights, norm_path)


def _build_agent(run: Path, cfg_path: Path, state: dict, weights: Path,
                 norm_path: Path) -> AgentPolicy:
    """The agent of config ``cfg_path``, policy ``state`` and normalization ``norm_path``.

    The normalization file must exist where the config normalizes observations.
    """
    if not cfg_path.is_file():
        raise RunError(f"{run}: {cfg_path} is missing")
    try:
        cfg = config_from_dict(yaml.safe_load(cfg_path.read_text()), source=str(cfg_path))
    except (ConfigError, yaml.YAMLError) as exc:
        raise RunError(f"{cfg_path}: unreadable config: {exc}") from exc
    from rollrl.envs import make_vec_env

    venv = make_vec_env(cfg.env.id, 1, seed=0, processes=True, config=cfg.env.config)
    with warnings.catch_warnings():  # an inference-only model: its rollout sizes do not matter
        warnings.simplefilter("ignore", UserWarning)
        model = build_model(cfg, venv, None)
    try:
        model.policy.load_state_dict(state)
    except (RuntimeError, KeyError) as exc:
        raise RunError(
            f"{weights} does not fit {cfg.env.id} with the run's network "
            f"(observation space {venv.observation_space.shape}): {exc}"
        ) from exc
    try:
        norm = load_normalization(norm_path, shape=venv.observation_space.shape,
                                  missing_ok=not cfg.train.normalize_observations)
    finally:
        venv.close()
    return AgentPolicy(model, norm, cfg, run)
