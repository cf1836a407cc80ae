"""Compiled (numba) kernels of the hot path of star bodies: row-wise jet, contact geometry, support.

Notation (docs/design.md §3.1, §3.7; :mod:`rollrl.geometry.harmonics`,
:mod:`rollrl.geometry.surface`):

- F: coefficient table [n_obj, p], p = (N + 1)², columns ordered as in
  :func:`~rollrl.geometry.harmonics.harmonic_indices`; ``rows`` [k] picks the row of F that
  each query belongs to (ρ_b(u, v) = Σ_k F[b, k] Y_k(u, v), c = ρ d).
- α = uv = (u, v): azimuth and elevation (rad).
- The jet of c at α, [k, 6, 3]: (c, c_u, c_v, c_uu, c_uv, c_vv).
- Montana's M, K, T and the Gauss frame [x, y, n] (columns), as in
  :func:`~rollrl.geometry.surface.contact_geometry_from_jet`.
- n*: the direction whose support point is sought; θ the angle between n(α) and n*.

Each kernel is the numpy reference written out point by point (one loop over rows, no
temporaries per row): the same recurrences for P̄_l^m and their θ-derivatives
(:mod:`~rollrl.geometry.harmonics`), the same radial product rule
(:func:`~rollrl.geometry.analytic.radial_jet`), the same Montana formulas, and the same damped
Gauss-map Newton iteration as :func:`rollrl.geometry.support._fast_support` (turn n through the
whole angle θ, step on the sphere of directions, halve up to 8 times while θ does not drop, give
a row up near a pole, at a non-positive det K M or at a singular chart); cos(m u), sin(m u) come
from the angle-addition recurrence where numpy calls cos and sin per order.  They agree with the
numpy path to round-off; ``tests/test_compiled.py`` compares them.  Why compiled: at degree 4 a
row's jet is a few hundred flops, so the numpy path is dominated by the fixed cost of its ~70
array calls per Newton iteration (≈ 20 k calls per env step), not by arithmetic.

Compile time (the kernels compile once per fresh clone, then load from the cache): the kernels
avoid slice assignment between arrays (``a[:] = b``), which numba lowers with broadcasting
checks and an error path whose message formatting compiles a dozen string functions; small
copies are written as loops, iterates swap their scratch arrays.

Reference counting: the row loops of the kernels (:func:`_support_rows`, :func:`_solve_rows`,
:func:`_point_jet`, the plates step's ``_cf4_rows`` and ``_period_rows``, the pose
integrator's ``_readings_rows``) are compiled without numba's runtime (:func:`_njit_bare`):
they allocate nothing, their wrappers allocate the scratch once per call, and so no array
they pass to the inlined helpers is counted.  With the runtime, those counts were most of the
plates step's time (docs/performance.md).

Selection: :data:`ENABLED` (from the environment variable ``ROLLRL_COMPILED``; ``0`` selects
the pure-numpy reference path everywhere); the compiled control step runs its row chunks on
:data:`THREADS` threads (``ROLLRL_THREADS``, default the usable cores; the result is the same
on any number).  The kernels compile on first use and are cached on
disk (``cache=True``), so later processes and subprocess workers load them in well under a
second.
"""

from __future__ import annotations

import functools
import math
import os
import warnings

import numpy as np

from rollrl.errors import InvalidInputError
from rollrl.geometry.harmonics import _tables

try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency; this keeps a broken install usable
    numba = None
    warnings.warn("numba is not installed: rollrl uses its pure-numpy support solve (slower)",
                  stacklevel=1)

ENABLED = numba is not None and os.environ.get("ROLLRL_COMPILED", "1") != "0"
"""Whether the compiled kernels serve the hot path (``ROLLRL_COMPILED=0``: the numpy path)."""


def _threads_from_env() -> int:
    text = os.environ.get("ROLLRL_THREADS")
    if text is None:
        return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (
            os.cpu_count() or 1)
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise InvalidInputError(f"the environment variable ROLLRL_THREADS must be a whole "
                                f"number ≥ 1, got {text!r}")
    return n


THREADS = _threads_from_env()
"""Threads that run the row chunks of the compiled control step (:func:`map_row_chunks`;
``ROLLRL_THREADS``, default: the cores this process may use)."""

CHUNK_ROWS = 16
"""Rows per chunk of :func:`map_row_chunks`: fixed, so that a result does not depend on how
many threads computed it."""

_POOL = None


def _forget_pool() -> None:  # a forked child has none of the parent's threads: start afresh
    global _POOL
    _POOL = None


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_pool)


