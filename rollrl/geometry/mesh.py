"""Triangle meshes of closed surfaces (for MuJoCo, rerun and error metrics).

- :func:`icosphere`: a subdivided icosahedron on the unit sphere (near-uniform directions).
- :func:`surface_mesh`: a closed convex surface meshed through its support map, vertex i at
  s(nᵢ) for the icosphere's directions nᵢ (so the vertex normals are exactly nᵢ); a star-shaped
  surface through its radius, vertex i at ρ(dᵢ) dᵢ.  Both keep the icosphere's connectivity and
  its outward winding.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rollrl.errors import InvalidInputError
from rollrl.geometry.surface import Surface


@dataclass(frozen=True)
class TriangleMesh:
    """A closed triangle mesh.

    Attributes:
        vertices: [V, 3] (m).
        faces: [F, 3] vertex indices, counter-clockwise seen from outside.
        normals: [V, 3] unit outward vertex normals.
    """

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray

    def volume(self) -> float:
        """Enclosed volume by the divergence theorem (m³; > 0 for outward winding)."""
        a, b, c = (self.vertices[self.faces[:, k]] for k in range(3))
        return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)

    def centroid(self) -> np.ndarray:
        """Centre of the enclosed volume (uniform density), [3] (m): tetrahedra from the origin."""
        a, b, c = (self.vertices[self.faces[:, k]] for k in range(3))
        v = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0  # signed tetrahedron volumes
        return (v[:, None] * (a + b + c)).sum(axis=0) / (4.0 * v.sum())


def icosphere(subdivisions: int = 3) -> TriangleMesh:
    """Unit icosphere: 10·4ᵏ + 2 vertices, 20·4ᵏ faces for k subdivisions."""
    k = int(subdivisions)
    if k < 0 or k > 7:
        raise InvalidInputError(f"subdivisions must be in 0..7, got {subdivisions}")
    t = (1.0 + np.sqrt(5.0)) / 2.0
    verts = [
        (-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0),
        (0, -1, t), (0, 1, t), (0, -1, -t), (0, 1, -t),
        (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1),
    ]  # fmt: skip
    faces = [
        (0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11),
        (1, 5, 9), (5, 11, 4), (11, 10, 2), (10, 7, 6), (7, 1, 8),
        (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9),
        (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1),
    ]  # fmt: skip
    V = np.array(verts, dtype=np.float64)
    V /= np.linalg.norm(V, axis=1, keepdims=True)
    F = np.array(faces, dtype=np.int64)
    for _ in range(k):
        edges = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
        uniq, inv = np.unique(edges, axis=0, return_inverse=True)
        mid = V[uniq[:, 0]] + V[uniq[:, 1]]
        mid /= np.linalg.norm(mid, axis=1, keepdims=True)
        m = inv.reshape(3, -1).T + V.shape[0]  # midpoints of edges (01, 12, 20) per face
        V = np.vstack([V, mid])
        a, b, c = F[:, 0], F[:, 1], F[:, 2]
        ab, bc, ca = m[:, 0], m[:, 1], m[:, 2]
        F = np.concatenate(
            [np.stack(f, axis=1) for f in ((a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca))]
        )
    return TriangleMesh(V, F, V.copy())


def surface_mesh(surface: Surface, subdivisions: int = 4) -> TriangleMesh:
    """Mesh a closed surface: through ``surface.radius`` if star-shaped, else its support map.

    Raises:
        NonConvexSurfaceError: a surface that is neither star-shaped nor convex.
    """
    ico = icosphere(subdivisions)
    d = ico.vertices
    if hasattr(surface, "radius") and callable(surface.radius):
        u = np.arctan2(d[:, 1], d[:, 0])
        v = np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1]))
        verts = surface.radius(u, v)[:, None] * d
        # Vertex normals from the geometry where the chart is regular, else the direction.
        normals = d.copy()
        ok = np.abs(d[:, 2]) < 1 - 1e-9
        normals[ok] = surface.normal(np.stack([u[ok], v[ok]], axis=1))
        return TriangleMesh(verts, ico.faces, normals)
    surface.require_convex()
    return TriangleMesh(surface.support_point(d), ico.faces, d.copy())
