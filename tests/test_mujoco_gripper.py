"""The MuJoCo gripper: model, rolling without slip or spin, F/T contact sensing, and agreement
with the analytic plate kinematics (docs/design.md §3.2, §3.6, §5.1).

Measured figures quoted in the tolerances come from these very runs (mujoco 4.0.1, CPU): a
sphere R = 30 mm at 5 N penetrates δ ≈ 47 µm at each plate; MuJoCo's contact point sits at
δ/2 inside the object, so the ball rolls on the lever arm 2R − δ and turns by v t/(2R − δ),
0.08 % more than v t/(2R).
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from rollrl.envs.mujoco_gripper import (  # noqa: E402
    ModelBuildError,
    MuJoCoGripper,
    MuJoCoGripperConfig,
    PhysicsDivergenceError,
)
from rollrl.errors import InvalidInputError, NonConvexSurfaceError  # noqa: E402
from rollrl.geometry import Ellipsoid, Sphere, StarSurface, SurfaceOfRevolution  # noqa: E402
from rollrl.geometry.so3 import cross, geodesic_angle, matrix_to_quat  # noqa: E402
from rollrl.kinematics.plates import Plates  # noqa: E402
from rollrl.sensing.ft_sensor import ForceTorqueSensor, Wrench  # noqa: E402

R_BALL = 0.03
ELLIPSOID_AXES = (0.035, 0.03, 0.022)
TILTED = np.array([0.9, 0.2, 0.3, 0.1]) / np.linalg.norm([0.9, 0.2, 0.3, 0.1])
DT = 0.05


def mesh_edge(mesh):
    """The longest edge of a triangle mesh (m)."""
    v = mesh.vertices[mesh.faces]
    return float(np.linalg.norm(v - np.roll(v, 1, axis=1), axis=-1).max())


def arc_velocities(T=2.0, speed=0.02, turn=1.5):
    """Plate velocity turning at ``turn`` rad/s: a curved path, [T/DT, 2] (m/s)."""
    t = np.arange(round(T / DT)) * DT
    return speed * np.stack([np.cos(turn * t), np.sin(turn * t)], axis=1)


def smooth_velocities(T=2.0, speed=0.02, seed=1):
    """Random smooth plate velocities: three sinusoids per axis, |v_i| ≤ speed, [T/DT, 2]."""
    rng = np.random.default_rng(seed)
    t = np.arange(round(T / DT)) * DT
    f = rng.uniform(0.3, 1.5, (2, 3))
    phase = rng.uniform(0, 2 * np.pi, (2, 3))
    a = rng.normal(size=(2, 3))
    u = np.stack([(a[i] * np.sin(2 * np.pi * f[i] * t[:, None] + phase[i])).sum(1)
                  for i in range(2)], axis=1)
    return speed * u / np.abs(u).max()


class NormalSpinPlates(Plates):
    """§3.2 with the no-spin law of soft-finger contacts, ω_z = 0, in place of ω·d = 0.

    No slip at both contacts fixes ω up to a rotation λ d̂ about the contact axis; ω_z = 0
    picks λ = −ω_z/d̂_z, and the lower contact still does not slip: ȯ = ω × (o − c_bot).
    """

    def rates(self, x, u):
        r = super().rates(x, u)
        dh = r["d"] / np.linalg.norm(r["d"], axis=-1, keepdims=True)
        omega = r["omega"] - (r["omega"][..., 2] / dh[..., 2])[..., None] * dh
        return {**r, "omega": omega, "odot": cross(omega, x[..., 9:12] - r["c_bot"])}


def analytic_start(gripper, system):
    """The analytic state at the MuJoCo gripper's pose, with the analytic width as the gap."""
    x = gripper.state()
    x[14] = system.width(x[None, :9].reshape(1, 3, 3))[0]
    return x


def roll(gripper, velocities):
    for u in velocities:
        gripper.step(u, DT)