def map_row_chunks(fn, n_rows: int) -> list:
    """[fn(lo, hi) for each chunk of CHUNK_ROWS consecutive rows], on THREADS threads.

    For kernels that release the GIL (``nogil``) and whose rows are independent: each chunk
    reads and writes only its own rows, so the chunks may run in any order and at once.  Why
    threads and not ``numba.prange``: the kernels hand a whole call back to the numpy path when
    a row needs it, which a parallel loop cannot return from, and chunks of a fixed size keep
    the result independent of the thread count (the chunk is what the kernel sees).
    """
    global _POOL
    bounds = [(lo, min(lo + CHUNK_ROWS, n_rows)) for lo in range(0, n_rows, CHUNK_ROWS)]
    if THREADS == 1 or len(bounds) == 1:
        return [fn(lo, hi) for lo, hi in bounds]
    if _POOL is None or _POOL[0] != THREADS:  # (threads, executor); THREADS may be reset
        from concurrent.futures import ThreadPoolExecutor

        if _POOL is not None:
            _POOL[1].shutdown(wait=False)
        _POOL = (THREADS, ThreadPoolExecutor(THREADS, thread_name_prefix="rollrl-rows"))
    return list(_POOL[1].map(lambda b: fn(*b), bounds))


_POLE_MARGIN = 1e-3
"""A row whose iterate comes within this of a pole is given up (the generic solve takes it)."""


def _njit(fn):
    if numba is None:  # pragma: no cover
        return fn
    return numba.njit(cache=True, nogil=True)(fn)


def _njit_bare(fn):
    """Compiled without numba's reference counting of arrays (its runtime, NRT, off).

    For the row loops of the kernels, which allocate nothing: their wrappers allocate the
    scratch and call them once per kernel call.  Under NRT every array an inlined helper
    receives is a new reference: an atomic increment where it is bound and a decrement where
    it dies, and numba's pruning of such pairs fails across the loops and branches of these
    kernels (the decrements of several arrays merged into one block).  A support query bound
    some 50 arrays that way (the shape tables, the solve's scratch), twice per velocity of the
    CF4 step: in a ``perf`` profile of the compiled plates step on ellipsoid rows, whose
    support map is closed-form, 87 % of the samples were in ``NRT_incref`` and ``NRT_decref``
    (docs/performance.md, "Reference counting in the compiled step").  Without NRT the arrays
    are plain (pointer, shape, strides) values; a function compiled so may not allocate (numba
    refuses to compile it), and it keeps nothing beyond the call, so nothing needs counting.
    ``_nrt`` is numba's own target option (``numba/core/options.py``), not in its public
    documentation; the pin in pyproject.toml holds its meaning, and the kernel-against-numpy
    tests of ``tests/test_compiled.py`` run these kernels.
    """
    if numba is None:  # pragma: no cover
        return fn
    return numba.njit(cache=True, nogil=True, _nrt=False)(fn)


def _njit_inline(fn):
    """Compiled and inlined into its callers at numba's IR level.

    No per-call argument passing: the array arguments cost more than the arithmetic of these
    small kernels.
    """
    if numba is None:  # pragma: no cover
        return fn
    return numba.njit(cache=True, nogil=True, inline="always")(fn)


@functools.cache
def tables(degree: int) -> tuple[np.ndarray, ...]:
    """The recurrence constants of degree N as the kernels take them (cached per degree; read-only).

    Returns:
        (l [p], m [p], diag [N + 1], sub [max(N, 1)], a [N+1, N+1], b [N+1, N+1],
        up [N+1, N+1], down [N+1, N+1]), the tables of :mod:`~rollrl.geometry.harmonics`.
    """
    t = _tables(degree)
    sub = t.sub if t.sub.size else np.zeros(1)
    out = (t.l.astype(np.int64), t.m.astype(np.int64), t.diag.copy(), sub.copy(), t.a.copy(),
           t.b.copy(), np.ascontiguousarray(t.up[..., 0]), np.ascontiguousarray(t.down[..., 0]))
    for x in out:
        x.flags.writeable = False
    return out


