"""Quasi-static plate forces and the friction cone along rolling plans (seed 002 §2.1.4–2.1.5)."""

import numpy as np
import pytest

from rollrl.dynamics import (
    GraspSpec,
    contact_axis_ratio,
    friction_report,
    plate_contact_forces,
    plate_contacts,
)
from rollrl.errors import InvalidInputError
from rollrl.geometry import Ellipsoid
from rollrl.geometry.so3 import quat_to_matrix, random_rotations
from rollrl.kinematics.plates import PlateBall, Plates
from rollrl.planning import (
    ContinuationConfig,
    ContinuationPlanner,
    EndpointMap,
    FourierBasis,
    OrientationGoal,
    plan_friction_margin,
    plan_friction_report,
)
from rollrl.sensing.ft_sensor import squeeze_force

AXES = np.array([0.04, 0.03, 0.02])


def _independent_axis(R):
    """d/|d| of an ellipsoid diag(a²) at orientation R, by hand: the support points
    ±W n/√(nᵀWn), n = Rᵀe_z, W = diag(a²), so d ∝ R W Rᵀ e_z."""
    return (R @ np.diag(AXES**2) @ R.T)[:, 2]


def test_ball_plan_has_zero_tangential_force():
    ball = PlateBall(0.03)
    em = EndpointMap(ball, FourierBasis(2, 3, 1.0), n_steps=40)
    grasp = GraspSpec(grasp_force=5.0, mu=0.4, mass=0.1)
    planner = ContinuationPlanner(em, grasp=grasp)
    x0 = ball.initial_state()
    plan = planner.plan(x0, OrientationGoal(random_rotations(1, np.random.default_rng(3))[0]))
    assert plan.success, plan.reason
    rep = plan_friction_margin(plan, ball, x0, grasp_force=5.0, mu=0.4, mass=0.1)
    # For the ball d is vertical: tangential/normal = |d_xy|/d_z = 0 at both plates.
    assert rep.max_ratio < 1e-12 and rep.min_margin == pytest.approx(0.4) and rep.feasible
    # With its weight the two normal forces differ: f_g above, f_g + m g below.
    np.testing.assert_allclose(rep.normal_top, 5.0)
    np.testing.assert_allclose(rep.normal_bot, 5.0 + 0.1 * 9.81)
    assert plan.diagnostics["friction_margin"] == pytest.approx(0.4)
    assert plan.diagnostics["friction_feasible"] == 1.0
    assert np.abs(plan.trajectory[:, 9:11]).max() > 1e-3  # the ball did roll


def test_tilted_ellipsoid_ratio_against_the_closed_form():
    _, b, c = AXES
    plates = Plates(Ellipsoid(AXES))
    alpha = np.linspace(0.0, 1.4, 8)
    q = np.stack([np.cos(alpha / 2), np.sin(alpha / 2), 0 * alpha, 0 * alpha], -1)
    x = plates.initial_state(q)
    rep = friction_report(plates, x, GraspSpec(5.0, 0.3))
    # Tilted about x by α the contact line leans: |d_y|/d_z = |(b² − c²) sin α cos α| /
    # (b² sin² α + c² cos² α), zero upright and lying flat.
    closed = np.abs((b * b - c * c) * np.sin(alpha) * np.cos(alpha)) / (
        b * b * np.sin(alpha) ** 2 + c * c * np.cos(alpha) ** 2)
    np.testing.assert_allclose(rep.ratio_top, closed, atol=1e-9)
    np.testing.assert_allclose(rep.ratio_bot, closed, atol=1e-9)
    assert closed.max() > 0.3 and rep.feasible is False  # tilting makes the ratio non-zero
    np.testing.assert_allclose(rep.margin, 0.3 - closed, atol=1e-9)
    assert rep.worst_step == int(np.argmax(closed))
    # The force on the upper plate is the two-force body's of the F/T sensing.
    c_top, c_bot = plate_contacts(plates, x)
    np.testing.assert_allclose(-rep.force_top, squeeze_force(c_top, c_bot, 5.0), atol=1e-12)
    np.testing.assert_allclose(rep.force_bot, -rep.force_top, atol=1e-12)


