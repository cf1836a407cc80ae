"""Convex polyhedra from their vertices: faces, edges, face angles and vertex curvature.

Notation (docs/design.md §3.9, seed 000 §2.2):

- v ∈ R³ the V vertices (body frame, m); the F faces are convex polygons, each a cycle of
  vertex indices counter-clockwise seen from outside; n_f the outward unit normal of face f and
  d_f its offset (n_f·x = d_f on the face); the E edges join two vertices and separate two
  faces.
- β the face angle of a face at one of its corners; the curvature (angular defect) of vertex
  v is κ_v = 2π − Σ β over the faces at v, κ_v ∈ (0, 2π) for a convex polyhedron, and the
  discrete Gauss–Bonnet theorem gives Σ_v κ_v = 4π.
- φ_e the interior dihedral angle at edge e (between the two faces, inside the body); rolling
  over e turns the body by π − φ_e = the angle between the two outward normals.
- c the volume centroid, ℓ the mean edge length (the length scale of the rolling metric).

The hull comes from :class:`scipy.spatial.ConvexHull` (Qhull, triangles); triangles whose
planes agree within ``tol`` (relative to the diameter) are merged into polygonal faces, so a
cube has 6 square faces, not 12 triangles.  :meth:`Polyhedron.from_vertices` reports input that
is not the vertex set of a convex polyhedron: fewer than 4 points, non-finite values,
duplicates, coplanar (or collinear) points, and a point that is not a corner of the hull (inside
it, or on one of its faces or edges), unless ``strict=False`` asks for the hull of the points.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.spatial import ConvexHull, QhullError, cKDTree

from rollrl._validation import as_array, positive
from rollrl.errors import InvalidInputError, NonConvexSurfaceError
from rollrl.geometry.charts import angle_between

__all__ = ["Polyhedron"]

TWO_PI = 2.0 * np.pi


class _UnionFind:
    def __init__(self, n: int):
        self.parent = list(range(n))

    def find(self, i: int) -> int:
        while self.parent[i] != i:
            self.parent[i] = self.parent[self.parent[i]]
            i = self.parent[i]
        return i

    def union(self, i: int, j: int) -> None:
        self.parent[self.find(i)] = self.find(j)


@dataclass(frozen=True, eq=False)
class Polyhedron:
    """A convex polyhedron (module doc for the notation); build it with :meth:`from_vertices`.

    Attributes:
        vertices: [V, 3] corner positions (body frame, m), in the order they were given.
        faces: F arrays of vertex indices, each a face's corners counter-clockwise seen from
            outside.
        normals: [F, 3] outward unit normals n_f.
        offsets: [F] plane offsets d_f (n_f·x = d_f on face f).
    """

    vertices: np.ndarray
    faces: tuple[np.ndarray, ...]
    normals: np.ndarray
    offsets: np.ndarray

    # -- construction -----------------------------------------------------------------------------
    @classmethod
    def from_vertices(cls, vertices, *, strict: bool = True, tol: float = 1e-9) -> Polyhedron:
        """The convex polyhedron with these vertices.

        Args:
            vertices: [V, 3] points (m), V ≥ 4.
            strict: the points must be exactly the corners of their hull (each one a vertex);
                False takes the hull of a point cloud and drops the points that are not
                corners (``vertices`` then keeps only the corners, in input order).
            tol: relative tolerance (times the diameter of the point set) for duplicate points
                and for merging coplanar hull triangles into one face.

        Raises:
            InvalidInputError: a wrong shape, a non-finite value, fewer than 4 points,
                duplicate points, or points that are all coplanar (no volume).
            NonConvexSurfaceError: with ``strict``, a point that is not a corner of the hull
                (strictly inside it, or on a face or an edge of it).

        Example:
            >>> cube = Polyhedron.cube(1.0)
            >>> len(cube.faces), cube.n_edges, [len(f) for f in cube.faces][:2]
            (6, 12, [4, 4])
        """
        tol = positive("tol", tol)
        pts = as_array("vertices", vertices, (3,))
        if pts.ndim != 2:
            raise InvalidInputError(f"vertices must have shape (V, 3), got {pts.shape}")
        if pts.shape[0] < 4:
            raise InvalidInputError(
                f"a polyhedron needs at least 4 vertices, got {pts.shape[0]}: {pts.tolist()}"
            )
        diameter = float(np.max(np.linalg.norm(pts - pts.mean(axis=0), axis=1))) * 2.0
        if diameter == 0.0:
            raise InvalidInputError(f"vertices: all {pts.shape[0]} points coincide at {pts[0]}")
        eps = tol * diameter
        pairs = sorted(cKDTree(pts).query_pairs(eps))
        if pairs:
            i, j = pairs[0]
            raise InvalidInputError(
                f"vertices {i} and {j} coincide (within {eps:.3g} m): {pts[i]} and {pts[j]}"
                + (f"; {len(pairs)} duplicate pairs in all" if len(pairs) > 1 else "")
            )
        centered = pts - pts.mean(axis=0)
        sv = np.linalg.svd(centered, compute_uv=False)
        if sv[2] <= tol * sv[0]:
            what = "collinear" if sv[1] <= tol * sv[0] else "coplanar"
            raise InvalidInputError(
                f"vertices are {what} (singular values {sv[0]:.3g}, {sv[1]:.3g}, {sv[2]:.3g}): "
                "they span no volume"
            )
        try:
            hull = ConvexHull(pts)
        except QhullError as exc:  # pragma: no cover - the SVD check catches the flat cases
            raise InvalidInputError(f"vertices: Qhull cannot build their hull: {exc}") from exc
        faces_of_points, planes = cls._merge_facets(hull, pts, eps)
        count = np.array([len(s) for s in faces_of_points])
        not_corner = np.flatnonzero(count < 3)
        if not_corner.size and strict:
            where = {0: "strictly inside the hull", 1: "on a face", 2: "on an edge"}
            details = "; ".join(
                f"vertex {i} at {pts[i].tolist()} lies {where[int(count[i])]}"
                for i in not_corner[:5]
            )
            raise NonConvexSurfaceError(
                f"{not_corner.size} of the {pts.shape[0]} points are not corners of their convex "
                f"hull, so they are not the vertices of a convex polyhedron: {details} "
                "(strict=False takes the hull of the points)"
            )
        keep = np.flatnonzero(count >= 3)
        new_index = -np.ones(pts.shape[0], dtype=np.int64)
        new_index[keep] = np.arange(keep.size)
        verts = pts[keep]
        faces, normals, offsets = [], [], []
        for f, (n, _) in enumerate(planes):
            corners = [i for i in keep if f in faces_of_points[i]]
            cycle = cls._ccw_cycle(pts[corners], n)
            faces.append(new_index[np.asarray(corners)[cycle]])
            normals.append(n)
            offsets.append(float(np.mean(pts[corners] @ n)))
        return cls(verts, tuple(faces), np.array(normals), np.array(offsets))

    @staticmethod
    def _merge_facets(hull: ConvexHull, pts: np.ndarray, eps: float):
        """Group Qhull's triangles by plane; (faces containing each point, [(n, d)] per face)."""
        simplices, eq = hull.simplices, hull.equations
        uf = _UnionFind(len(simplices))
        for s, neighbors in enumerate(hull.neighbors):
            n_s, d_s = eq[s, :3], -eq[s, 3]
            for t in neighbors:
                if t > s:
                    far_t = np.abs(pts[simplices[t]] @ n_s - d_s).max()
                    far_s = np.abs(pts[simplices[s]] @ eq[t, :3] + eq[t, 3]).max()
                    if far_t <= eps and far_s <= eps:
                        uf.union(s, t)
        groups: dict[int, list[int]] = {}
        for s in range(len(simplices)):
            groups.setdefault(uf.find(s), []).append(s)
        planes = []
        for members in groups.values():
            n = eq[members, :3].mean(axis=0)
            n /= np.linalg.norm(n)
            idx = np.unique(simplices[members])
            planes.append((n, float(np.mean(pts[idx] @ n))))
        # A point is on face f when it is within eps of the face's plane (every point: Qhull
        # leaves points on a facet out of its triangles).
        faces_of_points: list[set[int]] = [set() for _ in range(len(pts))]
        for f, (n, d) in enumerate(planes):
            for i in np.flatnonzero(np.abs(pts @ n - d) <= eps):
                faces_of_points[int(i)].add(f)
        return faces_of_points, planes

    @staticmethod
    def _ccw_cycle(corners: np.ndarray, n: np.ndarray) -> np.ndarray:
        """Order of a convex face's corners, counter-clockwise about its outward normal n."""
        u = corners[0] - corners.mean(axis=0)
        u -= (u @ n) * n
        u /= np.linalg.norm(u)
        w = np.cross(n, u)
        rel = corners - corners.mean(axis=0)
        return np.argsort(np.arctan2(rel @ w, rel @ u))

    # -- named solids ---------------------------------------------------------------------------
    @classmethod
    def cuboid(cls, a: float, b: float, c: float) -> Polyhedron:
        """A box with edges a, b, c (m) along x, y, z, centred at the origin."""
        half = np.array([positive("a", a), positive("b", b), positive("c", c)]) / 2.0
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        return cls.from_vertices(signs * half)

    @classmethod
    def cube(cls, edge: float = 1.0) -> Polyhedron:
        """A cube of edge length ``edge`` (m), centred at the origin, faces normal to the axes."""
        return cls.cuboid(edge, edge, edge)

    @classmethod
    def tetrahedron(cls, edge: float = 1.0) -> Polyhedron:
        """The regular tetrahedron of edge length ``edge`` (m), centroid at the origin."""
        v = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], dtype=np.float64)
        return cls.from_vertices(v * positive("edge", edge) / np.sqrt(8.0))

    @classmethod
    def octahedron(cls, edge: float = 1.0) -> Polyhedron:
        """The regular octahedron of edge length ``edge`` (m), vertices on the axes."""
        v = np.concatenate([np.eye(3), -np.eye(3)])
        return cls.from_vertices(v * positive("edge", edge) / np.sqrt(2.0))

    @classmethod
    def icosahedron(cls, edge: float = 1.0) -> Polyhedron:
        """The regular icosahedron of edge length ``edge`` (m), centred at the origin."""
        t = (1.0 + np.sqrt(5.0)) / 2.0
        v = [(0, s1, s2 * t) for s1 in (-1, 1) for s2 in (-1, 1)]
        v = np.array([np.roll(p, k) for p in v for k in range(3)], dtype=np.float64)
        return cls.from_vertices(v * positive("edge", edge) / 2.0)

    @classmethod
    def dodecahedron(cls, edge: float = 1.0) -> Polyhedron:
        """The regular dodecahedron of edge length ``edge`` (m), centred at the origin."""
        t = (1.0 + np.sqrt(5.0)) / 2.0
        cube = [(sx, sy, sz) for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
        rest = [(0, s1 / t, s2 * t) for s1 in (-1, 1) for s2 in (-1, 1)]
        rest = [np.roll(p, k) for p in rest for k in range(3)]
        v = np.array(cube + rest, dtype=np.float64)
        return cls.from_vertices(v * positive("edge", edge) * t / 2.0)

    @classmethod
    def random(
        cls,
        rng: np.random.Generator,
        n_points: int = 8,
        *,
        min_face_angle: float = 0.35,
        min_edge_ratio: float = 0.35,
        max_tries: int = 1000,
    ) -> Polyhedron:
        """A random irregular convex polyhedron with mean edge length 1 (seeded by ``rng``).

        Points are drawn on the unit sphere (radii in [0.8, 1]) until all are corners of their
        hull and the hull is well shaped: every face angle ≥ ``min_face_angle`` (rad), every
        edge ≥ ``min_edge_ratio`` times the mean edge.  Its vertex curvatures are generic, so
        its reachable set is dense (Theorem 4).

        Raises:
            InvalidInputError: ``n_points`` < 4, or no acceptable hull in ``max_tries`` draws.
        """
        n = int(n_points)
        if n < 4:
            raise InvalidInputError(f"n_points must be ≥ 4, got {n_points}")
        for _ in range(int(max_tries)):
            d = rng.standard_normal((n, 3))
            pts = d / np.linalg.norm(d, axis=1, keepdims=True) * rng.uniform(0.8, 1.0, (n, 1))
            try:
                poly = cls.from_vertices(pts)
            except (InvalidInputError, NonConvexSurfaceError):
                continue
            lengths = poly.edge_lengths
            if (min(a.min() for a in poly.face_angles) >= min_face_angle
                    and lengths.min() >= min_edge_ratio * lengths.mean()):
                return poly.scaled(1.0 / lengths.mean())
        raise InvalidInputError(
            f"no well-shaped random polyhedron with {n} points in {max_tries} tries "
            f"(min_face_angle={min_face_angle}, min_edge_ratio={min_edge_ratio})"
        )

    def scaled(self, factor: float) -> Polyhedron:
        """The same polyhedron scaled by ``factor`` about the body origin."""
        s = positive("factor", factor)
        return Polyhedron(self.vertices * s, self.faces, self.normals, self.offsets * s)

    # -- combinatorics ----------------------------------------------------------------------------
    @property
    def n_vertices(self) -> int:
        """V."""
        return int(self.vertices.shape[0])

    @property
    def n_faces(self) -> int:
        """F."""
        return len(self.faces)

    @property
    def n_edges(self) -> int:
        """E (V − E + F = 2)."""
        return int(self.edges.shape[0])

    @cached_property
    def edges(self) -> np.ndarray:
        """[E, 2] vertex indices (i < j) of the edges, sorted."""
        return np.array(sorted(self._edge_faces), dtype=np.int64).reshape(-1, 2)

    @cached_property
    def _edge_faces(self) -> dict[tuple[int, int], tuple[int, int]]:
        """(i, j) with i < j -> (face with the directed edge i→j, face with j→i)."""
        directed: dict[tuple[int, int], int] = {}
        for f, cyc in enumerate(self.faces):
            for a, b in zip(cyc, np.roll(cyc, -1), strict=True):
                directed[(int(a), int(b))] = f
        out = {}
        for (a, b), f in directed.items():
            if (b, a) not in directed:  # pragma: no cover - a hull is always closed
                raise InvalidInputError(f"edge {a}-{b} has one face only: not a closed surface")
            if a < b:
                out[(a, b)] = (f, directed[(b, a)])
        return out

    @cached_property
    def edge_faces(self) -> np.ndarray:
        """[E, 2] the two faces of each edge of :attr:`edges` (the first has i→j in its cycle)."""
        return np.array([self._edge_faces[tuple(e)] for e in self.edges.tolist()], dtype=np.int64)

    @cached_property
    def vertex_faces(self) -> tuple[np.ndarray, ...]:
        """Per vertex, its faces in cyclic order (counter-clockwise seen from outside)."""
        nxt: list[dict[int, int]] = [{} for _ in range(self.n_vertices)]
        for f, cyc in enumerate(self.faces):
            for before, v in zip(np.roll(cyc, 1), cyc, strict=True):
                # Counter-clockwise about the outward direction at v, the face after f is the
                # one across f's edge before→v.
                pair = self._edge_faces[(min(before, v), max(before, v))]
                nxt[int(v)][f] = pair[1] if pair[0] == f else pair[0]
        out = []
        for v in range(self.n_vertices):
            start = next(iter(nxt[v]))
            cycle, f = [start], nxt[v][start]
            while f != start:
                cycle.append(f)
                f = nxt[v][f]
            out.append(np.array(cycle, dtype=np.int64))
        return tuple(out)

    # -- metric quantities ------------------------------------------------------------------------
    @cached_property
    def edge_lengths(self) -> np.ndarray:
        """[E] edge lengths (m)."""
        e = self.edges
        return np.linalg.norm(self.vertices[e[:, 1]] - self.vertices[e[:, 0]], axis=1)

    @property
    def length_scale(self) -> float:
        """ℓ: the mean edge length (m)."""
        return float(self.edge_lengths.mean())

    @cached_property
    def face_angles(self) -> tuple[np.ndarray, ...]:
        """Per face, the angle β (rad) at each corner, in the order of ``faces[f]``."""
        out = []
        for cyc in self.faces:
            p = self.vertices[cyc]
            out.append(angle_between(np.roll(p, 1, axis=0) - p, np.roll(p, -1, axis=0) - p))
        return tuple(out)

    @cached_property
    def vertex_defects(self) -> np.ndarray:
        """[V] curvature κ_v = 2π − Σ β of each vertex (rad)."""
        total = np.zeros(self.n_vertices)
        for cyc, beta in zip(self.faces, self.face_angles, strict=True):
            np.add.at(total, cyc, beta)
        return TWO_PI - total

    def gauss_bonnet_residual(self) -> float:
        """Σ_v κ_v − 4π (zero up to rounding for every convex polyhedron)."""
        return float(self.vertex_defects.sum() - 2.0 * TWO_PI)

    @cached_property
    def dihedral_angles(self) -> np.ndarray:
        """[E] interior dihedral angles φ_e (rad) of :attr:`edges`."""
        ef = self.edge_faces
        return np.pi - angle_between(self.normals[ef[:, 0]], self.normals[ef[:, 1]])

    @cached_property
    def _volume_and_centroid(self) -> tuple[float, np.ndarray]:
        o = self.vertices.mean(axis=0)
        vol, moment = 0.0, np.zeros(3)
        for cyc in self.faces:
            p = self.vertices[cyc]
            for i in range(1, len(cyc) - 1):
                a, b, c = p[0] - o, p[i] - o, p[i + 1] - o
                v = float(np.dot(a, np.cross(b, c))) / 6.0
                vol += v
                moment += v * (a + b + c) / 4.0
        return vol, o + moment / vol

    @property
    def volume(self) -> float:
        """Enclosed volume (m³)."""
        return self._volume_and_centroid[0]

    @property
    def centroid(self) -> np.ndarray:
        """[3] volume centroid c (the reference point of the rolling configurations)."""
        return self._volume_and_centroid[1].copy()

    @cached_property
    def face_areas(self) -> np.ndarray:
        """[F] face areas (m²)."""
        out = []
        for cyc, n in zip(self.faces, self.normals, strict=True):
            p = self.vertices[cyc]
            out.append(0.5 * float(np.cross(p, np.roll(p, -1, axis=0)).sum(axis=0) @ n))
        return np.array(out)

    @cached_property
    def stable_faces(self) -> np.ndarray:
        """[F] bool: resting on face f under gravity is stable (c projects inside the face)."""
        c = self.centroid
        out = []
        for cyc, n in zip(self.faces, self.normals, strict=True):
            p = self.vertices[cyc]
            q = c - ((c - p[0]) @ n) * n
            side = np.cross(np.roll(p, -1, axis=0) - p, q - p) @ n
            out.append(bool(np.all(side > 0)))
        return np.array(out)

    def __repr__(self) -> str:
        return (f"Polyhedron(V={self.n_vertices}, E={self.n_edges}, F={self.n_faces}, "
                f"ℓ={self.length_scale:.4g} m)")