# -- one point ------------------------------------------------------------------------------------
@_njit_bare
def _point_jet(f, N, u, v, lk, mk, diag, sub, a, b, up, down, P0, P1, P2, cm, sm, out):
    """Jet of c = ρ d at (u, v) for the degree-N coefficients f [≥ (N + 1)²] into out [6, 3].

    The tables (and the scratch P*, cm, sm) may be those of any degree ≥ N: their entries
    depend on (l, m) only, and the columns are ordered by degree, so the first (N + 1)² of a
    higher degree's are degree N's.
    """
    sv = math.sin(v)
    cv = math.cos(v)
    for i in range(N + 1):  # P̄_l^m = 0 for m > l (the ladder reads P̄_l^{l+1}); the
        for j in range(i + 1, N + 1):  # derivative tables are written whole below
            P0[i, j] = 0.0
    power = 1.0
    for mm in range(N + 1):
        if mm > 0:
            power = power * cv
        P0[mm, mm] = diag[mm] * power
    for mm in range(N):
        P0[mm + 1, mm] = sub[mm] * sv * P0[mm, mm]
    for ll in range(2, N + 1):
        for mm in range(ll - 1):
            P0[ll, mm] = a[ll, mm] * (sv * P0[ll - 1, mm] - b[ll, mm] * P0[ll - 2, mm])
    # Ladder identity twice (θ-derivatives); entries with m > l stay zero.
    for src, dst in ((P0, P1), (P1, P2)):
        if N == 0:
            dst[0, 0] = 0.0
        else:
            for ll in range(N + 1):
                dst[ll, 0] = -(up[ll, 0] + down[ll, 0]) * src[ll, 1]
                for mm in range(1, N):
                    dst[ll, mm] = up[ll, mm] * src[ll, mm - 1] - down[ll, mm] * src[ll, mm + 1]
                dst[ll, N] = up[ll, N] * src[ll, N - 1]
    cu = math.cos(u)
    su = math.sin(u)
    cm[0], sm[0] = 1.0, 0.0
    if N > 0:  # cos(m u), sin(m u) by the angle-addition recurrence (two libm calls, not 2N)
        cm[1], sm[1] = cu, su
    for mm in range(2, N + 1):
        cm[mm] = cm[mm - 1] * cu - sm[mm - 1] * su
        sm[mm] = sm[mm - 1] * cu + cm[mm - 1] * su
    r = 0.0
    r_u = 0.0
    r_v = 0.0
    r_uu = 0.0
    r_uv = 0.0
    r_vv = 0.0
    root2 = math.sqrt(2.0)
    for k in range((N + 1) * (N + 1)):
        ll = lk[k]
        mm = mk[k]
        am = abs(mm)
        scale = 1.0 if mm == 0 else root2
        if mm < 0:
            trig = scale * sm[am]
            trig_u = scale * (-mm * cm[am])
        else:
            trig = scale * cm[am]
            trig_u = scale * (-mm * sm[am])
        p0 = P0[ll, am]
        p1 = P1[ll, am]
        y = p0 * trig
        fk = f[k]
        r += fk * y
        r_u += fk * (p0 * trig_u)
        r_v += fk * (-p1 * trig)
        r_uu += fk * (-(mm * mm) * y)
        r_uv += fk * (-p1 * trig_u)
        r_vv += fk * (P2[ll, am] * trig)
    d = (cv * cu, cv * su, sv)
    d_u = (-cv * su, cv * cu, 0.0)
    d_v = (-sv * cu, -sv * su, cv)
    d_uu = (-cv * cu, -cv * su, 0.0)
    d_uv = (sv * su, -sv * cu, 0.0)
    d_vv = (-cv * cu, -cv * su, -sv)
    for i in range(3):
        out[0, i] = r * d[i]
        out[1, i] = r_u * d[i] + r * d_u[i]
        out[2, i] = r_v * d[i] + r * d_v[i]
        out[3, i] = r_uu * d[i] + 2 * r_u * d_u[i] + r * d_uu[i]
        out[4, i] = r_uv * d[i] + r_u * d_v[i] + r_v * d_u[i] + r * d_uv[i]
        out[5, i] = r_vv * d[i] + 2 * r_v * d_v[i] + r * d_vv[i]


@_njit_inline
def rodrigues(w0, w1, w2, E):
    """E [3, 3] = exp([w]×), Rodrigues' formula as :func:`~rollrl.geometry.so3.exp_so3`.

    The same Taylor branch below θ = 1e-4 and the same order of terms (I + a W + b W², W² as a
    matrix product), so the compiled steps agree with the numpy reference to round-off.
    """
    th2 = w0 * w0 + w1 * w1 + w2 * w2
    th = math.sqrt(th2)
    if th < 1e-4:
        a = 1.0 - th2 / 6.0
        b = 0.5 - th2 / 24.0
    else:
        a = math.sin(th) / th
        b = (1.0 - math.cos(th)) / (th * th)
    W = ((0.0, -w2, w1), (w2, 0.0, -w0), (-w1, w0, 0.0))
    for i in range(3):
        for j in range(3):
            ww = W[i][0] * W[0][j] + W[i][1] * W[1][j] + W[i][2] * W[2][j]
            E[i, j] = ((1.0 if i == j else 0.0) + a * W[i][j]) + b * ww


