"""Rolling a convex polyhedron over its edges on the plane z = 0, as exact maps.

Notation (docs/design.md §2, §3.9; :mod:`rollrl.geometry.polyhedron`):

- A **configuration** is (f, x, y, θ): face f down on z = 0, (x, y) the ground projection of the
  reference point c (the volume centroid, m), θ the heading (rad, wrapped to (−π, π]): the
  rotation about z from face f's canonical pose R⁰_f.  R⁰_f is the smallest rotation taking the
  outward normal n_f to −e_z (a rotation by π about x when n_f = +e_z).  The full rigid pose is

      R = R_z(θ) R⁰_f,   p = (x, y, h_f) − R c,   world point of body point v: R v + p,

  with h_f = d_f − n_f·c the height of c above face f.
- Face f's **local frame** is the plane frame of R⁰_f with c at its origin; Q_f [k_f, 2] is
  the face's polygon there, counter-clockwise seen from above (+z, the body above it).  Local
  edge k of face f runs from Q_f[k] to Q_f[k + 1] (cyclic).  A configuration is the planar
  rigid motion T = (θ, x, y) ∈ SE(2) that places the local frame in the world.
- **Rolling over edge k** of the bottom face f tips the body about that edge (a line in the
  plane) by π − φ_e onto the adjacent face g.  The edge does not move, so g's footprint is the
  unfolding of g across the edge: T' = T · E_{f,k}, where E_{f,k} ∈ SE(2) is the fixed motion
  that maps g's copy of the edge onto f's.  E_{g,k'} = E_{f,k}⁻¹ for the same edge seen from g
  (edge k' of g): rolling back restores the configuration.  A sequence of rolls is a product
  of these constant motions, composed exactly (no integration).

The 3D form, :meth:`RollingPolyhedron.tip`, rotates the pose (R, p) about the edge line
itself (Rodrigues); the tests check that both forms agree and that no vertex goes below the
plane during a roll.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rollrl._validation import as_array
from rollrl.errors import InvalidInputError
from rollrl.geometry.charts import angle_between
from rollrl.geometry.planar_curves import wrap_angle
from rollrl.geometry.polyhedron import Polyhedron
from rollrl.geometry.so3 import exp_so3

__all__ = ["Configuration", "RollingPolyhedron", "compose", "wrap_angle"]


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Planar rigid motions a · b, each (x, y, θ); [..., 3] x [..., 3] -> [..., 3]."""
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    return np.stack([x, y, wrap_angle(a[..., 2] + b[..., 2])], axis=-1)


def inverse(a: np.ndarray) -> np.ndarray:
    """Inverse planar rigid motion of (x, y, θ); [..., 3] -> [..., 3]."""
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack([-(c * a[..., 0] + s * a[..., 1]), s * a[..., 0] - c * a[..., 1],
                     wrap_angle(-a[..., 2])], axis=-1)


@dataclass(frozen=True)
class Configuration:
    """A rolling configuration (module doc): face f down, reference point at (x, y), heading θ.

    Attributes:
        face: index of the bottom face.
        x: ground projection of the reference point, m.
        y: m.
        heading: θ, rad in (−π, π].
    """

    face: int
    x: float = 0.0
    y: float = 0.0
    heading: float = 0.0

    @property
    def pose2d(self) -> np.ndarray:
        """(x, y, θ) as a [3] array."""
        return np.array([self.x, self.y, self.heading])

    @property
    def position(self) -> np.ndarray:
        """(x, y) as a [2] array (m)."""
        return np.array([self.x, self.y])

    @classmethod
    def from_pose2d(cls, face: int, pose) -> Configuration:
        """From a face and an (x, y, θ) array (θ is wrapped)."""
        p = np.asarray(pose, dtype=np.float64)
        return cls(int(face), float(p[0]), float(p[1]), float(wrap_angle(p[2])))

    def __str__(self) -> str:
        return (f"(face {self.face}, x={self.x:.6g} m, y={self.y:.6g} m, "
                f"heading={self.heading:.6g} rad)")


