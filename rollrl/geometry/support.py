"""The batched support map of B different convex bodies: closed forms and a Gauss-map Newton solve.

Notation (docs/design.md §3.1–3.2, §3.7; :mod:`rollrl.geometry.surface`,
:mod:`rollrl.geometry.compiled`):

- ρ_b(u, v) = Σ_k F[b, k] Y_k(u, v): radius of the star body of row b (m), F its
  spherical-harmonic coefficients [B, p], p = (N + 1)²; c = ρ d its surface point.
- α = uv = (u, v): azimuth and elevation (rad) of the azimuth–elevation chart.
- n: a unit direction (body frame); s(n): the body's support point, the surface point whose
  outward normal is n; the solve seeks α with n(α) = n, θ the angle between them.
- Montana's M, K (and the Gauss frame [x, y, n]) at α, as in
  :func:`~rollrl.geometry.surface.contact_geometry_from_jet`.

:class:`ShapeBatch` presents B different bodies (one per row) as one
:class:`~rollrl.geometry.surface.Surface` whose support map is evaluated row by row, so
``Plates(ShapeBatch(...))`` steps B envs with B different objects in one array operation:
sphere and ellipsoid rows in closed form, harmonic rows by the warm-started active-set Newton
iteration on the Gauss map (:func:`_fast_support`), falling back to the generic
:meth:`Surface.support_parameters` for the rows it gives up on.  The compiled kernels of
:mod:`rollrl.geometry.compiled` run the same iteration row by row.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from rollrl._validation import as_array
from rollrl.errors import (
    ConvergenceError,
    InvalidInputError,
    NonConvexSurfaceError,
    SingularConfigurationError,
)
from rollrl.geometry import compiled
from rollrl.geometry.analytic import Ellipsoid, FittedEllipsoid, Sphere
from rollrl.geometry.charts import direction_jet, direction_parameters, radial_jet
from rollrl.geometry.harmonics import (
    n_coefficients,
    pad_coefficients,
    real_sph_harm,
    sphere_quadrature,
)
from rollrl.geometry.so3 import cross
from rollrl.geometry.star import StarSurface
from rollrl.geometry.surface import (
    ContactGeometry,
    Surface,
    SurfaceJet,
    _take,
    contact_geometry_from_jet,
)

__all__ = ["ShapeBatch", "SupportBody"]


class SupportBody(Protocol):
    """What :class:`ShapeBatch` reads of a body."""

    semi_axes: tuple[float, float, float] | None
    """(a, b, c) in m of a sphere or an ellipsoid (closed-form support map), else None.  An
    ellipsoid that is turned or moved also has ``shape_matrix`` W [3, 3] (m²) and ``center`` m
    [3] (m): s(n) = m + W n / √(nᵀWn) (without them W = diag(a², b², c²), m = 0)."""
    coefficients: np.ndarray
    """f of ρ (body frame, m), [(N + 1)²] at the body's own degree N (used where
    ``semi_axes`` is None)."""
    centrally_symmetric: bool
    """Whether s(−n) = −s(n)."""


class _RowHarmonics(Surface):
    """Star bodies, one per row: ρ_b(u, v) = Σ_k F[b, k] Y_k(u, v) for chart points uv [k, 2]."""

    is_convex = True
    azimuth_elevation_chart = True
    name = "ShapeBatch rows"

    def __init__(self, F: np.ndarray, degree: int):
        self.F = F
        self.degree = degree

    def jet(self, uv):
        """Per-row chart jet c = ρ_b d at uv [k, 2], each [k, 3].

        Compiled (:func:`rollrl.geometry.compiled.row_jets`) unless ``compiled.ENABLED`` is off;
        the numpy reference below gives the same to round-off.
        """
        uv = np.asarray(uv, dtype=np.float64)
        if compiled.ENABLED and uv.ndim == 2 and uv.shape[0] == self.F.shape[0]:
            k = uv.shape[0]
            J = compiled.row_jets(np.ascontiguousarray(self.F), np.arange(k),
                                  np.ascontiguousarray(uv), *compiled.tables(self.degree))
            return SurfaceJet(*(J[:, i] for i in range(6)))
        Y = real_sph_harm(self.degree, uv[..., 0], uv[..., 1], derivatives=2)
        # Contiguous operands: the same summation order whatever the batch size, so a row's
        # result does not depend on which other rows share the call (bitwise reproducible).
        F = np.ascontiguousarray(self.F)
        rho = [
            np.einsum("bk,bk->b", F, np.ascontiguousarray(y))[:, None]
            for y in (Y.value, Y.d_u, Y.d_v, Y.d_uu, Y.d_uv, Y.d_vv)
        ]
        return radial_jet(rho, uv)

    def jet_rows(self, rows: np.ndarray, uv: np.ndarray) -> SurfaceJet:
        """The jet at uv [k, 2] of rows ``rows`` (int [k]): their coefficients, the same rows."""
        return _RowHarmonics(self.F[rows], self.degree).jet(uv)

    def geometry_rows(self, rows: np.ndarray, uv: np.ndarray) -> ContactGeometry:
        """Montana's quantities of rows ``rows`` at uv [k, 2] (non-strict, for the numpy solve)."""
        sub = _RowHarmonics(self.F[rows], self.degree)
        return contact_geometry_from_jet(sub.jet(uv), name=self.name, strict=False)