@_njit_inline
def _point_geometry(jet, frame, M, K, T):
    """Montana's quantities from a jet [6, 3] into frame [3, 3], M, K [2, 2], T [2].

    Returns False where the chart is singular (|c_u × c_v| / max(|c_u|, |c_v|)² ≤ 1e-300, the
    non-strict rule of :func:`~rollrl.geometry.surface.contact_geometry_from_jet`).
    """
    c_u = jet[1]
    c_v = jet[2]
    n0 = c_u[1] * c_v[2] - c_u[2] * c_v[1]
    n1 = c_u[2] * c_v[0] - c_u[0] * c_v[2]
    n2 = c_u[0] * c_v[1] - c_u[1] * c_v[0]
    area = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
    len_u = math.sqrt(c_u[0] * c_u[0] + c_u[1] * c_u[1] + c_u[2] * c_u[2])
    len_v = math.sqrt(c_v[0] * c_v[0] + c_v[1] * c_v[1] + c_v[2] * c_v[2])
    scale = max(len_u, len_v) ** 2
    if not area / max(scale, 1e-300) > 1e-300:
        return False
    n0, n1, n2 = n0 / area, n1 / area, n2 / area
    x0, x1, x2 = c_u[0] / len_u, c_u[1] / len_u, c_u[2] / len_u
    y0 = n1 * x2 - n2 * x1
    y1 = n2 * x0 - n0 * x2
    y2 = n0 * x1 - n1 * x0
    frame[0, 0], frame[1, 0], frame[2, 0] = x0, x1, x2
    frame[0, 1], frame[1, 1], frame[2, 1] = y0, y1, y2
    frame[0, 2], frame[1, 2], frame[2, 2] = n0, n1, n2
    m00 = len_u
    m01 = x0 * c_v[0] + x1 * c_v[1] + x2 * c_v[2]
    m11 = y0 * c_v[0] + y1 * c_v[1] + y2 * c_v[2]
    M[0, 0], M[0, 1], M[1, 0], M[1, 1] = m00, m01, 0.0, m11
    c_uu, c_uv, c_vv = jet[3], jet[4], jet[5]
    h00 = c_uu[0] * n0 + c_uu[1] * n1 + c_uu[2] * n2
    h01 = c_uv[0] * n0 + c_uv[1] * n1 + c_uv[2] * n2
    h11 = c_vv[0] * n0 + c_vv[1] * n1 + c_vv[2] * n2
    det = m00 * m11 - m01 * 0.0
    i00, i01, i10, i11 = m11 / det, -m01 / det, -0.0 / det, m00 / det
    # K = −M⁻ᵀ II M⁻¹, then symmetrized.
    a00, a01 = -i00 * h00 - i10 * h01, -i00 * h01 - i10 * h11
    a10, a11 = -i01 * h00 - i11 * h01, -i01 * h01 - i11 * h11
    k00 = a00 * i00 + a01 * i10
    k01 = a00 * i01 + a01 * i11
    k10 = a10 * i00 + a11 * i10
    k11 = a10 * i01 + a11 * i11
    K[0, 0] = 0.5 * (k00 + k00)
    K[0, 1] = 0.5 * (k01 + k10)
    K[1, 0] = 0.5 * (k10 + k01)
    K[1, 1] = 0.5 * (k11 + k11)
    t0 = (y0 * c_uu[0] + y1 * c_uu[1] + y2 * c_uu[2]) / len_u
    t1 = (y0 * c_uv[0] + y1 * c_uv[1] + y2 * c_uv[2]) / len_u
    T[0] = t0 * i00 + t1 * i10
    T[1] = t0 * i01 + t1 * i11
    return True


@_njit_inline
def _angle(frame, n):
    """Angle between the normal (third column of frame) and n (rad), accurate at 0 and π."""
    a0, a1, a2 = frame[0, 2], frame[1, 2], frame[2, 2]
    c0 = a1 * n[2] - a2 * n[1]
    c1 = a2 * n[0] - a0 * n[2]
    c2 = a0 * n[1] - a1 * n[0]
    return math.atan2(math.sqrt(c0 * c0 + c1 * c1 + c2 * c2), a0 * n[0] + a1 * n[1] + a2 * n[2])


@_njit_inline
def _inverse_km(K, M, inv):
    """(K M)⁻¹ into inv [2, 2] (adjugate over det where det > 0, else the adjugate); det K M."""
    km00 = K[0, 0] * M[0, 0] + K[0, 1] * M[1, 0]
    km01 = K[0, 0] * M[0, 1] + K[0, 1] * M[1, 1]
    km10 = K[1, 0] * M[0, 0] + K[1, 1] * M[1, 0]
    km11 = K[1, 0] * M[0, 1] + K[1, 1] * M[1, 1]
    det = km00 * km11 - km01 * km10
    safe = det if det > 0 else 1.0
    inv[0, 0] = km11 / safe
    inv[0, 1] = -km01 / safe
    inv[1, 0] = -km10 / safe
    inv[1, 1] = km00 / safe
    return det


@_njit_inline
def _direction(u, v, out):
    cu, su, cv, sv = math.cos(u), math.sin(u), math.cos(v), math.sin(v)
    out[0], out[1], out[2] = cv * cu, cv * su, sv


