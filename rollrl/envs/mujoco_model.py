"""The MJCF model of the two-plate gripper holding a convex object.

The model (settings measured in docs/design.md §5.1):

- Lower plate: a fixed box.  Upper plate: a massless box on a carriage with x/y/z slide joints
  and gravity compensation; x and y are driven by ``position`` actuators (stiffness k_p,
  damping k_v = 2√(k_p m) for the carriage mass m) whose target is x_ref + k_v v/k_p (the
  *lead* term cancels the servo lag at constant v) plus F_xy/k_p from the F/T reading (a
  feed-forward of the contact force, so a tilted contact axis does not push the plate off its
  path); z is a ``motor`` pressing down with the grasp force f_g.  Mocap plates are not used:
  MuJoCo's contacts with mocap bodies do not roll objects.
- Object: a free body with the true shape (a native sphere or ellipsoid geom, otherwise the
  convex mesh of :func:`~rollrl.geometry.mesh.surface_mesh`; multi-point CCD disabled, since it
  puts several contacts on flat hull faces and makes the object spin).
- Contacts: elliptic cones, impratio 10, Newton solver, stiff ``solref``/``solimp`` (≈ 50 µm
  penetration at 5 N), noslip iterations; a semi-implicit Euler integrator with no x/y joint
  damping (implicit integrators with joint damping make the top contact slip).
- Spin: no slip at both contacts leaves one free rotation, about the contact axis d.  What
  fixes it is a modelling choice (``MuJoCoGripperConfig.spin_law``).  "axis" (default) gives
  the kinematics of docs/design.md §3.2 / seed 000, ω·d = 0: point contacts without torsional
  friction (condim 3) plus a torque −c (ω·d̂ + k σ) d̂ on the object (σ = ∫ω·d̂ dt; a stiff,
  critically damped constraint) standing in for the quasi-static assumption.  "normal" gives
  soft-finger contacts (condim 4): torsional friction about the contact normals e_z enforces
  ω_z = 0 instead, which differs from ω·d = 0 by ω·d̂ = −ω_z^(3.2)/d̂_z whenever d is tilted
  (measured: a tilted 35/30/22 mm ellipsoid on a 2 s arc, 0.66 rad rolled, ends 0.16 rad away
  from the §3.2 model and within 4e-4 rad of the ω_z = 0 law).  Both agree for a sphere.
- F/T sensor: ``force``/``torque`` sensors at a site on the (massless) plate's face; MuJoCo
  reports the carriage's force on the plate, which is −(F, M) because nothing else acts on a
  massless body.

:func:`build_mjcf` writes the model's XML for a body, :func:`compile_model` has MuJoCo build
it; the settings are :class:`~rollrl.envs.mujoco_config.MuJoCoGripperConfig`.
"""

from __future__ import annotations

import mujoco
import numpy as np

from rollrl.envs.mujoco_config import MuJoCoGripperConfig
from rollrl.errors import InvalidInputError
from rollrl.geometry.analytic import Ellipsoid, Sphere
from rollrl.geometry.mesh import TriangleMesh, surface_mesh
from rollrl.geometry.surface import Surface

__all__ = ["ModelBuildError", "build_mjcf", "compile_model"]


class ModelBuildError(InvalidInputError):
    """MuJoCo rejected the generated model (the message names the problem and the model).

    Attributes:
        xml: the MJCF text that MuJoCo rejected.
    """

    def __init__(self, message: str, xml: str = ""):
        super().__init__(message)
        self.xml = xml


def _fmt(values) -> str:
    return " ".join(f"{float(v):.17g}" for v in np.ravel(values))


def _object_geom(surface: Surface, subdivisions: int) -> tuple[str, str, TriangleMesh | None]:
    """(asset XML, geom attributes, mesh or None) of the object's collision geom."""
    if isinstance(surface, Sphere):
        return "", f'type="sphere" size="{surface.radius:.17g}" pos="{_fmt(surface.center)}"', None
    if isinstance(surface, Ellipsoid):
        attrs = f'type="ellipsoid" size="{_fmt(surface.semi_axes)}" pos="{_fmt(surface.center)}"'
        return "", attrs, None
    surface.require_convex()  # MuJoCo collides with the convex hull: it must be the surface
    mesh = surface_mesh(surface, subdivisions)
    asset = (
        f'<asset><mesh name="object" vertex="{_fmt(mesh.vertices)}" '
        f'face="{" ".join(str(int(i)) for i in mesh.faces.ravel())}"/></asset>'
    )
    return asset, 'type="mesh" mesh="object"', mesh


