"""Motion planning for rolling: control bases, endpoint map, continuation, shooting, policies."""

from rollrl.planning.bases import ControlBasis, FourierBasis, PiecewiseConstantBasis
from rollrl.planning.continuation import ContinuationConfig, ContinuationPlanner
from rollrl.planning.endpoint import EndpointMap
from rollrl.planning.feasibility import GraspSpec, plan_friction_margin, plan_friction_report
from rollrl.planning.goals import OrientationContactGoal, OrientationGoal
from rollrl.planning.plan import Plan
from rollrl.planning.policy import PlannerPolicy
from rollrl.planning.shooting import ShootingPlanner

__all__ = [
    "ContinuationConfig",
    "ContinuationPlanner",
    "ControlBasis",
    "EndpointMap",
    "FourierBasis",
    "GraspSpec",
    "OrientationContactGoal",
    "OrientationGoal",
    "PiecewiseConstantBasis",
    "Plan",
    "PlannerPolicy",
    "ShootingPlanner",
    "plan_friction_margin",
    "plan_friction_report",
]