def test_random_orientations_with_gravity_against_an_independent_computation():
    plates = Plates(Ellipsoid(AXES))
    R = random_rotations(6, np.random.default_rng(5))
    from rollrl.geometry.so3 import matrix_to_quat

    x = plates.initial_state(matrix_to_quat(R))
    fg, m, g = 3.0, 0.2, 9.81
    rep = friction_report(plates, x, GraspSpec(fg, 0.5, mass=m, gravity=g))
    for i in range(6):
        dh = _independent_axis(R[i])
        ratio = np.hypot(dh[0], dh[1]) / dh[2]
        # Centre of mass at the centre, half way along the contact axis (t = ½):
        t = 0.5
        np.testing.assert_allclose(rep.ratio_top[i], (fg + t * m * g) * ratio / fg, rtol=1e-8)
        np.testing.assert_allclose(rep.ratio_bot[i], (fg + t * m * g) * ratio / (fg + m * g),
                                   rtol=1e-8)
    assert np.abs(rep.axis_moment).max() < 1e-15
    # Equilibrium of forces and moments (about the lower contact).
    c_top, c_bot = plate_contacts(plates, x)
    W = np.array([0.0, 0.0, -m * g])
    np.testing.assert_allclose(rep.force_top + rep.force_bot + W, 0.0, atol=1e-12)
    mom = np.cross(c_top - c_bot, rep.force_top) + np.cross(x[:, 9:12] - c_bot, W)
    np.testing.assert_allclose(mom, 0.0, atol=1e-13)


def test_off_axis_centre_of_mass_reports_the_unbalanced_moment():
    plates = Plates(Ellipsoid(AXES))
    q = np.array([np.cos(0.3), np.sin(0.3), 0.0, 0.0])
    x = plates.initial_state(q)
    com = (0.01, 0.0, 0.005)
    rep = friction_report(plates, x, GraspSpec(3.0, 0.5, mass=0.2, com=com))
    c_top, c_bot = plate_contacts(plates, x)
    R = x[0, :9].reshape(3, 3)
    e = x[0, 9:12] + R @ np.array(com) - c_bot[0]
    d = (c_top - c_bot)[0]
    expected = np.cross(e, [0.0, 0.0, -0.2 * 9.81]) @ d / np.linalg.norm(d)
    np.testing.assert_allclose(rep.axis_moment[0], expected, rtol=1e-12)
    assert abs(expected) > 1e-4
    # The remaining balance still holds off the axis direction.
    F_top, _, _ = plate_contact_forces(c_top, c_bot, 3.0, 0.2 * 9.81, e[None] + c_bot)
    assert F_top[0, 2] == pytest.approx(-3.0)


def test_ellipsoid_plan_report_matches_states_and_execution():
    plates = Plates(Ellipsoid(AXES))
    em = EndpointMap(plates, FourierBasis(2, 2, 1.0), n_steps=20)
    planner = ContinuationPlanner(em, ContinuationConfig(tol=1e-4),
                                  grasp=GraspSpec(5.0, 0.3, mass=0.05))
    x0 = plates.initial_state()
    goal = OrientationGoal(quat_to_matrix(np.array([np.cos(0.3), 0.0, np.sin(0.3), 0.0])))
    plan = planner.plan(x0, goal)
    assert plan.success, plan.reason
    rep = plan_friction_report(plan, plates, None, GraspSpec(5.0, 0.3, mass=0.05))
    assert plan.diagnostics["friction_margin"] == pytest.approx(rep.min_margin)
    # Per state against the independent axis, and against re-executing the plan.
    for k, xk in enumerate(plan.trajectory):
        dh = _independent_axis(xk[:9].reshape(3, 3))
        r = np.hypot(dh[0], dh[1]) / dh[2] * (5.0 + 0.5 * 0.05 * 9.81) / 5.0
        assert rep.ratio_top[k] == pytest.approx(r, rel=1e-7, abs=1e-10)
    executed = plan_friction_report(plan, plates, x0, GraspSpec(5.0, 0.3, mass=0.05))
    np.testing.assert_allclose(executed.margin, rep.margin, atol=1e-9)
    assert rep.max_ratio > 0.1  # rolling an ellipsoid tilts it


def test_planner_enforces_the_cone():
    plates = Plates(Ellipsoid(AXES))
    em = EndpointMap(plates, FourierBasis(2, 2, 1.0), n_steps=20)
    x0 = plates.initial_state()
    goal = OrientationGoal(quat_to_matrix(np.array([np.cos(0.3), 0.0, np.sin(0.3), 0.0])))
    cfg = ContinuationConfig(tol=1e-4, restarts=1)
    # μ = 0.02: rolling the ellipsoid needs more, so every path is rejected, with the reason.
    tight = ContinuationPlanner(em, cfg, grasp=GraspSpec(5.0, 0.02, enforce=True)).plan(x0, goal)
    assert not tight.success and "friction cone violated" in tight.reason
    assert tight.diagnostics["friction_margin"] < 0
    # μ = 1: the same planner succeeds and reports a positive margin.
    loose = ContinuationPlanner(em, cfg, grasp=GraspSpec(5.0, 1.0, enforce=True)).plan(x0, goal)
    assert loose.success and loose.diagnostics["friction_margin"] > 0


