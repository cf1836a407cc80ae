"""Pose of the object from sensing alone: integrating measured contacts and plate motions.

Notation (docs/design.md §3.6, seed 000 §3): c₁, c₂ the contact points on the upper and lower plate
(from the F/T wrench axis), ċ₁, ċ₂ the velocities of the plates' material points there (the
plates' measured velocities; ċ₁ includes the rate ġ of the gap), d = c₁ − c₂.  No slip at both
contacts and no spin about d give

    ω = d × (ċ₁ − ċ₂) / |d|²,   ȯ = ċ₂ + ω × (o − c₂),   Ṙ = [ω]× R.

:class:`PoseIntegrator` integrates these per env, batched: each :meth:`PoseIntegrator.update`
receives the contacts measured *after* the last control interval and closes that interval with
the trapezoidal rule (ω averaged between the contacts at its start and end, under the same plate
velocities), which is second order in the control period.

:meth:`PoseIntegrator.update_readings` closes a control step from the k readings taken at the
sensor's rate within it (periods of h = dt/k).  R is advanced over each pair of periods
[t, t + 2h] by the fourth-order Magnus integrator with Simpson nodes (Iserles & Nørsett 1999;
Blanes, Casas & Ros 2000, eq. for Ω^[4]):

    Ω = (H/6)(ω₀ + 4ω₁ + ω₂) − (H²/12) ω₀ × ω₂,   R ← exp([Ω]×) R,   H = 2h,

with ω_j the angular velocity at the readings t + jh from the contacts and the plate's
horizontal velocity v, the gap rate taken at each node from its contacts,
ġ = −(d_x v_x + d_y v_y)/d_z (docs/design.md §3.2; the no-slip model that gives ω).  An odd last
period [t₁, t₂] (k odd, k ≥ 3) takes the quadratic through its last three nodes,
Ω = (h/12)(−ω₀ + 8ω₁ + 5ω₂) − (h²/12) ω₁ × ω₂ (local error O(h⁴), once per step); k = 1 and a
pair with a reading without contact fall back to the trapezoid.  The error per step is
O(h⁴) against the trapezoid's O(h²) (at 8 readings per step on an aspect-3.6 ellipsoid,
17× smaller; README, Sensing).  The origin o is integrated by the trapezoid per period.

:meth:`PoseIntegrator.update_readings` runs compiled (numba, :func:`_readings_kernel`) where
:data:`rollrl.geometry.compiled.ENABLED`: a control step is ~10 updates and 5 Magnus steps per
sub-env, each a few dozen numpy calls on [B, 3] arrays, so the numpy path is its calls' fixed
cost; the kernel is the same arithmetic row by row (agreeing to round-off; ``ROLLRL_COMPILED=0``
keeps the numpy reference, ``tests/test_compiled.py`` compares them).

The body frame is the estimate's own: at reset it is (R₀, o₀) as given — by default the world
axes and the midpoint of the contacts, which lies inside a convex body — so reconstructed shapes
live in that frame.

Body-frame samples of the surface are p = Rᵀ(c − o) for each valid contact; spherical
coordinates ρ = |p|, u = atan2(p_y, p_x), v = atan2(p_z, hypot(p_x, p_y)).
"""

from __future__ import annotations

import numpy as np

from rollrl._validation import as_array
from rollrl.errors import InvalidInputError
from rollrl.geometry import compiled
from rollrl.geometry.compiled import _njit, _njit_bare, _njit_inline, rodrigues
from rollrl.geometry.so3 import cross, exp_so3


def angular_velocity_from_contacts(c_upper, c_lower, v_upper, v_lower) -> np.ndarray:
    """ω = d × (ċ₁ − ċ₂) / |d|² (no slip at both contacts, no spin about d); [B, 3] each."""
    d = np.asarray(c_upper) - np.asarray(c_lower)
    return cross(d, np.asarray(v_upper) - np.asarray(v_lower)) / np.sum(
        d * d, axis=-1, keepdims=True
    )


def _node_omega(c_upper, c_lower, v_upper, v_lower) -> np.ndarray:
    """ω at one instant: the plates' horizontal velocities and ġ = −(d_x v_x + d_y v_y)/d_z.

    The gap rate is that of the instant's own contacts (docs/design.md §3.2), not the
    period's mean, so the Magnus nodes see the angular velocity at their instants.
    [B, 3] each -> [B, 3].
    """
    d = c_upper - c_lower
    rel = v_upper - v_lower
    gdot = -(d[:, 0] * rel[:, 0] + d[:, 1] * rel[:, 1]) / d[:, 2]
    v_up = np.concatenate([v_upper[:, :2], (v_lower[:, 2] + gdot)[:, None]], axis=1)
    return angular_velocity_from_contacts(c_upper, c_lower, v_up, v_lower)


