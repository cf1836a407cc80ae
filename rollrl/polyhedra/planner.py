"""Planning by tipping: the shortest roll sequence that brings a polyhedron near a target.

Notation (:mod:`rollrl.polyhedra.rolling`): configurations (f, x, y, θ); the metric
d = sqrt(|Δp|² + (ℓ·Δθ)²) between configurations with the same face (ℓ = 0 ignores the heading).

:func:`plan_rolls` searches the reachable set breadth first (:func:`~rollrl.polyhedra.reachable.
bfs_levels`, a whole depth level at a time), so the first level with a configuration of the
target face within ``tolerance`` of the target holds a shortest sequence; among that level's
hits it returns the closest.  It prunes with an admissible bound: a roll moves the reference
point by at most D_max (the longest step of the polyhedron), so a configuration at depth k whose
position is farther than ``tolerance`` + (max_depth − k)·D_max from the target's cannot finish
in time and is not expanded.  Duplicates are dropped, so on a lattice the search is polynomial
in depth; on a dense polyhedron it is exponential, and the tolerance decides the depth
(the covering radius of :func:`~rollrl.polyhedra.reachable.covering_radius` at depth d is the
tolerance that depth d meets everywhere).

Before searching, the target is checked against the structure of the reachable set
(:func:`~rollrl.polyhedra.lattice.lattice_structure`): when it is a lattice and no lattice point
lies within the tolerance, :class:`UnreachableTargetError` names the nearest reachable
configuration and its distance, instead of searching forever.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rollrl._validation import integer, positive
from rollrl.errors import InvalidInputError, RollrlError
from rollrl.polyhedra.lattice import LatticeStructure, NearestReachable, lattice_structure
from rollrl.polyhedra.reachable import SearchLimitError, bfs_levels
from rollrl.polyhedra.rolling import Configuration, RollingPolyhedron, wrap_angle

__all__ = ["PlanningError", "RollPlan", "UnreachableTargetError", "plan_rolls"]


class UnreachableTargetError(RollrlError, ValueError):
    """No reachable configuration lies within the tolerance of the target.

    Attributes:
        target: the target.
        nearest: the nearest reachable configuration and its distance.
        tolerance: the tolerance asked for (m).
    """

    def __init__(self, target: Configuration, nearest: NearestReachable, tolerance: float):
        self.target, self.nearest, self.tolerance = target, nearest, tolerance
        kind = ("the nearest reachable configuration is" if nearest.exact
                else "reachable configurations come no closer than")
        super().__init__(
            f"target {target} is not reachable within tolerance {tolerance:.6g} m: {kind} "
            f"{nearest.configuration} at distance {nearest.distance:.6g} m"
        )


class PlanningError(RollrlError, RuntimeError):
    """No roll sequence within the search limits reaches the target within the tolerance."""


@dataclass(frozen=True)
class RollPlan:
    """A roll sequence and what it reaches.

    Attributes:
        edges: local edge indices, one per roll (each of the bottom face at that moment).
        configurations: the start and the configuration after each roll.
        error: distance of the last configuration to the target (m).
        explored: configurations the search generated.
    """

    edges: tuple[int, ...]
    configurations: tuple[Configuration, ...]
    error: float
    explored: int

    @property
    def final(self) -> Configuration:
        """The configuration the plan reaches."""
        return self.configurations[-1]

    def __len__(self) -> int:
        return len(self.edges)


def _distance(poses: np.ndarray, target: Configuration, ell: float) -> np.ndarray:
    dth = wrap_angle(poses[:, 2] - target.heading)
    return np.sqrt((poses[:, 0] - target.x) ** 2 + (poses[:, 1] - target.y) ** 2
                   + (ell * dth) ** 2)


def plan_rolls(
    rolling: RollingPolyhedron,
    start: Configuration,
    target: Configuration,
    tolerance: float,
    *,
    length_scale: float | None = None,
    max_depth: int = 16,
    max_nodes: int = 1_000_000,
    structure: LatticeStructure | None = None,
) -> RollPlan:
    """A shortest roll sequence from ``start`` to within ``tolerance`` of ``target``.

    Args:
        rolling: the rolling maps of the polyhedron.
        start: the start configuration.
        target: the target configuration (face, position of the reference point, heading).
        tolerance: the largest acceptable distance d to the target (m).
        length_scale: ℓ of the metric (m); None: the mean edge length; 0: heading ignored.
        max_depth: the longest sequence searched.
        max_nodes: budget of configurations the search may generate.
        structure: the precomputed structure of the set reachable from ``start``.

    Returns:
        The plan (the first level of the breadth-first search with a hit, its closest hit).

    Raises:
        UnreachableTargetError: the reachable set is a lattice (or has finitely many
            headings) and none of it lies within ``tolerance``: the message names the
            nearest reachable configuration and its distance.
        PlanningError: no sequence of ≤ ``max_depth`` rolls within ``max_nodes``
            configurations (the message gives the closest configuration found).

    Example:
        >>> from rollrl.geometry.polyhedron import Polyhedron
        >>> cube = RollingPolyhedron(Polyhedron.cube(1.0))
        >>> east = Configuration(0, 1.0, 0.0, np.pi / 2)  # one edge east, a quarter turn
        >>> plan_rolls(cube, cube.start(), east, 1e-9).edges  # three rolls about a corner
        (0, 3, 1)
    """
    start = rolling.check(start, "start")
    target = rolling.check(target, "target")
    tol = positive("tolerance", tolerance)
    ell = rolling.polyhedron.length_scale if length_scale is None else float(length_scale)
    if not np.isfinite(ell) or ell < 0:
        raise InvalidInputError(f"length_scale must be ≥ 0, got {length_scale!r}")
    max_depth = integer("max_depth", max_depth)
    if structure is None:
        structure = lattice_structure(rolling, start, length_scale=ell)
    elif structure.start != start:
        raise InvalidInputError(
            f"structure was computed for start {structure.start}, not {start}"
        )
    if structure.heading_order is not None:
        nearest = structure.nearest(target)
        if nearest.distance > tol * (1.0 + 1e-9):
            raise UnreachableTargetError(target, nearest, tol)
    d_max = float(np.linalg.norm(rolling.displacement, axis=-1).max())

    def keep(faces, poses, depth):
        far = np.hypot(poses[:, 0] - target.x, poses[:, 1] - target.y)
        return far - tol <= (max_depth - depth) * d_max + 1e-12 * rolling.polyhedron.length_scale

    levels = []
    best = (np.inf, None)
    explored = 0
    try:
        for level in bfs_levels(rolling, start, max_depth, max_nodes=max_nodes, keep=keep):
            levels.append(level)
            explored += len(level.faces)
            on_face = np.flatnonzero(level.faces == target.face)
            if on_face.size == 0:
                continue
            d = _distance(level.poses[on_face], target, ell)
            i = int(np.argmin(d))
            if d[i] < best[0]:
                best = (float(d[i]), (len(levels) - 1, int(on_face[i])))
            if d[i] <= tol:
                return _plan(rolling, levels, len(levels) - 1, int(on_face[i]), float(d[i]),
                             explored)
    except SearchLimitError as exc:
        raise PlanningError(
            f"no roll sequence reaches {target} within {tol:.6g} m before the search budget "
            f"ran out ({exc}); closest found: {_describe(levels, best)}. Raise max_nodes or "
            "the tolerance"
        ) from exc
    raise PlanningError(
        f"no roll sequence of ≤ {max_depth} rolls reaches {target} within {tol:.6g} m "
        f"(searched {explored} configurations); closest found: {_describe(levels, best)}. "
        "Raise max_depth or the tolerance"
    )


def _describe(levels, best) -> str:
    if best[1] is None:
        return "none with the target face"
    lv, i = best[1]
    c = Configuration.from_pose2d(int(levels[lv].faces[i]), levels[lv].poses[i])
    return f"{c} at distance {best[0]:.6g} m after {lv} rolls"


def _plan(rolling, levels, lv: int, i: int, error: float, explored: int) -> RollPlan:
    offsets = np.cumsum([0] + [len(level.faces) for level in levels])
    edges, configs = [], []
    while lv >= 0:
        level = levels[lv]
        configs.append(Configuration.from_pose2d(int(level.faces[i]), level.poses[i]))
        if lv > 0:
            edges.append(int(level.edge[i]))
            i = int(level.parent[i] - offsets[lv - 1])
        lv -= 1
    return RollPlan(tuple(edges[::-1]), tuple(configs[::-1]), error, explored)