def analytic_roll(system, x, velocities, substeps=2):
    for u in velocities:
        x = system.step(x, u, DT, substeps=substeps)[0]
    return x


def rolled_angle(system, x, velocities, substeps=2):
    """∫|ω| dt along the analytic rollout (rad): how much the object rolled, path-wise."""
    total = 0.0
    for u in velocities:
        total += float(np.linalg.norm(system.rates(x[None], u[None])["omega"])) * DT
        x = system.step(x, u, DT, substeps=substeps)[0]
    return total


def orientation_error(gripper, x):
    return float(geodesic_angle(gripper.orientation, matrix_to_quat(x[:9].reshape(3, 3))))


# -- the model ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("surface", "kind"),
    [
        (Sphere(R_BALL), mujoco.mjtGeom.mjGEOM_SPHERE),
        (Ellipsoid(ELLIPSOID_AXES), mujoco.mjtGeom.mjGEOM_ELLIPSOID),
        (SurfaceOfRevolution.egg(0.03, 0.2), mujoco.mjtGeom.mjGEOM_MESH),
    ],
    ids=["sphere", "ellipsoid", "egg-mesh"],
)
def test_model_builds_with_the_true_shape_touching_both_plates(surface, kind):
    g = MuJoCoGripper(surface)
    m = g.model
    gid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "object")
    assert m.geom_type[gid] == kind
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_MULTICCD  # one contact per plate
    assert m.nmocap == 0  # mocap plates do not roll objects
    plate = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "upper_plate")
    assert m.body_mass[plate] == 0.0  # nothing below the F/T site but the contact force
    assert g.object_mass > 0.05

    g.reset(TILTED, (0.01, -0.02))
    c = g.contacts()
    assert c.upper.count == 1 and c.lower.count == 1 and g.in_grasp
    # The settled grasp: 5 N on the upper contact, 5 N + weight on the lower one.
    assert c.upper.normal_force == pytest.approx(5.0, rel=1e-6)
    assert c.lower.normal_force == pytest.approx(5.0 + 9.81 * g.object_mass, rel=1e-3)
    assert 2e-5 < c.upper.penetration < 1e-4
    assert np.allclose(c.lower.point[:2], (0.01, -0.02), atol=5e-5)
    # The state layout of Plates: the pose matches the analytic initial state.
    x0 = Plates(surface).initial_state(TILTED, (0.01, -0.02))[0]
    x = g.state()
    assert x.shape == (17,)
    assert geodesic_angle(g.orientation, TILTED) < 1e-4
    # The upper plate is centred above the upper contact; a mesh's support point (a vertex of
    # its hull) is off the smooth surface's by up to an edge (1.2 mm here; measured 0.5 mm).
    tol = 1e-4 if g.mesh is None else mesh_edge(g.mesh)
    assert np.allclose(x[12:14], x0[12:14], atol=tol)
    if g.mesh is not None:  # the mesh is placed as authored: world vertices = R V + o
        Rg = g.data.geom_xmat[gid].reshape(3, 3)
        world = g.data.geom_xpos[gid] + m.mesh_vert[: m.mesh_vertnum[0]] @ Rg.T
        expected = g.mesh.vertices @ g.rotation.T + g.position
        # (MuJoCo stores mesh vertices in float32: 2e-9 m of rounding at 30 mm)
        assert np.abs(np.sort(world, axis=0) - np.sort(expected, axis=0)).max() < 1e-8
    # The F/T frame has the world's axes, its origin the centre of the plate's face.
    assert np.allclose(g.data.site_xmat[g._site], np.eye(3).ravel())
    assert np.allclose(g.sensor_origin, g.plate_position)


# -- rolling a sphere ---------------------------------------------------------------------------