@_njit_inline
def _gauss_step(u, v, xy, inv, normal_angle, n, out):
    """One Newton step on the Gauss map from α = (u, v) towards n (see support._gauss_step).

    xy [2, 3]: the Gauss frame's x and y as rows; inv: (K M)⁻¹; normal_angle: θ at α.
    Writes the new α into out [2].
    """
    t0 = xy[0, 0] * n[0] + xy[0, 1] * n[1] + xy[0, 2] * n[2]
    t1 = xy[1, 0] * n[0] + xy[1, 1] * n[1] + xy[1, 2] * n[2]
    sin_err = math.sqrt(t0 * t0 + t1 * t1)
    gain = normal_angle / max(sin_err, 1e-300) if sin_err > 0 else 1.0
    g0, g1 = t0 * gain, t1 * gain
    d0 = inv[0, 0] * g0 + inv[0, 1] * g1
    d1 = inv[1, 0] * g0 + inv[1, 1] * g1
    cu, su, cv, sv = math.cos(u), math.sin(u), math.cos(v), math.sin(v)
    e0 = cv * cu + (-cv * su) * d0 + (-sv * cu) * d1
    e1 = cv * su + (cv * cu) * d0 + (-sv * su) * d1
    e2 = sv + 0.0 * d0 + cv * d1
    out[0] = math.atan2(e1, e0)
    out[1] = math.atan2(e2, math.hypot(e0, e1))


# -- batches --------------------------------------------------------------------------------------
@_njit
def row_jets(F, rows, uv, lk, mk, diag, sub, a, b, up, down):
    """Jets of rows ``rows`` [k] of F at uv [k, 2], [k, 6, 3] (c, c_u, c_v, c_uu, c_uv, c_vv)."""
    N = diag.shape[0] - 1
    k = uv.shape[0]
    out = np.empty((k, 6, 3))
    P0 = np.empty((N + 1, N + 1))
    P1 = np.empty((N + 1, N + 1))
    P2 = np.empty((N + 1, N + 1))
    cm = np.empty(N + 1)
    sm = np.empty(N + 1)
    for i in range(k):
        _point_jet(F[rows[i]], N, uv[i, 0], uv[i, 1], lk, mk, diag, sub, a, b, up, down,
                   P0, P1, P2, cm, sm, out[i])
    return out


@_njit
def row_geometry(F, rows, uv, lk, mk, diag, sub, a, b, up, down):
    """Contact geometry of rows ``rows`` of F at uv [k, 2] (contact_geometry_from_jet's).

    Returns:
        (point [k, 3], frame [k, 3, 3], M [k, 2, 2], K [k, 2, 2], T [k, 2], regular [k] bool);
        the entries of irregular (singular-chart) rows are undefined.
    """
    jets = row_jets(F, rows, uv, lk, mk, diag, sub, a, b, up, down)
    k = uv.shape[0]
    frame = np.zeros((k, 3, 3))
    M = np.zeros((k, 2, 2))
    K = np.zeros((k, 2, 2))
    T = np.zeros((k, 2))
    regular = np.empty(k, dtype=np.bool_)
    for i in range(k):
        regular[i] = _point_geometry(jets[i], frame[i], M[i], K[i], T[i])
    return jets[:, 0].copy(), frame, M, K, T, regular


@_njit
def gauss_steps(uv, xy, inv, normal, n):
    """Batched Gauss-map Newton steps (support._gauss_step): the new α [k, 2].

    From α = uv [k, 2] with the Gauss frame's x, y as rows xy [k, 2, 3], (K M)⁻¹ inv [k, 2, 2]
    and normals [k, 3] there, towards the directions n [k, 3].
    """
    k = uv.shape[0]
    out = np.empty((k, 2))
    frame = np.empty((3, 3))
    for i in range(k):
        for j in range(3):
            frame[j, 2] = normal[i, j]
        err = _angle(frame, n[i])
        _gauss_step(uv[i, 0], uv[i, 1], xy[i], inv[i], err, n[i], out[i])
    return out



# -- one support solve ----------------------------------------------------------------------------
@_njit
def work_arrays(N):
    """Scratch of the support solves of degree ≤ N (one set per kernel call, reused per row)."""
    return (np.empty((N + 1, N + 1)), np.empty((N + 1, N + 1)), np.empty((N + 1, N + 1)),
            np.empty(N + 1), np.empty(N + 1), np.empty((6, 3)), np.empty((6, 3)),
            np.empty((3, 3)), np.empty((3, 3)), np.empty((2, 2)), np.empty((2, 2)),
            np.empty((2, 2)), np.empty((2, 2)), np.empty(2), np.empty(2), np.empty((2, 2)),
            np.empty((2, 3)), np.empty(2), np.empty(2), np.empty(3), np.empty(3))