def _yaw_task(mu, **config):
    """A turn of 1 rad about the plates' normal (loops: the ratio is 0 at both ends and 0.72 at
    its peak on the plain plan) with the cone μ enforced, without restarts."""
    plates = Plates(Ellipsoid(AXES))
    em = EndpointMap(plates, FourierBasis(2, 2, 1.0), n_steps=20)
    x0 = plates.initial_state()
    goal = OrientationGoal(quat_to_matrix(np.array([np.cos(0.5), 0.0, 0.0, np.sin(0.5)])))
    grasp = GraspSpec(5.0, mu, mass=0.1, enforce=True)
    cfg = ContinuationConfig(tol=1e-4, restarts=0, **config)
    return ContinuationPlanner(em, cfg, grasp=grasp).plan(x0, goal), plates, x0, grasp, goal


def test_planner_repairs_a_plan_that_leaves_the_cone():
    """The null-space repair moves a converged plan inside the cone, the goal still reached.

    Checked independently: the plan's controls executed afresh from x₀ (``plan_friction_report``
    with x₀) stay inside μ, and the endpoint's error is within the tolerance.  Without the
    repair the same plan is refused at its peak ratio.
    """
    mu = 0.5
    plain, *_ = _yaw_task(mu, friction_iters=0)
    assert not plain.success and "friction cone violated" in plain.reason
    peak = plain.diagnostics["friction_ratio_max"]
    assert peak > 1.3 * mu  # the plain plan is far outside
    plan, plates, x0, grasp, goal = _yaw_task(mu)
    assert plan.success, plan.reason
    assert plan.diagnostics["friction_steps"] >= 1
    executed = plan_friction_report(plan, plates, x0, grasp)
    assert executed.feasible and executed.max_ratio <= mu
    x = np.atleast_2d(x0)
    for u, n in zip(plan.controls, plan.substeps, strict=True):
        x = plates.step(x, u[None], plan.dt, int(n))
    assert goal.errors(plates, x)["orientation_error"][0] < 1e-4
    # Unbounded, the repair speeds the plates up (0.14 → 0.55 m/s here); with the plates' speed
    # bound among its rows it finds a plan inside both.
    assert np.abs(plan.controls).max() > 0.3
    bounded, *_ = _yaw_task(mu, max_speed=0.2)
    assert bounded.success, bounded.reason
    assert np.abs(bounded.controls).max() <= 0.2
    assert bounded.diagnostics["friction_ratio_max"] <= mu
    # μ = 0.3 is out of the repair's reach here: refused, and the plan returned is the least
    # outside the cone it found (below the plain plan's peak), still converged on the goal.
    tight, *_ = _yaw_task(0.3)
    assert not tight.success and "least outside of 1 attempts" in tight.reason
    assert 0.3 < tight.diagnostics["friction_ratio_max"] < peak - 0.1
    assert tight.diagnostics["residual"] < 1e-4


def test_bad_grasps_are_rejected():
    for mu in (0.0, -0.5, np.nan):
        with pytest.raises(InvalidInputError, match="friction coefficient"):
            GraspSpec(5.0, mu)
    with pytest.raises(InvalidInputError):
        GraspSpec(0.0, 0.5)
    for bad in ({"friction_iters": -1}, {"friction_target": 0.0}, {"friction_target": 1.5},
                {"max_speed": 0.0}):
        with pytest.raises(InvalidInputError, match=next(iter(bad))):
            ContinuationConfig(**bad)
    with pytest.raises(InvalidInputError, match="contacts are lost"):
        plate_contact_forces(np.array([[0, 0, 0.04]]), np.zeros((1, 3)), -1.0)
    with pytest.raises(InvalidInputError, match="above"):
        contact_axis_ratio(np.zeros(3), np.array([0.0, 0.0, 0.01]))
    from rollrl.geometry import Sphere
    from rollrl.kinematics.montana import MontanaContact

    with pytest.raises(InvalidInputError, match="plates model"):
        ContinuationPlanner(EndpointMap(MontanaContact(Sphere(0.03), Sphere(0.05)),
                                        FourierBasis(2, 1, 1.0)), grasp=GraspSpec())


def test_envs_report_the_friction_ratio_in_info():
    import gymnasium as gym

    import rollrl  # noqa: F401  (registers the envs)

    env = gym.make("rollrl/PlateBall-v0")
    _, info = env.reset(seed=0)
    for _ in range(5):
        *_, info = env.step(np.array([0.5, -0.3], dtype=np.float32))
    assert info["friction_ratio"] == pytest.approx(0.0, abs=1e-12)  # a ball: d is vertical
    env = gym.make("rollrl/PlateRoll-v0")
    env.reset(seed=1)
    ratios = []
    for _ in range(10):
        *_, info = env.step(np.array([0.8, 0.4], dtype=np.float32))
        c_top, c_bot = env.unwrapped.core.physics.contacts()
        np.testing.assert_allclose(info["friction_ratio"], contact_axis_ratio(c_top, c_bot)[0])
        ratios.append(float(info["friction_ratio"]))
    assert max(ratios) > 1e-3  # the training shapes are not balls: tilting shows
