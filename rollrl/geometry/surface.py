"""Parametrized regular surfaces and Montana's differential-geometric quantities.

Notation (docs/design.md §3.1, Montana 1988; Murray, Li & Sastry 1994, §5.2):

- c(α), α = (u, v): a chart of the surface in the body frame, c: [..., 2] -> [..., 3].
- c_u, c_v, c_uu, c_uv, c_vv: partial derivatives (a :class:`SurfaceJet`).
- n = c_u × c_v / |c_u × c_v|: the unit normal.  Charts are oriented so that n points *out of*
  the body (for a closed convex surface) or, for a plate, towards the object it touches.
- Gauss frame F = [x, y, n] with x = c_u/|c_u|, y = n × x (columns of a [..., 3, 3] matrix).
- Metric M = [x, y]ᵀ [c_u, c_v] (2×2; upper triangular; diag(|c_u|, |c_v|) when the chart is
  orthogonal, which is Montana's setting; the general form keeps every formula valid on
  non-orthogonal charts such as the ellipsoid's).
- Curvature form K = [x, y]ᵀ [n_u, n_v] M⁻¹ = −M⁻ᵀ II M⁻¹ with II_ij = c_ij · n.  Symmetric;
  positive definite on a convex surface with outward normal (sphere of radius r: K = I/r).
- Torsion form T = yᵀ [x_u, x_v] M⁻¹ = [y·c_uu, y·c_uv] M⁻¹ / |c_u|  (a 1×2 row, shape [..., 2]).
- Principal curvatures κ₁ ≤ κ₂: eigenvalues of K.
- Support point s(n) = argmax_{x∈S} ⟨x, n⟩ and support function h(n) = ⟨s(n), n⟩ (convex only).

Everything is batched over the leading axes of α.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from rollrl._validation import as_array, directions
from rollrl.errors import ConvergenceError, NonConvexSurfaceError, SingularConfigurationError
from rollrl.geometry.charts import SurfaceJet, angle_between, direction_jet, direction_parameters


@dataclass(frozen=True)
class ContactGeometry:
    """Montana's quantities at a batch of surface points.

    Attributes:
        point: c(α), [..., 3].
        frame: Gauss frame [x, y, n] as columns, [..., 3, 3].
        metric: M, [..., 2, 2].
        curvature: K, [..., 2, 2].
        torsion: T, [..., 2].
    """

    point: np.ndarray
    frame: np.ndarray
    metric: np.ndarray
    curvature: np.ndarray
    torsion: np.ndarray

    @property
    def normal(self) -> np.ndarray:
        """Unit normal n, [..., 3]."""
        return self.frame[..., :, 2]


_POLE_OFFSET = 1e-7
"""How far from a pole (rad) the support solve starts an unconverged point found at the pole."""


#: Charts with |c_u × c_v| / max(|c_u|, |c_v|)² at or below this are treated as singular.
SINGULAR_CHART_RATIO = 1e-10


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", a, b)


def _inv2(A: np.ndarray) -> np.ndarray:
    """Inverse of a batch of 2×2 matrices in closed form (no LAPACK call per matrix)."""
    det = A[..., 0, 0] * A[..., 1, 1] - A[..., 0, 1] * A[..., 1, 0]
    out = np.empty_like(A)
    out[..., 0, 0] = A[..., 1, 1]
    out[..., 1, 1] = A[..., 0, 0]
    out[..., 0, 1] = -A[..., 0, 1]
    out[..., 1, 0] = -A[..., 1, 0]
    return out / det[..., None, None]


def contact_geometry_from_jet(
    jet: SurfaceJet, *, name: str = "surface", strict: bool = True
) -> ContactGeometry:
    """Montana's M, K, T and the Gauss frame from a chart's jet (formulas in the module doc).

    Raises:
        SingularConfigurationError: where the chart is not regular (c_u × c_v ≈ 0).
    """
    cross = np.cross(jet.c_u, jet.c_v)
    area = np.linalg.norm(cross, axis=-1)
    len_u = np.linalg.norm(jet.c_u, axis=-1)
    # Compare with the larger tangent squared: at a pole of a spherical chart c_u → 0 while
    # staying orthogonal to c_v, so |c_u × c_v| / (|c_u||c_v|) would stay 1.
    scale = np.maximum(len_u, np.linalg.norm(jet.c_v, axis=-1)) ** 2
    ratio = area / np.maximum(scale, 1e-300)
    # Non-strict callers (the support solve, grid checks) handle poles themselves and only
    # need the frame to exist; strict callers (the kinematics) need trustworthy K and T.
    limit = SINGULAR_CHART_RATIO if strict else 1e-300
    if np.any(ratio <= limit):
        i = int(np.argmin(ratio.reshape(-1)))
        raise SingularConfigurationError(
            f"{name}: the chart is singular (|c_u × c_v| / max(|c_u|, |c_v|)² = "
            f"{ratio.reshape(-1)[i]:.2e} ≤ {SINGULAR_CHART_RATIO:g}) at some points, e.g. a pole "
            "of a spherical chart; move the contact off the pole or use another chart"
        )
    n = cross / area[..., None]
    x = jet.c_u / len_u[..., None]
    y = np.cross(n, x)
    frame = np.stack([x, y, n], axis=-1)
    M = np.zeros((*n.shape[:-1], 2, 2))
    M[..., 0, 0] = len_u
    M[..., 0, 1] = _dot(x, jet.c_v)
    M[..., 1, 1] = _dot(y, jet.c_v)
    II = np.empty_like(M)
    II[..., 0, 0] = _dot(jet.c_uu, n)
    II[..., 0, 1] = II[..., 1, 0] = _dot(jet.c_uv, n)
    II[..., 1, 1] = _dot(jet.c_vv, n)
    Minv = _inv2(M)
    K = -np.swapaxes(Minv, -1, -2) @ II @ Minv
    K = 0.5 * (K + np.swapaxes(K, -1, -2))
    t_raw = np.stack([_dot(y, jet.c_uu), _dot(y, jet.c_uv)], axis=-1) / len_u[..., None]
    T = np.einsum("...i,...ij->...j", t_raw, Minv)
    return ContactGeometry(point=jet.c, frame=frame, metric=M, curvature=K, torsion=T)


def _take(g: ContactGeometry, keep: np.ndarray) -> ContactGeometry:
    """The entries ``keep`` (an index or mask of the leading axis) of a batch [k, ...]."""
    return ContactGeometry(g.point[keep], g.frame[keep], g.metric[keep], g.curvature[keep],
                           g.torsion[keep])


class Surface(ABC):
    """A regular surface given by a chart α = (u, v) -> c(α) in the body frame.

    Subclasses implement :meth:`jet` (the point and its derivatives to second order) and, if
    convex, may override :meth:`support_parameters` with a closed form; everything else is
    derived here from the jet, so one set of formulas serves every surface.

    Attributes:
        is_convex: True for a closed, strictly convex surface (support map defined).
        centrally_symmetric: True when the surface is symmetric about a point (s(−n) = 2m − s(n)
            for a fixed centre m): between plates its centre then moves at the mean plate
            velocity, which removes two dimensions from the reachable configurations.
        name: a short human-readable name used in error messages.
        azimuth_elevation_chart: True when α = (u, v) are the azimuth and elevation of a chart
            c = F(d(u, v)) over the unit sphere, d = (cos v cos u, cos v sin u, sin v) (sphere,
            ellipsoid, star-shaped bodies).  The default initial guess then reads n that way,
            and the support solve steps on the sphere of directions d, which passes smoothly
            over the poles v = ±π/2 where the chart itself is singular.  Set it False for any
            other chart (the solve then steps in α directly).
    """

    is_convex: bool = False
    centrally_symmetric: bool = False
    name: str = "surface"
    azimuth_elevation_chart: bool = True

    @abstractmethod
    def jet(self, uv: np.ndarray) -> SurfaceJet:
        """Point and partial derivatives to second order at α = uv ([..., 2])."""

    def jet_rows(self, rows: np.ndarray, uv: np.ndarray) -> SurfaceJet:
        """The jet at uv [k, 2] of entries ``rows`` (int [k]) of a batch of queries [B, 2].

        The shrinking support solve (:meth:`support_parameters`) evaluates the directions still
        iterating only.  A surface's jet is a function of α alone, so here the rows do not
        matter; a surface whose batch rows are different bodies (per-row operands, e.g. the
        rows of a :class:`~rollrl.geometry.support.ShapeBatch`) overrides this to take those
        operands at the same ``rows``.
        """
        return self.jet(uv)

    # -- derived quantities --
    def _uv(self, uv) -> np.ndarray:
        return as_array("uv", uv, (2,))

    def point(self, uv: np.ndarray) -> np.ndarray:
        """c(α), [..., 2] -> [..., 3]."""
        return self.jet(self._uv(uv)).c

    def partials(self, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(c_u, c_v), each [..., 3]."""
        j = self.jet(self._uv(uv))
        return j.c_u, j.c_v

    def geometry(self, uv: np.ndarray, *, strict: bool = True) -> ContactGeometry:
        """All of Montana's quantities at once (cheapest when several are needed).

        Args:
            uv: chart parameters [..., 2].
            strict: raise :class:`SingularConfigurationError` where the chart is near-singular
                (|c_u × c_v| / max(|c_u|, |c_v|)² ≤ ``SINGULAR_CHART_RATIO``, e.g. at a pole,
                where K and T are not trustworthy); False only checks the frame exists.
        """
        return contact_geometry_from_jet(self.jet(self._uv(uv)), name=self.name, strict=strict)

    def normal(self, uv: np.ndarray) -> np.ndarray:
        """Unit outward normal n, [..., 3]."""
        return self.geometry(uv).normal

    def gauss_frame(self, uv: np.ndarray) -> np.ndarray:
        """Gauss frame [x, y, n] as columns, [..., 3, 3]."""
        return self.geometry(uv).frame

    def metric(self, uv: np.ndarray) -> np.ndarray:
        """Metric M, [..., 2, 2]."""
        return self.geometry(uv).metric

    def curvature_form(self, uv: np.ndarray) -> np.ndarray:
        """Curvature form K, [..., 2, 2] (positive definite where convex)."""
        return self.geometry(uv).curvature

    def torsion_form(self, uv: np.ndarray) -> np.ndarray:
        """Torsion form T, [..., 2]."""
        return self.geometry(uv).torsion

    def principal_curvatures(self, uv: np.ndarray) -> np.ndarray:
        """Principal curvatures (κ₁ ≤ κ₂), [..., 2]."""
        return np.linalg.eigvalsh(self.curvature_form(uv))

    # -- support map (convex surfaces) -----------------------------------------------------------
    def require_convex(self) -> None:
        """Raise :class:`NonConvexSurfaceError` unless the surface is closed and strictly convex."""
        if not self.is_convex:
            raise NonConvexSurfaceError(
                f"{self.name} is not a closed strictly convex surface; the support map s(n) "
                "and the plates model need one"
            )

    def initial_parameters(self, n: np.ndarray) -> np.ndarray:
        """A starting guess α₀ for the support point of direction n ([..., 3] -> [..., 2]).

        The default reads n as azimuth/elevation, right for charts by direction (spheres,
        star-shaped bodies, most surfaces of revolution).  Override where that is wrong.
        """
        return direction_parameters(n)

    def support_parameters(
        self,
        n: np.ndarray,
        uv0: np.ndarray | None = None,
        *,
        tol: float = 1e-12,
        max_iter: int = 50,
    ) -> np.ndarray:
        """Chart parameters α of the support point s(n) (where the normal equals n).

        A damped Newton iteration on the Gauss map, batched: the step δ = M⁻¹K⁻¹[x, y]ᵀn* makes
        the tangential part of n* vanish to first order (n(α + δ) ≈ n + [x, y] K M δ), and is
        halved while it does not reduce the angle between n(α) and n*.  Warm-started from
        ``uv0`` (e.g. the previous step's contact) or :meth:`initial_parameters`.  Each
        iteration evaluates the jets of the directions not yet converged only (the batch
        shrinks as rows converge; rows are independent, so the result is the same; a surface with
        per-row operands takes them at the same rows, :meth:`jet_rows`).

        On an azimuth–elevation chart (:attr:`azimuth_elevation_chart`) the step is taken on the
        sphere of directions: d ← (d + t [d_u, d_v] δ)/|·| and α is read back from d.  Near a
        pole δ_u grows like 1/cos v while d_u shrinks like cos v, so the move of d stays finite
        and the iteration converges there as anywhere else (stepping in α instead behaves like
        Newton in polar coordinates about the pole).  There the step also aims to turn n through
        the whole angle θ to n* (the tangential part of n* has length sin θ only), and a point
        found exactly at a pole, where K carries rounding errors of order one, is first moved
        10⁻⁷ rad off it.  On other charts a point on the back side (n·n* < 0) jumps half way
        round in u.

        Args:
            n: directions, [..., 3] (normalized here).
            uv0: warm start, [..., 2], optional.
            tol: convergence tolerance on the angle between n(α) and n (rad).
            max_iter: Newton iterations before giving up.

        Returns:
            α, [..., 2]; on an azimuth–elevation chart with u ∈ (−π, π], v ∈ [−π/2, π/2] once a
            step has been taken.

        Raises:
            NonConvexSurfaceError: the surface is not convex.
            ConvergenceError: some directions did not converge (the message says which).
        """
        return self._support_solve(n, uv0, tol, max_iter)[0]

    def _support_solve(self, n, uv0, tol: float, max_iter: int) -> tuple[np.ndarray, np.ndarray]:
        """(α [..., 2], c(α) [..., 3]) of :meth:`support_parameters` (c from the last jet)."""
        self.require_convex()
        n = directions("n", n)
        n = n / np.linalg.norm(n, axis=-1, keepdims=True)
        shape = n.shape[:-1]
        uv = self.initial_parameters(n) if uv0 is None else as_array("uv0", uv0, (2,)).copy()
        uv = np.broadcast_to(uv, (*shape, 2)).reshape(-1, 2).copy()
        n = n.reshape(-1, 3)
        on_sphere = self.azimuth_elevation_chart

        g = contact_geometry_from_jet(self.jet(uv), name=self.name, strict=False)
        err = angle_between(g.normal, n)  # monotone over [0, π]: a sound merit function
        if on_sphere:
            # At a pole K is the ratio of quantities vanishing like cos² v and carries an O(1)
            # rounding error; start unconverged points from just beside it instead.
            v = uv[:, 1]
            at_pole = (np.abs(np.cos(v)) < _POLE_OFFSET) & (err >= tol)
            if np.any(at_pole):
                uv[:, 1] = np.where(at_pole, np.sign(np.sin(v)) * (np.pi / 2 - _POLE_OFFSET), v)
                g = contact_geometry_from_jet(self.jet(uv), name=self.name, strict=False)
                err = angle_between(g.normal, n)
        point = g.point.copy()
        act = np.flatnonzero(err >= tol)  # the directions still iterating
        g = _take(g, act)
        for _ in range(max_iter):
            if act.size == 0:
                break
            na, uva, erra = n[act], uv[act], err[act]
            tang = np.einsum("kji,kj->ki", g.frame[:, :, :2], na)
            KM = g.curvature @ g.metric
            det = KM[:, 0, 0] * KM[:, 1, 1] - KM[:, 0, 1] * KM[:, 1, 0]
            if np.any(det <= 0):
                raise NonConvexSurfaceError(
                    f"{self.name}: curvature form not positive definite during the support solve "
                    f"(det K M = {det.min():.3g}); the surface is not strictly convex"
                )
            if on_sphere:
                # Aim to turn n through the whole angle θ towards n* (|tang| = sin θ): the log
                # map of the sphere of normals; the same step as before to first order in θ.
                sin_err = np.linalg.norm(tang, axis=-1)
                gain = np.where(sin_err > 0, erra / np.maximum(sin_err, 1e-300), 1.0)
                delta = np.einsum("kij,kj->ki", _inv2(KM), tang * gain[:, None])
                dj = direction_jet(uva)
                move = dj.c_u * delta[:, :1] + dj.c_v * delta[:, 1:]  # tangent to S² at d
                flip = (sin_err == 0) & (erra > 1.0)  # exactly antipodal: no direction to turn

                def trial_at(step, d=dj.c, move=move, flip=flip):
                    return direction_parameters(
                        np.where(flip[:, None], -d, d + step[:, None] * move)
                    )

                may_halve = ~flip
            else:
                delta = np.einsum("kij,kj->ki", _inv2(KM), tang)
                # Back side: the tangential step points the wrong way; go half way round.
                back = _dot(g.normal, na) < 0
                delta = np.where(back[:, None], delta + np.array([np.pi, 0.0]), delta)

                def trial_at(step, uv=uva, delta=delta):
                    return uv + step[:, None] * delta

                may_halve = np.ones(erra.shape, dtype=bool)
            step = np.ones(erra.shape)
            for _ in range(30):
                trial = trial_at(step)
                g_t = contact_geometry_from_jet(self.jet_rows(act, trial), name=self.name,
                                                strict=False)
                err_t = angle_between(g_t.normal, na)
                worse = (err_t >= erra) & may_halve
                if not np.any(worse):
                    break
                step = np.where(worse, 0.5 * step, step)
            uv[act], err[act], point[act] = trial, err_t, g_t.point
            keep = err_t >= tol
            act, g = act[keep], _take(g_t, keep)
        if act.size:
            bad = int(np.argmax(err))
            raise ConvergenceError(
                f"{self.name}: support point did not converge for {act.size} "
                f"directions (worst angle error {err[bad]:.3g} rad at "
                f"n = {n[bad]}) after {max_iter} iterations"
            )
        return uv.reshape(*shape, 2), point.reshape(*shape, 3)

    def support_point(self, n: np.ndarray, uv0: np.ndarray | None = None) -> np.ndarray:
        """s(n) = argmax_{x∈S} ⟨x, n⟩ in the body frame, [..., 3] -> [..., 3]."""
        if type(self).support_parameters is not Surface.support_parameters:
            return self.point(self.support_parameters(n, uv0))  # a subclass's own solve
        return self._support_solve(n, uv0, 1e-12, 50)[1]

    def support_function(self, n: np.ndarray, uv0: np.ndarray | None = None) -> np.ndarray:
        """h(n) = ⟨s(n), n⟩ for unit n, [..., 3] -> [...]."""
        n = directions("n", n)
        n = n / np.linalg.norm(n, axis=-1, keepdims=True)
        return _dot(self.support_point(n, uv0), n)
