"""The sphere of directions: its azimuth–elevation chart, radial charts, angles between directions.

Notation (docs/design.md §3.1):

- α = (u, v): azimuth u and elevation v; d(u, v) = (cos v cos u, cos v sin u, sin v), the unit
  direction (singular at the poles v = ±π/2, where d_u = 0).
- A radial chart c = ρ(u, v)·d(u, v) (a star-shaped body about the origin).
- :class:`SurfaceJet`: a chart's point c and its partial derivatives c_u, c_v, c_uu, c_uv, c_vv,
  each [..., 3].

This module imports nothing else from :mod:`rollrl.geometry`, so that the surface classes
(:mod:`rollrl.geometry.surface`) and the closed-form surfaces (:mod:`rollrl.geometry.analytic`)
can both build on it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["SurfaceJet", "angle_between", "direction_jet", "direction_parameters", "radial_jet"]


@dataclass(frozen=True)
class SurfaceJet:
    """A chart's point and partial derivatives up to order two, each [..., 3]."""

    c: np.ndarray
    c_u: np.ndarray
    c_v: np.ndarray
    c_uu: np.ndarray
    c_uv: np.ndarray
    c_vv: np.ndarray


def direction_jet(uv: np.ndarray) -> SurfaceJet:
    """Jet of the unit-direction chart d(u, v) = (cos v cos u, cos v sin u, sin v)."""
    u, v = uv[..., 0], uv[..., 1]
    cu, su, cv, sv = np.cos(u), np.sin(u), np.cos(v), np.sin(v)
    z = np.zeros_like(u)
    d = np.stack([cv * cu, cv * su, sv], axis=-1)
    d_u = np.stack([-cv * su, cv * cu, z], axis=-1)
    d_v = np.stack([-sv * cu, -sv * su, cv], axis=-1)
    d_uu = np.stack([-cv * cu, -cv * su, z], axis=-1)
    d_uv = np.stack([sv * su, -sv * cu, z], axis=-1)
    d_vv = np.stack([-cv * cu, -cv * su, -sv], axis=-1)
    return SurfaceJet(d, d_u, d_v, d_uu, d_uv, d_vv)


def radial_jet(rho_jet, uv: np.ndarray) -> SurfaceJet:
    """Jet of a radial chart c = ρ(u, v)·d(u, v) by the product rule.

    Args:
        rho_jet: (ρ, ρ_u, ρ_v, ρ_uu, ρ_uv, ρ_vv), each [..., 1] (or broadcastable to [..., 3]).
        uv: (azimuth, elevation), [..., 2].
    """
    r, r_u, r_v, r_uu, r_uv, r_vv = rho_jet
    d = direction_jet(uv)
    return SurfaceJet(
        c=r * d.c,
        c_u=r_u * d.c + r * d.c_u,
        c_v=r_v * d.c + r * d.c_v,
        c_uu=r_uu * d.c + 2 * r_u * d.c_u + r * d.c_uu,
        c_uv=r_uv * d.c + r_u * d.c_v + r_v * d.c_u + r * d.c_uv,
        c_vv=r_vv * d.c + 2 * r_v * d.c_v + r * d.c_vv,
    )


def angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The angle between vectors a and b (rad, in [0, π]), [..., 3] × [..., 3] -> [...].

    For unit vectors this is the geodesic distance on the sphere of directions.  By
    atan2(|a × b|, a · b), accurate at 0 and π, where arccos of the cosine loses half the
    digits; a and b need not be unit vectors (nor of one length), only nonzero.
    """
    return np.arctan2(
        np.linalg.norm(np.cross(a, b), axis=-1), np.einsum("...i,...i->...", a, b)
    )


def direction_parameters(n: np.ndarray) -> np.ndarray:
    """Inverse of the direction chart: (azimuth, elevation) of n, [..., 3] -> [..., 2]."""
    # atan2 rather than arcsin(n_z): arcsin loses half the digits near the poles (|n_z| → 1).
    horizontal = np.hypot(n[..., 0], n[..., 1])
    return np.stack([np.arctan2(n[..., 1], n[..., 0]), np.arctan2(n[..., 2], horizontal)], axis=-1)