def to_spherical(points: np.ndarray) -> np.ndarray:
    """(ρ, u, v) of body-frame points [..., 3] -> [..., 3] (m, rad, rad)."""
    p = np.asarray(points, dtype=np.float64)
    rho = np.linalg.norm(p, axis=-1)
    u = np.arctan2(p[..., 1], p[..., 0])
    v = np.arctan2(p[..., 2], np.hypot(p[..., 0], p[..., 1]))
    return np.stack([rho, u, v], axis=-1)


class PoseIntegrator:
    """Batched dead reckoning of the object's pose from contacts and plate velocities.

    Args:
        n_envs: batch size B.
    """

    def __init__(self, n_envs: int):
        if int(n_envs) < 1:
            raise InvalidInputError(f"n_envs must be ≥ 1, got {n_envs}")
        self.n_envs = int(n_envs)
        self.R = np.broadcast_to(np.eye(3), (self.n_envs, 3, 3)).copy()
        self.o = np.zeros((self.n_envs, 3))
        self._c1 = np.full((self.n_envs, 3), np.nan)
        self._c2 = np.full((self.n_envs, 3), np.nan)
        self._ok = np.zeros(self.n_envs, dtype=bool)

    def reset(self, mask, c_upper, c_lower, R0=None, o0=None) -> None:
        """Start the estimate for the envs in ``mask`` [B] from their first contacts.

        Args:
            mask: which envs to reset, [B] bool.
            c_upper: the first measured upper contacts, [B, 3] (rows outside mask ignored).
            c_lower: the first measured lower contacts, [B, 3].
            R0: initial body-to-world rotation estimate [B, 3, 3]; default the identity.
            o0: initial origin estimate [B, 3]; default the midpoint of the contacts.
        """
        mask = np.asarray(mask, dtype=bool)
        c1 = np.asarray(c_upper, dtype=np.float64)
        c2 = np.asarray(c_lower, dtype=np.float64)
        if mask.any() and not np.all(np.isfinite(c1[mask]) & np.isfinite(c2[mask])):
            raise InvalidInputError(
                "PoseIntegrator.reset: the first contacts must be valid (finite)"
            )
        self.R[mask] = np.eye(3) if R0 is None else np.asarray(R0)[mask]
        self.o[mask] = 0.5 * (c1[mask] + c2[mask]) if o0 is None else np.asarray(o0)[mask]
        self._c1[mask] = c1[mask]
        self._c2[mask] = c2[mask]
        self._ok[mask] = True

    def update(self, c_upper, c_lower, valid, v_upper, v_lower, dt: float) -> None:
        """Close the last control interval with the contacts measured at its end.

        Args:
            c_upper: upper contacts measured now, [B, 3] (NaN where not valid).
            c_lower: lower contacts measured now, [B, 3] (NaN where not valid).
            valid: [B] bool, contact measured now.
            v_upper: velocity of the upper plate over the interval, [B, 3] (includes ġ in z).
            v_lower: velocity of the lower plate over the interval, [B, 3].
            dt: length of the interval (s).

        Where the contact was lost (at the start or the end of the interval) the pose is held
        (no information to integrate); the next valid contact becomes the new start.
        """
        c1 = as_array("c_upper", np.where(np.isnan(c_upper), 0.0, c_upper), (3,))
        c2 = as_array("c_lower", np.where(np.isnan(c_lower), 0.0, c_lower), (3,))
        valid = np.asarray(valid, dtype=bool)
        use = valid & self._ok
        w_start = angular_velocity_from_contacts(
            np.where(use[:, None], self._c1, 0.0) + ~use[:, None] * np.array([0, 0, 1.0]),
            np.where(use[:, None], self._c2, 0.0),
            v_upper,
            v_lower,
        )
        w_end = angular_velocity_from_contacts(
            c1 + ~use[:, None] * np.array([0, 0, 1.0]), c2, v_upper, v_lower
        )
        w = 0.5 * (w_start + w_end)
        # ȯ at both ends, with o at the end predicted by the start's rate.
        od_start = v_lower + cross(w_start, self.o - np.where(use[:, None], self._c2, 0.0))
        o_pred = self.o + dt * od_start
        od_end = v_lower + cross(w_end, o_pred - c2)
        dR = exp_so3(dt * w * use[:, None])
        self.R = dR @ self.R
        self.o = np.where(use[:, None], self.o + 0.5 * dt * (od_start + od_end), self.o)
        self._c1 = np.where(valid[:, None], c1, self._c1)
        self._c2 = np.where(valid[:, None], c2, self._c2)
        self._ok = self._ok | valid

    def update_readings(self, c_upper, c_lower, valid, v_upper, v_lower, h: float) -> None:
        """Close a control step from the k readings within it (module doc: Magnus-4 on pairs).

        Args:
            c_upper: upper contacts at the ends of the k periods, [B, k, 3] (NaN where invalid).
            c_lower: lower contacts, [B, k, 3].
            valid: contact measured, [B, k] bool.
            v_upper: velocity of the upper plate over each period, [B, k, 3] (ġ in z); its
                horizontal part must be constant within the step (one action per step).
            v_lower: velocity of the lower plate, [B, k, 3].
            h: length of a period (s).

        Where a reading has no contact the pose is held over its period and the next valid
        reading restarts the integration, as in :meth:`update`.
        """
        valid = np.asarray(valid, dtype=bool)
        # NaN marks a reading without contact (MuJoCo can lose one); anywhere else it is an
        # error, named.  The readings without contact are never used (masks below).
        lost = ~valid[..., None] if valid.shape == np.shape(c_upper)[:-1] else False
        c1 = as_array("c_upper", np.where(lost & np.isnan(c_upper), 0.0, c_upper))
        c2 = as_array("c_lower", np.where(lost & np.isnan(c_lower), 0.0, c_lower))
        vu = as_array("v_upper", v_upper)
        vl = as_array("v_lower", v_lower)
        if c1.ndim != 3 or c1.shape[0] != self.n_envs or c1.shape[2] != 3:
            raise InvalidInputError(f"update_readings: c_upper must be [B={self.n_envs}, k, 3], "
                                    f"got {c1.shape}")
        k = c1.shape[1]
        if compiled.ENABLED and valid.shape == c1.shape[:2] and vu.shape == c1.shape \
                and vl.shape == c1.shape:
            # The state in fresh C arrays, updated in place (one numba signature).
            state = [np.array(a, dtype=t, order="C") for a, t in (
                (self.R, np.float64), (self.o, np.float64), (self._c1, np.float64),
                (self._c2, np.float64), (self._ok, np.bool_))]
            _readings_kernel(*state, *(np.ascontiguousarray(a) for a in (c1, c2, valid, vu, vl)),
                             float(h))
            self.R, self.o, self._c1, self._c2, self._ok = state
            return
        j = 0
        while j < k:
            if j + 1 < k:
                R_before = self.R.copy()
                ok0 = self._ok.copy()
                ca, cb = self._c1.copy(), self._c2.copy()
                self.update(c1[:, j], c2[:, j], valid[:, j], vu[:, j], vl[:, j], h)
                self.update(c1[:, j + 1], c2[:, j + 1], valid[:, j + 1], vu[:, j + 1],
                            vl[:, j + 1], h)
                pair = ok0 & valid[:, j] & valid[:, j + 1]
                if pair.any():
                    w0 = _node_omega(ca[pair], cb[pair], vu[pair, j], vl[pair, j])
                    w1 = _node_omega(c1[pair, j], c2[pair, j], vu[pair, j], vl[pair, j])
                    w2 = _node_omega(c1[pair, j + 1], c2[pair, j + 1], vu[pair, j + 1],
                                     vl[pair, j + 1])
                    H = 2.0 * h
                    omega = H / 6.0 * (w0 + 4.0 * w1 + w2) - H * H / 12.0 * cross(w0, w2)
                    self.R[pair] = exp_so3(omega) @ R_before[pair]
                j += 2
            else:  # an odd last period: its own quadrature on the last three nodes
                R_before = self.R.copy()
                ok0 = self._ok.copy()
                self.update(c1[:, j], c2[:, j], valid[:, j], vu[:, j], vl[:, j], h)
                if j >= 2:  # nodes j − 2, j − 1, j (readings), all within this step
                    last = ok0 & valid[:, j - 2] & valid[:, j - 1] & valid[:, j]
                    if last.any():
                        w0, w1, w2 = (_node_omega(c1[last, i], c2[last, i], vu[last, i],
                                                  vl[last, i]) for i in (j - 2, j - 1, j))
                        omega = h / 12.0 * (-w0 + 8.0 * w1 + 5.0 * w2) - h * h / 12.0 * cross(
                            w1, w2)
                        self.R[last] = exp_so3(omega) @ R_before[last]
                j += 1

    def body_points(self, c_upper, c_lower, valid) -> tuple[np.ndarray, np.ndarray]:
        """Body-frame samples p = Rᵀ(c − o) of both contacts: [B, 2, 3] and a mask [B, 2]."""
        c = np.stack([np.asarray(c_upper), np.asarray(c_lower)], axis=1)
        p = np.einsum("bji,bkj->bki", self.R, c - self.o[:, None, :])
        mask = np.repeat(np.asarray(valid, dtype=bool)[:, None], 2, axis=1)
        return np.where(mask[..., None], p, np.nan), mask