def test_straight_motion_rolls_a_sphere_by_vt_over_2r_minus_penetration():
    g = MuJoCoGripper(Sphere(R_BALL))
    g.reset()
    o0, p0 = g.position, g.plate_position
    v, T = 0.02, 1.0
    stats = [g.step((v, 0.0), DT) for _ in range(round(T / DT))]
    c = g.contacts()
    delta = c.upper.penetration + c.lower.penetration
    theta = geodesic_angle(g.orientation, (1.0, 0.0, 0.0, 0.0))
    # Ideal v t/(2R) = 0.33333 rad.  MuJoCo's contact points lie δ/2 inside the ball at each
    # plate, so the lever arm is 2R − (δ_top + δ_bot)/2: measured 0.333594 rad, as predicted.
    assert v * T / (2 * R_BALL) == pytest.approx(1 / 3)
    assert theta == pytest.approx(v * T / (2 * R_BALL - delta / 2), abs=1e-6)  # measured 1.2e-7
    assert abs(theta - v * T / (2 * R_BALL)) > 1e-4  # the penetration effect is resolved
    # About +y (ω = (−v_y, v_x, 0)/(2R)), centre at v/2, plate on its path.
    q = g.orientation
    assert q[0] >= 0 and q[2] > 0 and abs(q[1]) < 1e-12 and abs(q[3]) < 1e-12
    assert g.position[0] - o0[0] == pytest.approx(v * T / 2, abs=2e-7)  # measured 1.0e-8 m
    assert g.plate_position[0] - p0[0] == pytest.approx(v * T, abs=1e-8)
    assert np.abs(g.plate_position[:2] - g.plate_reference).max() < 1e-8
    # Slip and spin: measured slip path 3e-17 m (top), 8e-9 m (bottom, including the start
    # transient); spin 0 to rounding.
    total = g.slip_since_reset
    assert total.duration == pytest.approx(T)
    assert total.lost_contact_steps == 0
    assert total.path[0] < 1e-9 and total.path[1] < 2e-7
    assert total.abs_spin < 1e-12
    assert sum(s.path[1] for s in stats) == pytest.approx(total.path[1])
    now = g.slip_velocity()
    assert np.abs(now.upper).max() < 1e-9 and np.abs(now.lower).max() < 1e-9
    assert abs(now.spin_rate) < 1e-12


def test_slip_integral_matches_the_pose_change_when_the_sphere_slides():
    # Slippery plates (μ = 0.002) and a fast plate: the ball slides.  For rotation about +y
    # only, the slip integrals follow from the state: slip_top = Δo_x + r Δθ − Δp_x and
    # slip_bottom = Δo_x − r Δθ, r the centre-to-contact distance (R − δ/2).
    cfg = MuJoCoGripperConfig(friction=(0.002, 0.005, 0.0001))
    g = MuJoCoGripper(Sphere(R_BALL), config=cfg)
    g.reset()
    o0, p0 = g.position, g.plate_position
    for _ in range(4):
        g.step((0.2, 0.0), DT)
    c = g.contacts()
    r = R_BALL - c.upper.penetration / 2
    dtheta = geodesic_angle(g.orientation, (1.0, 0.0, 0.0, 0.0))
    do, dp = g.position[0] - o0[0], g.plate_position[0] - p0[0]
    s = g.slip_since_reset
    assert -s.upper[0] > 0.01  # it really slid: 35 mm of the 40 mm plate travel
    assert s.upper[0] == pytest.approx(do + r * dtheta - dp, abs=2e-6)
    assert s.lower[0] == pytest.approx(do - r * dtheta, abs=2e-6)
    assert s.path[0] == pytest.approx(abs(s.upper[0]), rel=1e-3)