@_njit_inline
def _solve_row(f, N, ni, u, v, tol, max_iter, tab, work, uv_out, point, xy_out, inv_out):
    """Damped Gauss-map Newton for one support point (the row of :func:`fast_support`).

    f: degree-N coefficients; ni: the unit direction [3]; (u, v): the warm start; tab: the
    :func:`tables` (of a degree ≥ N) as a tuple; work: :func:`work_arrays`.  Writes the last α
    into uv_out [2] and, when converged, c(α) into point [3], the Gauss frame's x, y as rows
    into xy_out [2, 3] and (K M)⁻¹ into inv_out [2, 2].

    Returns:
        Whether the iterate converged (θ < tol) without meeting a pole, a non-positive det K M
        or a singular chart.
    """
    lk, mk, diag, sub, a, b, up, down = tab
    (P0, P1, P2, cm, sm, jet, jet_t, frame, frame_t, M, M_t, K, K_t, T, T_t, inv, xy, full,
     trial, d0, d1) = work
    uv_out[0], uv_out[1] = u, v
    _point_jet(f, N, u, v, lk, mk, diag, sub, a, b, up, down, P0, P1, P2, cm, sm, jet)
    if not _point_geometry(jet, frame, M, K, T):
        return False
    err = _angle(frame, ni)
    converged = False
    alive = True
    for _ in range(max_iter):
        det = _inverse_km(K, M, inv)
        if err < tol:
            converged = True
            break
        if not det > 0:
            alive = False
            break
        for j in range(3):
            xy[0, j] = frame[j, 0]
            xy[1, j] = frame[j, 1]
        _gauss_step(u, v, xy, inv, err, ni, full)
        trial[0], trial[1] = full[0], full[1]
        _point_jet(f, N, trial[0], trial[1], lk, mk, diag, sub, a, b, up, down,
                   P0, P1, P2, cm, sm, jet_t)
        regular = _point_geometry(jet_t, frame_t, M_t, K_t, T_t)
        err_t = _angle(frame_t, ni) if regular else np.nan
        step = 1.0
        for _h in range(8):  # halve while the angle does not drop
            if not err_t >= err:
                break
            step *= 0.5
            _direction(u, v, d0)
            _direction(full[0], full[1], d1)
            e0 = d0[0] + step * (d1[0] - d0[0])
            e1 = d0[1] + step * (d1[1] - d0[1])
            e2 = d0[2] + step * (d1[2] - d0[2])
            trial[0] = math.atan2(e1, e0)
            trial[1] = math.atan2(e2, math.hypot(e0, e1))
            _point_jet(f, N, trial[0], trial[1], lk, mk, diag, sub, a, b, up, down,
                       P0, P1, P2, cm, sm, jet_t)
            regular = _point_geometry(jet_t, frame_t, M_t, K_t, T_t)
            err_t = _angle(frame_t, ni) if regular else np.nan
        u, v = trial[0], trial[1]
        uv_out[0], uv_out[1] = u, v
        if not (err_t < err) or abs(math.cos(v)) < _POLE_MARGIN:
            alive = False
            break
        # The trial becomes the iterate: swap the scratch arrays (no slice copies).
        jet, jet_t = jet_t, jet
        frame, frame_t = frame_t, frame
        M, M_t = M_t, M
        K, K_t = K_t, K
        T, T_t = T_t, T
        err = err_t
    if alive and not converged:  # after the last iteration
        _inverse_km(K, M, inv)
        converged = err < tol
    if converged:
        for j in range(3):
            point[j] = jet[0, j]
            xy_out[0, j] = frame[j, 0]
            xy_out[1, j] = frame[j, 1]
        for i in range(2):
            for j in range(2):
                inv_out[i, j] = inv[i, j]
    return converged


@_njit
def fast_support(F, rows, n, uv0, tol, max_iter, lk, mk, diag, sub, a, b, up, down):
    """Active-set Gauss-map Newton for support points, row by row (support._fast_support).

    Queries: row ``rows[i]`` of the coefficient table F [n_obj, p], unit direction n [k, 3],
    warm start uv0 [k, 2], angle tolerance ``tol`` (rad), ``max_iter`` Newton iterations; the
    trailing arrays are :func:`tables`.

    Returns:
        (α [k, 2], ok [k], points c(α) [k, 3], Gauss-frame x, y as rows [k, 2, 3],
        (K M)⁻¹ [k, 2, 2]); the last three valid where ok (zero elsewhere).
    """
    N = diag.shape[0] - 1
    k = n.shape[0]
    uv_out = np.empty((k, 2))
    ok = np.zeros(k, dtype=np.bool_)
    points = np.zeros((k, 3))
    xy_out = np.zeros((k, 2, 3))
    inv_out = np.zeros((k, 2, 2))
    _solve_rows(F, rows, n, uv0, tol, max_iter, (lk, mk, diag, sub, a, b, up, down),
                work_arrays(N), uv_out, ok, points, xy_out, inv_out)
    return uv_out, ok, points, xy_out, inv_out


