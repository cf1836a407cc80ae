"""Surfaces, their differential geometry (Montana's M, K, T), support maps; rotations; polyhedra.

:class:`ShapeBatch` is the support map of B different bodies at once
(:mod:`~rollrl.geometry.support`).
"""

from rollrl.geometry.analytic import (
    Cylinder,
    Ellipsoid,
    FittedEllipsoid,
    Plane,
    Sphere,
    ellipsoid_radius,
)
from rollrl.geometry.harmonics import HarmonicsJet, n_coefficients, real_sph_harm
from rollrl.geometry.polyhedron import Polyhedron
from rollrl.geometry.revolution import ProfileJet, SurfaceOfRevolution
from rollrl.geometry.star import ConvexityReport, StarSurface
from rollrl.geometry.support import ShapeBatch, SupportBody
from rollrl.geometry.support_harmonics import SupportHarmonicSurface
from rollrl.geometry.surface import ContactGeometry, Surface, SurfaceJet

__all__ = [
    "ContactGeometry",
    "ConvexityReport",
    "Cylinder",
    "Ellipsoid",
    "FittedEllipsoid",
    "HarmonicsJet",
    "Plane",
    "Polyhedron",
    "ProfileJet",
    "ShapeBatch",
    "Sphere",
    "StarSurface",
    "SupportBody",
    "SupportHarmonicSurface",
    "Surface",
    "SurfaceJet",
    "SurfaceOfRevolution",
    "ellipsoid_radius",
    "n_coefficients",
    "real_sph_harm",
]
