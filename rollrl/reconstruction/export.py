"""Triangle-mesh export of reconstructed surfaces (MuJoCo, rerun) and the convexity gate.

Notation (:mod:`rollrl.geometry.mesh`): a :class:`~rollrl.geometry.mesh.TriangleMesh` has
vertices [V, 3] (m, body frame), faces [F, 3] (counter-clockwise seen from outside, so the
right-hand normal points out) and unit outward vertex normals [V, 3].

- OBJ: ``v``/``vn`` lines and 1-based ``f a//a b//b c//c`` faces; MuJoCo and rerun read it.
- STL: binary (80-byte header, uint32 count, per face: normal, three vertices as float32,
  uint16 0), the format MuJoCo's ``<mesh file=...>`` loads; ASCII on request.  Facet normals
  are the faces' right-hand normals.

MuJoCo collides with the convex hull of a mesh, while the plates kinematics need the surface
itself to be strictly convex; :func:`export_mesh` checks convexity first (``convexity``).
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Literal

import numpy as np

from rollrl.errors import InvalidInputError, NonConvexSurfaceError
from rollrl.geometry.mesh import TriangleMesh, surface_mesh
from rollrl.geometry.star import ConvexityReport
from rollrl.geometry.surface import Surface
from rollrl.reconstruction.harmonic_fit import ReconstructionWarning


def write_obj(mesh: TriangleMesh, path) -> Path:
    """Write ``mesh`` as a Wavefront OBJ file (vertices, normals, faces); returns the path."""
    path = Path(path)
    lines = ["# rollrl reconstruction mesh (m)"]
    lines += [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in mesh.vertices]
    lines += [f"vn {x:.9g} {y:.9g} {z:.9g}" for x, y, z in mesh.normals]
    lines += [f"f {a}//{a} {b}//{b} {c}//{c}" for a, b, c in mesh.faces + 1]
    path.write_text("\n".join(lines) + "\n")
    return path


def _face_normals(mesh: TriangleMesh) -> np.ndarray:
    a, b, c = (mesh.vertices[mesh.faces[:, k]] for k in range(3))
    n = np.cross(b - a, c - a)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def write_stl(mesh: TriangleMesh, path, *, binary: bool = True) -> Path:
    """Write ``mesh`` as an STL file (binary by default, as MuJoCo expects); returns the path."""
    path = Path(path)
    normals = _face_normals(mesh)
    tri = mesh.vertices[mesh.faces]  # [F, 3, 3]
    if binary:
        rec = np.zeros(
            mesh.faces.shape[0],
            dtype=[("n", "<f4", (3,)), ("v", "<f4", (3, 3)), ("attr", "<u2")],
        )
        rec["n"], rec["v"] = normals, tri
        header = b"rollrl reconstruction mesh (m)".ljust(80, b" ")
        with path.open("wb") as fh:
            fh.write(header)
            fh.write(np.uint32(rec.size).tobytes())
            fh.write(rec.tobytes())
        return path
    out = ["solid rollrl"]
    for n, (a, b, c) in zip(normals, tri, strict=True):
        out += [f"  facet normal {n[0]:.9g} {n[1]:.9g} {n[2]:.9g}", "    outer loop"]
        out += [f"      vertex {x:.9g} {y:.9g} {z:.9g}" for x, y, z in (a, b, c)]
        out += ["    endloop", "  endfacet"]
    path.write_text("\n".join([*out, "endsolid rollrl"]) + "\n")
    return path


def check_convexity(
    surface: Surface,
    *,
    action: Literal["warn", "raise", "off"] = "warn",
    n_grid: int | None = None,
) -> ConvexityReport | None:
    """Check a star-shaped surface for strict convexity (κ₁ > 0 on a grid) and act on it.

    Args:
        surface: a surface with ``convexity_check`` (a StarSurface or reconstruction); other
            surfaces are judged by their ``is_convex`` flag.
        action: warn (:class:`ReconstructionWarning`), raise
            (:class:`~rollrl.errors.NonConvexSurfaceError`) or do nothing when not convex.
        n_grid: elevation nodes of the grid (default the surface's construction grid).

    Returns:
        The :class:`~rollrl.geometry.star.ConvexityReport`, or None for a surface without a
        ``convexity_check``.
    """
    if action not in ("warn", "raise", "off"):
        raise InvalidInputError(f'action must be "warn", "raise" or "off", got {action!r}')
    check = getattr(surface, "convexity_check", None)
    report = check(n_grid) if callable(check) else None
    convex = report.is_convex if report is not None else bool(surface.is_convex)
    if not convex and action != "off":
        msg = (report.message if report is not None else f"{surface.name} is not convex") + (
            "; the plates kinematics and MuJoCo's contact model (the convex hull) need a "
            "strictly convex surface"
        )
        if action == "raise":
            raise NonConvexSurfaceError(msg)
        warnings.warn(msg, ReconstructionWarning, stacklevel=2)
    return report


def export_mesh(
    surface: Surface,
    path,
    *,
    subdivisions: int = 4,
    convexity: Literal["warn", "raise", "off"] = "warn",
) -> TriangleMesh:
    """Mesh ``surface`` (:func:`~rollrl.geometry.mesh.surface_mesh`) and write it.

    The format follows the suffix: ``.obj`` or ``.stl`` (binary).

    Args:
        surface: a star-shaped or convex surface.
        path: output file.
        subdivisions: icosphere level (4: 2562 vertices, 5120 faces).
        convexity: what to do when the surface is not strictly convex (:func:`check_convexity`).

    Returns:
        The :class:`~rollrl.geometry.mesh.TriangleMesh` written (also the arrays to log to
        rerun: vertices, faces, normals).

    Raises:
        InvalidInputError: an unknown suffix.
        NonConvexSurfaceError: not convex and ``convexity="raise"``.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".obj", ".stl"):
        raise InvalidInputError(f"export_mesh: path must end in .obj or .stl, got {str(path)!r}")
    check_convexity(surface, action=convexity)
    mesh = surface_mesh(surface, subdivisions)
    (write_obj if suffix == ".obj" else write_stl)(mesh, path)
    return mesh
