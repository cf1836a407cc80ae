"""Physics settings of the MuJoCo gripper and the checks of its time steps.

The settings are those measured in docs/design.md §5.1 (:class:`MuJoCoGripperConfig`); the
model they configure is built by :mod:`rollrl.envs.mujoco_model` and simulated by
:mod:`rollrl.envs.mujoco_gripper`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rollrl._validation import as_array, positive
from rollrl.errors import InvalidInputError

__all__ = ["MuJoCoGripperConfig", "check_timestep", "steps_per_period"]

_INTEGRATORS = ("Euler", "RK4", "implicit", "implicitfast")


def _finite_tuple(name: str, value, size: int, positive_entries: bool = False) -> tuple:
    arr = as_array(name, value)
    if arr.shape != (size,):
        raise InvalidInputError(f"MuJoCoGripperConfig.{name} must have {size} entries, got {value}")
    if positive_entries and np.any(arr <= 0):
        raise InvalidInputError(f"MuJoCoGripperConfig.{name} entries must be > 0, got {value}")
    return tuple(float(a) for a in arr)


@dataclass(frozen=True)
class MuJoCoGripperConfig:
    """Physics settings of :class:`~rollrl.envs.mujoco_gripper.MuJoCoGripper`.

    Defaults are the measured settings of docs/design.md §5.1 except the contact
    dimensionality, which follows ``spin_law`` (condim 3 for the default "axis").
    """

    integrator: str = "Euler"
    """MuJoCo integrator: "Euler" (semi-implicit, default) or "RK4"; "implicit"/"implicitfast"
    are accepted but slip where joints are damped."""
    condim: int | None = None
    """Contact dimensionality: 3 (sliding friction), 4 (+ torsional: no spin about the normal)
    or 6 (+ rolling friction, which opposes ideal rolling); None: 4 for spin_law "normal", 3 for
    "axis" (which needs 3)."""
    friction: tuple[float, float, float] = (1.0, 0.005, 0.0001)
    """Sliding, torsional (m) and rolling (m) friction coefficients of every geom."""
    solref: tuple[float, float] = (0.004, 1.0)
    """Contact time constant (s) and damping ratio."""
    solimp: tuple[float, float, float] = (0.95, 0.99, 0.001)
    """Contact impedance (d₀, d_width, width in m)."""
    impratio: float = 10.0
    """Ratio of frictional to normal constraint impedance (elliptic cones)."""
    tolerance: float = 1e-10
    """Tolerance of the Newton constraint solver."""
    noslip_iterations: int = 10
    """Iterations of MuJoCo's no-slip post-processor (0 turns it off)."""
    servo_kp: float = 2e4
    """Stiffness of the x/y position actuators, N/m."""
    carriage_mass: float = 0.5
    """Mass of the upper-plate carriage, kg (the plate itself is massless for the F/T sensor)."""
    force_feedforward: bool = True
    """Add the measured horizontal contact force to the servo target (F_xy/k_p), so the plate
    follows its commanded path when the contact axis is tilted."""
    object_density: float = 1000.0
    """Density of the object, kg/m³."""
    object_gravity: bool = True
    """Whether gravity acts on the object; False compensates it (the two-force body of seed 000
    §3, whose lower contact the F/T wrench axis then locates exactly)."""
    plate_half_size: float = 0.15
    """Half the side of the square plates, m (the object must stay on them)."""
    plate_thickness: float = 0.005
    """Thickness of the plates, m."""
    mesh_subdivisions: int = 5
    """Icosphere subdivisions of the mesh of a non-analytic object (5: 10,242 vertices)."""
    settle_time: float = 0.2
    """Seconds of physics after a reset, with the grasp force on, for the contacts to settle."""
    spin_law: str = "axis"
    """Which rotation about the contact axis the contacts forbid.  "normal": soft-finger contacts
    (condim ≥ 4) resist spin about the contact normals e_z, so ω_z = 0 — what rubber-padded
    plates do.  "axis": the kinematics of seed 000, docs/design.md §3.2, ω·d = 0 — torsion-free
    point contacts (condim 3) plus a stiff spin constraint on ω·d̂ that stands in for the
    quasi-static assumption.  The two agree when d is vertical (a sphere) and differ for a
    tilted axis."""
    spin_damping: float = 0.9
    """For spin_law "axis": β, the fraction of ω·d̂ the spin constraint's damping removes per
    physics step (0 < β < 1: an explicit damper is stable below 2 and monotone below 1); its
    stiffness on σ = ∫ω·d̂ dt is set to critical damping, β/(4h)."""
    track_slip: bool = True
    """Integrate slip and spin at every physics step (Python work per physics step: about 15 %
    of the step time with a sphere; turn off for speed)."""

    def __post_init__(self):
        if self.integrator not in _INTEGRATORS:
            raise InvalidInputError(
                f"MuJoCoGripperConfig.integrator must be one of {_INTEGRATORS}, got "
                f"{self.integrator!r}"
            )
        if self.spin_law not in ("normal", "axis"):
            raise InvalidInputError(
                f'MuJoCoGripperConfig.spin_law must be "normal" or "axis", got {self.spin_law!r}'
            )
        if not 0.0 < self.spin_damping < 1.0:
            raise InvalidInputError(
                f"MuJoCoGripperConfig.spin_damping must lie in (0, 1), got {self.spin_damping!r}"
            )
        if self.condim is not None and self.condim not in (3, 4, 6):
            raise InvalidInputError(
                f"MuJoCoGripperConfig.condim must be 3, 4, 6 or None, got {self.condim!r}"
            )
        if self.spin_law == "axis" and self.condim not in (None, 3):
            raise InvalidInputError(
                f'MuJoCoGripperConfig: spin_law "axis" needs condim 3 (torsional friction would '
                f"enforce ω_z = 0 instead), got condim {self.condim}"
            )
        object.__setattr__(self, "friction", _finite_tuple("friction", self.friction, 3, True))
        object.__setattr__(self, "solref", _finite_tuple("solref", self.solref, 2))
        object.__setattr__(self, "solimp", _finite_tuple("solimp", self.solimp, 3))
        for name in ("impratio", "tolerance", "servo_kp", "carriage_mass", "object_density",
                     "plate_half_size", "plate_thickness", "settle_time"):
            positive(f"MuJoCoGripperConfig.{name}", getattr(self, name))
        if int(self.noslip_iterations) != self.noslip_iterations or self.noslip_iterations < 0:
            raise InvalidInputError(
                "MuJoCoGripperConfig.noslip_iterations must be an integer ≥ 0, got "
                f"{self.noslip_iterations!r}"
            )
        if self.solref[0] <= 0:
            raise InvalidInputError(
                f"MuJoCoGripperConfig.solref time constant must be > 0 s, got {self.solref}"
            )
        if not 0 <= int(self.mesh_subdivisions) <= 7:
            raise InvalidInputError(
                "MuJoCoGripperConfig.mesh_subdivisions must be in 0..7, got "
                f"{self.mesh_subdivisions!r}"
            )

    @property
    def contact_dim(self) -> int:
        """The condim of every geom: ``condim``, or its default for the spin law."""
        if self.condim is not None:
            return int(self.condim)
        return 3 if self.spin_law == "axis" else 4

    @property
    def servo_kv(self) -> float:
        """Damping of the x/y position actuators, N·s/m: critical, 2√(k_p m)."""
        return 2.0 * float(np.sqrt(self.servo_kp * self.carriage_mass))


