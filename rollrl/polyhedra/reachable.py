"""Enumerating the reachable set by breadth-first search, and its covering radius.

Notation (:mod:`rollrl.polyhedra.rolling`): configurations (f, x, y, θ); the metric
d = sqrt(|Δp|² + (ℓ·Δθ)²) between configurations with the same face, Δθ wrapped.

:func:`enumerate_reachable` expands every roll of every configuration of a depth level at once
(numpy over the level), skips the roll straight back, and drops duplicates: two configurations
are the same when their face and their rounded (x/q, y/q, θ/q_θ) agree, q = ``resolution``·ℓ
and q_θ = 2π/M ≈ ``resolution`` (a whole number M of steps per turn, so θ = π and θ = −π
round alike).  On a lattice the set grows polynomially with depth (the cube: ~2d² positions
at depth d), on a dense polyhedron exponentially (~(k − 1)^d for k-gon faces).

:func:`covering_radius` measures how well the set covers a region of target configurations
of one face: the largest distance from a target to its nearest reached configuration, found
with a :class:`scipy.spatial.cKDTree` on (x, y, ℓθ) with copies at θ ± 2π.  For a lattice it
stops decreasing at the lattice's own covering radius once the region is filled; for a dense
polyhedron it keeps shrinking with depth.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from rollrl._validation import as_array, integer, positive
from rollrl.errors import RollrlError
from rollrl.polyhedra.rolling import Configuration, RollingPolyhedron

__all__ = ["ReachableSet", "SearchLimitError", "covering_radius", "enumerate_reachable",
           "target_grid"]


class SearchLimitError(RollrlError, RuntimeError):
    """A breadth-first search would exceed its node budget."""


@dataclass(frozen=True)
class Level:
    """One depth level of a breadth-first search (arrays of the new configurations).

    Attributes:
        faces: [n] bottom faces.
        poses: [n, 3] (x, y, θ).
        parent: [n] index of the parent in the whole set (−1 for the start).
        edge: [n] local edge of the parent's face rolled over (−1 for the start).
        depth: number of rolls.
    """

    faces: np.ndarray
    poses: np.ndarray
    parent: np.ndarray
    edge: np.ndarray
    depth: int


def _keys(faces: np.ndarray, poses: np.ndarray, q: float, m_turn: int) -> np.ndarray:
    k = np.empty((len(faces), 4), dtype=np.int64)
    k[:, 0] = faces
    k[:, 1] = np.round(poses[:, 0] / q)
    k[:, 2] = np.round(poses[:, 1] / q)
    k[:, 3] = np.mod(np.round(poses[:, 2] * (m_turn / (2.0 * np.pi))), m_turn)
    return np.ascontiguousarray(k).view(np.dtype((np.void, 32))).ravel()


def bfs_levels(
    rolling: RollingPolyhedron,
    start: Configuration,
    max_depth: int,
    *,
    resolution: float = 1e-7,
    max_nodes: int = 2_000_000,
    keep: Callable[[np.ndarray, np.ndarray, int], np.ndarray] | None = None,
) -> Iterator[Level]:
    """Yield the depth levels 0, 1, … ``max_depth`` of the breadth-first search (module doc).

    Args:
        rolling: the rolling maps.
        start: the start configuration (level 0).
        max_depth: the last depth.
        resolution: relative rounding step of the duplicate test.
        max_nodes: budget of configurations in all.
        keep: optional filter ``keep(faces, poses, depth) -> bool mask`` applied to each new
            level before it is expanded (a planner's pruning).

    Raises:
        SearchLimitError: the next level would take the total over ``max_nodes``.
    """
    start = rolling.check(start, "start")
    q = positive("resolution", resolution) * rolling.polyhedron.length_scale
    m_turn = max(round(2.0 * np.pi / resolution), 1)
    faces = np.array([start.face], dtype=np.int64)
    poses = start.pose2d[None]
    level = Level(faces, poses, np.array([-1]), np.array([-1]), 0)
    visited = np.sort(_keys(faces, poses, q, m_turn))
    total, offset = 1, 0
    came_by = np.array([-1])  # local edge of the current face leading back to the parent
    yield level
    K = rolling.max_edges
    for depth in range(1, int(max_depth) + 1):
        n = len(level.faces)
        if n == 0:
            return
        f = np.repeat(level.faces, K)
        k = np.tile(np.arange(K), n)
        src = np.repeat(np.arange(n), K)
        ok = (k < rolling.n_edges[f]) & (k != np.repeat(came_by, K))
        f, k, src = f[ok], k[ok], src[ok]
        nf, npose = rolling.roll_batch(f, level.poses[src], k)
        keys = _keys(nf, npose, q, m_turn)
        uniq, first = np.unique(keys, return_index=True)
        idx = np.clip(np.searchsorted(visited, uniq), 0, len(visited) - 1)
        new = first[visited[idx] != uniq]
        new.sort()
        if keep is not None and new.size:
            new = new[np.asarray(keep(nf[new], npose[new], depth), dtype=bool)]
        if total + new.size > max_nodes:
            raise SearchLimitError(
                f"depth {depth} would bring the search to {total + new.size} configurations, "
                f"over max_nodes={max_nodes}"
            )
        visited = np.sort(np.concatenate([visited, keys[new]]))
        came_by = rolling.back[f[new], k[new]]
        parent_offset = offset
        offset = total
        total += new.size
        level = Level(nf[new], npose[new], parent_offset + src[new], k[new], depth)
        yield level


@dataclass(frozen=True, eq=False)
class ReachableSet:
    """The configurations reached within a depth, each once, with the tree of sequences.

    Attributes:
        rolling: the rolling maps.
        faces: [n] bottom faces.
        poses: [n, 3] (x, y, θ) (m, m, rad).
        depth: [n] fewest rolls found (breadth first: the shortest sequence).
        parent: [n] index of the configuration it was rolled from (−1 for the start).
        edge: [n] the local edge rolled over from the parent (−1 for the start).
    """

    rolling: RollingPolyhedron
    faces: np.ndarray
    poses: np.ndarray
    depth: np.ndarray
    parent: np.ndarray
    edge: np.ndarray

    def __len__(self) -> int:
        return int(self.faces.size)

    def configuration(self, i: int) -> Configuration:
        """Configuration i."""
        return Configuration.from_pose2d(int(self.faces[i]), self.poses[i])

    def sequence(self, i: int) -> list[int]:
        """The roll sequence (local edge indices) from the start to configuration i."""
        out = []
        while self.parent[i] >= 0:
            out.append(int(self.edge[i]))
            i = int(self.parent[i])
        return out[::-1]

    def counts(self) -> np.ndarray:
        """[max depth + 1] new configurations per depth."""
        return np.bincount(self.depth)


def enumerate_reachable(
    rolling: RollingPolyhedron,
    start: Configuration | None = None,
    depth: int = 8,
    *,
    resolution: float = 1e-7,
    max_nodes: int = 2_000_000,
) -> ReachableSet:
    """Every configuration reachable from ``start`` within ``depth`` rolls (module doc).

    Raises:
        SearchLimitError: more than ``max_nodes`` configurations.

    Example:
        >>> from rollrl.geometry.polyhedron import Polyhedron
        >>> cube = RollingPolyhedron(Polyhedron.cube(1.0))
        >>> enumerate_reachable(cube, depth=2).counts().tolist()
        [1, 4, 12]
    """
    start = rolling.start() if start is None else start
    depth = integer("depth", depth)
    levels = list(bfs_levels(rolling, start, depth, resolution=resolution, max_nodes=max_nodes))
    cat = lambda name: np.concatenate([getattr(lv, name) for lv in levels])  # noqa: E731
    depths = np.concatenate([np.full(len(lv.faces), lv.depth) for lv in levels])
    return ReachableSet(rolling, cat("faces"), cat("poses"), depths, cat("parent"), cat("edge"))


def target_grid(center, radius: float, n_positions: int = 21, n_headings: int = 24) -> np.ndarray:
    """Target configurations (x, y, θ) [m, 3] filling a disc of positions times a turn.

    A square grid of ``n_positions`` per side clipped to the disc of ``radius`` (m) about
    ``center``, times ``n_headings`` headings evenly spaced over (−π, π].
    """
    c = as_array("center", center, (2,))
    r = positive("radius", radius)
    s = np.linspace(-r, r, int(n_positions))
    X, Y = np.meshgrid(s, s, indexing="ij")
    pts = np.stack([X.ravel(), Y.ravel()], axis=-1)
    pts = pts[np.linalg.norm(pts, axis=1) <= r + 1e-12] + c
    th = -np.pi + (np.arange(int(n_headings)) + 1.0) * (2.0 * np.pi / int(n_headings))
    return np.concatenate([np.column_stack([pts, np.full(len(pts), t)]) for t in th])


def covering_radius(
    reachable: ReachableSet,
    face: int,
    targets: np.ndarray,
    *,
    length_scale: float | None = None,
    by_depth: bool = False,
):
    """Largest distance from a target of ``face`` to the nearest reached configuration.

    Args:
        reachable: the enumerated set.
        face: the face of the targets.
        targets: [m, 3] (x, y, θ) target configurations (e.g. :func:`target_grid`).
        length_scale: ℓ of the metric (m); None: the mean edge length.
        by_depth: return the radius using the configurations of depth ≤ d, for every d.

    Returns:
        The covering radius (m), or [max depth + 1] of them with ``by_depth`` (∞ where no
        configuration of the face is reached yet).
    """
    tg = as_array("targets", targets, (3,))
    ell = (reachable.rolling.polyhedron.length_scale if length_scale is None
           else float(length_scale))
    mask = reachable.faces == int(face)
    depths = np.arange(int(reachable.depth.max()) + 1) if by_depth else [None]
    q = np.column_stack([tg[:, :2], ell * tg[:, 2]])
    best = np.full(len(tg), np.inf)
    out = []
    for d in depths:
        sel = mask & (reachable.depth == d) if d is not None else mask
        if sel.any():
            p = reachable.poses[sel]
            pts = np.concatenate([np.column_stack([p[:, :2], ell * (p[:, 2] + s)])
                                  for s in (-2.0 * np.pi, 0.0, 2.0 * np.pi)])
            dist, _ = cKDTree(pts).query(q)
            best = np.minimum(best, dist)
        out.append(float(best.max()))
    return np.array(out) if by_depth else out[0]