# -- the compiled update_readings ------------------------------------------------------------------
@_njit_inline
def _omega_row(cu, cl, vu, vl, gap_rate, out):
    """ω = d × (ċ₁ − ċ₂)/|d|² of one instant into out [3] (:func:`angular_velocity_from_contacts`).

    ``gap_rate``: the upper plate's z velocity from the instant's own contacts
    (:func:`_node_omega`) instead of vu[2].
    """
    d0, d1, d2 = cu[0] - cl[0], cu[1] - cl[1], cu[2] - cl[2]
    if gap_rate:
        g = -(d0 * (vu[0] - vl[0]) + d1 * (vu[1] - vl[1])) / d2
        r2 = (vl[2] + g) - vl[2]
    else:
        r2 = vu[2] - vl[2]
    r0, r1 = vu[0] - vl[0], vu[1] - vl[1]
    dd = (d0 * d0 + d1 * d1) + d2 * d2
    out[0] = (d1 * r2 - d2 * r1) / dd
    out[1] = (d2 * r0 - d0 * r2) / dd
    out[2] = (d0 * r1 - d1 * r0) / dd


@_njit_inline
def _rotate_row(w0, w1, w2, R_in, R_out, E):
    """R_out = exp([w]×) R_in for one rotation (Rodrigues as :func:`exp_so3`; E [3, 3] scratch)."""
    rodrigues(w0, w1, w2, E)
    for i in range(3):
        for j in range(3):
            R_out[i, j] = E[i, 0] * R_in[0, j] + E[i, 1] * R_in[1, j] + E[i, 2] * R_in[2, j]


