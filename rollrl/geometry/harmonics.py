"""Real orthonormal spherical harmonics and their derivatives in the (azimuth, elevation) chart.

Notation (docs/design.md §3.7):

- u: azimuth, v: elevation (rad); direction d(u, v) = (cos v cos u, cos v sin u, sin v).
- θ = π/2 − v: colatitude.  The Legendre argument is cos θ = sin v.
- N: the maximum degree; p = (N + 1)² harmonics, in the order l = 0..N and, within a degree,
  m = −l..l: column k = l(l + 1) + m (see :func:`harmonic_indices`).
- P̄_l^m(θ), 0 ≤ m ≤ l: associated Legendre functions normalized so that P̄_l^m(θ) e^{imu} is
  orthonormal on the unit sphere, *without* the Condon–Shortley phase (−1)^m.
- Real harmonics (the Y_ls of docs/design.md §3.7, s written m here)::

      Y_l,0  = P̄_l^0(θ)
      Y_l,m  = √2 P̄_l^m(θ) cos(m u)        m > 0
      Y_l,−m = √2 P̄_l^m(θ) sin(m u)        m > 0

  orthonormal on the unit sphere: ∫∫ Y_k Y_k' cos v du dv = δ_kk' over u ∈ [0, 2π),
  v ∈ [−π/2, π/2].  With the Condon–Shortley phase left out, the degree-1 harmonics are
  Y_1,−1 = κ d_y, Y_1,0 = κ d_z, Y_1,1 = κ d_x with the same positive κ = √(3/4π).  In terms of
  scipy's complex ``sph_harm_y(l, m, θ, u)`` (which includes the phase):
  Y_l,m = √2 (−1)^m Re Y_l^m and Y_l,−m = √2 (−1)^m Im Y_l^m for m > 0.

The functions are evaluated as polynomials in (sin v, cos v) with cos v kept signed, so a chart
point beyond a pole, (u, v) with |v| > π/2, gives the harmonic at the direction d(u, v) it
represents, and the values, the u-derivatives (which vanish there) and the v-derivatives are
finite and smooth at and through the poles.  θ-derivatives come from the ladder identity
dP̄_l^m/dθ = ½[√((l+m)(l−m+1)) P̄_l^{m−1} − √((l−m)(l+m+1)) P̄_l^{m+1}] (P̄_l^{−1} = −P̄_l^1),
applied k times for the k-th derivative (k ≤ 3), so no division by cos v occurs anywhere.

Why not scipy.special here: ``sph_legendre_p_all(N, N, θ, diff_n=2)`` gives the same P̄ (with
the phase) and serves the tests as the reference, but it also fills the negative orders and
costs roughly three times as long at N = 20 (about 30 µs against 10 µs per point for the whole
ρ jet of :func:`harmonic_series`, batches of 1000); the support solve evaluates the jet in
every Newton iteration.
"""

from __future__ import annotations

import functools
import operator
from dataclasses import dataclass

import numpy as np

from rollrl._validation import as_array
from rollrl.errors import InvalidInputError

MAX_DEGREE = 60
"""Largest degree accepted (the recurrences are stable far beyond; this bounds memory)."""


def _check_degree(degree) -> int:
    if isinstance(degree, bool | np.bool_):  # operator.index(True) is 1
        raise InvalidInputError(f"degree must be an integer, got the bool {degree!r}")
    try:
        n = operator.index(degree)
    except TypeError as exc:
        raise InvalidInputError(f"degree must be an integer, got {degree!r}") from exc
    if not 0 <= n <= MAX_DEGREE:
        raise InvalidInputError(f"degree must be in [0, {MAX_DEGREE}], got {n}")
    return n


def n_coefficients(degree: int) -> int:
    """Number p = (N + 1)² of real harmonics of degree ≤ N.

    >>> n_coefficients(2)
    9
    """
    return (_check_degree(degree) + 1) ** 2


def pad_coefficients(f: np.ndarray, degree: int) -> np.ndarray:
    """Coefficients f [p'] zero-padded to degree N ≥ their own, [(N + 1)²].

    >>> pad_coefficients(np.array([1.0, 2.0, 3.0, 4.0]), 2).tolist()
    [1.0, 2.0, 3.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    """
    out = np.zeros(n_coefficients(degree))
    out[: f.shape[0]] = f
    return out


