"""The two-plate gripper in MuJoCo physics: a physical check of the analytic plate kinematics.

Notation (docs/design.md §2, §3.2, §3.6; world frame z up, the lower plate's top face is z = 0):

- Object pose (R, o): body-to-world rotation (quaternion q = (w, x, y, z)) and the world
  position of the body origin, the origin of the :class:`~rollrl.geometry.surface.Surface`.
- s(n): body-frame support point; n = Rᵀ e_z.  The reset places the object with the lower
  contact c_bot = o + R s(−n) at (x, y, 0) and the upper face at the width g = d_z.
- Upper plate: p_top = (x, y, g), the centre of its contact face (the carriage's three slide
  joints); g is the face-to-face gap, which is the object's width minus the two penetrations
  δ_top + δ_bot of MuJoCo's soft contacts.
- v = (v_x, v_y): commanded velocity of the upper plate (m/s); the lower plate is fixed.
- c_top, c_bot: MuJoCo contact points (midway through the penetration), d = c_top − c_bot,
  d̂ = d/|d| (the contact axis).
- Slip: tangential (x, y) velocity of the object's material point at a contact relative to
  the plate there, v_o + ω × (c − o) − v_plate; its time integral is the slip displacement.
- Spin: ω·d̂, the object's angular velocity about the contact axis (the plates do not rotate);
  its time integral is the spin angle.  Rolling without slip or spin makes both zero.
- Wrench (F, M): what the six-axis F/T sensor on the upper plate reads, in the convention of
  :mod:`rollrl.sensing.ft_sensor`: the force the object applies to the upper plate, world
  axes, torque about the sensor origin s = p_top (the centre of the plate's contact face).

This module is the simulator (reset, stepping, contacts, slip and spin, the F/T wrench).  The
model it steps is described and written as MJCF in :mod:`rollrl.envs.mujoco_model`, with the
settings and time-step checks of :mod:`rollrl.envs.mujoco_config`; their names are importable
from here too.

The pitfall when reading MuJoCo: after ``mj_step`` the positions, contacts and sensors in
``data`` belong to the state *before* the step.  :meth:`MuJoCoGripper.step` ends with
``mj_forward`` so that every readout describes the current state; the per-step slip integral
uses exactly that lag (contacts and pose of step k with the velocity that moved step k to k+1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from rollrl._validation import as_array, positive
from rollrl.envs.mujoco_config import MuJoCoGripperConfig, check_timestep, steps_per_period
from rollrl.envs.mujoco_model import ModelBuildError, build_mjcf, compile_model
from rollrl.envs.task import check_start_position
from rollrl.errors import InvalidInputError, RollrlError
from rollrl.geometry.so3 import quat_to_matrix
from rollrl.geometry.surface import Surface
from rollrl.sensing.ft_sensor import Wrench

__all__ = [  # the config's and the model builder's names too, where they were imported from
    "GripperContacts",
    "ModelBuildError",
    "MuJoCoGripper",
    "MuJoCoGripperConfig",
    "PhysicsDivergenceError",
    "PlateContact",
    "SlipStats",
    "SlipVelocity",
    "build_mjcf",
    "check_timestep",
    "steps_per_period",
]


class PhysicsDivergenceError(RollrlError, ArithmeticError):
    """The simulation diverged (MuJoCo reported bad accelerations or a non-finite state)."""


@dataclass(frozen=True)
class PlateContact:
    """The object's contact with one plate, from MuJoCo's contacts (world frame).

    Attributes:
        point: contact point, [3] (m); the normal-force-weighted mean of MuJoCo's contact
            points (midway through the penetration), NaN when there is no contact.
        normal_force: total normal force, N (0 without contact).
        penetration: largest penetration δ, m (0 without contact).
        count: number of MuJoCo contacts between the object and this plate.
    """

    point: np.ndarray
    normal_force: float
    penetration: float
    count: int


@dataclass(frozen=True)
class GripperContacts:
    """The object's contacts with the upper and the lower plate."""

    upper: PlateContact
    lower: PlateContact


@dataclass(frozen=True)
class SlipVelocity:
    """Instantaneous slip and spin (module notation).

    Attributes:
        upper: slip velocity at the upper contact relative to the upper plate, [2] (m/s).
        lower: slip velocity at the lower contact relative to the lower plate, [2] (m/s).
        spin_rate: ω·d̂, rad/s.
    """

    upper: np.ndarray
    lower: np.ndarray
    spin_rate: float