@_njit_inline
def _update_row(R, o, c1p, c2p, ok, cu, cl, valid, vu, vl, dt, ws, we, E, Rt):
    """:meth:`PoseIntegrator.update` of one row; returns the row's new ``_ok``.

    R [3, 3], o [3] and the last contacts c1p, c2p [3] are updated in place.
    """
    if valid and ok:
        _omega_row(c1p, c2p, vu, vl, False, ws)
        _omega_row(cu, cl, vu, vl, False, we)
        e0, e1, e2 = o[0] - c2p[0], o[1] - c2p[1], o[2] - c2p[2]
        s0 = vl[0] + (ws[1] * e2 - ws[2] * e1)
        s1 = vl[1] + (ws[2] * e0 - ws[0] * e2)
        s2 = vl[2] + (ws[0] * e1 - ws[1] * e0)
        p0, p1, p2 = o[0] + dt * s0 - cl[0], o[1] + dt * s1 - cl[1], o[2] + dt * s2 - cl[2]
        n0 = vl[0] + (we[1] * p2 - we[2] * p1)
        n1 = vl[1] + (we[2] * p0 - we[0] * p2)
        n2 = vl[2] + (we[0] * p1 - we[1] * p0)
        _rotate_row(dt * (0.5 * (ws[0] + we[0])), dt * (0.5 * (ws[1] + we[1])),
                    dt * (0.5 * (ws[2] + we[2])), R, Rt, E)
        for i in range(3):
            for j in range(3):
                R[i, j] = Rt[i, j]
        o[0] = o[0] + 0.5 * dt * (s0 + n0)
        o[1] = o[1] + 0.5 * dt * (s1 + n1)
        o[2] = o[2] + 0.5 * dt * (s2 + n2)
    if valid:
        for i in range(3):
            c1p[i] = cu[i]
            c2p[i] = cl[i]
    return ok or valid


