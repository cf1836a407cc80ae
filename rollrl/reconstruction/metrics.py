"""Errors of a reconstructed surface against a known one.

Notation (docs/design.md §3.1, §3.7; :mod:`rollrl.geometry.surface`):

- Estimate Ŝ: star-shaped about its body origin (a StarSurface, a
  :class:`~rollrl.reconstruction.harmonic_fit.ReconstructedSurface`, a
  :class:`~rollrl.reconstruction.quadric.FittedEllipsoid`), radius ρ̂(d).
- Truth S: any closed convex or star-shaped :class:`~rollrl.geometry.surface.Surface`, placed
  in the estimate's frame by the pose (R, t): p ↦ R p + t (identity by default; an exploration
  reconstructs in the frame its pose estimate started from, see
  :class:`rollrl.sensing.ExplorationResult`).
- The truth is sampled by a fine triangle mesh (:func:`~rollrl.geometry.mesh.surface_mesh`);
  vertex p_i has direction d_i = p_i/|p_i| and radius ρ_i = |p_i| about the estimate's
  origin, and weight Ω_i = the solid angle it stands for (a third of the solid angles of its
  triangles, Van Oosterom & Strackee 1983), Σ Ω_i = 4π.

Metrics:

- radial error e_i = ρ̂(d_i) − ρ_i; RMS = √(Σ Ω e²/4π) (the RMS over the sphere of directions),
  max |e|; both also relative to the mean radius ρ̄ = Σ Ω ρ/4π.
- normal angle ∠(n̂(d_i), n(p_i)) at the same direction: RMS (Ω-weighted) and max.
- Chamfer distance: the mean (area-weighted) distance from each surface's mesh vertices to
  the other surface, averaged over both directions; Hausdorff: the larger of the two maxima.
  Each distance is to the smooth surface itself, not to its mesh: the foot point is found by
  damped Gauss–Newton on the chart, min |c(α) − a|², started at the nearest mesh vertex
  (point-to-mesh distances would carry a bias of order h²κ for vertex spacing h, 6 µm on a
  5 cm ellipsoid at 10⁴ vertices, comparable to the errors being measured).
- curvature at matched directions: principal curvatures κ₁ ≤ κ₂ of both surfaces at the
  points along d_i (always defined), error RMS_Ω|κ̂ − κ| / RMS_Ω κ over both curvatures
  (normalized by the truth's RMS curvature, so nearly flat patches do not blow it up).
- curvature at matched normals (what the plates kinematics use: the contact with normal n is
  the support point s(n), docs/design.md §3.2), for a near-uniform set of normals n: the principal
  curvatures at s(n) as above; the shape operator S = [x y] K [x y]ᵀ (3×3, frame-free),
  RMS‖Ŝ − S‖_F / RMS‖S‖_F; and the support function error ĥ(n) − h(n) (the gap between the
  plates is h(n) + h(−n)).  Only when both surfaces are strictly convex (else NaN).
- volume: relative error of the enclosed volumes.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.spatial import cKDTree

from rollrl.errors import InvalidInputError
from rollrl.geometry.charts import angle_between, direction_parameters
from rollrl.geometry.mesh import TriangleMesh, icosphere, surface_mesh
from rollrl.geometry.surface import Surface
from rollrl.reconstruction.quadric import FittedEllipsoid


@dataclass(frozen=True)
class ShapeErrors:
    """Errors of an estimate against the truth (module doc); lengths in m, angles in rad.

    Attributes:
        mean_radius: ρ̄ of the truth about the estimate's origin.
        rms_radial: RMS radial error.
        max_radial: max |radial error|.
        rms_radial_rel: rms_radial / ρ̄.
        max_radial_rel: max_radial / ρ̄.
        chamfer: symmetric mean surface-to-surface distance.
        hausdorff: symmetric max surface-to-surface distance.
        rms_normal_angle: RMS angle between normals at the same direction.
        max_normal_angle: max of that angle.
        rms_curvature_rel: RMS |κ̂ − κ| / RMS κ over both principal curvatures at matched
            directions.
        max_curvature_rel: max |κ̂ − κ| / RMS κ at matched directions.
        rms_contact_curvature_rel: the same RMS ratio at matched normals, the contact points of
            the plates kinematics (NaN unless both are strictly convex).
        rms_shape_operator_rel: RMS‖Ŝ − S‖_F / RMS‖S‖_F at matched normals (NaN if not convex).
        rms_support: RMS of ĥ(n) − h(n) (NaN if not convex).
        volume_rel: V̂/V − 1.
        estimate_convex: whether the estimate is strictly convex.
        n_directions: directions the radial and normal errors were measured at.
    """

    mean_radius: float
    rms_radial: float
    max_radial: float
    rms_radial_rel: float
    max_radial_rel: float
    chamfer: float
    hausdorff: float
    rms_normal_angle: float
    max_normal_angle: float
    rms_curvature_rel: float
    max_curvature_rel: float
    rms_contact_curvature_rel: float
    rms_shape_operator_rel: float
    rms_support: float
    volume_rel: float
    estimate_convex: bool
    n_directions: int

    def as_dict(self) -> dict[str, float | bool | int]:
        """The fields as a plain dict (for JSON and tables)."""
        return asdict(self)

    def summary(self) -> str:
        """One line in readable units (%, mm, degrees)."""
        return (
            f"radial RMS {100 * self.rms_radial_rel:.3g} % (max {100 * self.max_radial_rel:.3g} %) "
            f"of ρ̄ = {1e3 * self.mean_radius:.4g} mm, Chamfer {1e3 * self.chamfer:.3g} mm, normals "
            f"{np.degrees(self.rms_normal_angle):.3g}° RMS, curvature "
            f"{100 * self.rms_curvature_rel:.3g} % RMS, volume {100 * self.volume_rel:+.3g} %"
        )


def _radial_geometry(estimate: Surface, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """ρ̂(d) and the estimate's chart parameters α of the point ρ̂(d) d, for unit d [n, 3]."""
    uv = direction_parameters(d)
    if isinstance(estimate, FittedEllipsoid):
        rho = estimate.radial_distance(uv[:, 0], uv[:, 1])
        local = ((rho[:, None] * d - estimate.center) @ estimate.axes) / estimate.semi_axes
        return rho, direction_parameters(local)
    radius = getattr(estimate, "radius", None)
    if not callable(radius) or not getattr(estimate, "azimuth_elevation_chart", False):
        raise InvalidInputError(
            f"shape_errors: the estimate {getattr(estimate, 'name', estimate)!r} must be "
            "star-shaped about its origin with a radial chart (a StarSurface, a "
            "ReconstructedSurface or a FittedEllipsoid)"
        )
    return radius(uv[:, 0], uv[:, 1]), uv


