"""A convex object rolled between two parallel plates (docs/design.md §3.2, seed 000 §3).

Notation (world frame, z up; the lower plate is the plane z = 0, the upper plate z = g):

- Object pose (R, o): body-to-world rotation and the world position of the body origin.
- s(n): body-frame support point of the object's surface; n = Rᵀ e_z.
- Contacts c_top = o + R s(n) (with the upper plate) and c_bot = o + R s(−n) (lower plate);
  d = c_top − c_bot, so d_z = g is the gap, i.e. the object's width along e_z.
- Plate velocities: upper (v_x, v_y) and lower (w_x, w_y), horizontal; relative velocity
  v_rel = v − w.  The upper plate's height follows the object (the grasp force keeps contact).

Rolling without slip at both contacts and without spin about the contact axis (ω·d = 0):

    ġ = −(d_x v_rel,x + d_y v_rel,y) / d_z
    ω = d × (v_rel + ġ e_z) / |d|²
    Ṙ = [ω]× R,   ȯ = w + ω × (o − c_bot).

State x = (R, o, p_top, p_bot): R row-major (9), o (3), the upper plate's position
p_top = (x, y, g) (3; g its height = the gap), the lower plate's offset p_bot = (x, y) (2);
17 numbers, tangent (ω, ȯ, ṗ_top, ṗ_bot) of size 11.  Inputs: (v_x, v_y) (m/s), and also
(w_x, w_y) when the lower plate moves.  For a sphere of radius r this is the plate–ball system,
ω = (−v_y, v_x, 0)/(2r), ȯ = v/2 (:class:`PlateBall` has it in closed form).
"""

from __future__ import annotations

import copy
import functools
import math
import time
from collections import Counter

import numpy as np

from rollrl._validation import positive
from rollrl.errors import InvalidInputError, SingularConfigurationError
from rollrl.geometry import compiled
from rollrl.geometry.compiled import (
    _njit,
    _njit_bare,
    _njit_inline,
    batch_support,
    rodrigues,
    support_row,
    support_scratch,
    work_arrays,
)
from rollrl.geometry.so3 import cross, quat_to_matrix
from rollrl.geometry.support import ShapeBatch
from rollrl.geometry.surface import Surface
from rollrl.kinematics.base import CF4_ORDER, DriftlessSystem

_EZ = np.array([0.0, 0.0, 1.0])

KERNEL_COUNTS: Counter = Counter()
"""Diagnostics of the compiled plates step, summed over every :class:`Plates` in the process.

``calls``, ``rows``: kernel calls and the rows they held; ``fallback_rows``: rows redone alone
on the numpy path (a support solve left to the generic one); ``whole_calls``: calls handed
back whole to the numpy path (the singularity rule); ``fallback_s``: wall seconds spent on both
kinds of fallback.  Read and reset freely (``KERNEL_COUNTS.clear()``); nothing depends on it.
"""

KERNEL_METHODS = ("contacts", "rates", "velocity", "rotation", "vector_part", "retract", "_cf4",
                  "_doubling_pair")
"""The methods of a :class:`Plates` model that its compiled step computes in their stead: a
model whose class redefines any of them steps on the numpy path (``doubling_error`` is called
after the kernel where redefined, :meth:`Plates.doubling_step`)."""


@functools.cache
def _class_is_exact(cls: type) -> bool:
    """Whether ``cls`` (a Plates class) redefines none of :data:`KERNEL_METHODS`.

    Cached per class: a class's methods are fixed once it is defined (a method assigned to a
    class after its first kernel call would not be seen).
    """
    return all(getattr(cls, m) is getattr(Plates, m) for m in KERNEL_METHODS)


