"""Shape reconstruction from body-frame contacts (docs/design.md §3.7, seed 000 §4, seed 001 §6).

- :func:`fit_star_surface`: the entry point for (n, 3) contact points: a regularized
  spherical-harmonic radius ρ(u, v), λ given or chosen by GCV, returned as a
  :class:`ReconstructedSurface` (a StarSurface: the plates kinematics and the planner use it
  like an analytic surface) with the fit's diagnostics in ``.fit``.
- :func:`fit_harmonics`: the same fit from (ρ, u, v) samples, returning an :class:`SHFit`.
- :class:`SHStatistics`: batched streaming fits from fixed-size sufficient statistics, one per
  environment (add every step, solve on demand).
- :func:`fit_quadric`, :class:`RecursiveQuadricFit`: the quadric P(X)ᵀβ = 1 by batch or
  recursive least squares, as a :class:`FittedEllipsoid` or a StarSurface.
- :class:`RecursiveLeastSquares`: the sequential least squares of any model linear in its
  parameters (seed 001 eqs. 33–34), shared by the quadric fit and rollrl.dynamics.
- :func:`shape_errors`: radial, Chamfer, normal, curvature, support and volume errors against a
  known surface.
- :class:`RollingSLAM`, :func:`hermite_design`: pose and shape estimated together from dead
  reckoning and located contacts (loop closures, samples re-located; experimental: it does not
  beat dead reckoning with its own map, docs/results.md *Pose correction*).
- :func:`export_mesh`, :func:`write_obj`, :func:`write_stl`, :func:`check_convexity`: meshes for
  MuJoCo and rerun, and the convexity gate.
"""

from rollrl.reconstruction.export import check_convexity, export_mesh, write_obj, write_stl
from rollrl.reconstruction.harmonic_fit import (
    LambdaCurve,
    ReconstructedSurface,
    ReconstructionWarning,
    SHFit,
    block_cv,
    design_matrix,
    fit_harmonics,
    fit_star_surface,
    penalty_weights,
)
from rollrl.reconstruction.joint import RollingSLAM, hermite_design
from rollrl.reconstruction.least_squares import RecursiveLeastSquares
from rollrl.reconstruction.metrics import ShapeErrors, shape_errors
from rollrl.reconstruction.quadric import (
    FittedEllipsoid,
    QuadricFit,
    RecursiveQuadricFit,
    fit_quadric,
    quadric_features,
)
from rollrl.reconstruction.samples import (
    Coverage,
    SphericalSamples,
    StarShapeReport,
    check_star_shaped,
    to_spherical,
)
from rollrl.reconstruction.streaming import SHBatchSolution, SHStatistics

__all__ = [
    "Coverage",
    "FittedEllipsoid",
    "LambdaCurve",
    "QuadricFit",
    "ReconstructedSurface",
    "ReconstructionWarning",
    "RecursiveLeastSquares",
    "RecursiveQuadricFit",
    "RollingSLAM",
    "SHBatchSolution",
    "SHFit",
    "SHStatistics",
    "ShapeErrors",
    "SphericalSamples",
    "StarShapeReport",
    "block_cv",
    "check_convexity",
    "check_star_shaped",
    "design_matrix",
    "export_mesh",
    "fit_harmonics",
    "fit_quadric",
    "fit_star_surface",
    "hermite_design",
    "penalty_weights",
    "quadric_features",
    "shape_errors",
    "to_spherical",
    "write_obj",
    "write_stl",
]