def degree_from_count(count: int) -> int:
    """The degree N with (N + 1)² = ``count``; raises unless ``count`` is such a square.

    >>> degree_from_count(16)
    3
    """
    try:
        c = operator.index(count)
    except TypeError as exc:
        raise InvalidInputError(f"coefficient count must be an integer, got {count!r}") from exc
    root = int(np.sqrt(c)) if c > 0 else 0
    for r in (root - 1, root, root + 1):
        if r >= 1 and r * r == c:
            return _check_degree(r - 1)
    raise InvalidInputError(
        f"{c} spherical-harmonic coefficients do not form a full set (N + 1)² for any degree N; "
        "pass (N + 1)² coefficients ordered by l, then m = −l..l"
    )


def harmonic_indices(degree: int) -> tuple[np.ndarray, np.ndarray]:
    """Degree l and order m of each column, each int [p] (column k = l(l + 1) + m).

    >>> l, m = harmonic_indices(1)
    >>> l.tolist(), m.tolist()
    ([0, 1, 1, 1], [0, -1, 0, 1])
    """
    t = _tables(_check_degree(degree))
    return t.l.copy(), t.m.copy()


@dataclass(frozen=True)
class HarmonicsJet:
    """Real harmonics and their partial derivatives in (u, v), each [..., p].

    Entries beyond the derivative order asked for are None.

    Attributes:
        value: Y_k(u, v).
        d_u: ∂Y_k/∂u.
        d_v: ∂Y_k/∂v.
        d_uu: ∂²Y_k/∂u².
        d_uv: ∂²Y_k/∂u∂v.
        d_vv: ∂²Y_k/∂v².
    """

    value: np.ndarray
    d_u: np.ndarray | None = None
    d_v: np.ndarray | None = None
    d_uu: np.ndarray | None = None
    d_uv: np.ndarray | None = None
    d_vv: np.ndarray | None = None


@dataclass(frozen=True)
class _Tables:
    """Degree-dependent constants of the recurrences (cached per degree)."""

    l: np.ndarray  # [p] degree of each column
    m: np.ndarray  # [p] signed order of each column
    abs_m: np.ndarray  # [p]
    diag: np.ndarray  # [N + 1] P̄_m^m = diag[m] · (cos v)^m
    sub: np.ndarray  # [N] P̄_{m+1}^m = sub[m] · sin v · P̄_m^m
    a: np.ndarray  # [N + 1, N + 1] three-term recurrence (degree l, order m)
    b: np.ndarray  # [N + 1, N + 1]
    up: np.ndarray  # [N + 1, N + 1, 1] ladder coefficient of P̄_l^{m−1}
    down: np.ndarray  # [N + 1, N + 1, 1] ladder coefficient of P̄_l^{m+1}


@functools.cache
def _tables(N: int) -> _Tables:
    l = np.concatenate([np.full(2 * k + 1, k) for k in range(N + 1)])
    m = np.concatenate([np.arange(-k, k + 1) for k in range(N + 1)])
    k = np.arange(1, N + 1)
    diag = np.concatenate([[1.0], np.cumprod(np.sqrt((2 * k + 1) / (2 * k)))]) / np.sqrt(4 * np.pi)
    sub = np.sqrt(2 * np.arange(N) + 3.0)
    L, M = np.meshgrid(np.arange(N + 1), np.arange(N + 1), indexing="ij")
    a = np.zeros((N + 1, N + 1))
    b = np.zeros((N + 1, N + 1))
    ok = M <= L - 2
    a[ok] = np.sqrt((4.0 * L[ok] ** 2 - 1) / (L[ok] ** 2 - M[ok] ** 2))
    b[ok] = np.sqrt(((L[ok] - 1.0) ** 2 - M[ok] ** 2) / (4.0 * (L[ok] - 1) ** 2 - 1))
    valid = M <= L
    up = np.where(valid, 0.5 * np.sqrt(np.maximum((L + M) * (L - M + 1.0), 0.0)), 0.0)
    down = np.where(valid, 0.5 * np.sqrt(np.maximum((L - M) * (L + M + 1.0), 0.0)), 0.0)
    return _Tables(l, m, np.abs(m), diag, sub, a, b, up[..., None], down[..., None])