# -- F/T contact sensing ------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("surface", "q", "gravity"),
    [
        (Sphere(R_BALL), (1.0, 0.0, 0.0, 0.0), True),
        (Ellipsoid(ELLIPSOID_AXES), TILTED, False),
    ],
    ids=["sphere", "tilted-ellipsoid-weightless"],
)
def test_ft_wrench_axis_locates_the_mujoco_contacts(surface, q, gravity):
    g = MuJoCoGripper(surface, config=MuJoCoGripperConfig(object_gravity=gravity))
    g.reset(q, (0.01, -0.01))
    sensor = ForceTorqueSensor(threshold=0.01)
    errs, axis_dist = [], []
    for u in arc_velocities(T=1.0, speed=0.015)[::2]:
        g.step(u, DT)
        c, W = g.contacts(), g.wrench()
        est = sensor.locate_contacts(Wrench(W.force[None], W.torque[None]),
                                     g.sensor_origin[None], np.array([g.gap]))
        assert est.valid[0]
        F = W.force
        assert F[2] == pytest.approx(5.0, rel=1e-3)  # the grasp force, on the upper plate
        for k, (cp, z_face) in enumerate([(c.upper.point, g.gap), (c.lower.point, 0.0)]):
            # MuJoCo's contact point lies on the wrench axis ...
            r = cp - (g.sensor_origin + np.cross(F, W.torque) / (F @ F))
            axis_dist.append(np.linalg.norm(np.cross(r, F)) / np.linalg.norm(F))
            # ... δ/2 inside the object: slid along F onto the plate face it is the estimate.
            on_face = cp + (z_face - cp[2]) / F[2] * F
            errs.append(np.abs((est.upper, est.lower)[k][0] - on_face).max())
    # Measured: ≤ 0.45 µm (sphere with weight: its axis is vertical), ≤ 0.63 µm (ellipsoid).
    assert max(axis_dist) < 1e-6
    assert max(errs) < 1e-6


def test_object_weight_moves_the_wrench_axis_off_the_lower_contact():
    # Seed 000: c₂ lies on the axis only if the weight is negligible or known.  With the
    # weight of a 97 g ellipsoid the upper contact is still located within 1 µm (its force
    # acts there) but the lower one is millimetres off.
    g = MuJoCoGripper(Ellipsoid(ELLIPSOID_AXES))
    g.reset(TILTED, (0.0, 0.0))
    g.step((0.01, 0.0), DT)
    c, W = g.contacts(), g.wrench()
    est = ForceTorqueSensor(threshold=0.01).locate_contacts(
        Wrench(W.force[None], W.torque[None]), g.sensor_origin[None], np.array([g.gap]))
    on_face = c.upper.point + (g.gap - c.upper.point[2]) / W.force[2] * W.force
    assert np.abs(est.upper[0] - on_face).max() < 1e-6
    assert np.abs(est.lower[0, :2] - c.lower.point[:2]).max() > 5e-4  # measured 2.3 mm


# -- agreement with the analytic model ------------------------------------------------------------

# (surface, start orientation, tolerance on the orientation error per radian rolled, ∫|ω| dt).
# Measured on the arc / the random smooth motion (2 s at ≤ 20 mm/s, 0.43–0.67 rad rolled):
# - sphere: 5.3e-4/rad / 8.8e-5/rad: the lever arm 2R − δ (δ/2R = 7.8e-4, a bound: the net
#   rotation of a wandering path is smaller than its ∫|ω| dt);
# - ellipsoid (tilted): 6.3e-4 / 1.6e-4 per rad: penetration plus the residual spin about
#   the contact axis (2e-4–6e-4 rad of ∫|ω·d̂| dt);
# - egg (mesh, 10,242 vertices): 1.4e-3 / 2.1e-3 per rad: the facets (the same run with
#   40,962 vertices halves it);
# - star (mesh): 2.3e-3 / 6.0e-4 per rad: facets plus a residual spin of 3.6e-4 rad.
AGREEMENT = {
    "sphere": (lambda: Sphere(R_BALL), (1.0, 0.0, 0.0, 0.0), 1.2e-3),
    "ellipsoid": (lambda: Ellipsoid(ELLIPSOID_AXES), TILTED, 1.5e-3),
    "egg-mesh": (lambda: SurfaceOfRevolution.egg(0.03, 0.2), TILTED, 4e-3),
    "star-mesh": (StarSurface.random, TILTED, 6e-3),
}