def _curvatures(surface: Surface, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(κ₁ ≤ κ₂ [n, 2], S [n, 3, 3], unit normals [n, 3]) at chart points uv, own frame.

    Points within 10⁻³ of a pole of an azimuth–elevation chart (where K in the chart carries
    rounding errors) get NaN curvatures.
    """
    g = surface.geometry(uv, strict=False)
    F2 = g.frame[..., :, :2]
    S = F2 @ g.curvature @ np.swapaxes(F2, -1, -2)
    kappa = np.linalg.eigvalsh(g.curvature)
    if surface.azimuth_elevation_chart:
        near_pole = np.abs(np.cos(uv[..., 1])) <= 1e-3
        kappa[near_pole] = np.nan
        S[near_pole] = np.nan
    return kappa, S, g.normal


def _rms_ratio(err: np.ndarray, ref: np.ndarray, w: np.ndarray | None = None) -> float:
    """RMS of err over RMS of ref (rows with a NaN dropped), weights w over rows."""
    ok = np.all(np.isfinite(err.reshape(err.shape[0], -1)), axis=1) & np.all(
        np.isfinite(ref.reshape(ref.shape[0], -1)), axis=1
    )
    w = np.ones(err.shape[0]) if w is None else w
    e2 = np.sum(err.reshape(err.shape[0], -1)[ok] ** 2, axis=1)
    r2 = np.sum(ref.reshape(ref.shape[0], -1)[ok] ** 2, axis=1)
    return float(np.sqrt(np.sum(w[ok] * e2) / np.sum(w[ok] * r2)))


def _solid_angle_weights(mesh: TriangleMesh) -> np.ndarray:
    """Ω_i per vertex: a third of the solid angles of its triangles seen from the origin."""
    a, b, c = (mesh.vertices[mesh.faces[:, k]] for k in range(3))
    la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
    num = np.einsum("ij,ij->i", a, np.cross(b, c))
    den = (
        la * lb * lc
        + np.einsum("ij,ij->i", a, b) * lc
        + np.einsum("ij,ij->i", a, c) * lb
        + np.einsum("ij,ij->i", b, c) * la
    )
    omega = 2.0 * np.arctan2(num, den)
    w = np.zeros(mesh.vertices.shape[0])
    for k in range(3):
        w += np.bincount(mesh.faces[:, k], weights=omega / 3.0, minlength=w.size)
    return w


def _area_weights(mesh: TriangleMesh) -> np.ndarray:
    a, b, c = (mesh.vertices[mesh.faces[:, k]] for k in range(3))
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    w = np.zeros(mesh.vertices.shape[0])
    for k in range(3):
        w += np.bincount(mesh.faces[:, k], weights=area / 3.0, minlength=w.size)
    return w


def _chart_of_mesh(surface: Surface, subdivisions: int) -> tuple[TriangleMesh, np.ndarray]:
    """:func:`surface_mesh` and the chart parameters α of its vertices, [V, 2]."""
    mesh = surface_mesh(surface, subdivisions)
    d = icosphere(subdivisions).vertices
    if callable(getattr(surface, "radius", None)):
        return mesh, direction_parameters(d)  # radial chart: α = angles of the direction
    return mesh, surface.support_parameters(d)


def _distance_to_surface(surface: Surface, a: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Distance from points a [m, 3] (surface frame) to the surface, from chart starts uv."""
    uv = uv.copy()
    best = np.linalg.norm(surface.point(uv) - a, axis=1)
    for _ in range(12):
        j = surface.jet(uv)
        r = j.c - a
        g = np.stack([np.einsum("ij,ij->i", j.c_u, r), np.einsum("ij,ij->i", j.c_v, r)], -1)
        huu = np.einsum("ij,ij->i", j.c_u, j.c_u)
        huv = np.einsum("ij,ij->i", j.c_u, j.c_v)
        hvv = np.einsum("ij,ij->i", j.c_v, j.c_v)
        mu = 1e-9 * (huu + hvv)  # Levenberg damping: finite steps at chart poles (c_u → 0)
        det = (huu + mu) * (hvv + mu) - huv**2
        step = (
            -np.stack(
                [(hvv + mu) * g[:, 0] - huv * g[:, 1], (huu + mu) * g[:, 1] - huv * g[:, 0]], -1
            )
            / det[:, None]
        )
        trial = uv + step
        dist = np.linalg.norm(surface.point(trial) - a, axis=1)
        better = dist < best
        uv[better] = trial[better]
        best = np.where(better, dist, best)
        if np.all(np.abs(step[better]) < 1e-12) or not better.any():
            break
    return best


def _one_sided(
    src: TriangleMesh, dst: TriangleMesh, dst_uv: np.ndarray, dst_surface: Surface, pose
) -> tuple[float, float]:
    """Area-weighted mean and max distance from src's vertices to the smooth surface of dst.

    ``dst`` is the mesh of ``dst_surface`` already in the common frame, ``pose`` = (R, t)
    maps dst_surface's own frame into it.
    """
    R, t = pose
    _, j = cKDTree(dst.vertices).query(src.vertices, k=1)
    dist = _distance_to_surface(dst_surface, (src.vertices - t) @ R, dst_uv[j])
    w = _area_weights(src)
    return float(np.sum(w * dist) / np.sum(w)), float(dist.max())


def shape_errors(
    estimate: Surface,
    truth: Surface,
    *,
    truth_pose: tuple[np.ndarray, np.ndarray] | None = None,
    subdivisions: int = 5,
    curvature_directions: int = 3,
) -> ShapeErrors:
    """Radial, Chamfer, normal, curvature, support and volume errors of ``estimate``.

    Args:
        estimate: the reconstructed surface (star-shaped about its origin).
        truth: the known surface (in its own body frame).
        truth_pose: (R [3, 3], t [3]) placing the truth in the estimate's frame, p ↦ R p + t.
        subdivisions: icosphere level of the meshes (5: 10,242 vertices each).
        curvature_directions: icosphere level of the normals at which curvatures are matched
            (3: 642 directions, turned by a fixed rotation so none sits on a chart pole).

    Returns:
        A :class:`ShapeErrors`.

    Raises:
        InvalidInputError: an estimate that is not star-shaped about its origin, or a truth
            whose surface does not surround the estimate's origin.

    >>> from rollrl.geometry import Sphere, StarSurface
    >>> e = shape_errors(StarSurface.sphere(0.0202), Sphere(0.02), subdivisions=3)
    >>> round(e.rms_radial, 12), round(e.chamfer, 12), round(e.rms_curvature_rel, 12)
    (0.0002, 0.0002, 0.009900990099)
    """
    R = np.eye(3) if truth_pose is None else np.asarray(truth_pose[0], dtype=np.float64)
    t = np.zeros(3) if truth_pose is None else np.asarray(truth_pose[1], dtype=np.float64)
    tm, truth_uv = _chart_of_mesh(truth, subdivisions)
    truth_mesh = TriangleMesh(tm.vertices @ R.T + t, tm.faces, tm.normals @ R.T)
    omega = _solid_angle_weights(truth_mesh)
    if abs(omega.sum() - 4 * np.pi) > 1e-6 * 4 * np.pi or np.any(omega < -1e-12):
        raise InvalidInputError(
            f"shape_errors: the truth {truth.name!r} does not surround the estimate's origin as a "
            f"star-shaped surface (solid angles sum to {omega.sum():.6g} ≠ 4π): check truth_pose"
        )
    p = truth_mesh.vertices
    rho = np.linalg.norm(p, axis=1)
    d = p / rho[:, None]
    rho_hat, est_uv_d = _radial_geometry(estimate, d)
    err = rho_hat - rho
    mean_radius = float(np.sum(omega * rho) / (4 * np.pi))
    rms = float(np.sqrt(np.sum(omega * err**2) / (4 * np.pi)))
    mx = float(np.abs(err).max())
    k_hat, _, n_hat = _curvatures(estimate, est_uv_d)
    k_true, _, _ = _curvatures(truth, truth_uv)
    k_ok = np.all(np.isfinite(k_hat) & np.isfinite(k_true), axis=1)
    curv_rms = _rms_ratio(k_hat - k_true, k_true, omega)
    curv_max = float(np.abs(k_hat - k_true)[k_ok].max()) / float(
        np.sqrt(np.sum(omega[k_ok, None] * k_true[k_ok] ** 2) / (2 * np.sum(omega[k_ok])))
    )
    ang = angle_between(n_hat, truth_mesh.normals)
    ok = np.isfinite(ang)
    rms_ang = float(np.sqrt(np.sum(omega[ok] * ang[ok] ** 2) / np.sum(omega[ok])))

    est_mesh, est_uv = _chart_of_mesh(estimate, subdivisions)
    ab_mean, ab_max = _one_sided(est_mesh, truth_mesh, truth_uv, truth, (R, t))
    ba_mean, ba_max = _one_sided(truth_mesh, est_mesh, est_uv, estimate, (np.eye(3), np.zeros(3)))
    volume_rel = est_mesh.volume() / truth_mesh.volume() - 1.0

    nan = float("nan")
    contact_rms = shape_rms = support_rms = nan
    convex = bool(getattr(estimate, "is_convex", False))
    if convex and truth.is_convex:
        n = icosphere(curvature_directions).vertices @ _TURN.T
        kc_hat, S_hat, _ = _curvatures(estimate, estimate.support_parameters(n))
        kc_true, S_true, _ = _curvatures(truth, truth.support_parameters(n @ R))  # Rᵀ n
        S_true = R @ S_true @ R.T
        contact_rms = _rms_ratio(kc_hat - kc_true, kc_true)
        shape_rms = _rms_ratio(S_hat - S_true, S_true)
        h_hat = np.einsum("ij,ij->i", estimate.support_point(n), n)
        h_true = np.einsum("ij,ij->i", truth.support_point(n @ R) @ R.T + t, n)
        support_rms = float(np.sqrt(np.mean((h_hat - h_true) ** 2)))
    return ShapeErrors(
        mean_radius=mean_radius,
        rms_radial=rms,
        max_radial=mx,
        rms_radial_rel=rms / mean_radius,
        max_radial_rel=mx / mean_radius,
        chamfer=0.5 * (ab_mean + ba_mean),
        hausdorff=max(ab_max, ba_max),
        rms_normal_angle=rms_ang,
        max_normal_angle=float(ang[ok].max()),
        rms_curvature_rel=curv_rms,
        max_curvature_rel=curv_max,
        rms_contact_curvature_rel=contact_rms,
        rms_shape_operator_rel=shape_rms,
        rms_support=support_rms,
        volume_rel=float(volume_rel),
        estimate_convex=convex,
        n_directions=int(p.shape[0]),
    )


def _rotation(axis, angle) -> np.ndarray:
    k = np.asarray(axis, dtype=np.float64)
    k = k / np.linalg.norm(k)
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * Kx + (1 - np.cos(angle)) * Kx @ Kx


_TURN = _rotation([0.3, 0.5, 0.8], 0.7)
"""A fixed rotation of the curvature directions, so that none is on a pole of a chart."""
