"""Resumable training checkpoints of plain tensors, arrays and JSON: nothing is unpickled.

A checkpoint is a folder ``checkpoints/step_N/`` of the run folder, written as
``checkpoints/.step_N.tmp`` and renamed when whole (so a folder of that name is complete):

- ``model.pt``: ``{"policy": state dict, "optimizer": state dict, "torch_rng": uint8 tensor}``,
  read with ``torch.load(weights_only=True)``, which refuses anything but tensors and
  containers of plain values (no pickled code);
- ``normalization.npz``: the observation statistics (mean, var, count, clip_obs, epsilon) as in
  the run folder's ``normalization.npz`` (:mod:`rollrl.training.normalization`, read with
  ``allow_pickle=False``); absent when the run does not normalize;
- ``state.json``: the format version, PPO's counters (``num_timesteps``, ``n_updates``,
  ``episode_num``), NumPy's and Python's global RNG states and the best periodic evaluation so
  far (``{"timesteps", "success_rate"}`` or null);
- ``best_policy.pt`` and ``best_normalization.npz``: the best weights as of step N, if any (a
  resume puts them back, so the best model never comes from a discarded trajectory).

The PPO object itself is rebuilt from the run's config (:func:`~rollrl.training.runner.
build_model`) and these states are loaded into it.  SB3's ``step_N.zip`` of runs trained before
this format are never opened: ``PPO.load`` unpickles whatever the zip holds.
"""

from __future__ import annotations

import json
import math
import os
import random
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from rollrl.training.normalization import Normalization, load_normalization, save_normalization
from rollrl.training.runfolder import RunError

FORMAT = 1
"""Version of the checkpoint layout (``state.json["format"]``)."""

BEST_FILES = ("best_policy.pt", "best_normalization.npz")
"""The run folder's best-model files, copied into each checkpoint."""


@dataclass(frozen=True)
class Checkpoint:
    """A training checkpoint read back from disk (plain data only).

    Attributes:
        path: its folder ``checkpoints/step_N``.
        step: environment steps N.
        tensors: ``model.pt``'s dict (policy, optimizer, torch_rng).
        state: ``state.json``'s dict.
        normalization: ``normalization.npz``'s statistics, or None.
    """

    path: Path
    step: int
    tensors: dict[str, Any]
    state: dict[str, Any]
    normalization: Normalization | None

    @property
    def best(self) -> dict | None:
        """The best periodic evaluation as of this step (timesteps, success_rate) or None."""
        return self.state.get("best")


def checkpoint_steps(run: Path) -> list[int]:
    """Steps N of the complete checkpoints ``run/checkpoints/step_N/``, ascending."""
    folder = run / "checkpoints"
    if not folder.is_dir():
        return []
    steps = []
    for p in folder.iterdir():
        tail = p.name.removeprefix("step_")
        if p.is_dir() and p.name.startswith("step_") and tail.isdigit():
            steps.append(int(tail))
    return sorted(steps)


def save_checkpoint(model, run: Path, best: dict | None) -> Path:
    """Save the model's training state at its current step; returns ``checkpoints/step_N``.

    An existing complete checkpoint of that step is kept as it is (a resumed run reaching a
    step it saved already).

    Args:
        model: the PPO (or RecurrentPPO) model; its env may be a VecNormalize.
        run: the run folder (its best-model files are copied in when ``best`` is set).
        best: the best periodic evaluation so far, or None.
    """
    step = int(model.num_timesteps)
    folder = run / "checkpoints"
    final = folder / f"step_{step}"
    if final.is_dir():
        return final
    tmp = folder / f".step_{step}.tmp"
    if tmp.exists():  # a save of ours killed half-way
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    torch.save(
        {
            "policy": model.policy.state_dict(),
            "optimizer": model.policy.optimizer.state_dict(),
            "torch_rng": torch.get_rng_state(),
        },
        tmp / "model.pt",
    )
    save_normalization(model.get_env(), tmp / "normalization.npz")
    # SB3 draws minibatches from NumPy's legacy global generator: its state is part of ours.
    kind, key, pos, has_gauss, cached = np.random.get_state()  # noqa: NPY002
    version, internal, gauss_next = random.getstate()
    state = {
        "format": FORMAT,
        "num_timesteps": step,
        "n_updates": int(model._n_updates),
        "episode_num": int(model._episode_num),
        "numpy_rng": {"kind": kind, "key": key.tolist(), "pos": int(pos),
                      "has_gauss": int(has_gauss), "cached_gaussian": float(cached)},
        "python_rng": {"version": version, "internal": list(internal), "gauss_next": gauss_next},
        "best": best,
    }
    if best is not None:
        for name in BEST_FILES:
            if (run / name).is_file():
                shutil.copyfile(run / name, tmp / name)
    (tmp / "state.json").write_text(json.dumps(state))
    os.replace(tmp, final)
    return final


