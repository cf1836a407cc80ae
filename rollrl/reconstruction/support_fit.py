"""Support-function fits: h(n) = Σ_k g_k Y_k(n) from located contacts and their normals.

Notation (docs/design.md §3.7; :mod:`rollrl.geometry.support_harmonics`):

- x: a body-frame contact point (m); n: the body's outward unit normal there (body frame; the
  plate's normal, turned by the pose estimate); d(u, v) the direction chart, n = d(u, v).
- At a contact the body's support point of n *is* x, s(n) = h(n) n + ∇_S h(n), so each contact
  gives three equations linear in g:

      h(n)           = ⟨x, n⟩      (row Y(n): the contact's height along its normal),
      ∂h/∂e_u (n)    = ⟨x, e_u⟩    (row Y_u(n)/cos v),
      ∂h/∂e_v (n)    = ⟨x, e_v⟩    (row Y_v(n)),

  with the orthonormal tangent frame e_u = d_u / cos v, e_v = d_v.  A radial fit of ρ from the
  same points uses one equation per contact and no normal; here the contact's offset along the
  plate (the gradient of h) is data too, and it is what tilts a long body's contact line.
- The fit is the ridge least squares g = (AᵀWA + n λ D)⁻¹ AᵀWy over the 3n rows, W weighting
  the two tangential rows by ``tangent_weight``² (the contact location along the plate is less
  certain than the height along the normal), D = diag([l(l + 1)]^m) (zero at l = 0: λ shrinks
  the body towards a sphere of free size, and l = 1, a translation, only weakly).

:class:`SupportStatistics` keeps AᵀWA [p, p], AᵀWy [p], yᵀWy and n per environment (p = 25 at
degree 4), so B environments add a step's contacts in one batched rank-3k update and solve in
one batched linear solve.  (pyshtools and scipy fit functions, not support functions from
their gradients: written here.)

The rows are evaluated with the elevation clipped to |v| ≤ π/2 − 10⁻⁶: the chart's frame is
undefined at the poles (the first reading's normals are ±z of the estimate's frame exactly),
and the clipped frame is that of a direction 10⁻⁶ rad away, an error of 10⁻⁶ |x| in the
tangential equations.
"""

from __future__ import annotations

import numpy as np

from rollrl.errors import InvalidInputError
from rollrl.geometry.charts import direction_parameters
from rollrl.geometry.harmonics import n_coefficients, real_sph_harm
from rollrl.reconstruction.harmonic_fit import penalty_weights

__all__ = ["SupportStatistics", "fit_support", "support_rows"]

_POLE_CLIP = 1e-6
"""How far from a pole (rad) the rows are evaluated (module doc)."""