@_njit_bare
def _solve_rows(F, rows, n, uv0, tol, max_iter, tab, work, uv_out, ok, points, xy_out, inv_out):
    """The row loop of :func:`fast_support` (outputs written in place)."""
    N = tab[2].shape[0] - 1
    for i in range(n.shape[0]):
        ok[i] = _solve_row(F[rows[i]], N, n[i], uv0[i, 0], uv0[i, 1], tol, max_iter, tab, work,
                           uv_out[i], points[i], xy_out[i], inv_out[i])


# -- the support query of a ShapeBatch ------------------------------------------------------------
@_njit_inline
def support_row(r, x0, x1, x2, batch, tol, max_iter, tab, work, scratch, s_out, n_out, uv0):
    """Support point of row r of a ShapeBatch for the direction (x0, x1, x2) (not unit).

    Inlined into the kernels of :mod:`rollrl.kinematics.plates`, whose numba cache does not
    see this file: edit that file too when this changes (its ``_contacts_all`` says why).

    ``batch`` is the tuple (assignment, closed, axes, sym, F, degree, grid_pts, grid_uv,
    slot_n, slot_s, slot_uv, slot_ok, slot_xy, slot_inv, slot_pred) of
    :func:`batch_support` (the slots updated in place); scratch: (n [3], α [2], point [3],
    x-y [2, 3], (K M)⁻¹ [2, 2], α step [2], frame [3, 3]).  Writes the unit direction into
    n_out [3] and the point into s_out [3].

    Returns:
        −1 when answered, else the slot (0 or 1) of a row left to the generic solve, whose warm
        start is then in uv0 [2] (s_out and the slots not written).
    """
    (assignment, closed, axes, sym, F, degree, grid_pts, grid_uv, slot_n, slot_s, slot_uv,
     slot_ok, slot_xy, slot_inv, slot_pred) = batch
    ni, uv, pt, xy, inv, step_uv, frame = scratch
    norm = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    x0, x1, x2 = x0 / norm, x1 / norm, x2 / norm
    n_out[0], n_out[1], n_out[2] = x0, x1, x2
    obj = assignment[r]
    if closed[obj]:  # axes[obj] = (W row-major, m): s = m + W n / √(nᵀWn)
        a0 = axes[obj, 0] * x0 + axes[obj, 1] * x1 + axes[obj, 2] * x2
        a1 = axes[obj, 3] * x0 + axes[obj, 4] * x1 + axes[obj, 5] * x2
        a2 = axes[obj, 6] * x0 + axes[obj, 7] * x1 + axes[obj, 8] * x2
        h = math.sqrt(x0 * a0 + x1 * a1 + x2 * a2)
        s_out[0] = axes[obj, 9] + a0 / h
        s_out[1] = axes[obj, 10] + a1 / h
        s_out[2] = axes[obj, 11] + a2 / h
        return -1
    score0 = -2.0
    score1 = -2.0
    if slot_ok[r, 0]:
        score0 = slot_n[r, 0, 0] * x0 + slot_n[r, 0, 1] * x1 + slot_n[r, 0, 2] * x2
    if slot_ok[r, 1]:
        score1 = slot_n[r, 1, 0] * x0 + slot_n[r, 1, 1] * x1 + slot_n[r, 1, 2] * x2
    best = 1 if score1 > score0 else 0
    warm = max(score0, score1) > 0.5
    if warm:
        slot = best
    elif not slot_ok[r, 0]:
        slot = 0
    elif not slot_ok[r, 1]:
        slot = 1
    else:
        slot = best
    if warm and slot_n[r, best, 0] == x0 and slot_n[r, best, 1] == x1 \
            and slot_n[r, best, 2] == x2:
        for j in range(3):
            s_out[j] = slot_s[r, best, j]
        return -1
    if sym[obj]:
        for j in range(2):
            if slot_ok[r, j] and slot_n[r, j, 0] == -x0 and slot_n[r, j, 1] == -x1 \
                    and slot_n[r, j, 2] == -x2:
                for i in range(3):
                    s_out[i] = -slot_s[r, j, i]
                return -1
    ni[0], ni[1], ni[2] = x0, x1, x2
    if warm:
        u0, v0 = slot_uv[r, best, 0], slot_uv[r, best, 1]
        if slot_pred[r, best]:  # predictor: a Newton step from the slot's stored geometry
            for j in range(3):
                frame[j, 2] = slot_n[r, best, j]
            err = _angle(frame, ni)
            _gauss_step(u0, v0, slot_xy[r, best], slot_inv[r, best], err, ni, step_uv)
            u0, v0 = step_uv[0], step_uv[1]
    else:  # cold: the grid point of largest ⟨c, n⟩
        g_best = 0
        d_best = -np.inf
        for g in range(grid_uv.shape[0]):
            dot = grid_pts[obj, g, 0] * x0 + grid_pts[obj, g, 1] * x1 + grid_pts[obj, g, 2] * x2
            if dot > d_best:
                d_best = dot
                g_best = g
        u0, v0 = grid_uv[g_best, 0], grid_uv[g_best, 1]
    for j in range(3):
        xy[0, j] = 0.0
        xy[1, j] = 0.0
    inv[0, 0], inv[0, 1], inv[1, 0], inv[1, 1] = 0.0, 0.0, 0.0, 0.0
    if not _solve_row(F[obj], degree[obj], ni, u0, v0, tol, max_iter, tab, work, uv, pt, xy,
                      inv):
        uv0[0], uv0[1] = u0, v0
        return slot
    for j in range(3):
        s_out[j] = pt[j]
        slot_n[r, slot, j] = ni[j]
        slot_s[r, slot, j] = pt[j]
    slot_uv[r, slot, 0], slot_uv[r, slot, 1] = uv[0], uv[1]
    slot_ok[r, slot] = True
    for i in range(2):
        for j in range(3):
            slot_xy[r, slot, i, j] = xy[i, j]
        for j in range(2):
            slot_inv[r, slot, i, j] = inv[i, j]
    slot_pred[r, slot] = True
    return -1