def _fail(path: Path, why: str) -> RunError:
    return RunError(f"checkpoint {path}: {why}; resume from another checkpoint or start afresh")


def load_checkpoint(path: Path) -> Checkpoint:
    """Read a checkpoint folder without unpickling anything.

    Raises:
        RunError: a missing or malformed file, or one that holds more than plain data (the
            message names the file).
    """
    path = Path(path)
    for name in ("model.pt", "state.json"):
        if not (path / name).is_file():
            raise _fail(path, f"{name} is missing")
    try:
        tensors = torch.load(path / "model.pt", map_location="cpu", weights_only=True)
    except Exception as exc:  # torch's refusal of a pickled object, or a corrupt file
        raise _fail(path, f"model.pt is not plain tensors ({type(exc).__name__}: "
                          f"{str(exc).splitlines()[0] if str(exc) else ''})") from None
    if not isinstance(tensors, dict) or not {"policy", "optimizer", "torch_rng"} <= set(tensors):
        raise _fail(path, "model.pt lacks policy, optimizer or torch_rng")
    try:
        state = json.loads((path / "state.json").read_text())
    except (ValueError, UnicodeDecodeError) as exc:
        raise _fail(path, f"state.json is not valid JSON ({exc})") from None
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise _fail(path, f"state.json is not format {FORMAT}")
    step = state.get("num_timesteps")
    if not isinstance(step, int) or step < 0 or path.name != f"step_{step}":
        raise _fail(path, f"state.json num_timesteps {step!r} does not match the folder name")
    best = state.get("best")
    if best is not None and not (
        isinstance(best, dict)
        and isinstance(best.get("timesteps"), int)
        and isinstance(best.get("success_rate"), int | float)
        and math.isfinite(best["success_rate"])
    ):
        raise _fail(path, f"state.json best {best!r} is not {{timesteps, success_rate}}")
    norm = load_normalization(path / "normalization.npz", missing_ok=True)
    return Checkpoint(path, step, tensors, state, norm)


def restore(model, ckpt: Checkpoint) -> None:
    """Load a checkpoint into a model freshly built from the run's config.

    Sets the policy and optimizer states, PPO's counters, the observation statistics of a
    VecNormalize env and the global RNG states (torch, NumPy, Python).

    Raises:
        RunError: the weights or statistics do not fit the model built from the config.
    """
    from stable_baselines3.common.vec_env import VecNormalize

    try:
        model.policy.load_state_dict(ckpt.tensors["policy"])
        model.policy.optimizer.load_state_dict(ckpt.tensors["optimizer"])
    except (RuntimeError, KeyError, ValueError) as exc:
        raise _fail(ckpt.path, f"the weights do not fit the run's config ({exc})") from None
    env = model.get_env()
    if isinstance(env, VecNormalize):
        if ckpt.normalization is None:
            raise _fail(ckpt.path, "normalization.npz is missing but the run normalizes")
        norm = ckpt.normalization
        if norm.mean.shape != env.obs_rms.mean.shape:
            raise _fail(ckpt.path, f"normalization.npz has shape {norm.mean.shape}, the env "
                                   f"observes {env.obs_rms.mean.shape}")
        env.obs_rms.mean = norm.mean.astype(np.float64)
        env.obs_rms.var = norm.var.astype(np.float64)
        env.obs_rms.count = norm.count
    s = ckpt.state
    model.num_timesteps = ckpt.step
    model._n_updates = int(s["n_updates"])
    model._episode_num = int(s["episode_num"])
    try:
        r = s["numpy_rng"]
        key = np.asarray(r["key"], dtype=np.uint32)
        np.random.set_state(  # noqa: NPY002
            (r["kind"], key, int(r["pos"]), int(r["has_gauss"]), float(r["cached_gaussian"]))
        )
        p = s["python_rng"]
        random.setstate((int(p["version"]), tuple(int(v) for v in p["internal"]),
                         p["gauss_next"]))
        torch.set_rng_state(ckpt.tensors["torch_rng"])
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise _fail(ckpt.path, f"state.json has malformed RNG states ({exc})") from None