def support_rows(degree: int, points: np.ndarray, normals: np.ndarray,
                 tangent_weight: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The weighted equations of contacts (x, n): (A [..., 3, p], y [..., 3]) (module doc).

    Args:
        degree: N of h.
        points: x, [..., 3] (m).
        normals: n, [..., 3] (normalized here).
        tangent_weight: weight of the two tangential equations.
    """
    n = normals / np.linalg.norm(normals, axis=-1, keepdims=True)
    uv = direction_parameters(n)
    u = uv[..., 0]
    v = np.clip(uv[..., 1], -np.pi / 2 + _POLE_CLIP, np.pi / 2 - _POLE_CLIP)
    cu, su, cv, sv = np.cos(u), np.sin(u), np.cos(v), np.sin(v)
    d = np.stack([cv * cu, cv * su, sv], axis=-1)
    e_u = np.stack([-su, cu, np.zeros_like(u)], axis=-1)
    e_v = np.stack([-sv * cu, -sv * su, cv], axis=-1)
    Y = real_sph_harm(degree, u, v, derivatives=1)
    w = float(tangent_weight)
    A = np.stack([Y.value, w * Y.d_u / cv[..., None], w * Y.d_v], axis=-2)
    y = np.stack([np.sum(points * d, axis=-1), w * np.sum(points * e_u, axis=-1),
                  w * np.sum(points * e_v, axis=-1)], axis=-1)
    return A, y


def _check(degree, lam, tangent_weight, m) -> tuple[int, float, float]:
    N = int(degree)
    n_coefficients(N)  # validates the degree
    lam = float(lam)
    if not (np.isfinite(lam) and lam >= 0):
        raise InvalidInputError(f"support fit: lam must be a finite number ≥ 0, got {lam!r}")
    w = float(tangent_weight)
    if not (np.isfinite(w) and w >= 0):
        raise InvalidInputError(
            f"support fit: tangent_weight must be a finite number ≥ 0, got {tangent_weight!r}")
    penalty_weights(N, m)  # validates m
    return N, lam, w


def fit_support(points, normals, degree: int, lam: float, *, tangent_weight: float = 1.0,
                m: float = 2.0) -> np.ndarray:
    """The ridge fit g [(N + 1)²] of one body's support function from its contacts (module doc).

    Args:
        points: body-frame contact points x, [n, 3] (m).
        normals: the outward normals there, [n, 3].
        degree: N.
        lam: λ ≥ 0 (0: plain least squares, which needs enough independent equations).
        tangent_weight: weight of the tangential equations (0: heights only).
        m: the penalty's order.

    Raises:
        InvalidInputError: bad shapes, non-finite or zero normals, bad settings, or a singular
            system at λ = 0.
    """
    N, lam, w = _check(degree, lam, tangent_weight, m)
    x = np.asarray(points, dtype=np.float64)
    nn = np.asarray(normals, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3 or nn.shape != x.shape:
        raise InvalidInputError(f"fit_support: points and normals must both be [n, 3], got "
                                f"{x.shape} and {nn.shape}")
    if not (np.isfinite(x).all() and np.isfinite(nn).all()):
        raise InvalidInputError("fit_support: points and normals must be finite")
    if np.any(np.linalg.norm(nn, axis=1) == 0):
        raise InvalidInputError("fit_support: a normal is zero")
    A, y = support_rows(N, x, nn, w)
    A, y = A.reshape(-1, A.shape[-1]), y.reshape(-1)
    G = A.T @ A + len(x) * lam * np.diag(penalty_weights(N, m))
    if _singular(G[None])[0]:
        raise InvalidInputError(
            f"fit_support: the {len(x)} contacts do not determine the {A.shape[1]} coefficients "
            f"at lam = {lam:g}; give lam > 0 or more contacts")
    return np.linalg.solve(G, A.T @ y)


_MAX_CONDITION = 1e12
"""Largest condition number of a fit's normal equations accepted."""


def _singular(G: np.ndarray) -> np.ndarray:
    """Whether each symmetric system G [k, p, p] is too ill-conditioned to solve, [k]."""
    ev = np.linalg.eigvalsh(G)
    return ~(ev[:, 0] > ev[:, -1] / _MAX_CONDITION)


class SupportStatistics:
    """Streaming support-function fits of B environments (module doc).

    Args:
        n_envs: B.
        degree: N.
        tangent_weight: weight of the tangential equations.
        m: the penalty's order (D = diag([l(l+1)]^m)).

    Attributes:
        count: contacts per environment, [B].
        gram_: AᵀWA, [B, p, p]; moments: AᵀWy, [B, p]; sum_y2: yᵀWy, [B].
    """

    def __init__(self, n_envs: int, degree: int, *, tangent_weight: float = 1.0, m: float = 2.0):
        B = int(n_envs)
        if B < 1:
            raise InvalidInputError(f"SupportStatistics: n_envs must be ≥ 1, got {n_envs}")
        self.degree, _, self.tangent_weight = _check(degree, 0.0, tangent_weight, m)
        self.n_envs = B
        self.p = n_coefficients(self.degree)
        self.delta = penalty_weights(self.degree, m)
        self.count = np.zeros(B)
        self.gram_ = np.zeros((B, self.p, self.p))
        self.moments = np.zeros((B, self.p))
        self.sum_y2 = np.zeros(B)

    def add(self, points, normals, mask=None) -> None:
        """Add contacts x [B, k, 3] with outward normals n [B, k, 3] where mask [B, k] is true.

        Entries under a false mask are ignored whatever they hold.

        Raises:
            InvalidInputError: wrong shapes, or a masked-in entry non-finite or a zero normal.
        """
        x = np.asarray(points, dtype=np.float64)
        nn = np.asarray(normals, dtype=np.float64)
        if x.ndim == 2:
            x, nn = x[:, None], nn[:, None]
        B = self.n_envs
        if x.ndim != 3 or x.shape[0] != B or x.shape[2] != 3 or nn.shape != x.shape:
            raise InvalidInputError(
                f"SupportStatistics.add: points and normals must be [B = {B}, k, 3], got "
                f"{np.shape(points)} and {np.shape(normals)}")
        k = x.shape[1]
        valid = np.ones((B, k), dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        if valid.ndim == 1 and k == 1:
            valid = valid[:, None]
        if valid.shape != (B, k):
            raise InvalidInputError(
                f"SupportStatistics.add: mask must be [B, k] = [{B}, {k}], got {valid.shape}")
        x = np.where(valid[..., None], x, 0.0)
        nn = np.where(valid[..., None], nn, [0.0, 0.0, 1.0])
        bad = valid & ~(np.isfinite(x).all(-1) & np.isfinite(nn).all(-1)
                        & (np.linalg.norm(nn, axis=-1) > 0))
        if bad.any():
            b, j = np.argwhere(bad)[0]
            raise InvalidInputError(
                f"SupportStatistics.add: contact [{b}, {j}] (point {x[b, j].tolist()}, normal "
                f"{nn[b, j].tolist()}) is not finite or has a zero normal; mask it out")
        A, y = support_rows(self.degree, x, nn, self.tangent_weight)  # [B, k, 3, p], [B, k, 3]
        w = valid[..., None].astype(np.float64)
        A = (A * w[..., None]).reshape(B, 3 * k, self.p)
        y = (y * w).reshape(B, 3 * k)
        self.gram_ += np.einsum("bri,brj->bij", A, A)
        self.moments += np.einsum("bri,br->bi", A, y)
        self.sum_y2 += np.einsum("br,br->b", y, y)
        self.count += valid.sum(axis=1)

    def reset(self, env_mask=None) -> None:
        """Forget the contacts of environments ``env_mask`` (bool [B] or indices; all if None)."""
        idx = slice(None) if env_mask is None else env_mask
        self.count[idx] = 0.0
        self.gram_[idx] = 0.0
        self.moments[idx] = 0.0
        self.sum_y2[idx] = 0.0

    def solve(self, lam: float, rows=None) -> np.ndarray:
        """The fits g of environments ``rows`` (int [k]; all if None) at λ, [k, p] (m).

        λ > 0: (AᵀWA + n λ D) g = AᵀWy, whose l = 0 entry is free, so an environment needs one
        contact (count ≥ 1; rows with none get g = 0).  λ = 0 needs the equations to determine
        every coefficient (a singular system raises).
        """
        _, lam, _ = _check(self.degree, lam, self.tangent_weight, 2.0)
        idx = np.arange(self.n_envs) if rows is None else np.asarray(rows, dtype=np.int64)
        out = np.zeros((idx.size, self.p))
        have = self.count[idx] > 0
        sel = idx[have]
        if sel.size:
            G = self.gram_[sel] + (self.count[sel] * lam)[:, None, None] * np.diag(self.delta)
            bad = _singular(G)
            if bad.any():
                raise InvalidInputError(
                    f"SupportStatistics.solve: the contacts of environment {int(sel[bad][0])} do "
                    f"not determine the {self.p} coefficients at lam = {lam:g}; give lam > 0")
            out[have] = np.linalg.solve(G, self.moments[sel][..., None])[..., 0]
        return out

    def residual(self, g: np.ndarray, rows=None) -> np.ndarray:
        """The weighted RMS residual √(RSS / 3n) of fits g [k, p] of ``rows`` (m), [k]."""
        idx = np.arange(self.n_envs) if rows is None else np.asarray(rows, dtype=np.int64)
        rss = (self.sum_y2[idx] - 2 * np.einsum("ki,ki->k", g, self.moments[idx])
               + np.einsum("ki,kij,kj->k", g, self.gram_[idx], g))
        return np.sqrt(np.maximum(rss, 0.0) / np.maximum(3 * self.count[idx], 1.0))
