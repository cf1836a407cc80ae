"""Radius and curvature of star-shaped bodies along given directions, with no chart pole.

Notation (docs/design.md §3.1, §3.7; as :mod:`rollrl.geometry.star`): a star-shaped body is
c(d) = ρ(d)·d over unit directions d of its body frame; its shape operator at c(d) is the
symmetric 3×3 map S = F K Fᵀ on the tangent plane, F = [x, y] the Gauss frame's tangents and K
Montana's curvature form in that frame (positive definite on a strictly convex body; S n = 0).

The azimuth–elevation chart of :class:`~rollrl.geometry.star.StarSurface` is singular at the
body's poles, and a contact can sit there.  :func:`shape_operator` therefore uses the gnomonic
chart about d itself, d(a, b) = (d + a t₁ + b t₂)/|d + a t₁ + b t₂| with t₁ ⟂ d and
t₂ = d × t₁ (so the chart's normal is outward), and differentiates c(a, b) = ρ(d(a, b)) d(a, b)
by central differences of step h at a = b = 0: O(h²) truncation, O(ε/h²) rounding, ≈ 1e-7
relative at the default h = 5e-4 on bodies of ρ'' ~ ρ (tested against the closed-form
curvatures of ellipsoids).  No library offers curvature of a radius function given only by
values; nine ρ evaluations per point keep it one batched call.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from rollrl.geometry.charts import direction_parameters
from rollrl.geometry.harmonics import degree_from_count, real_sph_harm
from rollrl.geometry.surface import SurfaceJet, contact_geometry_from_jet

__all__ = ["harmonic_radius", "shape_operator"]

_STEP = 5e-4
"""Default step h (rad) of the gnomonic chart's central differences."""


def harmonic_radius(coefficients: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """ρ_k(d) of K bodies given by rows of SH coefficients, at directions [K, m, 3] -> [K, m].

    ``coefficients`` [K, p] (any degree: p = (N + 1)²) are in the frame of ``directions``;
    directions need not be unit (they are normalized).
    """
    F = np.asarray(coefficients, dtype=np.float64)
    N = degree_from_count(F.shape[-1])
    uv = direction_parameters(np.asarray(directions, dtype=np.float64))
    Y = real_sph_harm(N, uv[..., 0], uv[..., 1]).value  # [K, m, p]
    return np.einsum("kmp,kp->km", Y, F)


def _tangents(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """An orthonormal pair t₁, t₂ = d × t₁ perpendicular to unit d [..., 3]."""
    # Cross with the frame axis least aligned with d: never near-parallel.
    axis = np.eye(3)[np.argmin(np.abs(d), axis=-1)]
    t1 = np.cross(d, axis)
    t1 /= np.linalg.norm(t1, axis=-1, keepdims=True)
    return t1, np.cross(d, t1)


def shape_operator(radius: Callable[[np.ndarray], np.ndarray], directions: np.ndarray,
                   step: float = _STEP) -> tuple[np.ndarray, np.ndarray]:
    """Surface point and shape operator of a star-shaped body at directions d [k, 3].

    Args:
        radius: ρ of unit directions, [k, m, 3] -> [k, m] (e.g. a closure over
            :func:`harmonic_radius` with one row of coefficients per point).
        directions: body-frame directions [k, 3] (normalized here).
        step: h of the central differences (rad).

    Returns:
        (c [k, 3], S [k, 3, 3]): the point c(d) and the symmetric shape operator there, both in
        the frame of ``directions``; eigenvalues of S are 0 (along n) and κ₁, κ₂.
    """
    d = np.asarray(directions, dtype=np.float64)
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    t1, t2 = _tangents(d)
    h = float(step)
    ab = np.array([(0, 0), (h, 0), (-h, 0), (0, h), (0, -h), (h, h), (h, -h), (-h, h), (-h, -h)])
    pts = d[:, None, :] + ab[None, :, :1] * t1[:, None, :] + ab[None, :, 1:] * t2[:, None, :]
    pts /= np.linalg.norm(pts, axis=-1, keepdims=True)  # [k, 9, 3]
    c = radius(pts)[..., None] * pts
    c0, cap, cam, cbp, cbm, cpp, cpm, cmp, cmm = (c[:, i] for i in range(9))
    jet = SurfaceJet(
        c=c0,
        c_u=(cap - cam) / (2 * h),
        c_v=(cbp - cbm) / (2 * h),
        c_uu=(cap - 2 * c0 + cam) / h**2,
        c_uv=(cpp - cpm - cmp + cmm) / (4 * h * h),
        c_vv=(cbp - 2 * c0 + cbm) / h**2,
    )
    g = contact_geometry_from_jet(jet, name="shape_operator", strict=False)
    F = g.frame[..., :, :2]
    S = F @ g.curvature @ np.swapaxes(F, -1, -2)
    return c0, 0.5 * (S + np.swapaxes(S, -1, -2))