def _angle(normal: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Angle between unit vectors [k, 3] (rad), accurate at 0 and π."""
    return np.arctan2(np.linalg.norm(cross(normal, n), axis=-1), np.sum(normal * n, axis=-1))


_POLE_MARGIN = compiled._POLE_MARGIN
"""The fast solve hands a row to the generic one when its iterate comes within this of a pole."""


def _inverse_km(g: ContactGeometry) -> tuple[np.ndarray, np.ndarray]:
    """(K M)⁻¹ [k, 2, 2] in closed form and det(K M) [k] of a batch of contact geometries."""
    KM = g.curvature @ g.metric
    det = KM[:, 0, 0] * KM[:, 1, 1] - KM[:, 0, 1] * KM[:, 1, 0]
    adj = np.stack([KM[:, 1, 1], -KM[:, 0, 1], -KM[:, 1, 0], KM[:, 0, 0]], -1).reshape(-1, 2, 2)
    safe = np.where(det > 0, det, 1.0)
    return adj / safe[:, None, None], det


def _gauss_step(uv, frame_xy, inv_km, normal, n) -> np.ndarray:
    """One Newton step on the Gauss map from α towards n*, [k, 2].

    At α the normal is ``normal``, the Gauss frame's x and y are the rows of frame_xy
    [k, 2, 3] and (K M)⁻¹ is inv_km; the step turns n through the whole angle θ, stepping on the
    sphere of directions (the step of :meth:`Surface.support_parameters`).
    """
    tang = np.einsum("kji,ki->kj", frame_xy, n)
    sin_err = np.linalg.norm(tang, axis=-1)
    err = _angle(normal, n)
    gain = np.where(sin_err > 0, err / np.maximum(sin_err, 1e-300), 1.0)
    delta = np.einsum("kij,kj->ki", inv_km, tang * gain[:, None])
    dj = direction_jet(uv)
    return direction_parameters(dj.c + dj.c_u * delta[:, :1] + dj.c_v * delta[:, 1:])


def _fast_support(surf: _RowHarmonics, n: np.ndarray, uv0: np.ndarray, tol: float,
                  max_iter: int = 10):
    """Active-set Newton on the Gauss map for the support points of rows (n [k, 3] unit).

    The same step as :meth:`Surface.support_parameters` on an azimuth–elevation chart (turn
    n(α) through the whole angle θ towards n*, step on the sphere of directions, halve while
    the angle does not drop), but each iteration evaluates only the rows not yet converged, so a
    batch costs about as many jets as its slowest rows need, not max-iterations × rows.  Rows
    that come near a pole of the chart (where K in this chart is ill-conditioned), meet a
    non-positive K M or do not converge are returned as not ok, for the generic solve.

    Compiled row by row (:func:`rollrl.geometry.compiled.fast_support`, the same iteration)
    unless ``compiled.ENABLED`` is off; the numpy code below is the reference.  The one
    difference: a trial point where the chart is singular gives that row up here (for the
    generic solve), where the numpy path raises :class:`SingularConfigurationError` for the
    whole call.

    Returns:
        (α [k, 2], ok [k] bool, the surface points c(α) [k, 3], and the Gauss-frame axes x, y
        [k, 2, 3] and (K M)⁻¹ [k, 2, 2] at α for the next warm start's predictor; the last three
        valid where ok).
    """
    if compiled.ENABLED:
        k = n.shape[0]
        return compiled.fast_support(
            np.ascontiguousarray(surf.F), np.arange(k), np.ascontiguousarray(n),
            np.ascontiguousarray(uv0), float(tol), int(max_iter),
            *compiled.tables(surf.degree),
        )
    k = n.shape[0]
    uv = uv0.copy()
    ok = np.zeros(k, dtype=bool)
    points = np.zeros((k, 3))
    frame_xy = np.zeros((k, 2, 3))
    inv_out = np.zeros((k, 2, 2))
    act = np.arange(k)
    g = surf.geometry_rows(act, uv)
    err = _angle(g.normal, n)
    for _ in range(max_iter):
        inv_km, det = _inverse_km(g)
        done = err < tol
        d_act = act[done]
        ok[d_act] = True
        points[d_act] = g.point[done]
        frame_xy[d_act] = np.swapaxes(g.frame[done][..., :2], -1, -2)
        inv_out[d_act] = inv_km[done]
        keep = ~done & (det > 0)
        if not keep.any():
            return uv, ok, points, frame_xy, inv_out
        act, g, err, inv_km = act[keep], _take(g, keep), err[keep], inv_km[keep]
        base = uv[act]
        xy = np.swapaxes(g.frame[..., :2], -1, -2)
        trial = _gauss_step(base, xy, inv_km, g.normal, n[act])
        g_t = surf.geometry_rows(act, trial)
        err_t = _angle(g_t.normal, n[act])
        step = np.ones(act.shape[0])
        for _ in range(8):  # halve the rows whose angle did not drop
            worse = err_t >= err
            if not worse.any():
                break
            w = np.flatnonzero(worse)
            step[w] *= 0.5
            full = _gauss_step(base[w], xy[w], inv_km[w], g.normal[w], n[act[w]])
            dj0, dj1 = direction_jet(base[w]).c, direction_jet(full).c
            trial[w] = direction_parameters(dj0 + step[w, None] * (dj1 - dj0))
            g_w = surf.geometry_rows(act[w], trial[w])
            for a, b in zip((g_t.point, g_t.frame, g_t.metric, g_t.curvature, g_t.torsion),
                            (g_w.point, g_w.frame, g_w.metric, g_w.curvature, g_w.torsion),
                            strict=True):
                a[w] = b
            err_t[w] = _angle(g_w.normal, n[act[w]])
        near_pole = np.abs(np.cos(trial[:, 1])) < _POLE_MARGIN
        fine = (err_t < err) & ~near_pole
        uv[act] = trial
        act, g, err = act[fine], _take(g_t, fine), err_t[fine]
        if not act.size:
            return uv, ok, points, frame_xy, inv_out
    inv_km, _ = _inverse_km(g)
    done = err < tol
    ok[act[done]] = True
    points[act[done]] = g.point[done]
    frame_xy[act[done]] = np.swapaxes(g.frame[done][..., :2], -1, -2)
    inv_out[act[done]] = inv_km[done]
    return uv, ok, points, frame_xy, inv_out


_GRID = sphere_quadrature(12)
_GRID_UV = np.stack([_GRID.u, _GRID.v], axis=-1)  # [G, 2] cold-start candidates
_FAST_MAX_ITER = 10
"""Newton iterations of the fast solve before a row goes to the generic one."""


@dataclass(frozen=True)
class _Body:
    """A :class:`SupportBody` made of one surface (:meth:`ShapeBatch.of_surface`)."""

    semi_axes: tuple[float, float, float] | None
    coefficients: np.ndarray
    centrally_symmetric: bool
    shape_matrix: np.ndarray | None = None
    center: np.ndarray | None = None


def _closed_form(body) -> np.ndarray:
    """(W row-major, m) of a closed-form body, [12] (:attr:`SupportBody.semi_axes`)."""
    W = getattr(body, "shape_matrix", None)
    if body.semi_axes is None:
        return np.concatenate([np.eye(3).reshape(-1), np.zeros(3)])
    if W is None:
        return np.concatenate([np.diag(np.square(body.semi_axes)).reshape(-1), np.zeros(3)])
    return np.concatenate([np.asarray(W, dtype=np.float64).reshape(-1),
                           np.asarray(body.center, dtype=np.float64).reshape(3)])


_BODY_METHODS = ("jet", "point", "support_parameters", "support_point", "support_function")
"""What defines a surface's body and its support map (:meth:`ShapeBatch.of_surface`)."""


def _plain(surface: Surface, base: type, extra: tuple[str, ...] = ()) -> bool:
    """Whether ``surface`` is a ``base`` that keeps ``base``'s body and support map.

    True where its class redefines none of :data:`_BODY_METHODS` and ``extra``: the ShapeBatch
    form of ``base`` then computes the same body.
    """
    cls = type(surface)
    return isinstance(surface, base) and all(
        getattr(cls, m) is getattr(base, m) for m in _BODY_METHODS + extra)


class ShapeBatch(Surface):
    """B convex bodies, row b of every batched query belonging to body b.

    Use it as the surface of :class:`~rollrl.kinematics.plates.Plates`: every query it answers
    must be batched as [B, 3] (one direction per env), which is how the plates model asks
    (``contacts``, ``rates``, ``step``, ``width``).  Spheres and ellipsoids are answered in
    closed form; harmonic bodies by Newton's method on the Gauss map, rows grouped by degree.

    The harmonic solve is warm-started from the last solution of each row: two slots per row,
    one for each of the two antipodal directions the plates model asks for (the upper contact's
    n and the lower contact's −n); a query equal to a slot's direction returns its point without
    solving, and a centrally symmetric row answers −n from n's slot.  An active-set Newton
    iteration (:func:`_fast_support`) handles almost every row; rows it gives up on (near a pole
    of the chart, or slow) go to the generic :meth:`Surface.support_parameters`.  When the
    harmonic bodies share one degree (every object set), the whole query, bookkeeping included,
    is one compiled call (:func:`rollrl.geometry.compiled.batch_support`, the same steps row by
    row); ``ROLLRL_COMPILED=0`` selects the numpy reference path, equal to round-off.

    Failure rule: a row whose support solve does not converge even alone and cold-started gets
    the best point of a 12 × 24 grid of its surface (finite, approximate) and is flagged; the
    envs read the flags with :meth:`take_failures` and end those episodes as singular.

    Args:
        objects: the bodies the rows may hold (:class:`SupportBody`, e.g. the
            :class:`~rollrl.envs.objects.RollingObject` of an object set).
        assignment: which object each row holds, int [B].
        tol: angle tolerance (rad) of the harmonic support solve (default 1e-7: the contact
            point exact to ~1e-7 times the radius of curvature, far inside an env step's
            error); :meth:`of_surface` takes 1e-12, the generic solve's, for the planner's
            finite differences.
    """

    azimuth_elevation_chart = True
    is_convex = True

    def __init__(self, objects: Sequence[SupportBody], assignment, tol: float = 1e-7):
        if len(objects) == 0:
            raise InvalidInputError("ShapeBatch: needs at least one object")
        if not 0 < tol < 1e-2:
            raise InvalidInputError(f"ShapeBatch: tol must be in (0, 1e-2) rad, got {tol!r}")
        self._tol = float(tol)
        self.objects = tuple(objects)
        # Closed-form bodies as (W, m) [12] each: s(n) = m + W n / √(nᵀWn).
        self._axes = np.stack([_closed_form(o) for o in self.objects])
        self._closed = np.array([o.semi_axes is not None for o in self.objects])
        self._sym = np.array([o.centrally_symmetric for o in self.objects])
        self._degree = np.array([round(np.sqrt(o.coefficients.shape[0])) - 1
                                 for o in self.objects])
        self._degree[self._closed] = -1
        self._F = {
            N: np.stack([pad_coefficients(o.coefficients, N) if d == N
                         else np.zeros(n_coefficients(N))
                         for o, d in zip(self.objects, self._degree, strict=True)])
            for N in set(self._degree[~self._closed].tolist())
        }
        # Cold-start grids: each harmonic object's surface points at the grid's chart points.
        self._grid_pts = np.zeros((len(self.objects), _GRID_UV.shape[0], 3))
        for i in range(len(self.objects)):
            if not self._closed[i]:
                N = int(self._degree[i])
                F = np.broadcast_to(self._F[N][i], (_GRID_UV.shape[0], n_coefficients(N)))
                self._grid_pts[i] = _RowHarmonics(F, N).point(_GRID_UV)
        # The compiled query takes every harmonic body at its own degree from one table padded
        # to the highest degree (zero coefficients above a body's own; its tables' first
        # columns are the lower degrees').
        N = max(self._degree[~self._closed].tolist(), default=0)
        self._kernel_degree = N
        self._kernel_F = np.stack([
            np.zeros(n_coefficients(N)) if closed else pad_coefficients(o.coefficients, N)
            for o, closed in zip(self.objects, self._closed, strict=True)
        ])
        self._kernel_deg = np.maximum(self._degree, 0)
        self.centrally_symmetric = bool(self._sym.all())
        self.name = f"ShapeBatch({len(self.objects)} objects)"
        a = np.asarray(assignment, dtype=np.int64).reshape(-1)
        self.size = a.shape[0]
        self.assignment = np.zeros(self.size, dtype=np.int64)
        self._slot_n = np.zeros((self.size, 2, 3))
        self._slot_s = np.zeros((self.size, 2, 3))
        self._slot_uv = np.zeros((self.size, 2, 2))
        self._slot_ok = np.zeros((self.size, 2), dtype=bool)
        self._slot_xy = np.zeros((self.size, 2, 2, 3))  # Gauss-frame x, y at the solution
        self._slot_inv = np.zeros((self.size, 2, 2, 2))  # (K M)⁻¹ there
        self._slot_pred = np.zeros((self.size, 2), dtype=bool)  # predictor data present
        self._failed = np.zeros(self.size, dtype=bool)
        self.assign(np.arange(self.size), a)

    @classmethod
    def of_surface(cls, surface: Surface, size: int, tol: float = 1e-12) -> ShapeBatch | None:
        """``size`` rows of one body, or None where ``surface`` has no ShapeBatch form.

        The forms: a :class:`~rollrl.geometry.analytic.Sphere` or
        :class:`~rollrl.geometry.analytic.Ellipsoid` about the origin, any
        :class:`~rollrl.geometry.analytic.FittedEllipsoid` (closed forms), a
        :class:`~rollrl.geometry.star.StarSurface` (the warm-started harmonic solve, to
        ``tol``: the default is the tolerance of :meth:`Surface.support_parameters`, so the
        support points agree with the surface's own to round-off).  A subclass that redefines
        the body or its support queries (:data:`_BODY_METHODS`) has no ShapeBatch form; one
        that only adds to them (a fitted
        :class:`~rollrl.reconstruction.harmonic_fit.ReconstructedSurface`) keeps its base's.
        """
        if _plain(surface, Sphere) or _plain(surface, Ellipsoid):
            if np.any(surface.center != 0.0):
                return None
            axes = surface.semi_axes if isinstance(surface, Ellipsoid) else [surface.radius] * 3
            body = _Body(tuple(float(a) for a in axes), np.zeros(1), True)
        elif _plain(surface, FittedEllipsoid):
            body = _Body(tuple(float(a) for a in surface.semi_axes), np.zeros(1), True,
                         surface.shape_matrix, surface.center)
        elif _plain(surface, StarSurface, ("radius", "radius_jet")):
            body = _Body(None, surface.coefficients, surface.centrally_symmetric)
        else:
            return None
        return cls([body], np.zeros(int(size), dtype=np.int64), tol=tol)

    # -- rows -----------------------------------------------------------------------------------
    def assign(self, rows, object_index) -> None:
        """Put object ``object_index[i]`` into row ``rows[i]`` (forgets those rows' warm starts)."""
        rows = np.asarray(rows, dtype=np.int64)
        idx = np.asarray(object_index, dtype=np.int64)
        if idx.size and (idx.min() < 0 or idx.max() >= len(self.objects)):
            raise InvalidInputError(
                f"ShapeBatch.assign: object indices must be in [0, {len(self.objects)}), "
                f"got {idx.min()}..{idx.max()}"
            )
        self.assignment[rows] = idx
        self._slot_ok[rows] = False
        self._slot_pred[rows] = False
        self._failed[rows] = False

    def subset(self, rows) -> ShapeBatch:
        """A ShapeBatch of the given rows (with their warm starts), for part of the batch."""
        out = object.__new__(ShapeBatch)
        out.__dict__.update(self.__dict__)
        rows = np.asarray(rows, dtype=np.int64)
        out.size = rows.shape[0]
        out.assignment = self.assignment[rows].copy()
        out._slot_n = self._slot_n[rows].copy()
        out._slot_s = self._slot_s[rows].copy()
        out._slot_uv = self._slot_uv[rows].copy()
        out._slot_ok = self._slot_ok[rows].copy()
        out._slot_xy = self._slot_xy[rows].copy()
        out._slot_inv = self._slot_inv[rows].copy()
        out._slot_pred = self._slot_pred[rows].copy()
        out._failed = np.zeros(out.size, dtype=bool)
        return out

    def merge(self, rows, sub: ShapeBatch) -> None:
        """Take back the warm starts and failure flags of ``sub = self.subset(rows)``."""
        rows = np.asarray(rows, dtype=np.int64)
        self._slot_n[rows] = sub._slot_n
        self._slot_s[rows] = sub._slot_s
        self._slot_uv[rows] = sub._slot_uv
        self._slot_ok[rows] = sub._slot_ok
        self._slot_xy[rows] = sub._slot_xy
        self._slot_inv[rows] = sub._slot_inv
        self._slot_pred[rows] = sub._slot_pred
        self._failed[rows] |= sub._failed

    def take_failures(self) -> np.ndarray:
        """Rows whose support solve failed since the last call, bool [B] (then cleared)."""
        out = self._failed.copy()
        self._failed[:] = False
        return out

    def kernel_support(self) -> tuple:
        """The arguments of the compiled support query after the directions.

        (assignment, closed, axes, sym, F, degree, grid_pts, grid_uv, the seven slot arrays
        (updated in place by the kernels), tol, max_iter, the eight :func:`compiled.tables`),
        as :func:`rollrl.geometry.compiled.batch_support` and the compiled plates step
        (:mod:`rollrl.kinematics.plates`) take them.
        """
        return (self.assignment, self._closed, self._axes, self._sym, self._kernel_F,
                self._kernel_deg, self._grid_pts, _GRID_UV, *self._slots(), self._tol,
                _FAST_MAX_ITER, *compiled.tables(self._kernel_degree))

    def _slots(self) -> tuple[np.ndarray, ...]:
        return (self._slot_n, self._slot_s, self._slot_uv, self._slot_ok, self._slot_xy,
                self._slot_inv, self._slot_pred)

    def save_slots(self) -> tuple[np.ndarray, ...]:
        """A copy of every row's warm starts, for :meth:`restore_slots`."""
        return tuple(a.copy() for a in self._slots())

    def restore_slots(self, saved: tuple[np.ndarray, ...], rows=None) -> None:
        """Put back the warm starts of :meth:`save_slots` (in place: kernels hold the arrays).

        ``rows``: only those rows (int [k]); None: every row.
        """
        for a, b in zip(self._slots(), saved, strict=True):
            if rows is None:
                a[...] = b
            else:
                a[rows] = b[rows]

    # -- Surface ----------------------------------------------------------------------------------
    def jet(self, uv):
        """Chart jet at uv [B, 2] of each row's ρ (harmonic rows only; see the class doc)."""
        return self._row_harmonics("jet").jet(as_array("uv", uv, (2,)))

    def jet_rows(self, rows: np.ndarray, uv: np.ndarray) -> SurfaceJet:
        """The jet at uv [k, 2] of rows ``rows`` (int [k]), each on its own body."""
        return self._row_harmonics("jet_rows").jet_rows(rows, as_array("uv", uv, (2,)))

    def _row_harmonics(self, caller: str) -> _RowHarmonics:
        """Every row's ρ as one :class:`_RowHarmonics` (harmonic rows of one degree only)."""
        obj = self.assignment
        if self._closed[obj].any() or len({int(d) for d in self._degree[obj]}) != 1:
            raise InvalidInputError(f"ShapeBatch.{caller}: needs rows that are all harmonic, of "
                                    "one degree; use each object's surface instead")
        N = int(self._degree[obj[0]])
        return _RowHarmonics(self._F[N][obj], N)

    def support_point(self, n, uv0=None) -> np.ndarray:
        """s_b(n_b) for directions n [B, 3] (row b on body b), body frame, [B, 3]."""
        n = np.asarray(n, dtype=np.float64)
        if n.shape != (self.size, 3):
            raise InvalidInputError(
                f"ShapeBatch holds {self.size} bodies: support queries must be [{self.size}, 3], "
                f"got {n.shape}"
            )
        if compiled.ENABLED:
            return self._compiled_support(n)
        n = n / np.linalg.norm(n, axis=-1, keepdims=True)
        obj = self.assignment
        closed = self._closed[obj]
        out = np.empty_like(n)
        if closed.any():
            Wm = self._axes[obj[closed]]
            Wn = np.einsum("kij,kj->ki", Wm[:, :9].reshape(-1, 3, 3), n[closed])
            out[closed] = Wm[:, 9:] + Wn / np.sqrt(np.sum(n[closed] * Wn, axis=-1,
                                                           keepdims=True))
        harm = np.flatnonzero(~closed)
        if harm.size:
            out[harm] = self._harmonic_support(harm, n[harm])
        return out

    def _compiled_support(self, n: np.ndarray) -> np.ndarray:
        """:meth:`support_point` in one compiled call (:func:`compiled.batch_support`).

        The same bookkeeping and solve as the numpy path (closed forms, slots, predictor, fast
        solve); the rows the fast solve gives up on go to :meth:`_generic` here, as there.
        """
        B = self.size
        s, n_unit = np.empty((B, 3)), np.empty((B, 3))
        bad, uv0, slot = np.empty(B, dtype=np.int64), np.empty((B, 2)), np.empty(B, np.int64)
        j = compiled.batch_support(
            np.ascontiguousarray(n), *self.kernel_support(), s, n_unit, bad, uv0, slot,
        )
        if j:
            bad, uv0, slot = bad[:j], uv0[:j], slot[:j]
            # Each row at its own degree (the padded table's higher columns are zero).
            surf = _RowHarmonics(self._kernel_F[self.assignment[bad]], self._kernel_degree)
            uv = self._generic(surf, bad, n_unit[bad], uv0)
            pts = surf.point(uv)
            s[bad] = pts
            self._slot_n[bad, slot] = n_unit[bad]
            self._slot_s[bad, slot] = pts
            self._slot_uv[bad, slot] = uv
            self._slot_ok[bad, slot] = True
            self._slot_xy[bad, slot] = 0.0
            self._slot_inv[bad, slot] = 0.0
            self._slot_pred[bad, slot] = False
        return s

    def _harmonic_support(self, rows: np.ndarray, n: np.ndarray) -> np.ndarray:
        dots = np.einsum("kji,ki->kj", self._slot_n[rows], n)
        score = np.where(self._slot_ok[rows], dots, -2.0)
        best = np.argmax(score, axis=1)
        k = np.arange(rows.shape[0])
        warm = score[k, best] > 0.5
        # Slot to write: the matching one when warm, else a free one (0 first), else the best.
        free = np.where(~self._slot_ok[rows, 0], 0, np.where(~self._slot_ok[rows, 1], 1, best))
        slot = np.where(warm, best, free)
        s = np.empty_like(n)
        same = warm & np.all(self._slot_n[rows, best] == n, axis=1)
        s[same] = self._slot_s[rows[same], best[same]]
        # A symmetric row asked for −n of a stored n: s(−n) = −s(n).
        anti = np.zeros_like(same)
        sym = self._sym[self.assignment[rows]] & ~same
        for j in (0, 1):
            hit = sym & ~anti & self._slot_ok[rows, j] & np.all(self._slot_n[rows, j] == -n, 1)
            s[hit] = -self._slot_s[rows[hit], j]
            anti |= hit
        solve = np.flatnonzero(~(same | anti))
        if solve.size == 0:
            return s
        r, b, ns = rows[solve], best[solve], n[solve]
        uv0 = self._slot_uv[r, b]
        cold = ~warm[solve]
        if cold.any():
            uv0[cold] = self._cold_start(r[cold], ns[cold])
        # Predictor: one Newton step from the stored geometry of the slot (no jet needed).
        pred = np.flatnonzero(~cold & self._slot_pred[r, b])
        if pred.size:
            rp, bp = r[pred], b[pred]
            step = compiled.gauss_steps if compiled.ENABLED else _gauss_step
            uv0[pred] = step(uv0[pred], self._slot_xy[rp, bp], self._slot_inv[rp, bp],
                             self._slot_n[rp, bp], ns[pred])
        uv = np.empty_like(uv0)
        pts = np.empty((r.shape[0], 3))
        xy = np.zeros((r.shape[0], 2, 3))
        inv = np.zeros((r.shape[0], 2, 2))
        has = np.zeros(r.shape[0], dtype=bool)
        degree = self._degree[self.assignment[r]]
        for N in np.unique(degree):  # one group per harmonic degree in the batch (≤ 2)
            g = np.flatnonzero(degree == N)
            surf = _RowHarmonics(self._F[int(N)][self.assignment[r[g]]], int(N))
            uv[g], has[g], pts[g], xy[g], inv[g] = self._solve(surf, r[g], ns[g], uv0[g])
        s[solve] = pts
        w = slot[solve]
        self._slot_n[r, w] = ns
        self._slot_s[r, w] = pts
        self._slot_uv[r, w] = uv
        self._slot_ok[r, w] = True
        self._slot_xy[r, w] = xy
        self._slot_inv[r, w] = inv
        self._slot_pred[r, w] = has
        return s

    def _cold_start(self, rows: np.ndarray, n: np.ndarray) -> np.ndarray:
        pts = self._grid_pts[self.assignment[rows]]  # [k, G, 3]
        best = np.argmax(np.einsum("kgi,ki->kg", pts, n), axis=1)
        return _GRID_UV[best]

    def _solve(self, surf: _RowHarmonics, rows, n, uv0):
        """Support parameters of rows: the fast solve, then the generic one for what it left.

        Returns (α, has_predictor, points, x-y frame, (K M)⁻¹) as :func:`_fast_support`.
        """
        uv, ok, pts, xy, inv = _fast_support(surf, n, uv0, self._tol, _FAST_MAX_ITER)
        if not ok.all():
            bad = np.flatnonzero(~ok)
            sub = _RowHarmonics(surf.F[bad], surf.degree)
            uv[bad] = self._generic(sub, rows[bad], n[bad], uv0[bad])
            pts[bad] = sub.point(uv[bad])
        return uv, ok, pts, xy, inv

    def _generic(self, surf: _RowHarmonics, rows, n, uv0) -> np.ndarray:
        """:meth:`Surface.support_parameters` on rows; bisects the rows on a failure."""
        try:
            return surf.support_parameters(n, uv0, tol=self._tol, max_iter=40)
        except (ConvergenceError, NonConvexSurfaceError, SingularConfigurationError):
            if rows.shape[0] > 1:
                h = rows.shape[0] // 2
                return np.concatenate([
                    self._generic(_RowHarmonics(surf.F[:h], surf.degree), rows[:h], n[:h],
                                  uv0[:h]),
                    self._generic(_RowHarmonics(surf.F[h:], surf.degree), rows[h:], n[h:],
                                  uv0[h:]),
                ])
        # A single row that failed: retry cold with more iterations, else fall back to the grid.
        cold = self._cold_start(rows, n)
        try:
            return surf.support_parameters(n, cold, tol=self._tol, max_iter=100)
        except (ConvergenceError, NonConvexSurfaceError, SingularConfigurationError):
            self._failed[rows] = True
            return cold