# The star's analytic support solve is slow: its smooth motion is in the slow tier.
CASES = [(n, m) for n in AGREEMENT for m in ("arc", "smooth")]
CASES = [pytest.param(*c, marks=pytest.mark.slow) if c == ("star-mesh", "smooth") else c
         for c in CASES]


@pytest.mark.parametrize(("name", "motion"), CASES)
def test_same_plate_motion_gives_the_analytic_orientation(name, motion):
    make, q, rel_tol = AGREEMENT[name]
    surface = make()
    velocities = arc_velocities() if motion == "arc" else smooth_velocities()
    g = MuJoCoGripper(surface)
    g.reset(q, (0.0, 0.0))
    system = Plates(surface)
    x = analytic_start(g, system)
    roll(g, velocities)
    rolled = rolled_angle(system, x, velocities)
    x = analytic_roll(system, x, velocities)
    err = orientation_error(g, x)
    print(f"{name} {motion}: error {err:.3g} rad of {rolled:.3g} rad rolled "
          f"({err / rolled:.3g}/rad), centre {np.linalg.norm(g.position[:2] - x[9:11]):.3g} m, "
          f"slip path {g.slip_since_reset.path}, |spin| {g.slip_since_reset.abs_spin:.3g} rad")
    assert rolled > 0.4
    assert err < rel_tol * rolled, (err, rolled)
    # The object's centre agrees too (measured ≤ 4 µm).
    assert np.linalg.norm(g.position[:2] - x[9:11]) < 2e-5
    total = g.slip_since_reset
    assert total.lost_contact_steps == 0
    assert total.path.max() < 1e-5  # measured ≤ 4.6 µm of slip over 2 s
    assert total.abs_spin < 2e-3  # measured ≤ 5.7e-4 rad (ellipsoid), 3.6e-4 (star)


def test_soft_finger_contacts_follow_the_normal_spin_law_not_section_3_2():
    # spin_law "normal" (condim 4): torsional friction about e_z makes ω_z = 0, which for a
    # tilted contact axis is a different motion than §3.2's ω·d = 0.  Measured on the arc
    # (0.66 rad rolled): 0.158 rad away from Plates, 4.0e-4 rad from the ω_z = 0 law, spin
    # ∫ω·d̂ dt = 0.167 rad; at the end ω_z = 5e-7 rad/s against ω·d̂ = 0.028 rad/s.
    surface = Ellipsoid(ELLIPSOID_AXES)
    velocities = arc_velocities()
    g = MuJoCoGripper(surface, config=MuJoCoGripperConfig(spin_law="normal"))
    assert g.model.geom_condim[g._object_geom] == 4
    g.reset(TILTED, (0.0, 0.0))
    x = analytic_start(g, Plates(surface))
    roll(g, velocities)
    rolled = float(geodesic_angle(g.orientation, TILTED))
    assert orientation_error(g, analytic_roll(Plates(surface), x, velocities)) > 0.1
    assert orientation_error(g, analytic_roll(NormalSpinPlates(surface), x, velocities)) < (
        1.5e-3 * rolled
    )
    assert g.slip_since_reset.spin > 0.1
    omega = g.data.xmat[g._object_body].reshape(3, 3) @ g.data.qvel[6:9]
    assert abs(omega[2]) < 1e-5 and abs(g.slip_velocity().spin_rate) > 0.01


# -- determinism, pickling, bad input -------------------------------------------------------------


def test_same_inputs_give_identical_rollouts_and_pickling_keeps_the_state():
    a, b = MuJoCoGripper(Ellipsoid(ELLIPSOID_AXES)), MuJoCoGripper(Ellipsoid(ELLIPSOID_AXES))
    for g in (a, b):
        g.reset(TILTED, (0.0, 0.01))
    velocities = smooth_velocities(T=0.3)
    for u in velocities[:3]:
        a.step(u, DT)
        b.step(u, DT)
    c = pickle.loads(pickle.dumps(a))
    for u in velocities[3:]:
        a.step(u, DT)
        b.step(u, DT)
        c.step(u, DT)
    assert np.array_equal(a.data.qpos, b.data.qpos)
    assert np.array_equal(a.data.qpos, c.data.qpos)


