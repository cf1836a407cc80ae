"""Coverage of the sphere of directions by body-frame contact samples (batched).

A fixed near-uniform set of K directions (an icosphere's vertices) is marked covered when a
sample's direction lies within ``radius`` (rad) of it; coverage is the covered fraction ∈ [0, 1].
"""

from __future__ import annotations

import numpy as np

from rollrl.errors import InvalidInputError
from rollrl.geometry.mesh import icosphere


class DirectionCoverage:
    """Batched coverage of the sphere of directions.

    Args:
        n_envs: batch size B.
        subdivisions: icosphere level of the reference directions (3 → 642 directions).
        radius: angular radius (rad) within which a sample covers a reference direction.
    """

    def __init__(self, n_envs: int, subdivisions: int = 3, radius: float = np.deg2rad(10.0)):
        if not 0 < radius < np.pi:
            raise InvalidInputError(f"radius must be in (0, π) rad, got {radius}")
        self.directions = icosphere(subdivisions).vertices  # [K, 3]
        self.cos_radius = float(np.cos(radius))
        self.covered = np.zeros((int(n_envs), self.directions.shape[0]), dtype=bool)

    def reset(self, mask) -> None:
        """Forget the samples of the envs in ``mask`` [B]."""
        self.covered[np.asarray(mask, dtype=bool)] = False

    def add(self, points: np.ndarray, mask: np.ndarray) -> None:
        """Mark directions near body-frame samples points [B, k, 3] (mask [B, k])."""
        p = np.where(np.asarray(mask, dtype=bool)[..., None], np.nan_to_num(points), 0.0)
        norm = np.linalg.norm(p, axis=-1, keepdims=True)
        d = np.divide(p, norm, out=np.zeros_like(p), where=norm > 0)
        hit = np.einsum("bki,ji->bkj", d, self.directions) >= self.cos_radius  # [B, k, K]
        self.covered |= hit.any(axis=1)

    @property
    def fraction(self) -> np.ndarray:
        """Covered fraction per env, [B]."""
        return self.covered.mean(axis=1)