@_njit
def support_scratch():
    """The scratch tuple of :func:`support_row`."""
    return (np.empty(3), np.empty(2), np.empty(3), np.empty((2, 3)), np.empty((2, 2)),
            np.empty(2), np.empty((3, 3)))


@_njit
def batch_support(n_raw, assignment, closed, axes, sym, F, degree, grid_pts, grid_uv, slot_n,
                  slot_s, slot_uv, slot_ok, slot_xy, slot_inv, slot_pred, tol, max_iter,
                  lk, mk, diag, sub, a, b, up, down, s_all, n_all, bad_rows, bad_uv, bad_slot):
    """The whole support query of a ShapeBatch (support.ShapeBatch), row by row.

    Row b of n_raw [B, 3] belongs to object assignment[b]: closed-form rows (``closed``: the
    ellipsoid m + W n / √(nᵀWn), ``axes`` its (W, m)), else the warm-started harmonic solve
    of degree ``degree[object]`` (F [n_obj, p] padded to the tables' degree) with the two slots
    per row (n, s, α, ok, x-y frame, (K M)⁻¹, predictor flag; updated in place), exactly the
    bookkeeping of ``ShapeBatch._harmonic_support``: a stored direction returns its point, a
    centrally symmetric row answers −n from n's slot, a slot within 60° is the warm start (with
    one predictor Newton step from its stored geometry), otherwise the best point of the
    cold-start grid (grid_pts [n_obj, G, 3] at grid_uv [G, 2]).  Rows are independent (each
    reads and writes its own slots only), so row-by-row order gives the batched path's result.

    Outputs (written in place, so that no array is boxed per call): s_all [B, 3] the support
    points, n_all [B, 3] the unit directions, and for the rows left to the generic solve, in
    their first j entries, bad_rows int [B], their warm starts bad_uv [B, 2] and the slot each
    is to be written to, bad_slot int [B]; those rows' slots and s_all are not written here.

    Returns:
        j, the number of rows left to the generic solve.
    """
    batch = (assignment, closed, axes, sym, F, degree, grid_pts, grid_uv, slot_n, slot_s,
             slot_uv, slot_ok, slot_xy, slot_inv, slot_pred)
    tab = (lk, mk, diag, sub, a, b, up, down)
    return _support_rows(n_raw, batch, tol, max_iter, tab, work_arrays(diag.shape[0] - 1),
                         support_scratch(), s_all, n_all, bad_rows, bad_uv, bad_slot)


@_njit_bare
def _support_rows(n_raw, batch, tol, max_iter, tab, work, scratch, s_all, n_all, bad_rows,
                  bad_uv, bad_slot):
    """The row loop of :func:`batch_support` (its outputs and return value)."""
    n_bad = 0
    for r in range(n_raw.shape[0]):
        slot = support_row(r, n_raw[r, 0], n_raw[r, 1], n_raw[r, 2], batch, tol, max_iter, tab,
                            work, scratch, s_all[r], n_all[r], bad_uv[n_bad])
        if slot >= 0:
            bad_rows[n_bad] = r
            bad_slot[n_bad] = slot
            n_bad += 1
    return n_bad