@dataclass(frozen=True)
class SlipStats:
    """Slip and spin integrated over the physics steps of an interval.

    Attributes:
        upper: net slip displacement at the upper contact, ∫ slip velocity dt, [2] (m).
        lower: net slip displacement at the lower contact, [2] (m).
        path: slip path length ∫ |slip velocity| dt at (upper, lower), [2] (m).
        spin: spin angle ∫ ω·d̂ dt, rad (signed).
        abs_spin: ∫ |ω·d̂| dt, rad.
        duration: length of the interval, s.
        lost_contact_steps: physics steps in which a plate had no contact with the object
            (those steps add nothing to the integrals).
    """

    upper: np.ndarray
    lower: np.ndarray
    path: np.ndarray
    spin: float
    abs_spin: float
    duration: float
    lost_contact_steps: int


@dataclass
class _SlipAccumulator:
    """Running slip/spin integrals in Python floats (the per-physics-step hot path)."""

    ux: float = 0.0
    uy: float = 0.0
    lx: float = 0.0
    ly: float = 0.0
    path_upper: float = 0.0
    path_lower: float = 0.0
    spin: float = 0.0
    abs_spin: float = 0.0
    duration: float = 0.0
    lost: int = 0

    def freeze(self) -> SlipStats:
        return SlipStats(np.array([self.ux, self.uy]), np.array([self.lx, self.ly]),
                         np.array([self.path_upper, self.path_lower]), self.spin,
                         self.abs_spin, self.duration, self.lost)

    def add(self, other: _SlipAccumulator) -> None:
        for name in ("ux", "uy", "lx", "ly", "path_upper", "path_lower", "spin", "abs_spin",
                     "duration", "lost"):
            setattr(self, name, getattr(self, name) + getattr(other, name))


