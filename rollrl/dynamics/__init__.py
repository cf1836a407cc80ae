"""Contact dynamics: tactile perception by gliding and rolling (seed 001), force feasibility.

Layering: imports geometry- and kinematics-level code (the planar curves U live in
:mod:`rollrl.geometry.planar_curves`; their names are re-exported here) and the sequential
least squares of :mod:`rollrl.reconstruction.least_squares`; never planning, envs or training
(the planning layer imports :mod:`rollrl.dynamics.plates_forces` for its friction check).

- :mod:`~rollrl.dynamics.planar`: convex effectors (disk, ellipse); gliding and rolling kinematics
  (seed 001 eqs. 5–12): :func:`roll`, :func:`glide`, :func:`rolling_rate`, :func:`gliding_rate`.
- :mod:`~rollrl.dynamics.arm`: the three-link planar arm (eqs. 13–16).
- :mod:`~rollrl.dynamics.constrained`: the arm in contact, with the holonomic and rolling
  constraints, the contact forces γ, λ and the friction cone (eqs. 16–23); simulation with
  Baumgarte stabilization and diagnosed stops.
- :mod:`~rollrl.dynamics.control`: the on-line hybrid force/velocity controller.
- :mod:`~rollrl.dynamics.estimation`: the differential surface models (eqs. 28, 31) and the
  sequential least squares of a curve linear in its parameters (eqs. 32–34).
- :mod:`~rollrl.dynamics.plates_forces`: quasi-static contact forces of an object between the
  plates and the friction-cone margin along a trajectory (seed 002 §2.1.4–2.1.5).
"""

from rollrl.dynamics.arm import ThreeLinkArm
from rollrl.dynamics.constrained import (
    ContactGeometry,
    ContactSensors,
    ContactSolution,
    Measurement,
    PlanarContactDynamics,
    Simulation,
    TactileNoise,
)
from rollrl.dynamics.control import ContactController, ControlGains
from rollrl.dynamics.estimation import (
    ConicModel,
    CurvatureFilter,
    DifferentialSurfaceModel,
    GraphModel,
    LinearCurveModel,
    SequentialSurfaceEstimator,
    SurfaceDifferentials,
)
from rollrl.dynamics.planar import (
    DiskEffector,
    Effector,
    EllipseEffector,
    PlanarMotion,
    glide,
    gliding_rate,
    roll,
    rolling_rate,
)
from rollrl.dynamics.plates_forces import (
    FrictionReport,
    GraspSpec,
    contact_axis_ratio,
    friction_report,
    limit_lift_change,
    plate_contact_forces,
    plate_contacts,
)
from rollrl.geometry.planar_curves import (
    Circle,
    Ellipse,
    GraphCurve,
    Line,
    PlanarCurve,
    PolynomialCurve,
    SineBump,
)

__all__ = [
    "Circle",
    "ConicModel",
    "ContactController",
    "ContactGeometry",
    "ContactSensors",
    "ContactSolution",
    "ControlGains",
    "CurvatureFilter",
    "DifferentialSurfaceModel",
    "DiskEffector",
    "Effector",
    "Ellipse",
    "EllipseEffector",
    "FrictionReport",
    "GraphCurve",
    "GraphModel",
    "GraspSpec",
    "Line",
    "LinearCurveModel",
    "Measurement",
    "PlanarContactDynamics",
    "PlanarCurve",
    "PlanarMotion",
    "PolynomialCurve",
    "SequentialSurfaceEstimator",
    "Simulation",
    "SineBump",
    "SurfaceDifferentials",
    "TactileNoise",
    "ThreeLinkArm",
    "contact_axis_ratio",
    "friction_report",
    "glide",
    "gliding_rate",
    "limit_lift_change",
    "plate_contact_forces",
    "plate_contacts",
    "roll",
    "rolling_rate",
]
