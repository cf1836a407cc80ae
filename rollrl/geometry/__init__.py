"""Surfaces, their differential geometry (Montana's M, K, T) and support maps; rotations."""

from rollrl.geometry.analytic import Ellipsoid, Plane, Sphere
from rollrl.geometry.surface import ContactGeometry, Surface, SurfaceJet

__all__ = ["ContactGeometry", "Ellipsoid", "Plane", "Sphere", "Surface", "SurfaceJet"]