class MuJoCoGripper:
    """A convex object rolled between two parallel plates, simulated by MuJoCo (one env).

    The lower plate is fixed with its face at z = 0; the upper plate moves horizontally at a
    commanded velocity and presses down with the grasp force.  The state in the layout of
    :class:`~rollrl.kinematics.plates.Plates` is :meth:`state`, so a rollout can be compared
    with the analytic model step by step.  MuJoCo is per-env: a batch is a list of these.

    Args:
        surface: the object's surface in its body frame; a :class:`Sphere` or
            :class:`Ellipsoid` becomes a native geom, any other convex surface a mesh.
        grasp_force: f_g, the downward force on the upper plate, N (> 0).
        timestep: physics time step, s (> 0).
        config: the remaining physics settings (:class:`MuJoCoGripperConfig`).

    Attributes:
        surface, grasp_force, timestep, config: the arguments.
        xml: the generated MJCF text.
        mesh: the object's :class:`TriangleMesh` (None for a native geom).
        model, data: MuJoCo's ``MjModel`` and ``MjData``.

    Raises:
        InvalidInputError: a non-positive grasp force or timestep.
        NonConvexSurfaceError: a surface that is not convex (MuJoCo would roll its hull).
        ModelBuildError: MuJoCo rejected the model; the message quotes MuJoCo.
    """

    def __init__(
        self,
        surface: Surface,
        grasp_force: float = 5.0,
        timestep: float = 1e-3,
        config: MuJoCoGripperConfig | None = None,
    ):
        if not isinstance(surface, Surface):
            raise InvalidInputError(
                f"MuJoCoGripper: surface must be a rollrl Surface, got {type(surface).__name__}"
            )
        self.surface = surface
        self.grasp_force = positive("grasp_force", grasp_force)
        self.config = config or MuJoCoGripperConfig()
        self.timestep = check_timestep("timestep", timestep, self.config)
        self.xml, self.mesh, self.model = compile_model(surface, self.grasp_force, self.timestep,
                                                        self.config)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._upper_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "upper_plate")
        self._lower_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "lower_plate")
        self._object_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "object")
        self._object_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "object")
        self._site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ft_sensor")
        self._kp = self.config.servo_kp
        self._kv = self.config.servo_kv
        self._ref = np.zeros(2)  # x_ref of the servo (m)
        self._lower_xy = np.zeros(2)
        self._t0 = 0.0
        self._slip_total = _SlipAccumulator()
        self._is_reset = False
        self.object_mass = float(m.body_subtreemass[self._object_body])
        # Spin constraint (spin_law "axis"): torque −c (ω·d̂ + k σ) d̂, σ = ∫ω·d̂ dt, with
        # c = β I_min/h, which removes at most the fraction β of ω·d̂ per step (the inertia about
        # the contact axis is ≥ I_min), and k = β/(4h), critical damping of I σ̈ + c σ̇ + c k σ = 0
        # at I = I_min.  The σ term holds steady torques about the axis (the weight of a body
        # whose centre of mass is off the axis, inertial terms) that a damper alone would let
        # spin the body at a rate ∝ h (measured: 0.013 rad/s on a lopsided star).
        self._spin_damper: float | None = None
        self._spin_stiffness = self.config.spin_damping / (4.0 * self.timestep)
        self._spin_angle = 0.0
        if self.config.spin_law == "axis":
            i_min = float(m.body_inertia[self._object_body].min())
            self._spin_damper = self.config.spin_damping * i_min / self.timestep

    # -- setup ------------------------------------------------------------------------------------
    def _support(self, n: np.ndarray) -> np.ndarray:
        """Body-frame support point of the collision shape (the mesh's hull for a mesh), [3]."""
        if self.mesh is None:
            return self.surface.support_point(n[None])[0]
        return self.mesh.vertices[int(np.argmax(self.mesh.vertices @ n))]

    def reset(self, orientation=(1.0, 0.0, 0.0, 0.0), position_xy=(0.0, 0.0)) -> None:
        """Place the object touching both plates and settle the grasp.

        The object gets orientation q with its lower contact at (x, y, 0) and the upper plate's
        face at the object's width (support function of the collision shape), centred above
        the upper contact.  The grasp force is then applied and the contacts settle for
        ``settle_time`` with the plate at rest (they penetrate by δ ≈ 50 µm; the orientation
        moves by ≲ 1e-4 rad).

        Args:
            orientation: q = (w, x, y, z), [4] (normalized here).
            position_xy: (x, y) of the lower contact, [2] (m).

        Raises:
            InvalidInputError: wrong shapes, non-finite or zero quaternion, a position off the
                plates.
            PhysicsDivergenceError: the settling diverged or lost a contact.
        """
        q = as_array("orientation", orientation)
        if q.shape != (4,):
            raise InvalidInputError(f"orientation must be a quaternion (w, x, y, z) [4], got "
                                    f"shape {q.shape}")
        qn = np.linalg.norm(q)
        if qn < 1e-9:
            raise InvalidInputError(f"orientation must be a non-zero quaternion, got {q}")
        q = q / qn
        xy = as_array("position_xy", position_xy)
        if xy.shape != (2,):
            raise InvalidInputError(f"position_xy must be [2], got shape {xy.shape}")
        check_start_position("position_xy", xy, 0.5 * self.config.plate_half_size)
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        R = quat_to_matrix(q)
        n = R[2]  # Rᵀ e_z
        s_top = R @ self._support(n)
        s_bot = R @ self._support(-n)
        o = np.array([xy[0], xy[1], 0.0]) - s_bot
        c_top = o + s_top
        d.qpos[0:3] = c_top
        d.qpos[3:6] = o
        d.qpos[6:10] = q
        self._ref = c_top[:2].copy()
        self._lower_xy = xy.copy()
        d.ctrl[:] = 0.0
        d.ctrl[0:2] = self._ref
        mujoco.mj_forward(m, d)
        n_settle = max(2, round(self.config.settle_time / self.timestep))
        warnings0 = d.warning.number.copy()
        scratch = _SlipAccumulator()
        self._spin_angle = 0.0
        # The full grasp force from the first step: a weak grasp lets a tilted object topple
        # under its weight before the plate catches it (measured: 0.18 rad with a 0.1 s ramp).
        d.ctrl[2] = -self.grasp_force
        for _ in range(n_settle):
            d.ctrl[0:2] = self._feedforward(self._ref, np.zeros(2))
            mujoco.mj_step(m, d)
            if self._spin_damper is not None:
                self._after_physics_step(scratch, self.timestep)
        d.ctrl[0:2] = self._feedforward(self._ref, np.zeros(2))
        mujoco.mj_forward(m, d)
        self._check_health(warnings0, "settling after reset")
        con = self.contacts()
        if con.upper.count == 0 or con.lower.count == 0:
            raise PhysicsDivergenceError(
                f"MuJoCoGripper.reset: the object lost a contact while settling (upper "
                f"{con.upper.count}, lower {con.lower.count} contacts) at orientation {q}"
            )
        self._t0 = float(d.time)
        self._slip_total = _SlipAccumulator()
        self._is_reset = True

    # -- stepping ---------------------------------------------------------------------------------
    def _feedforward(self, ref: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Servo target x_ref + k_v v/k_p (+ F_xy/k_p from the F/T reading), [2]."""
        target = ref + (self._kv / self._kp) * v
        if self.config.force_feedforward:
            # sensordata holds the carriage's force on the plate, the force the servo must supply.
            target = target + self.data.sensordata[0:2] / self._kp
        return target

    def _check_health(self, warnings0: np.ndarray, during: str) -> None:
        """Raise when MuJoCo diverged; the gripper then needs a reset."""
        d = self.data
        bad = mujoco.mjtWarning
        for w in (bad.mjWARN_BADQACC, bad.mjWARN_BADQPOS, bad.mjWARN_BADQVEL):
            if d.warning.number[w] > warnings0[w]:
                self._is_reset = False
                raise PhysicsDivergenceError(
                    f"MuJoCoGripper: the simulation diverged during {during} at t = "
                    f"{d.time:.4f} s ({w.name}); MuJoCo reset its state"
                )
        if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
            self._is_reset = False
            raise PhysicsDivergenceError(
                f"MuJoCoGripper: non-finite state during {during} at t = {d.time:.4f} s"
            )

    def n_substeps(self, dt: float) -> int:
        """Physics steps in dt seconds; dt must be a whole number of time steps."""
        return steps_per_period(dt, self.timestep)

    def step(self, plate_velocity, dt: float) -> SlipStats:
        """Move the upper plate at ``plate_velocity`` for dt seconds of physics.

        The servo reference advances by v·h each physics step h; the F/T feed-forward and the
        lead term keep the plate on it.  Ends with ``mj_forward``, so readouts are current.

        Args:
            plate_velocity: v = (v_x, v_y), [2] (m/s).
            dt: duration, s: a whole number of physics time steps.

        Returns:
            The slip and spin of this interval (zeros when ``track_slip`` is off).

        Raises:
            InvalidInputError: wrong shape or non-finite velocity, bad dt, or no reset yet.
            PhysicsDivergenceError: MuJoCo diverged (its auto-reset would hide it); call
                :meth:`reset` before stepping again.
        """
        if not self._is_reset:
            raise InvalidInputError("MuJoCoGripper.step: call reset() first")
        v = as_array("plate_velocity", plate_velocity)
        if v.shape != (2,):
            raise InvalidInputError(f"plate_velocity must be (v_x, v_y) [2] in m/s, got shape "
                                    f"{v.shape}")
        n = self.n_substeps(dt)
        m, d = self.model, self.data
        h = self.timestep
        per_step = self.config.track_slip or self._spin_damper is not None
        acc = _SlipAccumulator()
        warnings0 = d.warning.number.copy()
        # The servo loop in Python floats (see _feedforward for the target).
        rx, ry = self._ref.tolist()
        vx, vy = v.tolist()
        lead = self._kv / self._kp
        gain = 1.0 / self._kp if self.config.force_feedforward else 0.0
        ctrl, reading = d.ctrl, d.sensordata
        for k in range(n):
            ctrl[0] = rx + vx * (k * h + lead) + gain * reading[0]
            ctrl[1] = ry + vy * (k * h + lead) + gain * reading[1]
            mujoco.mj_step(m, d)
            if per_step:
                self._after_physics_step(acc, h)
        self._ref = np.array([rx + vx * n * h, ry + vy * n * h])
        acc.duration = n * h
        # The readouts' forces as if v continued: the servo target of the next physics step.
        d.ctrl[0:2] = self._feedforward(self._ref, v)
        mujoco.mj_forward(m, d)
        self._check_health(warnings0, "step")
        self._slip_total.add(acc)
        return acc.freeze()

    def _plate_points(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        """Mean contact point with the upper and the lower plate (None without contact)."""
        d = self.data
        ncon = d.ncon
        if ncon == 0:
            return None, None
        geom = d.contact.geom[:ncon]
        pos = d.contact.pos[:ncon]
        up = (geom == self._upper_geom).any(axis=1)
        lo = (geom == self._lower_geom).any(axis=1)
        c_up = pos[up].mean(axis=0) if up.any() else None
        c_lo = pos[lo].mean(axis=0) if lo.any() else None
        return c_up, c_lo

    def _after_physics_step(self, acc: _SlipAccumulator, h: float) -> None:
        """Add one physics step's slip and spin and set the spin constraint's torque.

        Uses the contacts and pose of step k (still in ``data`` after ``mj_step``) with the
        velocity that moved step k to k + 1 (``qvel``), i.e. exactly the step just taken.
        Written in Python floats: numpy's per-call overhead on 3-vectors is ~10× the physics.
        """
        d = self.data
        ncon = d.ncon
        up_geom, lo_geom = self._upper_geom, self._lower_geom
        nu = nl = 0
        cu = [0.0, 0.0, 0.0]
        cl = [0.0, 0.0, 0.0]
        if ncon:
            geoms = d.contact.geom[:ncon].tolist()
            points = d.contact.pos[:ncon].tolist()
            for (g1, g2), p in zip(geoms, points, strict=True):
                if g1 == up_geom or g2 == up_geom:
                    nu += 1
                    cu = [cu[0] + p[0], cu[1] + p[1], cu[2] + p[2]]
                elif g1 == lo_geom or g2 == lo_geom:
                    nl += 1
                    cl = [cl[0] + p[0], cl[1] + p[1], cl[2] + p[2]]
        b = self._object_body
        if nu == 0 or nl == 0:
            acc.lost += 1
            if self._spin_damper is not None:
                d.xfrc_applied[b, 3:6] = 0.0
            return
        cu = [c / nu for c in cu]
        cl = [c / nl for c in cl]
        R = d.xmat[b].tolist()
        qv = d.qvel.tolist()
        wl = qv[6:9]  # the free joint's ω is body-local: ω = R ω_local
        w0 = R[0] * wl[0] + R[1] * wl[1] + R[2] * wl[2]
        w1 = R[3] * wl[0] + R[4] * wl[1] + R[5] * wl[2]
        w2 = R[6] * wl[0] + R[7] * wl[1] + R[8] * wl[2]
        a0, a1, a2 = cu[0] - cl[0], cu[1] - cl[1], cu[2] - cl[2]
        inv = 1.0 / math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
        a0, a1, a2 = a0 * inv, a1 * inv, a2 * inv
        spin_rate = w0 * a0 + w1 * a1 + w2 * a2
        self._spin_angle += h * spin_rate
        if self._spin_damper is not None:
            k = -self._spin_damper * (spin_rate + self._spin_stiffness * self._spin_angle)
            d.xfrc_applied[b, 3:6] = (k * a0, k * a1, k * a2)
        if not self.config.track_slip:
            return
        o = d.xpos[b].tolist()
        # slip = h (v_o + ω × (c − o) − v_plate), x and y components
        ru = (cu[0] - o[0], cu[1] - o[1], cu[2] - o[2])
        rl = (cl[0] - o[0], cl[1] - o[1], cl[2] - o[2])
        sux = h * (qv[3] + w1 * ru[2] - w2 * ru[1] - qv[0])
        suy = h * (qv[4] + w2 * ru[0] - w0 * ru[2] - qv[1])
        slx = h * (qv[3] + w1 * rl[2] - w2 * rl[1])
        sly = h * (qv[4] + w2 * rl[0] - w0 * rl[2])
        acc.ux += sux
        acc.uy += suy
        acc.lx += slx
        acc.ly += sly
        acc.path_upper += math.hypot(sux, suy)
        acc.path_lower += math.hypot(slx, sly)
        spin = h * spin_rate
        acc.spin += spin
        acc.abs_spin += abs(spin)

    # -- readouts (all describe the current state) -------------------------------------------------
    @property
    def time(self) -> float:
        """Seconds of physics since the end of the last reset's settling."""
        return float(self.data.time) - self._t0

    @property
    def orientation(self) -> np.ndarray:
        """Object orientation q = (w, x, y, z) with w ≥ 0, [4]."""
        q = self.data.qpos[6:10].copy()
        return q / (np.linalg.norm(q) if q[0] >= 0 else -np.linalg.norm(q))

    @property
    def rotation(self) -> np.ndarray:
        """Object rotation R (body to world), [3, 3]."""
        return quat_to_matrix(self.orientation)

    @property
    def position(self) -> np.ndarray:
        """Object position o (world position of the body origin), [3] (m)."""
        return self.data.qpos[3:6].copy()

    @property
    def plate_position(self) -> np.ndarray:
        """Upper plate p_top = (x, y, g): centre of its contact face, [3] (m); g is the gap."""
        return self.data.qpos[0:3].copy()

    @property
    def gap(self) -> float:
        """Face-to-face gap between the plates, m (the width minus δ_top + δ_bot)."""
        return float(self.data.qpos[2])

    @property
    def plate_reference(self) -> np.ndarray:
        """Commanded (x, y) of the upper plate, [2] (m); :attr:`plate_position` tracks it."""
        return self._ref.copy()

    @property
    def sensor_origin(self) -> np.ndarray:
        """Origin s of the F/T sensor frame (the upper plate's face centre), world, [3] (m)."""
        return self.data.site_xpos[self._site].copy()

    @property
    def in_grasp(self) -> bool:
        """Whether the object touches both plates within their faces (else the episode is over)."""
        c = self.contacts()
        if c.upper.count == 0 or c.lower.count == 0:
            return False
        L = self.config.plate_half_size
        top = np.abs(c.upper.point[:2] - self.plate_position[:2]).max()
        return bool(top < L and np.abs(c.lower.point[:2]).max() < L)

    def state(self) -> np.ndarray:
        """The state in the layout of :class:`~rollrl.kinematics.plates.Plates`, [17].

        (R row-major (9), o (3), p_top = (x, y, g) (3), p_bot (2)); p_bot is the reset's
        position_xy (the lower plate does not move).  g is MuJoCo's face-to-face gap, smaller
        than the analytic width by the penetrations.
        """
        return np.concatenate([self.rotation.ravel(), self.position, self.plate_position,
                               self._lower_xy])

    def contacts(self) -> GripperContacts:
        """The object's contacts with both plates, from MuJoCo's contact list."""
        m, d = self.model, self.data
        f6 = np.zeros(6)
        found = {self._upper_geom: [], self._lower_geom: []}
        for i in range(d.ncon):
            con = d.contact[i]
            g1, g2 = int(con.geom[0]), int(con.geom[1])
            other = g2 if g1 == self._object_geom else g1 if g2 == self._object_geom else None
            if other not in found:
                continue
            mujoco.mj_contactForce(m, d, i, f6)
            found[other].append((con.pos.copy(), f6[0], -con.dist))
        out = []
        for g in (self._upper_geom, self._lower_geom):
            items = found[g]
            if not items:
                out.append(PlateContact(np.full(3, np.nan), 0.0, 0.0, 0))
                continue
            pts = np.array([p for p, _, _ in items])
            fn = np.array([f for _, f, _ in items])
            w = fn if fn.sum() > 0 else np.ones_like(fn)
            out.append(PlateContact((w @ pts) / w.sum(), float(fn.sum()),
                                    float(max(p for _, _, p in items)), len(items)))
        return GripperContacts(*out)

    def wrench(self) -> Wrench:
        """The F/T reading: force the object applies to the upper plate and torque about s.

        World axes (the carriage only translates); ``force`` [3] (N), ``torque`` [3] (N·m),
        unbatched; stack readings for :meth:`ForceTorqueSensor.locate_contacts`.
        """
        reading = self.data.sensordata
        return Wrench(-reading[0:3].copy(), -reading[3:6].copy())

    def slip_velocity(self) -> SlipVelocity:
        """Instantaneous slip velocities at both contacts and spin rate (module notation).

        Raises:
            PhysicsDivergenceError: the object has lost a contact.
        """
        d = self.data
        c_up, c_lo = self._plate_points()
        if c_up is None or c_lo is None:
            raise PhysicsDivergenceError("MuJoCoGripper.slip_velocity: the object lost a contact")
        b = self._object_body
        o = d.xpos[b]
        omega = d.xmat[b].reshape(3, 3) @ d.qvel[6:9]
        v_o = d.qvel[3:6]
        axis = c_up - c_lo
        return SlipVelocity(
            (v_o + np.cross(omega, c_up - o) - d.qvel[0:3])[:2].copy(),
            (v_o + np.cross(omega, c_lo - o))[:2].copy(),
            float(omega @ axis) / float(np.linalg.norm(axis)),
        )

    @property
    def slip_since_reset(self) -> SlipStats:
        """Slip and spin integrated since the last reset (after its settling)."""
        return self._slip_total.freeze()