def check_timestep(name: str, timestep: float, config: MuJoCoGripperConfig | None = None) -> float:
    """MuJoCo's time step h (s): finite, > 0 and ≤ half the contacts' solref time constant.

    Above solref/2 MuJoCo silently softens the contacts (its documented stability limit).

    Raises:
        InvalidInputError: h outside (0, solref/2] (the message names ``name`` and the bound).
    """
    h = positive(name, timestep)
    limit = 0.5 * (config or MuJoCoGripperConfig()).solref[0]
    if h > limit:
        raise InvalidInputError(
            f"{name} = {timestep} s must be ≤ solref time constant / 2 = {limit} s (MuJoCo "
            "would silently soften the contacts)"
        )
    return h


def steps_per_period(dt: float, timestep: float) -> int:
    """The number n = dt / h of physics steps per control period (dt a whole multiple of h).

    Raises:
        InvalidInputError: dt ≤ 0, or not a whole number of time steps.
    """
    dt = positive("dt", dt)
    n = round(dt / timestep)
    if n < 1 or abs(n * timestep - dt) > 1e-9 * max(dt, 1.0):
        raise InvalidInputError(
            f"dt = {dt} s must be a positive whole multiple of the physics time step "
            f"{timestep} s (nearest: {max(n, 1)} steps = {max(n, 1) * timestep} s)"
        )
    return n