class RollingPolyhedron:
    """The rolling maps of a convex polyhedron on the plane (module doc for the notation).

    Args:
        polyhedron: the body.

    Attributes:
        polyhedron: the body.
        n_edges: [F] edges per face k_f.
        max_edges: K = max k_f.
        local: per face, Q_f [k_f, 2] (m).
        vertex_cycle: per face, the vertex indices of Q_f's corners.
        neighbor: [F, K] face across local edge k (−1 past k_f).
        back: [F, K] local index of the same edge in the neighbour face.
        step: [F, K, 3] E_{f,k} as (x, y, θ) (zeros past k_f).
        roll_angle: [F, K] π − φ_e, the tip angle of the roll (rad).
        arc_length: [F, K] length of the reference point's circular path during the roll (m).
        displacement: [F, K, 2] ground displacement of the reference point in the local frame
            of the face before the roll (m): step[..., :2].
        edge_normal_angle: [F, K] direction (rad) of each edge's outward normal, local frame.
    """

    def __init__(self, polyhedron: Polyhedron):
        if not isinstance(polyhedron, Polyhedron):
            raise InvalidInputError(
                f"polyhedron must be a Polyhedron, got {type(polyhedron).__name__} "
                "(build one with Polyhedron.from_vertices)"
            )
        P = self.polyhedron = polyhedron
        c = P.centroid
        F = P.n_faces
        self.reference = c
        self.height = P.offsets - P.normals @ c
        self.canonical = np.stack([_down_rotation(n) for n in P.normals])
        self.local, self.vertex_cycle = [], []
        for f, cyc in enumerate(P.faces):
            cyc = cyc[::-1]  # ccw about n_f from outside = clockwise seen from above
            q = (P.vertices[cyc] - c) @ self.canonical[f].T
            self.local.append(q[:, :2].copy())
            self.vertex_cycle.append(np.array(cyc, dtype=np.int64))
        self.n_edges = np.array([len(q) for q in self.local], dtype=np.int64)
        K = self.max_edges = int(self.n_edges.max())
        where: dict[tuple[int, int], tuple[int, int]] = {}
        for f, cyc in enumerate(self.vertex_cycle):
            for k in range(len(cyc)):
                where[(int(cyc[k]), int(cyc[(k + 1) % len(cyc)]))] = (f, k)
        self.neighbor = -np.ones((F, K), dtype=np.int64)
        self.back = -np.ones((F, K), dtype=np.int64)
        self.step = np.zeros((F, K, 3))
        self.roll_angle = np.zeros((F, K))
        self.arc_length = np.zeros((F, K))
        for f, cyc in enumerate(self.vertex_cycle):
            k_f = len(cyc)
            for k in range(k_f):
                a, b = int(cyc[k]), int(cyc[(k + 1) % k_f])
                g, kg = where[(b, a)]
                self.neighbor[f, k], self.back[f, k] = g, kg
                self.step[f, k] = _edge_motion(
                    self.local[f][k], self.local[f][(k + 1) % k_f],
                    self.local[g][(kg + 1) % len(self.vertex_cycle[g])], self.local[g][kg],
                )
                tip = float(angle_between(P.normals[f], P.normals[g]))
                va, vb = P.vertices[a], P.vertices[b]
                u = (vb - va) / np.linalg.norm(vb - va)
                r = np.linalg.norm((c - va) - ((c - va) @ u) * u)
                self.roll_angle[f, k], self.arc_length[f, k] = tip, r * tip
        self.displacement = self.step[..., :2].copy()
        self.edge_normal_angle = np.zeros((F, K))
        for f, q in enumerate(self.local):
            e = np.roll(q, -1, axis=0) - q
            self.edge_normal_angle[f, : len(q)] = np.arctan2(-e[:, 0], e[:, 1])

    # -- configurations -------------------------------------------------------------------------
    @property
    def n_faces(self) -> int:
        """F."""
        return self.polyhedron.n_faces

    def check(self, config: Configuration, name: str = "configuration") -> Configuration:
        """``config`` validated (a face of this body, finite numbers); θ wrapped.

        Raises:
            InvalidInputError: a face index out of range or a non-finite value.
        """
        if not isinstance(config, Configuration):
            raise InvalidInputError(
                f"{name} must be a Configuration(face, x, y, heading), got {config!r}"
            )
        f = config.face
        if isinstance(f, bool) or not isinstance(f, int | np.integer) or not 0 <= f < self.n_faces:
            raise InvalidInputError(
                f"{name}.face must be a face index in 0..{self.n_faces - 1}, got {f!r}"
            )
        pose = as_array(f"{name} (x, y, heading)", [config.x, config.y, config.heading])
        return Configuration.from_pose2d(int(f), pose)

    def start(self, face: int = 0) -> Configuration:
        """Face ``face`` down, reference point at the origin, heading 0."""
        return self.check(Configuration(face))

    def edge_index(self, face: int, k) -> int:
        """A local edge index of ``face``, validated.

        Raises:
            InvalidInputError: not an integer in 0..k_f − 1.
        """
        if isinstance(k, bool) or not isinstance(k, int | np.integer):
            raise InvalidInputError(f"edge must be an integer, got {k!r}")
        if not 0 <= k < self.n_edges[face]:
            raise InvalidInputError(
                f"edge {k} does not exist: face {face} has {self.n_edges[face]} edges "
                f"(0..{self.n_edges[face] - 1})"
            )
        return int(k)

    def roll(self, config: Configuration, edge: int) -> Configuration:
        """The configuration after rolling over local edge ``edge`` of the bottom face."""
        config = self.check(config)
        k = self.edge_index(config.face, edge)
        pose = compose(config.pose2d, self.step[config.face, k])
        return Configuration.from_pose2d(int(self.neighbor[config.face, k]), pose)

    def roll_sequence(self, config: Configuration, edges: Sequence[int]) -> list[Configuration]:
        """The configurations after each roll of a sequence (local edge indices), in order."""
        out, c = [], config
        for k in edges:
            c = self.roll(c, k)
            out.append(c)
        return out

    def reach(self, config: Configuration, edges: Sequence[int]) -> Configuration:
        """The configuration a roll sequence reaches (``config`` itself for no rolls)."""
        seq = self.roll_sequence(config, edges)
        return seq[-1] if seq else self.check(config)

    def roll_batch(self, faces: np.ndarray, poses: np.ndarray, edges: np.ndarray):
        """Batched rolls: faces [n] int, poses [n, 3] (x, y, θ), edges [n] (each < k_f).

        Returns:
            (faces [n], poses [n, 3]) after the rolls.
        """
        faces = np.asarray(faces, dtype=np.int64)
        edges = np.asarray(edges, dtype=np.int64)
        return self.neighbor[faces, edges], compose(poses, self.step[faces, edges])

    def around_vertex(self, config: Configuration, vertex: int) -> list[int]:
        """The roll sequence that rolls once around ``vertex`` of the bottom face.

        Each roll is over the bottom edge that starts at the vertex (counter-clockwise seen
        from above), so the vertex stays put and the faces around it are unfolded clockwise
        about it, each by its face angle β.  After all of them (Σβ = 2π − κ_v) the first face is
        down again, turned by +κ_v about the vertex: ``reach(config, around_vertex(config,
        v))`` is the rotation by the curvature κ_v about the vertex's ground point.

        Raises:
            InvalidInputError: ``vertex`` is not a corner of the bottom face.
        """
        config = self.check(config)
        f = config.face
        cyc = self.vertex_cycle[f]
        hits = np.flatnonzero(cyc == int(vertex))
        if hits.size == 0:
            raise InvalidInputError(
                f"vertex {vertex} is not a corner of the bottom face {f} (its corners: "
                f"{cyc.tolist()})"
            )
        k, edges = int(hits[0]), []
        for _ in range(len(self.polyhedron.vertex_faces[int(vertex)])):
            edges.append(k)
            g, kb = int(self.neighbor[f, k]), int(self.back[f, k])
            f, k = g, (kb + 1) % int(self.n_edges[g])
        return edges

    def vertex_position(self, config: Configuration, vertex: int) -> np.ndarray:
        """[2] ground point (m) of a corner of the bottom face."""
        config = self.check(config)
        cyc = self.vertex_cycle[config.face]
        hits = np.flatnonzero(cyc == int(vertex))
        if hits.size == 0:
            raise InvalidInputError(f"vertex {vertex} is not a corner of face {config.face}")
        return self.footprint(config)[int(hits[0])]

    def back_edge(self, face: int, edge: int) -> int:
        """The local edge of the new bottom face that rolls back over the same edge."""
        return int(self.back[face, self.edge_index(face, edge)])

    # -- world quantities -----------------------------------------------------------------------
    def world_displacements(self, config: Configuration) -> np.ndarray:
        """[k_f, 2] ground displacement of the reference point for each edge roll (m)."""
        config = self.check(config)
        f, th = config.face, config.heading
        c, s = np.cos(th), np.sin(th)
        d = self.displacement[f, : self.n_edges[f]]
        return np.stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1]], axis=-1)

    def edge_directions(self, config: Configuration) -> np.ndarray:
        """[k_f] world angle (rad, in [0, 2π)) of each bottom edge's outward normal."""
        config = self.check(config)
        f = config.face
        return np.remainder(self.edge_normal_angle[f, : self.n_edges[f]] + config.heading,
                            2.0 * np.pi)

    def footprint(self, config: Configuration) -> np.ndarray:
        """[k_f, 2] world corners of the bottom face (m), counter-clockwise seen from above."""
        config = self.check(config)
        th = config.heading
        rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        return self.local[config.face] @ rot.T + config.position

    def rotations(self, faces: np.ndarray, headings: np.ndarray) -> np.ndarray:
        """Batched body rotations R = R_z(θ) R⁰_f: faces [n] int, headings [n] -> [n, 3, 3]."""
        th = np.asarray(headings, dtype=np.float64)
        Rz = np.zeros((*th.shape, 3, 3))
        c, s = np.cos(th), np.sin(th)
        Rz[..., 0, 0], Rz[..., 0, 1], Rz[..., 1, 0], Rz[..., 1, 1], Rz[..., 2, 2] = c, -s, s, c, 1
        return Rz @ self.canonical[np.asarray(faces, dtype=np.int64)]

    def pose(self, config: Configuration) -> tuple[np.ndarray, np.ndarray]:
        """The rigid pose (R [3, 3], p [3]) of a configuration (module doc)."""
        config = self.check(config)
        f = config.face
        R = self.rotations(np.array([f]), np.array([config.heading]))[0]
        p = np.array([config.x, config.y, self.height[f]]) - R @ self.reference
        return R, p

    def configuration_from_pose(self, R, p, tol: float = 1e-9) -> Configuration:
        """The configuration of a rigid pose with a face flat on z = 0 (inverse of :meth:`pose`).

        Raises:
            InvalidInputError: no face lies on z = 0 within ``tol`` (relative to ℓ), or the body
                is not above the plane.
        """
        R = as_array("R", R, (3, 3))
        p = as_array("p", p, (3,))
        world_normals = self.polyhedron.normals @ R.T
        f = int(np.argmin(world_normals[:, 2]))
        z = self.polyhedron.vertices @ R.T[:, 2] + p[2]
        scale = self.polyhedron.length_scale
        if world_normals[f, 2] > -1.0 + tol or abs(z.min()) > tol * scale:
            raise InvalidInputError(
                f"the pose has no face flat on z = 0 (lowest face normal z = "
                f"{world_normals[f, 2]:.6g}, lowest vertex z = {z.min():.3g} m)"
            )
        M = R @ self.canonical[f].T
        c = R @ self.reference + p
        return Configuration.from_pose2d(f, [c[0], c[1], np.arctan2(M[1, 0], M[0, 0])])

    def tip(self, config: Configuration, edge: int, fraction: float = 1.0):
        """The 3D pose (R, p) part way through a roll (the physical motion).

        Turned about the edge line by ``fraction``·(π − φ_e); for checks and rendering.
        """
        R, p = self.pose(config)
        k = self.edge_index(config.face, edge)
        f = config.face
        cyc = self.vertex_cycle[f]
        a = R @ self.polyhedron.vertices[cyc[k]] + p
        b = R @ self.polyhedron.vertices[cyc[(k + 1) % len(cyc)]] + p
        # Seen from above the face is counter-clockwise, so its interior lies left of a→b and
        # a positive rotation about the directed edge a→b tips the body over to the right.
        axis = (b - a) / np.linalg.norm(b - a)
        Q = exp_so3(axis * fraction * self.roll_angle[f, k])
        return Q @ R, Q @ (p - a) + a

    def distance(self, a: Configuration, b: Configuration, length_scale: float | None = None):
        """sqrt(|Δp|² + (ℓ·Δθ)²) (m) between configurations with the same face, else ∞.

        Args:
            a: a configuration.
            b: another.
            length_scale: ℓ (m) that weighs the heading; None: the mean edge length.
        """
        a, b = self.check(a, "a"), self.check(b, "b")
        if a.face != b.face:
            return float("inf")
        ell = self.polyhedron.length_scale if length_scale is None else float(length_scale)
        dth = wrap_angle(a.heading - b.heading)
        return float(np.sqrt((a.x - b.x) ** 2 + (a.y - b.y) ** 2 + (ell * dth) ** 2))


def _down_rotation(n: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit n to −e_z (by π about x when n = +e_z)."""
    down = np.array([0.0, 0.0, -1.0])
    axis = np.cross(n, down)
    s, c = np.linalg.norm(axis), float(n @ down)
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    return exp_so3(axis / s * np.arctan2(s, c))


def _edge_motion(a_f, b_f, a_g, b_g) -> np.ndarray:
    """The planar rigid motion (x, y, θ) that maps a_g → a_f and b_g → b_f (equal lengths)."""
    df, dg = b_f - a_f, b_g - a_g
    th = np.arctan2(df[1], df[0]) - np.arctan2(dg[1], dg[0])
    c, s = np.cos(th), np.sin(th)
    t = a_f - np.array([c * a_g[0] - s * a_g[1], s * a_g[0] + c * a_g[1]])
    return np.array([t[0], t[1], wrap_angle(th)])