def test_bad_input_raises_named_errors():
    g = MuJoCoGripper(Sphere(R_BALL))
    with pytest.raises(InvalidInputError, match="reset"):
        g.step((0.01, 0.0), DT)
    g.reset()
    with pytest.raises(InvalidInputError, match=r"plate_velocity.*non-finite"):
        g.step((np.nan, 0.0), DT)
    with pytest.raises(InvalidInputError, match=r"plate_velocity must be \(v_x, v_y\) \[2\]"):
        g.step((0.01, 0.0, 0.0), DT)
    with pytest.raises(InvalidInputError, match="whole multiple"):
        g.step((0.01, 0.0), 0.0505)
    with pytest.raises(InvalidInputError, match="dt"):
        g.step((0.01, 0.0), -0.05)
    with pytest.raises(InvalidInputError, match="orientation"):
        g.reset((1.0, 0.0, 0.0))
    with pytest.raises(InvalidInputError, match="non-zero quaternion"):
        g.reset((0.0, 0.0, 0.0, 0.0))
    with pytest.raises(InvalidInputError, match="position_xy"):
        g.reset((1.0, 0.0, 0.0, 0.0), (0.5, 0.0))
    for bad in (0.0, -5.0, np.nan, "strong"):
        with pytest.raises(InvalidInputError, match="grasp_force"):
            MuJoCoGripper(Sphere(R_BALL), grasp_force=bad)
    with pytest.raises(InvalidInputError, match="timestep"):
        MuJoCoGripper(Sphere(R_BALL), timestep=0.01)  # > solref time constant / 2
    with pytest.raises(InvalidInputError, match="surface must be a rollrl Surface"):
        MuJoCoGripper("sphere")
    with pytest.raises(InvalidInputError, match="condim"):
        MuJoCoGripperConfig(condim=5)
    with pytest.raises(InvalidInputError, match='spin_law "axis" needs condim 3'):
        MuJoCoGripperConfig(condim=4)
    with pytest.raises(InvalidInputError, match="friction"):
        MuJoCoGripperConfig(friction=(1.0, 0.005))
    with pytest.raises(InvalidInputError, match="integrator"):
        MuJoCoGripperConfig(integrator="Verlet")
    # A dented star (not convex): MuJoCo would roll its convex hull, so it is refused.
    dented = StarSurface.from_function(
        lambda u, v: 0.03 * (1 + 0.3 * np.cos(v) ** 8 * np.cos(4 * u)), 12)
    assert not dented.is_convex
    with pytest.raises(NonConvexSurfaceError):
        MuJoCoGripper(dented)
    # A plate velocity the physics cannot follow: the object is flung off (a state, not an
    # error), or MuJoCo diverges, which its auto-reset would hide: a named error instead.
    g.reset()
    lost = g.step((1e3, 0.0), DT)
    assert lost.lost_contact_steps > 40 and not g.in_grasp
    g.reset()
    warnings = []  # MuJoCo's own warning, caught here instead of its MUJOCO_LOG.TXT in the cwd
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(warnings.append)
    try:
        with pytest.raises(PhysicsDivergenceError, match="diverged"):
            g.step((1e9, 0.0), DT)
    finally:
        mujoco.set_mju_user_warning(previous)
    assert any("QACC" in w for w in warnings)
    with pytest.raises(InvalidInputError, match="reset"):
        g.step((0.01, 0.0), DT)
    # MuJoCo itself refusing the model: the error quotes MuJoCo and carries the MJCF.
    with pytest.raises(ModelBuildError, match="mass and inertia") as info:
        MuJoCoGripper(Sphere(R_BALL), config=MuJoCoGripperConfig(object_density=1e-30))
    assert "<mujoco" in info.value.xml
