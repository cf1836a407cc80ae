"""A convex body given by its support function in real spherical harmonics.

h(n) = max_{x ∈ K} ⟨x, n⟩ = Σ_k g_k Y_k(n) (the harmonics of :mod:`rollrl.geometry.harmonics`).
Between parallel plates the gap along n is h(n) + h(−n) and the contact points are ∇h, so the
plates sample h directly; and on elongated bodies h converges in harmonics several times faster
than the radial function ρ (``benchmarks/diagnose_shape_representation.py``).

h bounds a strictly convex body iff its radii-of-curvature tensor R = ∇²h + h·g is positive
definite everywhere on the unit sphere (∇² the covariant Hessian, g the sphere's metric); the
eigenvalues of R at n are the principal radii of curvature of the body at the point with outer
normal n.  In the chart d = (cos v cos u, cos v sin u, sin v), g = diag(cos² v, 1), Γ^v_uu =
sin v cos v and Γ^u_uv = −tan v, so in the orthonormal frame (∂_u / cos v, ∂_v)

    R = [[(h_uu − sin v cos v h_v)/cos² v + h, (h_uv + tan v h_u)/cos v],
         [(h_uv + tan v h_u)/cos v,            h_vv + h]].

(No well-kept library evaluates this tensor for harmonic support functions; pyshtools offers
the harmonics, not the convexity of a body they describe.)
"""

from __future__ import annotations

import numpy as np

from rollrl._validation import as_array
from rollrl.errors import InvalidInputError
from rollrl.geometry.harmonics import degree_from_count, harmonic_series, sphere_quadrature

__all__ = ["radii_of_curvature", "support_is_convex"]


def radii_of_curvature(g, u, v) -> np.ndarray:
    """The tensor R = ∇²h + h·g of h = Σ g_k Y_k at (u, v), in the frame (∂_u/cos v, ∂_v).

    Args:
        g: support-function coefficients [(N + 1)²] (m).
        u: azimuth (rad), broadcasting with ``v``.
        v: elevation (rad), |v| < π/2 (the chart's poles are excluded).

    Returns:
        R, [..., 2, 2] (m): its eigenvalues are the principal radii of curvature at the point of
        the body whose outer normal is d(u, v).

    Raises:
        InvalidInputError: coefficients not a full degree, or a latitude at a pole.
    """
    g = as_array("g", g)
    degree_from_count(g.shape[-1])  # raises on a count that is not (N + 1)²
    u, v = np.broadcast_arrays(np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64))
    c, s = np.cos(v), np.sin(v)
    if np.any(np.abs(c) < 1e-12):
        raise InvalidInputError("radii_of_curvature: v must avoid the poles (|v| < π/2), got "
                                f"max |v| = {float(np.abs(v).max())}")
    h, hu, hv, huu, huv, hvv = harmonic_series(g, u, v, derivatives=2)
    a = (huu - s * c * hv) / (c * c) + h
    b = (huv + s / c * hu) / c
    d = hvv + h
    return np.stack([np.stack([a, b], axis=-1), np.stack([b, d], axis=-1)], axis=-2)


def support_is_convex(g, n_v: int = 64) -> bool:
    """Whether h = Σ g_k Y_k bounds a strictly convex body.

    R positive definite at every node of an n_v × 2 n_v Gauss grid
    (:func:`~rollrl.geometry.harmonics.sphere_quadrature`).
    """
    q = sphere_quadrature(n_v)
    R = radii_of_curvature(g, q.u, q.v)
    a, b, d = R[..., 0, 0], R[..., 0, 1], R[..., 1, 1]
    return bool(np.all(a + d > 0) and np.all(a * d - b * b > 0))