class Plates(DriftlessSystem):
    """A strictly convex object between two parallel horizontal plates.

    Args:
        surface: the object's surface in its body frame (must be strictly convex).
        moving_lower: if True the lower plate's horizontal velocity is a second pair of inputs.
        min_gap_ratio: raise :class:`SingularConfigurationError` when d_z < min_gap_ratio·|d|
            (the contact axis lies nearly in the plate plane: ġ and ω blow up).
    """

    has_rotation = True
    vector_dim = 8
    state_names = ("o_x", "o_y", "o_z", "top_x", "top_y", "gap", "bot_x", "bot_y")

    def __init__(self, surface: Surface, moving_lower: bool = False, min_gap_ratio: float = 1e-3):
        surface.require_convex()
        self.surface = surface
        self.moving_lower = bool(moving_lower)
        self.min_gap_ratio = positive("min_gap_ratio", min_gap_ratio)
        self.n_inputs = 4 if moving_lower else 2
        self.input_names = ("v_x", "v_y", "w_x", "w_y")[: self.n_inputs]
        # R (3), o_xy (2), p_top_xy (2); o_z and g are fixed by contact.  A centrally symmetric
        # body's centre moves at the mean plate velocity: two dimensions fewer.
        self.config_dim = 5 if surface.centrally_symmetric else 7
        if self.moving_lower:
            self.config_dim += 2
        self._kernel_batches: dict[int, ShapeBatch | None] = {}

    # -- geometry of a state --
    def contacts(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World contact points (c_top, c_bot), each [B, 3]."""
        R = self.rotation(x)
        o = x[..., 9:12]
        n = R[..., 2, :]  # Rᵀ e_z: the third row of R
        s_top = self.surface.support_point(n)
        s_bot = self.surface.support_point(-n)
        c_top = o + np.einsum("...ij,...j->...i", R, s_top)
        c_bot = o + np.einsum("...ij,...j->...i", R, s_bot)
        return c_top, c_bot

    def lower_contact_xy(self, x: np.ndarray) -> np.ndarray:
        """(x, y) of the contact on the lower plate, world frame, [B, 2]."""
        return self.contacts(x)[1][..., :2]

    def width(self, R: np.ndarray) -> np.ndarray:
        """Width of the object along e_z, h(n) + h(−n), for orientations R [B, 3, 3]."""
        n = R[..., 2, :]
        return self.surface.support_function(n) + self.surface.support_function(-n)

    def initial_state(
        self,
        orientation=(1.0, 0.0, 0.0, 0.0),
        position_xy=(0.0, 0.0),
        batch: int | None = None,
    ) -> np.ndarray:
        """A state resting on the lower plate at the origin with the upper plate touching it.

        Args:
            orientation: quaternion(s) (w, x, y, z), [4] or [B, 4].
            position_xy: horizontal position of the bottom contact, [2] or [B, 2].
            batch: repeat a single state B times.

        The plates are placed with their origins at the bottom and top contacts.
        """
        R = quat_to_matrix(np.atleast_2d(np.asarray(orientation, dtype=np.float64)))
        if batch is not None:
            R = np.broadcast_to(R, (batch, 3, 3)).copy()
        B = R.shape[0]
        xy = np.broadcast_to(np.asarray(position_xy, dtype=np.float64), (B, 2))
        n = R[..., 2, :]
        s_bot = np.einsum("bij,bj->bi", R, self.surface.support_point(-n))
        s_top = np.einsum("bij,bj->bi", R, self.surface.support_point(n))
        o = np.concatenate([xy, np.zeros((B, 1))], axis=1) - s_bot
        c_top = o + s_top
        p_top = c_top
        p_bot = xy
        return self.pack(R, np.concatenate([o, p_top, p_bot], axis=1))

    def validate_state(self, x: np.ndarray) -> None:
        """Reject states whose gap (upper plate height) is not positive."""
        gap = x[..., 14]
        if np.any(gap <= 0):
            raise InvalidInputError(
                f"Plates: the gap (state entry 14) must be > 0, got {gap.min()}"
            )

    # -- kinematics --
    def rates(self, x: np.ndarray, u: np.ndarray) -> dict[str, np.ndarray]:
        """Named rates of states x under inputs u: ġ, ω, ȯ and the contacts (all batched)."""
        c_top, c_bot = self.contacts(x)
        d = c_top - c_bot
        dn = np.linalg.norm(d, axis=-1)
        if np.any(d[..., 2] < self.min_gap_ratio * dn):
            i = int(np.argmin(d[..., 2] / dn))
            raise SingularConfigurationError(
                f"Plates: contact axis d = {d[i]} is (nearly) parallel to the plates "
                f"(d_z/|d| = {d[i, 2] / dn[i]:.3g} < {self.min_gap_ratio}); ġ and ω are singular"
            )
        v = u[..., 0:2]
        w = u[..., 2:4] if self.moving_lower else np.zeros_like(v)
        vr = v - w
        gdot = -(d[..., 0] * vr[..., 0] + d[..., 1] * vr[..., 1]) / d[..., 2]
        rel = np.concatenate([vr, gdot[..., None]], axis=-1)
        omega = cross(d, rel) / (dn * dn)[..., None]
        o = x[..., 9:12]
        odot = np.concatenate([w, np.zeros_like(gdot)[..., None]], axis=-1) + cross(
            omega, o - c_bot
        )
        return {"gdot": gdot, "omega": omega, "odot": odot, "c_top": c_top, "c_bot": c_bot, "d": d}

    def velocity(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Tangent velocity (ω, ȯ, ṗ_top, ṗ_bot) [B, 11] of states x under inputs u."""
        r = self.rates(x, u)
        v = u[..., 0:2]
        w = u[..., 2:4] if self.moving_lower else np.zeros_like(v)
        return np.concatenate([r["omega"], r["odot"], v, r["gdot"][..., None], w], axis=-1)

    def vector_fields(self, x: np.ndarray) -> np.ndarray:
        """The fields gᵢ(x), [B, 17] -> [B, m, 11]."""
        # The velocity is linear in u: evaluate it on the unit inputs (one batched call).
        B, m = x.shape[0], self.n_inputs
        xs = np.repeat(x, m, axis=0)
        us = np.tile(np.eye(m), (B, 1))
        return self.velocity(xs, us).reshape(B, m, self.tangent_dim)

    # -- the compiled CF4 step (a ShapeBatch surface) --
    def _kernel_surface(self, batch: int) -> ShapeBatch | None:
        """The ShapeBatch the compiled step of ``batch`` rows queries, or None.

        None where the model redefines a method the kernel computes (:meth:`_kernel_is_exact`).
        The surface itself when it is one (the envs' batches); otherwise a private batch of
        ``batch`` rows of this body (:meth:`ShapeBatch.of_surface`: spheres, ellipsoids, star
        bodies; solved to 1e-12 rad, the generic solve's tolerance), one per batch size, whose
        warm starts carry over between calls (a planner's rollouts of 2P + 1 rows).
        """
        if not self._kernel_is_exact():
            return None
        if isinstance(self.surface, ShapeBatch):
            return self.surface
        if batch not in self._kernel_batches:
            self._kernel_batches[batch] = ShapeBatch.of_surface(self.surface, batch)
        return self._kernel_batches[batch]

    def _kernel_batch(self, batch: int) -> ShapeBatch | None:
        """The ShapeBatch a compiled call of ``batch`` rows steps, or None where none applies.

        None with ``compiled.ENABLED`` off, a moving lower plate, or no ShapeBatch form
        (:meth:`_kernel_surface`).
        """
        if not compiled.ENABLED or self.moving_lower:
            return None
        return self._kernel_surface(batch)

    def _kernel_is_exact(self) -> bool:
        """Whether the compiled step computes this model.

        True where its class redefines none of :data:`KERNEL_METHODS`; a subclass with its own
        ``rates`` (another contact law, say) steps on the numpy path, which calls them.
        Answered once per class (:func:`_class_is_exact`): it is asked at every kernel call,
        and a planner makes thousands.
        """
        return _class_is_exact(type(self))

    def _compiled_cf4(self, x, u, h, doubling: bool):
        """CF4 steps of every row in one compiled call (:func:`_plates_cf4`), or None.

        None where the kernel does not apply (``compiled.ENABLED`` off, a model whose class
        redefines what the kernel computes or a surface with no ShapeBatch form
        (:meth:`_kernel_surface`), a moving lower plate).  A row the kernel
        gives up on because one of its support solves is left to the generic solve is redone
        alone on the numpy path (those rows' warm starts restored first, then the numpy model
        on a :meth:`ShapeBatch.subset` of them, merged back): every other row keeps the
        kernel's result.  A row that breaks the singularity rule at a stage (or whose numpy
        redo raises) hands the whole call back: every slot is restored and None returned, so
        the caller's numpy path repeats the call with the same queries and raises as before.
        On a private batch (not the model's own surface) a row whose solve failed even alone
        (:meth:`ShapeBatch.take_failures`) also hands the call back, so that the surface's own
        solve raises as it would.  :data:`KERNEL_COUNTS` counts the calls, rows and fallbacks.

        Returns:
            (out [B, 17], coarse [B, 17], ε [B]): with ``doubling`` two steps of h/2, one of
            h and the Richardson estimate :meth:`doubling_error` of the first against the
            second; else one step of h (and None, None).
        """
        B = np.shape(x)[0]
        surface = self._kernel_batch(B)
        if surface is None:
            return None
        # Fresh, writable C arrays: one numba signature whatever the callers pass (a read-only
        # broadcast view would compile the kernel once more).
        x = np.array(x, dtype=np.float64, order="C")
        u_in, h_in = u, h
        u, h = np.empty((B, 2)), np.empty(B)
        u[...], h[...] = u_in, h_in
        saved = surface.save_slots()
        out = np.empty_like(x)
        coarse = np.empty_like(x) if doubling else out
        err = np.empty(B)
        status = np.zeros(B, dtype=np.int8)
        KERNEL_COUNTS["calls"] += 1
        KERNEL_COUNTS["rows"] += B
        if _plates_cf4(x, u, h, doubling, self.min_gap_ratio, *surface.kernel_support(), out,
                       coarse, err, status):
            t0 = time.perf_counter()
            bad = np.flatnonzero(status)
            redone = (status[bad] == 1).all() and self._numpy_rows(
                surface, bad, saved, x, u, h, doubling, out, coarse, err)
            if redone and surface is not self.surface and surface.take_failures().any():
                redone = False
            KERNEL_COUNTS["fallback_s"] += time.perf_counter() - t0
            if not redone:
                surface.restore_slots(saved)
                KERNEL_COUNTS["whole_calls"] += 1
                return None
            KERNEL_COUNTS["fallback_rows"] += bad.size
        return (out, coarse, err) if doubling else (out, None, None)

    def _numpy_rows(self, surface, rows, saved, x, u, h, doubling, out, coarse, err) -> bool:
        """Redo ``rows`` of a kernel call on ``surface`` on the numpy path; False if it raised.

        Written in place.  ``saved``: the slots before the call (those rows' are put back
        first, so the numpy path sees the warm starts the whole-batch numpy path would have
        seen).
        """
        surface.restore_slots(saved, rows)
        sub = copy.copy(self)
        sub.surface = surface.subset(rows)
        try:
            if doubling:
                fine, coarse_r = DriftlessSystem._doubling_pair(sub, x[rows], u[rows], h[rows])
                err[rows] = DriftlessSystem.doubling_error(sub, fine, coarse_r)
                coarse[rows] = coarse_r
            else:
                fine = DriftlessSystem._fixed_steps(sub, x[rows], u[rows], h[rows], 1)
        except SingularConfigurationError:
            return False
        out[rows] = fine
        surface.merge(rows, sub.surface)
        return True

    def doubling_step(self, x: np.ndarray, u: np.ndarray, h) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`DriftlessSystem.doubling_step`, compiled on a ShapeBatch (same queries)."""
        res = self._compiled_cf4(x, u, h, True)
        if res is None:
            return super().doubling_step(x, u, h)
        fine, coarse, err = res
        # The kernel computes the base class's estimate; a redefined one is called instead.
        if type(self).doubling_error is not DriftlessSystem.doubling_error:
            err = self.doubling_error(fine, coarse)
        return fine, err

    def _fixed_steps(self, x: np.ndarray, u: np.ndarray, h: float, substeps: int) -> np.ndarray:
        """``substeps`` CF4 steps of h, each compiled on a ShapeBatch where it applies."""
        for _ in range(substeps):
            res = self._compiled_cf4(x, u, h, False)
            x = super()._fixed_steps(x, u, h, 1) if res is None else res[0]
        return x

    def controlled_period(self, x, u, dt: float, apriori, n_pri, h_next, h_min: float,
                          h_max: float, tolerance: float, flag, hold_ratio: float):
        """The step-controlled physics call of the envs in one compiled call, or None.

        :func:`_plates_period`: the whole of ``AnalyticPhysics._step_controlled`` (the a-priori
        plain steps or the per-row doubling control, the contacts at the end and the
        singularity rule's hold) for the rows of this model's own ShapeBatch, where the numpy
        path makes one kernel call per trial round, one support query per contact and a few
        dozen numpy calls of bookkeeping around them.  None (every slot restored) where the
        kernel does not apply (as :meth:`_compiled_cf4`; also a surface that is not a
        ShapeBatch, or a redefined :meth:`doubling_error`) or a row needs the numpy path (a
        generic solve, a stage breaking the singularity rule): the caller's numpy path then
        makes the call with the same queries.

        Returns:
            (x [B, 17], c_top, c_bot [B, 3], accepted steps [B], rounds, flag [B], h_next
            [B]), fresh arrays; the arguments are the physics' (not written).
        """
        surface = self.surface
        # The kernel computes the base class's error estimate; a redefined one is the numpy
        # path's to call (as in doubling_step).
        if not compiled.ENABLED or self.moving_lower or not isinstance(surface, ShapeBatch) \
                or not self._kernel_is_exact() \
                or type(self).doubling_error is not DriftlessSystem.doubling_error:
            return None
        B = np.shape(x)[0]
        x = np.array(x, dtype=np.float64, order="C")
        u_in, u = u, np.empty((B, 2))
        u[...] = u_in
        apriori = np.broadcast_to(np.asarray(apriori, dtype=np.bool_), (B,)).copy()
        n_pri = np.array(n_pri, dtype=np.int64)
        h_next = np.array(h_next, dtype=np.float64)
        flag = np.array(flag, dtype=np.bool_)
        out, c_top, c_bot = np.empty_like(x), np.empty((B, 3)), np.empty((B, 3))
        steps, status = np.zeros(B, dtype=np.int64), np.zeros(B, dtype=np.int8)
        saved = surface.save_slots()
        support = surface.kernel_support()  # assignment [B], 7 per-body, 7 slots [B, …], rest
        assignment, bodies, slots, rest = support[0], support[1:8], support[8:15], support[15:]

        def chunk(lo, hi):  # rows lo:hi as a batch of their own (views: written in place)
            r = slice(lo, hi)
            return _plates_period(
                x[r], u[r], float(dt), apriori[r], n_pri[r], h_next[r], float(h_min),
                float(h_max), float(tolerance), flag[r], self.min_gap_ratio, float(hold_ratio),
                assignment[r], *bodies, *(a[r] for a in slots), *rest, out[r], c_top[r],
                c_bot[r], steps[r], status[r])

        chunk_rounds = compiled.map_row_chunks(chunk, B)
        rounds = -1 if min(chunk_rounds) < 0 else max(chunk_rounds)
        KERNEL_COUNTS["period_calls"] += 1
        if rounds < 0:
            surface.restore_slots(saved)
            KERNEL_COUNTS["period_handed_back"] += 1
            return None
        return out, c_top, c_bot, steps, int(rounds), flag, h_next

    def controlled_rollout(self, x, u, dt: float, counts, executed, tolerance: float,
                           min_substeps: int, max_substeps: int):
        """A planner's rollout over T intervals in one compiled call, or None.

        :func:`_plates_rollout`: the interval loop of
        :meth:`~rollrl.planning.endpoint.EndpointMap.endpoint` (``EndpointMap._advance``: each
        interval's batch-wide step count n, one doubling trial at n = 1, else n and 2n plain
        steps and their estimate; n doubles until every row's ε ≤ ``tolerance``, up to
        ``max_substeps``; the count remembered, halved with a fourfold margin, never below
        ``min_substeps``), where the Python loop makes a kernel call per trial or plain step
        and its bookkeeping around each (≈ 60 % of an ellipsoid plan after the reference
        counting went, docs/performance.md).  Each row makes the loop's support queries in its
        order, so the states are the same; the estimate at n ≥ 2 is the kernel's
        (:func:`_doubling_error`, the numpy estimate to round-off), which could move a count
        only where ε is within round-off of the tolerance.

        Args:
            x: start states [B, 17].
            u: controls [T, B, 2].
            dt: interval length (s).
            counts: int [T], the map's ``interval_substeps`` (updated in place; left as it
                was when None is returned).
            executed: int [T], the executed counts 2n (likewise).
            tolerance: the map's ``step_tolerance`` (rad per interval and row).
            min_substeps: the map's ``substeps``, the fewest steps per interval.
            max_substeps: the most (``kinematics.base.MAX_SUBSTEPS``).

        Returns:
            The end states [B, 17] (a fresh array), or None where the kernel does not apply
            (as :meth:`controlled_period`) or a row needs the numpy path (a generic solve, a
            stage breaking the singularity rule): every slot and count is then restored, and
            the caller's loop makes the rollout as before.
        """
        B = np.shape(x)[0]
        surface = None if type(self).doubling_error is not DriftlessSystem.doubling_error \
            else self._kernel_batch(B)
        if surface is None:
            return None
        x = np.array(x, dtype=np.float64, order="C")
        U = np.array(u, dtype=np.float64, order="C")
        counts_in, executed_in = counts.copy(), executed.copy()
        saved = surface.save_slots()
        out = np.empty_like(x)
        status = np.zeros(B, dtype=np.int8)
        KERNEL_COUNTS["rollout_calls"] += 1
        if _plates_rollout(x, U, float(dt), counts, executed, float(tolerance),
                           int(min_substeps), int(max_substeps), self.min_gap_ratio,
                           *surface.kernel_support(), out, status) < 0:
            surface.restore_slots(saved)
            counts[:], executed[:] = counts_in, executed_in
            KERNEL_COUNTS["rollout_handed_back"] += 1
            return None
        return out


class PlateBall(DriftlessSystem):
    """The plate–ball system: a sphere of radius r between the plates, in closed form.

    Same state and input layout as ``Plates(Sphere(r))``; the fields do not depend on the
    state (ω = (−v_y, v_x, 0)/(2r), ȯ = (v + w)/2, ġ = 0), so one exponential integrates a
    constant input exactly.  The centre moves at the mean plate velocity, so p_top − 2o + p_bot
    is conserved (a holonomic constraint) and ``config_dim`` is 5: R and o_xy (7 with a moving
    lower plate, whose position adds two).
    """

    has_rotation = True
    vector_dim = 8
    config_dim = 5
    fields_are_invariant = True
    state_names = Plates.state_names

    def __init__(self, radius: float, moving_lower: bool = False):
        self.radius = positive("radius", radius)
        self.moving_lower = bool(moving_lower)
        self.n_inputs = 4 if moving_lower else 2
        self.input_names = ("v_x", "v_y", "w_x", "w_y")[: self.n_inputs]
        if self.moving_lower:
            self.config_dim = 7
        g = np.zeros((self.n_inputs, 11))
        k = 1.0 / (2.0 * self.radius)
        # upper plate velocity v
        g[0, 1], g[1, 0] = k, -k
        g[0, 3], g[1, 4] = 0.5, 0.5
        g[0, 6], g[1, 7] = 1.0, 1.0
        if self.moving_lower:  # lower plate velocity w: ω = −(…)/(2r) of the relative velocity
            g[2, 1], g[3, 0] = -k, k
            g[2, 3], g[3, 4] = 0.5, 0.5
            g[2, 9], g[3, 10] = 1.0, 1.0
        self._g = g

    def vector_fields(self, x: np.ndarray) -> np.ndarray:
        """The constant fields, [B, 17] -> [B, m, 11]."""
        return np.broadcast_to(self._g, (x.shape[0], *self._g.shape))

    def velocity(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Velocity u @ g: [B, m] -> [B, 11]."""
        return u @ self._g

    def lower_contact_xy(self, x: np.ndarray) -> np.ndarray:
        """(x, y) of the contact on the lower plate (below the centre), [B, 2]."""
        return x[..., 9:11]

    def initial_state(self, orientation=(1.0, 0.0, 0.0, 0.0), position_xy=(0.0, 0.0), batch=None):
        """A state with the bottom contact at ``position_xy``; see :meth:`Plates.initial_state`."""
        R = quat_to_matrix(np.atleast_2d(np.asarray(orientation, dtype=np.float64)))
        if batch is not None:
            R = np.broadcast_to(R, (batch, 3, 3)).copy()
        B = R.shape[0]
        xy = np.broadcast_to(np.asarray(position_xy, dtype=np.float64), (B, 2))
        r = self.radius
        o = np.concatenate([xy, np.full((B, 1), r)], axis=1)
        p_top = np.concatenate([xy, np.full((B, 1), 2 * r)], axis=1)
        return self.pack(R, np.concatenate([o, p_top, xy], axis=1))


# -- the compiled CF4 step of Plates(ShapeBatch) --------------------------------------------------
@_njit
def _exp_retract(x, xi, out, E):
    """The group action ξ·x of one tangent [11] on one state [17] into out (E: [3, 3] scratch).

    The rotation is :func:`~rollrl.geometry.compiled.rodrigues`, as ``exp_so3`` to round-off.
    """
    rodrigues(xi[0], xi[1], xi[2], E)
    for i in range(3):
        for j in range(3):
            out[3 * i + j] = E[i, 0] * x[j] + E[i, 1] * x[3 + j] + E[i, 2] * x[6 + j]
    for i in range(8):
        out[9 + i] = x[9 + i] + xi[3 + i]


@_njit_inline
def _plates_velocity(r, x, v0, v1, ratio, batch, tol, max_iter, tab, work, scratch, buf, out):
    """Tangent velocity [11] of row r's state x [17] under (v_x, v_y) (:meth:`Plates.velocity`).

    buf [4, 3]: scratch.  Returns 0, or 1 when a support solve is left to the generic one, 2
    when the contact axis breaks the singularity rule (the numpy path raises there).
    """
    s_top, s_bot, n_unit, uv0 = buf[0], buf[1], buf[2], buf[3]
    for side in range(2):  # n = Rᵀe_z, then −n (one call site: the solve is inlined once)
        sign = 1.0 - 2.0 * side
        s = s_top if side == 0 else s_bot
        if support_row(r, sign * x[6], sign * x[7], sign * x[8], batch, tol, max_iter, tab,
                       work, scratch, s, n_unit, uv0) >= 0:
            return 1
    o0, o1, o2 = x[9], x[10], x[11]
    t0 = o0 + (x[0] * s_top[0] + x[1] * s_top[1] + x[2] * s_top[2])
    t1 = o1 + (x[3] * s_top[0] + x[4] * s_top[1] + x[5] * s_top[2])
    t2 = o2 + (x[6] * s_top[0] + x[7] * s_top[1] + x[8] * s_top[2])
    c0 = o0 + (x[0] * s_bot[0] + x[1] * s_bot[1] + x[2] * s_bot[2])
    c1 = o1 + (x[3] * s_bot[0] + x[4] * s_bot[1] + x[5] * s_bot[2])
    c2 = o2 + (x[6] * s_bot[0] + x[7] * s_bot[1] + x[8] * s_bot[2])
    d0, d1, d2 = t0 - c0, t1 - c1, t2 - c2
    dn = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    if d2 < ratio * dn:
        return 2
    gdot = -(d0 * v0 + d1 * v1) / d2
    dd = dn * dn
    w0 = (d1 * gdot - d2 * v1) / dd
    w1 = (d2 * v0 - d0 * gdot) / dd
    w2 = (d0 * v1 - d1 * v0) / dd
    e0, e1, e2 = o0 - c0, o1 - c1, o2 - c2
    out[0], out[1], out[2] = w0, w1, w2
    out[3] = 0.0 + (w1 * e2 - w2 * e1)
    out[4] = 0.0 + (w2 * e0 - w0 * e2)
    out[5] = 0.0 + (w0 * e1 - w1 * e0)
    out[6], out[7], out[8] = v0, v1, gdot
    out[9], out[10] = 0.0, 0.0
    return 0


@_njit_inline
def _cf4_stage(j, h, fv, base, st, E, xi, query, out):
    """Stage j of one CF4 step of h from ``base`` [17] (:meth:`DriftlessSystem._cf4`).

    fv [11] is the velocity at the last query (j = 0: at base).  Stages 0–2 write the next
    state to evaluate into query [17] (Y2, Y3, Y4); stage 3 writes the step's result into out.
    st [8, 17]: the step's F1..F4 (first 11 entries of rows 0–3) and Y2 (row 4), X (row 5).
    """
    F1, F2, F3, F4, Y2, X = st[0, :11], st[1, :11], st[2, :11], st[3, :11], st[4], st[5]
    if j == 0:
        for i in range(11):
            F1[i] = h * fv[i]
            xi[i] = 0.5 * F1[i]
        _exp_retract(base, xi, Y2, E)
        for i in range(17):
            query[i] = Y2[i]
    elif j == 1:
        for i in range(11):
            F2[i] = h * fv[i]
            xi[i] = 0.5 * F2[i]
        _exp_retract(base, xi, query, E)
    elif j == 2:
        for i in range(11):
            F3[i] = h * fv[i]
            xi[i] = F3[i] - 0.5 * F1[i]
        _exp_retract(Y2, xi, query, E)
    else:
        for i in range(11):
            F4[i] = h * fv[i]
            xi[i] = (3.0 * F1[i] + 2.0 * F2[i] + 2.0 * F3[i] - F4[i]) / 12.0
        _exp_retract(base, xi, X, E)
        for i in range(11):
            xi[i] = (-F1[i] + 2.0 * F2[i] + 2.0 * F3[i] + 3.0 * F4[i]) / 12.0
        _exp_retract(X, xi, out, E)


@_njit_inline
def _doubling_error(fine, coarse, M):
    """θ(R_fine, R_coarse)/(2ᵖ − 1) of two states [17] (:meth:`DriftlessSystem.doubling_error`).

    |log(R_f R_cᵀ)| through the quaternion as :func:`~rollrl.geometry.so3.log_so3` (Shepperd's
    largest pivot, normalized twice, w ≥ 0, the same small-angle branch below |v| = 1e-8).
    M: [3, 3] scratch.
    """
    for i in range(3):
        for j in range(3):
            M[i, j] = fine[3 * i] * coarse[3 * j] + fine[3 * i + 1] * coarse[3 * j + 1] \
                + fine[3 * i + 2] * coarse[3 * j + 2]
    r00, r11, r22 = M[0, 0], M[1, 1], M[2, 2]
    tr = r00 + r11 + r22
    d21, d02, d10 = M[2, 1] - M[1, 2], M[0, 2] - M[2, 0], M[1, 0] - M[0, 1]
    s21, s02, s10 = M[2, 1] + M[1, 2], M[0, 2] + M[2, 0], M[1, 0] + M[0, 1]
    k, best = 0, tr
    if r00 > best:
        k, best = 1, r00
    if r11 > best:
        k, best = 2, r11
    if r22 > best:
        k, best = 3, r22
    if k == 0:
        q0, q1, q2, q3 = 1 + tr, d21, d02, d10
    elif k == 1:
        q0, q1, q2, q3 = d21, 1 + 2 * r00 - tr, s10, s02
    elif k == 2:
        q0, q1, q2, q3 = d02, s10, 1 + 2 * r11 - tr, s21
    else:
        q0, q1, q2, q3 = d10, s02, s21, 1 + 2 * r22 - tr
    for _ in range(2):  # matrix_to_quat normalizes, and quat_to_rotvec once more
        norm = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
        q0, q1, q2, q3 = q0 / norm, q1 / norm, q2 / norm, q3 / norm
        if q0 < 0:
            q0, q1, q2, q3 = -q0, -q1, -q2, -q3
    s = math.sqrt(q1 * q1 + q2 * q2 + q3 * q3)
    angle = 2.0 * math.atan2(s, q0)
    scale = 2.0 / max(q0, 1e-300) if s < 1e-8 else angle / s
    w0, w1, w2 = q1 * scale, q2 * scale, q3 * scale
    return math.sqrt(w0 * w0 + w1 * w1 + w2 * w2) / (2.0**CF4_ORDER - 1.0)


@_njit
def _row_scratch():
    """The scratch tuple of :func:`_cf4_row`."""
    return (np.empty((4, 3)), np.empty((6, 17)), np.empty((3, 3)), np.empty(11), np.empty(11),
            np.empty(11), np.empty(17), np.empty(17))


@_njit_inline
def _cf4_row(r, x, v0, v1, hr, doubling, ratio, batch, tol, max_iter, tab, work, scratch, rs,
             out, coarse):
    """CF4 step(s) of row r from its state x [17] under (v_x, v_y) (:func:`_plates_cf4`).

    ``doubling``: two steps of hr/2 into out [17] and one of hr into coarse [17], with the
    Richardson estimate; else one step of hr into out.  Inlined into both kernels: as an
    ordinary call (one per row and trial, passing some 60 arrays) the physics call was 3–8 %
    slower (alternating runs of 128 and 1,024 rows, docs/performance.md), which every env step
    pays, against the solve compiled once more per fresh clone.

    Returns:
        (code, ε): code 0, or 1 when a support solve is left to the generic one, 2 when a stage
        breaks the singularity rule (out, coarse and the row's slots then partial); ε the
        estimate (doubling and code 0 only, else 0).
    """
    buf, st, E, xi, fv, f0, query, mid = rs
    n_eval = 11 if doubling else 4
    half = 0.5 * hr
    for i in range(17):
        query[i] = x[i]
    for e in range(n_eval):
        code = _plates_velocity(r, query, v0, v1, ratio, batch, tol, max_iter, tab, work,
                                scratch, buf, fv)
        if code:  # the caller redoes this row on the numpy path
            return code, 0.0
        if doubling and e == 0:  # the full step's first stage, used after the half steps
            for i in range(11):
                f0[i] = fv[i]
        # The stage(s) this velocity feeds, through one call site of the inlined stage:
        # plain step: stage e from x; doubling: the first half step (e < 4, from x), the
        # second (e < 8, from its start, mid), then the full step from x (at e = 7 its
        # stage 0, with f0, after the second half step's last stage).
        for c in range(2 if doubling and e == 7 else 1):
            vel, base, target, hs = fv, x, out, hr
            if not doubling:
                j = e
            elif e < 4:
                j, hs, target = e, half, mid
            elif e < 8 and c == 0:
                j, hs, base = e - 4, half, mid
            elif c == 1:
                j, vel, target = 0, f0, coarse
            else:
                j, target = e - 7, coarse
            _cf4_stage(j, hs, vel, base, st, E, xi, query, target)
        if doubling and e == 3:  # the second half step starts from the first's end
            for i in range(17):
                query[i] = mid[i]
    return 0, _doubling_error(out, coarse, E) if doubling else 0.0


@_njit
def _plates_cf4(x, u, h, doubling, ratio, assignment, closed, axes, sym, F, degree, grid_pts,
                grid_uv, slot_n, slot_s, slot_uv, slot_ok, slot_xy, slot_inv, slot_pred, tol,
                max_iter, lk, mk, diag, sub, a, b, up, down, out, coarse, err, status):
    """CF4 steps of ``Plates(ShapeBatch)``, row by row (the numpy path's stages and queries).

    x [B, 17], u [B, 2] (upper plate velocity), h [B] (s).  ``doubling``: two steps of h/2 into
    out and one of h into coarse, as :meth:`DriftlessSystem.doubling_step`, with its 11
    velocities in its order (x; the first half step's Y2, Y3, Y4; its end; the second's Y2, Y3,
    Y4; the full step's Y2, Y3, Y4), so every row sees the same support queries; else one step
    of h into out (4 velocities).  The support arguments are :meth:`ShapeBatch.kernel_support`'s
    (slots updated in place).  With ``doubling``, err [B] gets the Richardson estimate of out.

    Returns:
        The number of rows not finished: status [B] int8 is 1 for a row one of whose support
        solves is left to the generic solve, 2 for a row that broke the singularity rule at a
        stage (0 elsewhere).  Such a row stops there (out, coarse, err and its slots are then
        partial); every other row is finished as usual (rows are independent).
    """
    batch = (assignment, closed, axes, sym, F, degree, grid_pts, grid_uv, slot_n, slot_s,
             slot_uv, slot_ok, slot_xy, slot_inv, slot_pred)
    tab = (lk, mk, diag, sub, a, b, up, down)
    return _cf4_rows(x, u, h, doubling, ratio, batch, tol, max_iter, tab,
                     work_arrays(diag.shape[0] - 1), support_scratch(), _row_scratch(), out,
                     coarse, err, status)


@_njit_bare
def _cf4_rows(x, u, h, doubling, ratio, batch, tol, max_iter, tab, work, scratch, rs, out,
              coarse, err, status):
    """The row loop of :func:`_plates_cf4`.

    Compiled without reference counting (:func:`~rollrl.geometry.compiled._njit_bare`): it
    allocates nothing.
    """
    n_bad = 0
    for r in range(x.shape[0]):
        code, e = _cf4_row(r, x[r], u[r, 0], u[r, 1], h[r], doubling, ratio, batch, tol,
                           max_iter, tab, work, scratch, rs, out[r], coarse[r])
        if code:
            status[r] = code
            n_bad += 1
        elif doubling:
            err[r] = e
    return n_bad


@_njit_inline
def _contacts_all(x, batch, tol, max_iter, tab, dirs, s_top, s_bot, n_unit, bad_rows, bad_uv,
                  bad_slot, c_top, c_bot):
    """World contacts of every row's state x [B, 17] into c_top, c_bot [B, 3].

    :meth:`Plates.contacts`: the support query of n = Rᵀe_z of every row, then of −n, each
    one call of :func:`~rollrl.geometry.compiled.batch_support` (the signature its Python-level
    callers compile, so the solve is not compiled once more here; closed-form rows are any
    ellipsoid m + W n / √(nᵀWn)); dirs [B, 3] and the bad_* arrays and n_unit are scratch.
    Returns False when a solve is left to the generic one.

    numba's cache keys each kernel on its own file only: the helpers of
    :mod:`rollrl.geometry.compiled` inlined here are not part of the key, so an edit to them
    must come with an edit to this file (or a cleared ``__pycache__``), or the kernels cached
    here keep running the old helpers.
    """
    (assignment, closed, axes, sym, F, degree, grid_pts, grid_uv, slot_n, slot_s, slot_uv,
     slot_ok, slot_xy, slot_inv, slot_pred) = batch
    lk, mk, diag, sub, a, b, up, down = tab
    for side in range(2):
        sign = 1.0 - 2.0 * side
        s = s_top if side == 0 else s_bot
        for r in range(x.shape[0]):
            for i in range(3):
                dirs[r, i] = sign * x[r, 6 + i]
        if batch_support(dirs, assignment, closed, axes, sym, F, degree, grid_pts, grid_uv,
                         slot_n, slot_s, slot_uv, slot_ok, slot_xy, slot_inv, slot_pred, tol,
                         max_iter, lk, mk, diag, sub, a, b, up, down, s, n_unit,
                         bad_rows, bad_uv, bad_slot):
            return False
    for r in range(x.shape[0]):
        for i in range(3):
            c_top[r, i] = x[r, 9 + i] + (x[r, 3 * i] * s_top[r, 0] + x[r, 3 * i + 1]
                                         * s_top[r, 1] + x[r, 3 * i + 2] * s_top[r, 2])
            c_bot[r, i] = x[r, 9 + i] + (x[r, 3 * i] * s_bot[r, 0] + x[r, 3 * i + 1]
                                         * s_bot[r, 1] + x[r, 3 * i + 2] * s_bot[r, 2])
    return True


@_njit_inline
def _finite_row(x):
    """Whether every entry of x [n] is finite."""
    for i in range(x.shape[0]):
        if not math.isfinite(x[i]):
            return False
    return True


@_njit
def _plates_period(x, u, dt, apriori, n_pri, h_next, h_min, h_max, tolerance, flag, ratio,
                   hold_ratio, assignment, closed, axes, sym, F, degree, grid_pts, grid_uv,
                   slot_n, slot_s, slot_uv, slot_ok, slot_xy, slot_inv, slot_pred, tol,
                   max_iter, lk, mk, diag, sub, a, b, up, down, x_out, c_top, c_bot, steps,
                   status):
    """One step-controlled physics call of dt (``AnalyticPhysics._step_controlled``), row by row.

    x [B, 17], u [B, 2]; ``apriori`` [B]: the live rows it marks take their n_pri [B] plain
    CF4 steps of dt/n_pri (the a-priori path, the caller's choice per row), the other live rows
    run the doubling control from their proposal h_next [B] (clipped to [h_min, h_max];
    written back) with the orientation ``tolerance`` per dt.  flag [B] (in/out): the rows held
    by the singularity rule (not stepped; a non-finite result or a contact axis within
    ``hold_ratio`` of the plates at the end flags a row, which then keeps its state before
    its last accepted step).  Outputs: x_out [B, 17], the contacts at the end c_top, c_bot
    [B, 3] (each row's queries of n, then −n, as :meth:`Plates.contacts`; again for every row
    at the held states when a row was held, as the numpy path does for its batch), steps [B]
    (accepted steps).  :meth:`Plates.controlled_period` calls it on chunks of
    ``compiled.CHUNK_ROWS`` rows (:func:`~rollrl.geometry.compiled.map_row_chunks`).
    Each row makes the numpy path's support queries in its order (rows are independent: each
    reads and writes its own slots).

    Returns:
        The batched doubling rounds (the most of any row; 0 for a-priori rows), or −1 when a
        row needs the numpy path (status [B] 1: a solve left to the generic one, 2: a stage
        breaking the singularity rule, whose numpy path bisects the rows; a contact query left
        to the generic one marks row 0): the caller then restores the slots and makes the call
        on the numpy path (outputs and slots partial).
    """
    batch = (assignment, closed, axes, sym, F, degree, grid_pts, grid_uv, slot_n, slot_s,
             slot_uv, slot_ok, slot_xy, slot_inv, slot_pred)
    tab = (lk, mk, diag, sub, a, b, up, down)
    B = x.shape[0]
    prev = np.empty((B, 17))
    fresh = np.zeros(B, dtype=np.bool_)
    rounds = _period_rows(x, u, dt, apriori, n_pri, h_next, h_min, h_max, tolerance, flag, ratio,
                          batch, tol, max_iter, tab, work_arrays(diag.shape[0] - 1),
                          support_scratch(), _row_scratch(), np.empty(17), np.empty(17), prev,
                          x_out, steps, status)
    if rounds < 0:
        return -1
    dirs, s_top, s_bot, n_unit = np.empty((B, 3)), np.empty((B, 3)), np.empty((B, 3)), \
        np.empty((B, 3))
    bad_rows, bad_slot, bad_uv = np.empty(B, np.int64), np.empty(B, np.int64), np.empty((B, 2))
    if not _contacts_all(x_out, batch, tol, max_iter, tab, dirs, s_top, s_bot, n_unit,
                         bad_rows, bad_uv, bad_slot, c_top, c_bot):
        status[0] = 1
        return -1
    for r in range(B):
        d0, d1, d2 = c_top[r, 0] - c_bot[r, 0], c_top[r, 1] - c_bot[r, 1], \
            c_top[r, 2] - c_bot[r, 2]
        if d2 < hold_ratio * math.sqrt(d0 * d0 + d1 * d1 + d2 * d2):
            fresh[r] = not flag[r]
            flag[r] = True
    if fresh.any():  # the held rows' contacts, queried for every row as the numpy path does
        for r in range(B):
            if fresh[r]:
                for i in range(17):
                    x_out[r, i] = prev[r, i]
        if not _contacts_all(x_out, batch, tol, max_iter, tab, dirs, s_top, s_bot, n_unit,
                             bad_rows, bad_uv, bad_slot, c_top, c_bot):
            status[0] = 1
            return -1
    return rounds


@_njit_bare
def _period_rows(x, u, dt, apriori, n_pri, h_next, h_min, h_max, tolerance, flag, ratio, batch,
                 tol, max_iter, tab, work, scratch, rs, fine, coarse, prev, x_out, steps,
                 status):
    """The row loop of :func:`_plates_period`: each row's steps over dt.

    Its arguments; prev [B, 17] gets each row's state before its last accepted step, fine and
    coarse [17] are scratch.  Compiled without reference counting
    (:func:`~rollrl.geometry.compiled._njit_bare`): it allocates nothing.

    Returns:
        The batched doubling rounds, or −1 when a row needs the numpy path (status set).
    """
    B = x.shape[0]
    rounds = 0
    for r in range(B):
        for i in range(17):
            x_out[r, i] = x[r, i]
            prev[r, i] = x[r, i]
        steps[r] = 0
        h = min(max(h_next[r], h_min), h_max)
        if flag[r]:  # not stepped; its proposal clipped as the numpy path's
            h_next[r] = h
            continue
        # One loop and one call site of the inlined CF4 row for both paths (each call site
        # compiles the whole solve again): the a-priori path's n_pri plain steps of dt/n_pri,
        # or the doubling control's trials until the row reaches dt.
        ap = apriori[r]
        t = 0.0
        n_round = 0
        j = 0
        while True:
            if ap:
                if j >= n_pri[r]:
                    break
                ha = dt / n_pri[r]
            else:
                if flag[r] or not t < dt:
                    break
                n_round += 1
                rest = dt - t
                ha = min(h, rest)
                if rest - ha < 1e-3 * ha:  # no sliver at the end
                    ha = rest
            code, err = _cf4_row(r, x_out[r], u[r, 0], u[r, 1], ha, not ap, ratio, batch,
                                 tol, max_iter, tab, work, scratch, rs, fine, coarse)
            if code:
                status[r] = code
                return -1
            if not _finite_row(fine):
                flag[r] = True
            if ap:  # unchecked: every plain step is accepted
                if flag[r]:
                    break
                ok = True
                j += 1
            else:
                allowed = tolerance * ha / dt
                ok = (err <= allowed or ha <= h_min * (1 + 1e-9)) and not flag[r]
            if ok:
                for i in range(17):
                    prev[r, i] = x_out[r, i]
                    x_out[r, i] = fine[i]
                steps[r] += 1
                if not ap:
                    t += ha
                    if dt - t <= 1e-12 * dt:
                        t = dt
            # A step cut short by the end of dt keeps the earlier proposal (propose_step).
            if not ap and not (ok and ha < h * (1 - 1e-12)):
                ratio_e = allowed / max(err, 1e-300) if err > 0 else np.inf
                h = max(ha * min(max(0.9 * ratio_e ** (1.0 / CF4_ORDER), 0.2), 4.0), h_min)
        if not ap:  # the a-priori rows keep their proposal
            h_next[r] = h
            rounds = max(rounds, n_round)
    return rounds


@_njit
def _plates_rollout(x, U, dt, counts, executed, step_tolerance, min_substeps, max_substeps,
                    ratio, assignment, closed, axes, sym, F, degree, grid_pts, grid_uv, slot_n,
                    slot_s, slot_uv, slot_ok, slot_xy, slot_inv, slot_pred, tol, max_iter, lk,
                    mk, diag, sub, a, b, up, down, out, status):
    """The rollout of :meth:`Plates.controlled_rollout`: x [B, 17], U [T, B, 2] into out.

    Returns 0, or −1 when a row needs the numpy path (status [B] as :func:`_plates_cf4`'s;
    outputs, counts and slots then partial).
    """
    batch = (assignment, closed, axes, sym, F, degree, grid_pts, grid_uv, slot_n, slot_s,
             slot_uv, slot_ok, slot_xy, slot_inv, slot_pred)
    tab = (lk, mk, diag, sub, a, b, up, down)
    B = x.shape[0]
    return _rollout_rows(x, U, dt, counts, executed, step_tolerance, min_substeps,
                         max_substeps, ratio, batch, tol, max_iter, tab,
                         work_arrays(diag.shape[0] - 1), support_scratch(), _row_scratch(),
                         out, np.empty((B, 17)), np.empty((B, 17)), np.empty(17), np.empty(17),
                         np.empty(B), np.empty((3, 3)), status)


@_njit_bare
def _rollout_rows(x, U, dt, counts, executed, step_tolerance, min_substeps, max_substeps,
                  ratio, batch, tol, max_iter, tab, work, scratch, rs, cur, fine, coarse,
                  t_fine, t_coarse, err, M, status):
    """The interval loop of :func:`_plates_rollout`; cur [B, 17] ends as the result.

    fine, coarse [B, 17], t_fine, t_coarse [17], err [B] and M [3, 3] are scratch.  Compiled
    without reference counting (:func:`~rollrl.geometry.compiled._njit_bare`): it allocates
    nothing.
    """
    B = x.shape[0]
    for r in range(B):
        for i in range(17):
            cur[r, i] = x[r, i]
    for t in range(U.shape[0]):
        n = counts[t]
        while True:
            # Per row, in the loop's order: one doubling trial (n = 1), else the n plain steps
            # of dt/n (coarse) and then the 2n of dt/2n (fine), through one call site of the
            # inlined CF4 row.
            n_jobs = 1 if n == 1 else 3 * n
            for r in range(B):
                for jb in range(n_jobs):
                    if n == 1:
                        dbl, h, src = True, dt, cur[r]
                    elif jb < n:
                        dbl, h = False, dt / n
                        src = cur[r] if jb == 0 else coarse[r]
                    else:
                        dbl, h = False, dt / (2 * n)
                        src = cur[r] if jb == n else fine[r]
                    code, e = _cf4_row(r, src, U[t, r, 0], U[t, r, 1], h, dbl, ratio, batch,
                                       tol, max_iter, tab, work, scratch, rs, t_fine, t_coarse)
                    if code:
                        status[r] = code
                        return -1
                    for i in range(17):
                        if n == 1:
                            fine[r, i] = t_fine[i]
                            coarse[r, i] = t_coarse[i]
                        elif jb < n:
                            coarse[r, i] = t_fine[i]
                        else:
                            fine[r, i] = t_fine[i]
                    if n == 1:
                        err[r] = e
                if n > 1:
                    err[r] = _doubling_error(fine[r], coarse[r], M)
            passed = True
            finite = True
            for r in range(B):
                if not err[r] <= step_tolerance:
                    passed = False
                if not math.isfinite(err[r]):
                    finite = False
            if not passed and 2 * n <= max_substeps and finite:
                n *= 2
                continue
            # ε ∝ n^-p: when n/2 would pass with a 4× margin, the next call starts there.
            executed[t] = 2 * n
            shrink = n > min_substeps
            for r in range(B):
                if not err[r] <= step_tolerance / 64.0:
                    shrink = False
            counts[t] = max(min_substeps, n // 2) if shrink else n
            for r in range(B):
                for i in range(17):
                    cur[r, i] = fine[r, i]
            break
    return 0
