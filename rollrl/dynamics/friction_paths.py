"""Which reorientations of a body the plates can make inside the friction cone (quasi-statically).

Notation (docs/design.md §3.2; :mod:`rollrl.dynamics.plates_forces` for the forces):

- n ∈ S²: the body-frame direction that points up, n = Rᵀe_z for the body's orientation R.  The
  upper contact is the support point s(n), the lower one s(−n) (both in the body frame), so
  the contact axis d = s(n) − s(−n) and every force ratio of the quasi-static model depend on n
  alone: turning the body about the plates' normal e_z turns the contacts, the weight and the
  forces together.
- ρ(n) = max(ratio_top, ratio_bot), the larger tangential/normal ratio of the two contacts
  (:func:`~rollrl.dynamics.plates_forces.plate_contact_forces` with the grasp's weight and centre
  of mass).  Without gravity ρ(n) = |d − (d·n)n| / (d·n), the two-force body's |d_xy|/d_z.
- Rolling moves n along any path on S² (the plate's two velocity components turn the body about
  two independent horizontal axes), so a start n₀ can be brought to a goal n_g inside the cone
  μ only if some path from n₀ to n_g keeps ρ ≤ μ.  The least such bound over all paths is the
  *bottleneck* ρ* = min over paths of max ρ along the path; the reorientation is friction-
  feasible (as a necessary condition, quasi-statically) iff ρ* ≤ μ.
- Closed form (the test): an ellipsoid of revolution with semi-axes a (symmetry axis) and c,
  without gravity, has ρ = (a² − c²)|sin φ cos φ| / (a² sin²φ + c² cos²φ) at the angle φ
  between n and the axis orthogonal to the symmetry axis; its maximum (a² − c²)/(2ac) =
  (k² − 1)/(2k) for the aspect k = a/c lies on a ring that separates the lying from the standing
  poses, so that is ρ* between them.  A prolate body of aspect ≥ 2.42 cannot be stood up by
  plates of μ = 1, however it is rolled.

:func:`friction_bottleneck` computes ρ* on the vertices of a subdivided icosahedron (graph
bottleneck: the least threshold at which n₀'s and n_g's vertices are connected through vertices
of ρ below it, by bisection over the sorted vertex values with scipy's connected components).
It reports the change from the grid one subdivision coarser as its error estimate.
:func:`friction_path` gives a path that attains it: the shortest chain of grid vertices from
n₀ to n_g whose ρ stays at most ρ* (the way a reorientation inside the cone can go).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra

from rollrl._validation import as_array
from rollrl.dynamics.plates_forces import GraspSpec, plate_contact_forces
from rollrl.errors import InvalidInputError
from rollrl.geometry.mesh import icosphere
from rollrl.geometry.surface import Surface

__all__ = ["FrictionBottleneck", "FrictionPath", "friction_bottleneck", "friction_path",
           "upright_friction_ratios"]


def _unit(name: str, n) -> np.ndarray:
    v = as_array(name, n)
    if v.shape[-1] != 3:
        raise InvalidInputError(f"{name} must hold 3-vectors, got shape {v.shape}")
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    if not np.all(norm > 0):
        raise InvalidInputError(f"{name} must be non-zero directions, got {v}")
    return v / norm


def _frames(n: np.ndarray) -> np.ndarray:
    """Rotations Q [N, 3, 3] with rows (t₁, t₂, n): Q n = e_z (a world frame with n up)."""
    a = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    t1 = np.cross(a, n)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(n, t1)
    return np.stack([t1, t2, n], axis=1)


def upright_friction_ratios(surface: Surface, n, grasp: GraspSpec) -> np.ndarray:
    """ρ(n): the larger tangential/normal force ratio of the two contacts with n up, [N, 3] -> [N].

    Args:
        surface: the body (its support map gives the contacts).
        n: body-frame up directions (normalized here).
        grasp: grasp force, weight (``mass``, ``gravity``) and centre of mass (``com``, body
            frame); μ is not used.
    """
    n = _unit("n", np.atleast_2d(n))
    top = surface.support_point(n)
    bot = surface.support_point(-n)
    Q = _frames(n)
    c_top = np.einsum("nij,nj->ni", Q, top)
    c_bot = np.einsum("nij,nj->ni", Q, bot)
    weight = grasp.mass * grasp.gravity
    com = np.einsum("nij,j->ni", Q, np.asarray(grasp.com, dtype=np.float64))
    F_top, F_bot, _ = plate_contact_forces(c_top, c_bot, grasp.grasp_force, weight,
                                           com if weight > 0 else None)
    r_top = np.hypot(F_top[:, 0], F_top[:, 1]) / np.abs(F_top[:, 2])
    r_bot = np.hypot(F_bot[:, 0], F_bot[:, 1]) / np.abs(F_bot[:, 2])
    return np.maximum(r_top, r_bot)


@dataclass(frozen=True)
class FrictionBottleneck:
    """ρ* between a start and a goal (module doc).

    Attributes:
        value: ρ*, the least largest force ratio over paths from the start to the goal.
        start: ρ(n₀).
        goal: ρ(n_g).
        mu: the grasp's friction coefficient.
        grid_error: |ρ* − ρ* of the grid one subdivision coarser| (the grid's error estimate).
    """

    value: float
    start: float
    goal: float
    mu: float
    grid_error: float

    @property
    def feasible(self) -> bool:
        """ρ* ≤ μ: some rolling path stays inside the friction cone (quasi-statically)."""
        return self.value <= self.mu


_GRIDS: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def _grid(subdivisions: int) -> tuple[np.ndarray, np.ndarray]:
    """(unit vertices [V, 3], unique edges [E, 2]) of the subdivided icosahedron (cached)."""
    if subdivisions not in _GRIDS:
        mesh = icosphere(subdivisions)
        f = mesh.faces
        e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
        e = np.unique(np.sort(e, axis=1), axis=0)
        _GRIDS[subdivisions] = (mesh.vertices, e)
    return _GRIDS[subdivisions]


def _endpoints(surface: Surface, n_start, n_goal, grasp: GraspSpec, subdivisions):
    """The checked arguments of a start-to-goal query: (n₀ [3], n_g [3], their ρ [2])."""
    if not (isinstance(subdivisions, (int, np.integer)) and 2 <= subdivisions <= 7):
        raise InvalidInputError(f"subdivisions must be an integer in 2..7, got {subdivisions!r}")
    n0 = _unit("n_start", n_start).reshape(3)
    ng = _unit("n_goal", n_goal).reshape(3)
    return n0, ng, upright_friction_ratios(surface, np.stack([n0, ng]), grasp)


def friction_bottleneck(surface: Surface, n_start, n_goal, grasp: GraspSpec,
                        subdivisions: int = 5) -> FrictionBottleneck:
    """ρ* for bringing the up direction from ``n_start`` to ``n_goal`` (module doc).

    Args:
        surface: the body.
        n_start: body-frame up direction at the start, [3] (R₀ᵀe_z).
        n_goal: body-frame up direction of the goal, [3] (R_gᵀe_z).
        grasp: grasp force, μ, weight and centre of mass.
        subdivisions: of the icosahedron (5: 10,242 directions, edges ≈ 0.03 rad; 2 to 7);
            ``grid_error`` is the change from one subdivision fewer.

    Raises:
        InvalidInputError: a zero direction, or subdivisions outside 2..7.
    """
    n0, ng, ends = _endpoints(surface, n_start, n_goal, grasp, subdivisions)
    fine, coarse = (_bottleneck(surface, n0, ng, ends, grasp, s)
                    for s in (int(subdivisions), int(subdivisions) - 1))
    return FrictionBottleneck(fine, float(ends[0]), float(ends[1]), float(grasp.mu),
                              abs(fine - coarse))


def _vertex_graph(surface: Surface, n0: np.ndarray, ng: np.ndarray, ends: np.ndarray,
                  grasp: GraspSpec, subdivisions: int):
    """(directions [V + 2, 3], their ρ [V + 2], edges [E, 2], edge levels [E], ρ*) of one grid.

    The start and the goal are the nodes V and V + 1, joined to their nearest vertex; an edge's
    level is the larger ρ of its two ends; ρ* the least level joining the start to the goal.
    """
    verts, edges = _grid(subdivisions)
    V = len(verts)
    rho = np.concatenate([upright_friction_ratios(surface, verts, grasp), ends])
    near = np.argmax(verts @ np.stack([n0, ng]).T, axis=0)
    edges = np.concatenate([edges, [[V, near[0]], [V + 1, near[1]]]])
    w = np.maximum(rho[edges[:, 0]], rho[edges[:, 1]])
    levels = np.unique(w)
    lo, hi = 0, len(levels) - 1  # with every edge the graph is connected: levels[hi] joins

    def joined(level: float) -> bool:
        keep = w <= level
        g = coo_matrix((np.ones(int(keep.sum())), (edges[keep, 0], edges[keep, 1])),
                       shape=(V + 2, V + 2))
        _, label = connected_components(g, directed=False)
        return bool(label[V] == label[V + 1])

    while lo < hi:
        mid = (lo + hi) // 2
        if joined(levels[mid]):
            hi = mid
        else:
            lo = mid + 1
    return np.concatenate([verts, n0[None], ng[None]]), rho, edges, w, float(levels[lo])


def _bottleneck(surface: Surface, n0: np.ndarray, ng: np.ndarray, ends: np.ndarray,
                grasp: GraspSpec, subdivisions: int) -> float:
    """ρ* on one grid: the start and the goal join it through their nearest vertex."""
    return _vertex_graph(surface, n0, ng, ends, grasp, subdivisions)[4]


@dataclass(frozen=True)
class FrictionPath:
    """A shortest rolling path of the up direction among those whose largest ratio is ρ*.

    Attributes:
        points: unit body-frame up directions [K, 3] from the start to the goal (the grid's
            vertices between them).
        ratios: ρ at each point [K].
        value: ρ*, the largest of ``ratios`` (the bottleneck on this grid).
    """

    points: np.ndarray
    ratios: np.ndarray
    value: float


def friction_path(surface: Surface, n_start, n_goal, grasp: GraspSpec,
                  subdivisions: int = 4) -> FrictionPath:
    """The shortest path (in angle) from ``n_start`` to ``n_goal`` whose ρ stays ≤ ρ*.

    The path that a reorientation inside the friction cone can follow: among the grid's paths
    whose every vertex has ρ at most the bottleneck ρ* (:func:`friction_bottleneck`; 1e-9 above
    it, the round-off of equal levels), the one of least length along the grid's edges (scipy's
    Dijkstra on the edges' angles; 6–11 % longer than the geodesic where every path is free).

    Args:
        surface: the body.
        n_start: body-frame up direction at the start, [3].
        n_goal: body-frame up direction of the goal, [3].
        grasp: grasp force, weight and centre of mass (μ is not used).
        subdivisions: of the icosahedron (4: 2,562 directions, edges ≈ 0.08 rad; 2 to 7).

    Raises:
        InvalidInputError: a zero direction, or subdivisions outside 2..7.
    """
    n0, ng, ends = _endpoints(surface, n_start, n_goal, grasp, subdivisions)
    nodes, rho, edges, w, level = _vertex_graph(surface, n0, ng, ends, grasp, int(subdivisions))
    keep = w <= level + 1e-9  # ρ* itself, not the round-off among equal levels (a sphere's ~1e-17)
    e = edges[keep]
    length = np.arccos(np.clip(np.einsum("ei,ei->e", nodes[e[:, 0]], nodes[e[:, 1]]), -1, 1))
    N = len(nodes)
    g = coo_matrix((np.maximum(length, 1e-12), (e[:, 0], e[:, 1])), shape=(N, N))
    _, pred = dijkstra(g, directed=False, indices=N - 2, return_predecessors=True)
    order = [N - 1]
    while order[-1] != N - 2:
        order.append(int(pred[order[-1]]))
    order = np.array(order[::-1])
    return FrictionPath(nodes[order], rho[order], level)