@_njit
def _readings_kernel(R, o, c1p, c2p, okp, c1, c2, valid, vu, vl, h):
    """:meth:`PoseIntegrator.update_readings` row by row, in place.

    The state R [B, 3, 3], o, the last contacts c1p, c2p [B, 3] and okp [B]; the readings c1,
    c2, vu, vl [B, k, 3], valid [B, k].  Each row runs the numpy path's sequence: per pair of
    periods two trapezoid updates (o and the contacts), then R from the Magnus step on the
    pair's three nodes where all are valid; an odd last period its own quadrature on the last
    three nodes.
    """
    _readings_rows(R, o, c1p, c2p, okp, c1, c2, valid, vu, vl, h, np.empty((3, 3)),
                   np.empty((3, 3)), np.empty((3, 3)), np.empty(3), np.empty(3), np.empty(3),
                   np.empty(3), np.empty(3), np.empty(3), np.empty(3))


@_njit_bare
def _readings_rows(R, o, c1p, c2p, okp, c1, c2, valid, vu, vl, h, Rb, Rt, E, ws, we, w0, w1,
                   w2, ca, cb):
    """The row loop of :func:`_readings_kernel` (the trailing arrays its scratch).

    Compiled without reference counting (:func:`~rollrl.geometry.compiled._njit_bare`): it
    allocates nothing.
    """
    B, k = valid.shape
    for b in range(B):
        j = 0
        while j < k:
            for i in range(3):
                for m in range(3):
                    Rb[i, m] = R[b, i, m]
            ok0 = okp[b]
            if j + 1 < k:
                for i in range(3):
                    ca[i], cb[i] = c1p[b, i], c2p[b, i]
                for jj in range(j, j + 2):
                    okp[b] = _update_row(R[b], o[b], c1p[b], c2p[b], okp[b], c1[b, jj],
                                         c2[b, jj], valid[b, jj], vu[b, jj], vl[b, jj], h, ws,
                                         we, E, Rt)
                if ok0 and valid[b, j] and valid[b, j + 1]:
                    _omega_row(ca, cb, vu[b, j], vl[b, j], True, w0)
                    _omega_row(c1[b, j], c2[b, j], vu[b, j], vl[b, j], True, w1)
                    _omega_row(c1[b, j + 1], c2[b, j + 1], vu[b, j + 1], vl[b, j + 1], True, w2)
                    H = 2.0 * h
                    c0 = w0[1] * w2[2] - w0[2] * w2[1]
                    c1_ = w0[2] * w2[0] - w0[0] * w2[2]
                    c2_ = w0[0] * w2[1] - w0[1] * w2[0]
                    f, g = H / 6.0, H * H / 12.0
                    _rotate_row(f * ((w0[0] + 4.0 * w1[0]) + w2[0]) - g * c0,
                                f * ((w0[1] + 4.0 * w1[1]) + w2[1]) - g * c1_,
                                f * ((w0[2] + 4.0 * w1[2]) + w2[2]) - g * c2_, Rb, R[b], E)
                j += 2
            else:  # an odd last period: its own quadrature on the last three nodes
                okp[b] = _update_row(R[b], o[b], c1p[b], c2p[b], okp[b], c1[b, j], c2[b, j],
                                     valid[b, j], vu[b, j], vl[b, j], h, ws, we, E, Rt)
                if j >= 2 and ok0 and valid[b, j - 2] and valid[b, j - 1] and valid[b, j]:
                    _omega_row(c1[b, j - 2], c2[b, j - 2], vu[b, j - 2], vl[b, j - 2], True, w0)
                    _omega_row(c1[b, j - 1], c2[b, j - 1], vu[b, j - 1], vl[b, j - 1], True, w1)
                    _omega_row(c1[b, j], c2[b, j], vu[b, j], vl[b, j], True, w2)
                    c0 = w1[1] * w2[2] - w1[2] * w2[1]
                    c1_ = w1[2] * w2[0] - w1[0] * w2[2]
                    c2_ = w1[0] * w2[1] - w1[1] * w2[0]
                    f, g = h / 12.0, h * h / 12.0
                    _rotate_row(f * ((-w0[0] + 8.0 * w1[0]) + 5.0 * w2[0]) - g * c0,
                                f * ((-w0[1] + 8.0 * w1[1]) + 5.0 * w2[1]) - g * c1_,
                                f * ((-w0[2] + 8.0 * w1[2]) + 5.0 * w2[2]) - g * c2_, Rb, R[b], E)
                j += 1
