"""The observation statistics of a run, saved and loaded in one place.

A run that normalizes its observations (``train.normalize_observations``, SB3's
``VecNormalize``) keeps them as ``normalization.npz``: plain arrays ``mean`` and ``var``
[obs_dim] and the scalars ``count``, ``clip_obs`` and ``epsilon``.  The run folder's
``normalization.npz`` and ``best_normalization.npz`` and each checkpoint's
``normalization.npz`` are written by :func:`save_normalization` and read by
:func:`load_normalization` (``allow_pickle=False``: nothing is unpickled), whoever reads them
(resume, :func:`~rollrl.training.checkpoint.load_agent`, eval.py).  A normalized observation
is clip((o − mean)/√(var + epsilon), ±clip_obs), as ``VecNormalize.normalize_obs`` computes it.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rollrl.training.runfolder import RunError

KEYS = ("mean", "var", "count", "clip_obs", "epsilon")
"""The arrays of a ``normalization.npz``."""


@dataclass(frozen=True)
class Normalization:
    """A run's observation statistics (the arrays as stored)."""

    mean: np.ndarray
    """Running mean of the observations [obs_dim]."""
    var: np.ndarray
    """Running variance [obs_dim] (≥ 0)."""
    count: float
    """Observations the statistics were computed from."""
    clip_obs: float
    """Normalized observations are clipped to ±clip_obs (> 0)."""
    epsilon: float
    """Added to the variance before the square root (> 0)."""

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        """clip((obs − mean)/√(var + epsilon), ±clip_obs) for obs [..., obs_dim]."""
        return np.clip((obs - self.mean) / np.sqrt(self.var + self.epsilon), -self.clip_obs,
                       self.clip_obs)


def save_normalization(venv, path: Path) -> None:
    """Observation statistics of a VecNormalize env as plain arrays (nothing for other envs)."""
    from stable_baselines3.common.vec_env import VecNormalize

    if isinstance(venv, VecNormalize):
        rms = venv.obs_rms
        np.savez(path, mean=rms.mean, var=rms.var, count=rms.count, clip_obs=venv.clip_obs,
                 epsilon=venv.epsilon)


def load_normalization(path: str | Path, *, shape: tuple[int, ...] | None = None,
                       missing_ok: bool = False) -> Normalization | None:
    """Read a ``normalization.npz`` written by :func:`save_normalization`, checked.

    Args:
        path: the file.
        shape: the observation shape the statistics must have (None: any).
        missing_ok: return None for a file that does not exist (a run that does not normalize)
            instead of raising.

    Raises:
        RunError: the file is missing (unless ``missing_ok``), not an archive of plain arrays
            (corrupt, truncated, pickled objects, keys missing), malformed (non-finite or
            non-numeric values, mean and var of different shapes, var < 0, clip_obs or epsilon
            not a positive scalar, count not a scalar ≥ 0) or of another shape than ``shape``;
            the message names the file.
    """
    path = Path(path)
    if not path.is_file():
        if missing_ok and not path.exists():
            return None
        raise RunError(f"{path}: no observation statistics there (the file is missing)")
    try:
        data = np.load(path, allow_pickle=False)
        if not isinstance(data, np.lib.npyio.NpzFile):
            raise ValueError("a single array, not an .npz archive of named arrays")
        with data:
            missing = [k for k in KEYS if k not in data.files]
            if missing:
                raise KeyError(f"it lacks {missing}")
            arrays = {k: np.asarray(data[k]) for k in KEYS}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise RunError(
            f"{path}: not readable observation statistics ({exc}); the file is corrupt or was "
            "not written by train.py"
        ) from None
    mean, var = arrays["mean"], arrays["var"]
    scalars = [arrays[k] for k in ("count", "clip_obs", "epsilon")]
    if not (
        all(a.dtype.kind in "fiu" for a in arrays.values())  # real numbers
        and all(np.all(np.isfinite(a)) for a in arrays.values())
        and mean.shape == var.shape
        and np.all(var >= 0)
        and all(a.size == 1 for a in scalars)
        and arrays["count"].item() >= 0
        and arrays["clip_obs"].item() > 0
        and arrays["epsilon"].item() > 0
    ):
        raise RunError(
            f"{path}: malformed observation statistics (needed: finite numeric mean and var of "
            "one shape, var ≥ 0, scalars count ≥ 0 and positive clip_obs and epsilon; got "
            + ", ".join(f"{k} {a.dtype}{list(a.shape)}" for k, a in arrays.items())
            + "); the file is corrupt or was not written by train.py"
        )
    if shape is not None and mean.shape != tuple(shape):
        raise RunError(
            f"{path}: statistics for observations of shape {mean.shape}, but the env observes "
            f"{tuple(shape)}: checkpoint and env differ"
        )
    return Normalization(mean, var, float(arrays["count"].item()),
                         float(arrays["clip_obs"].item()), float(arrays["epsilon"].item()))