def build_mjcf(surface: Surface, grasp_force: float, timestep: float,
               config: MuJoCoGripperConfig) -> tuple[str, TriangleMesh | None]:
    """The MJCF text of the gripper holding ``surface`` (module doc for the model).

    Args:
        surface: the object's surface in its body frame (convex).
        grasp_force: f_g, N (the z motor's control range covers it).
        timestep: physics time step, s.
        config: the physics settings.

    Returns:
        (MJCF XML, the object's mesh or None for a native sphere/ellipsoid geom).
    """
    c = config
    asset, geom, mesh = _object_geom(surface, c.mesh_subdivisions)
    L, t = c.plate_half_size, c.plate_thickness
    grav = "" if c.object_gravity else ' gravcomp="1"'
    noslip = f' noslip_iterations="{int(c.noslip_iterations)}"' if c.noslip_iterations else ""
    xml = f"""<mujoco model="rollrl_plate_gripper">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{timestep:.17g}" integrator="{c.integrator}" cone="elliptic"
          impratio="{c.impratio:.17g}" solver="Newton" tolerance="{c.tolerance:.17g}"{noslip}>
    <flag multiccd="disable"/>
  </option>
  <default>
    <geom condim="{c.contact_dim}" friction="{_fmt(c.friction)}" solref="{_fmt(c.solref)}"
          solimp="{_fmt(c.solimp)}"/>
  </default>
  {asset}
  <worldbody>
    <geom name="lower_plate" type="box" size="{L:.17g} {L:.17g} {t / 2:.17g}"
          pos="0 0 {-t / 2:.17g}" contype="1" conaffinity="2"/>
    <body name="carriage" gravcomp="1">
      <joint name="plate_x" type="slide" axis="1 0 0"/>
      <joint name="plate_y" type="slide" axis="0 1 0"/>
      <joint name="plate_z" type="slide" axis="0 0 1"/>
      <inertial pos="0 0 {t:.17g}" mass="{c.carriage_mass:.17g}"
                diaginertia="1e-3 1e-3 1e-3"/>
      <body name="upper_plate">
        <geom name="upper_plate" type="box" size="{L:.17g} {L:.17g} {t / 2:.17g}"
              pos="0 0 {t / 2:.17g}" density="0" contype="1" conaffinity="2"/>
        <site name="ft_sensor" pos="0 0 0"/>
      </body>
    </body>
    <body name="object"{grav}>
      <freejoint name="object"/>
      <geom name="object" {geom} density="{c.object_density:.17g}" contype="2"
            conaffinity="1"/>
    </body>
  </worldbody>
  <actuator>
    <position name="plate_x" joint="plate_x" kp="{c.servo_kp:.17g}" kv="{c.servo_kv:.17g}"/>
    <position name="plate_y" joint="plate_y" kp="{c.servo_kp:.17g}" kv="{c.servo_kv:.17g}"/>
    <motor name="grasp" joint="plate_z" ctrlrange="{-2 * grasp_force:.17g} 0"/>
  </actuator>
  <sensor>
    <force name="ft_force" site="ft_sensor"/>
    <torque name="ft_torque" site="ft_sensor"/>
  </sensor>
</mujoco>
"""
    return xml, mesh


def compile_model(surface: Surface, grasp_force: float, timestep: float,
                  config: MuJoCoGripperConfig) -> tuple[str, TriangleMesh | None, mujoco.MjModel]:
    """The gripper holding ``surface`` as MuJoCo's model (arguments of :func:`build_mjcf`).

    Returns:
        (MJCF XML, the object's mesh or None, the ``MjModel``).

    Raises:
        NonConvexSurfaceError: a surface that is not convex (MuJoCo would roll its hull).
        ModelBuildError: MuJoCo rejected the model; the message quotes MuJoCo.
    """
    xml, mesh = build_mjcf(surface, grasp_force, timestep, config)
    try:
        model = mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:
        name = getattr(surface, "name", type(surface).__name__)
        raise ModelBuildError(
            f"MuJoCoGripper: MuJoCo could not build the model of {name}: {exc} "
            "(the generated MJCF is in the exception's .xml)",
            xml,
        ) from exc
    return xml, mesh, model