def _legendre(N: int, sin_v: np.ndarray, cos_v: np.ndarray) -> np.ndarray:
    """P̄_l^m(θ) for 0 ≤ m ≤ l ≤ N at flat points, [N + 1 (l), N + 1 (m), n] (zero for m > l)."""
    t = _tables(N)
    n = sin_v.shape[0]
    P = np.zeros((N + 1, N + 1, n))
    powers = np.ones((N + 1, n))
    if N > 0:
        powers[1:] = np.cumprod(np.broadcast_to(cos_v, (N, n)), axis=0)
    idx = np.arange(N + 1)
    P[idx, idx] = t.diag[:, None] * powers
    if N > 0:
        P[idx[1:], idx[:-1]] = t.sub[:, None] * sin_v * P[idx[:-1], idx[:-1]]
    for l in range(2, N + 1):
        a, b = t.a[l, : l - 1, None], t.b[l, : l - 1, None]
        P[l, : l - 1] = a * (sin_v * P[l - 1, : l - 1] - b * P[l - 2, : l - 1])
    return P


def _ladder(N: int, F: np.ndarray) -> np.ndarray:
    """d/dθ of the functions whose order table is F ([N + 1, N + 1, n]), by the ladder identity.

    Uses P̄_l^{−1} = −P̄_l^1 at m = 0 and P̄_l^{m} = 0 for m > l (the tables vanish there).
    """
    t = _tables(N)
    up, down = t.up, t.down
    out = np.zeros_like(F)
    if N > 0:
        out[:, 0] = -(up[:, 0] + down[:, 0]) * F[:, 1]
        out[:, 1:N] = up[:, 1:N] * F[:, : N - 1] - down[:, 1:N] * F[:, 2:]
        out[:, N] = up[:, N] * F[:, N - 1]
    return out


def _legendre_jet(N: int, v: np.ndarray, derivatives: int) -> list[np.ndarray]:
    """[P̄, dP̄/dθ, …, dᵏP̄/dθᵏ] (k = ``derivatives`` ≤ 3) at flat elevations v, each [N+1, N+1, n]."""
    out = [_legendre(N, np.sin(v), np.cos(v))]
    for _ in range(derivatives):
        out.append(_ladder(N, out[-1]))
    return out


def _trig(N: int, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """cos(m u) and sin(m u) for m = 0..N, each [N + 1, n]."""
    mu = np.arange(N + 1)[:, None] * u
    return np.cos(mu), np.sin(mu)


def _harmonics_flat(N: int, u: np.ndarray, v: np.ndarray, derivatives: int) -> list[np.ndarray]:
    """Harmonics at flat points as [p, n] arrays: [Y] or [Y, Y_u, Y_v] or all six."""
    t = _tables(N)
    legendre = _legendre_jet(N, v, derivatives)
    cos_mu, sin_mu = _trig(N, u)
    scale = np.where(t.m == 0, 1.0, np.sqrt(2.0))[:, None]
    neg = (t.m < 0)[:, None]
    m = t.m[:, None]
    # trig_k = √2 sin(|m|u) (m < 0), 1 (m = 0), √2 cos(mu) (m > 0), and its u-derivative.
    c, s = cos_mu[t.abs_m], sin_mu[t.abs_m]
    trig = scale * np.where(neg, s, c)
    trig_u = scale * np.where(neg, -m * c, -m * s)
    Pk = [F[t.l, t.abs_m] for F in legendre]
    Y = Pk[0] * trig
    if derivatives == 0:
        return [Y]
    Y_u = Pk[0] * trig_u
    Y_v = -Pk[1] * trig  # ∂/∂v = −∂/∂θ
    if derivatives == 1:
        return [Y, Y_u, Y_v]
    return [Y, Y_u, Y_v, -(m**2) * Y, -Pk[1] * trig_u, Pk[2] * trig]


def _prepare(
    degree, u, v, derivatives, max_derivatives: int = 2
) -> tuple[int, tuple[int, ...], np.ndarray, np.ndarray]:
    N = _check_degree(degree)
    if derivatives not in range(max_derivatives + 1):
        orders = ", ".join(map(str, range(max_derivatives)))
        raise InvalidInputError(
            f"derivatives must be {orders} or {max_derivatives}, got {derivatives!r}"
        )
    u = as_array("u", u)
    v = as_array("v", v)
    try:
        u, v = np.broadcast_arrays(u, v)
    except ValueError as exc:
        raise InvalidInputError(
            f"u and v must broadcast together, got shapes {u.shape} and {v.shape}"
        ) from exc
    return N, u.shape, u.reshape(-1), v.reshape(-1)


def real_sph_harm(degree: int, u, v, derivatives: int = 0) -> HarmonicsJet:
    """Real orthonormal spherical harmonics of degree ≤ N and their (u, v) partials.

    Args:
        degree: maximum degree N (0 ≤ N ≤ :data:`MAX_DEGREE`).
        u: azimuth (rad), any shape broadcasting with ``v``.
        v: elevation (rad); any real value (|v| > π/2 reads as the direction d(u, v)).
        derivatives: 0 (values), 1 (and first partials) or 2 (and second partials); the third
            partials are :func:`harmonic_series`'s only (no design matrix needs them).

    Returns:
        A :class:`HarmonicsJet` of [..., p] arrays, p = (N + 1)², columns ordered as in
        :func:`harmonic_indices`.

    Raises:
        InvalidInputError: a bad degree or derivative order, non-finite or non-broadcasting
            angles.

    >>> Y = real_sph_harm(1, 0.0, 0.0).value  # direction (1, 0, 0)
    >>> np.allclose(Y, [0.5 / np.sqrt(np.pi), 0.0, 0.0, np.sqrt(3 / (4 * np.pi))])
    True
    """
    N, shape, u, v = _prepare(degree, u, v, derivatives)
    arrays = [a.T.reshape(*shape, -1) for a in _harmonics_flat(N, u, v, derivatives)]
    return HarmonicsJet(*arrays)


def harmonic_series(coefficients: np.ndarray, u, v, derivatives: int = 0) -> list[np.ndarray]:
    """ρ = Σ_k f_k Y_k(u, v) and its partials, without forming the [..., p] design matrix.

    The sum over degrees is taken first for each order (ρ = Σ_m C_m(v) cos mu + S_m(v) sin mu),
    which keeps the work at O(p) per point and the memory at O(p) per point of a chunk.

    Args:
        coefficients: f, [p] with p = (N + 1)² (order of :func:`harmonic_indices`).
        u: azimuth (rad), broadcasting with ``v``.
        v: elevation (rad).
        derivatives: 0, 1, 2 or 3.

    Returns:
        [ρ] or [ρ, ρ_u, ρ_v] or [ρ, ρ_u, ρ_v, ρ_uu, ρ_uv, ρ_vv] or, with derivatives=3, those
        six and [ρ_uuu, ρ_uuv, ρ_uvv, ρ_vvv] (ten), each shaped like the broadcast of u and v.

    >>> f = np.zeros(4); f[3] = np.sqrt(4 * np.pi / 3)  # ρ = d_x
    >>> [float(np.round(x, 12)) for x in harmonic_series(f, 0.5, 0.0, derivatives=1)]
    [0.87758256189, -0.479425538604, -0.0]
    """
    f = as_array("coefficients", coefficients)
    if f.ndim != 1:
        raise InvalidInputError(f"coefficients must be a 1-D array [p], got shape {f.shape}")
    N, shape, u, v = _prepare(degree_from_count(f.shape[0]), u, v, derivatives, 3)
    t = _tables(N)
    Fc = np.zeros((N + 1, N + 1))
    Fs = np.zeros((N + 1, N + 1))
    pos, neg = t.m >= 0, t.m < 0
    Fc[t.l[pos], t.m[pos]] = np.where(t.m[pos] == 0, 1.0, np.sqrt(2.0)) * f[pos]
    Fs[t.l[neg], -t.m[neg]] = np.sqrt(2.0) * f[neg]
    m = np.arange(N + 1)[:, None]
    out = [np.empty(u.shape[0]) for _ in range((1, 3, 6, 10)[derivatives])]
    chunk = max(256, 4_000_000 // (N + 1) ** 2)  # bounds each [N+1, N+1, n] table (~32 MB)
    for start in range(0, u.shape[0], chunk):
        sl = slice(start, start + chunk)
        cos_mu, sin_mu = _trig(N, u[sl])
        CS = [
            (np.einsum("lm,lmn->mn", Fc, F), np.einsum("lm,lmn->mn", Fs, F))
            for F in _legendre_jet(N, v[sl], derivatives)
        ]
        even = [np.sum(C * cos_mu + S * sin_mu, axis=0) for C, S in CS]  # Σ C cos + S sin
        n_odd = 3 if derivatives == 3 else 2
        odd = [np.sum(m * (S * cos_mu - C * sin_mu), axis=0) for C, S in CS[:n_odd]]  # ∂/∂u of it
        res = [even[0]]
        if derivatives >= 1:
            res += [odd[0], -even[1]]
        if derivatives >= 2:
            res += [-np.sum(m**2 * (CS[0][0] * cos_mu + CS[0][1] * sin_mu), axis=0)]
            res += [-odd[1], even[2]]
        if derivatives == 3:  # ∂/∂v = −∂/∂θ; each ∂/∂u multiplies order m's terms by m
            res += [-np.sum(m**3 * (CS[0][1] * cos_mu - CS[0][0] * sin_mu), axis=0)]
            res += [np.sum(m**2 * (CS[1][0] * cos_mu + CS[1][1] * sin_mu), axis=0)]
            res += [odd[2], -even[3]]
        for dst, src in zip(out, res, strict=True):
            dst[sl] = src
    return [o.reshape(shape) for o in out]


@dataclass(frozen=True)
class SphereQuadrature:
    """A product quadrature on the unit sphere (flat arrays over the grid, each [n]).

    Gauss–Legendre in sin v times the uniform rule in u: with n_v elevation and n_u azimuth
    nodes it integrates exactly every polynomial in d of degree ≤ min(2 n_v − 1, n_u − 1), so
    it is exact for products Y_k Y_k' of harmonics of degree ≤ N when n_v ≥ N + 1 and
    n_u ≥ 2N + 1.

    Attributes:
        u: azimuths (rad).
        v: elevations (rad), never at a pole.
        weight: area weights (sum 4π).
        shape: (n_v, n_u), the grid's shape before flattening (elevation first).
    """

    u: np.ndarray
    v: np.ndarray
    weight: np.ndarray
    shape: tuple[int, int]


def sphere_quadrature(n_v: int, n_u: int | None = None) -> SphereQuadrature:
    """Gauss–Legendre (in sin v) × uniform (in u) quadrature with n_v × n_u nodes (n_u = 2 n_v).

    >>> q = sphere_quadrature(8)
    >>> round(float(q.weight.sum() / (4 * np.pi)), 12)
    1.0
    """
    from scipy.special import roots_legendre

    n_v = operator.index(n_v)
    n_u = 2 * n_v if n_u is None else operator.index(n_u)
    if n_v < 1 or n_u < 1:
        raise InvalidInputError(f"quadrature sizes must be ≥ 1, got n_v = {n_v}, n_u = {n_u}")
    x, w = roots_legendre(n_v)
    v = np.arcsin(x)
    u = 2 * np.pi * np.arange(n_u) / n_u
    V, U = np.meshgrid(v, u, indexing="ij")
    W = np.broadcast_to(w[:, None] * (2 * np.pi / n_u), V.shape)
    return SphereQuadrature(U.reshape(-1), V.reshape(-1), W.reshape(-1).copy(), (n_v, n_u))


def project_onto_harmonics(fn, degree: int, n_v: int | None, *, caller: str, arg: str,
                           what: str, each: str = "value per direction") -> np.ndarray:
    """The L² projection of fn(u, v) onto the harmonics of degree ≤ N, [(N + 1)²].

    f_k = Σ_i w_i fn(u_i, v_i) Y_k(u_i, v_i) on the product rule of :func:`sphere_quadrature`
    with n_v ≥ N + 1 elevation nodes (default 2(N + 1) + 8), on which the harmonics are exactly
    orthonormal (XᵀWX = I, so f = XᵀWy solves the weighted normal equations): a band-limited
    function of degree ≤ N is recovered to rounding.

    Args:
        fn: a vectorized function of azimuths and elevations (rad).
        degree: N.
        n_v: elevation nodes, or None for the default.
        caller: the caller's name, for the messages.
        arg: the caller's name for n_v, for the messages.
        what: what fn returns (e.g. "rho_fn(u, v)"), for the messages.
        each: what it must return one of per node, for the messages.

    Raises:
        InvalidInputError: a bad degree, n_v < N + 1, or fn's values not finite or not one per
            node.
    """
    n_coefficients(degree)  # validates the degree
    n_v = int(n_v or 2 * (degree + 1) + 8)
    if n_v < degree + 1:
        raise InvalidInputError(f"{caller}: {arg} = {n_v} elevation nodes cannot resolve degree "
                                f"{degree} (need ≥ {degree + 1})")
    q = sphere_quadrature(n_v)
    y = as_array(what, fn(q.u, q.v))
    if y.shape != q.u.shape:
        raise InvalidInputError(f"{caller}: {what} must return one {each}, shape {q.u.shape}, "
                                f"got {y.shape}")
    return real_sph_harm(degree, q.u, q.v).value.T @ (q.weight * y)
