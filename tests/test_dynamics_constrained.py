"""Constrained dynamics of the arm in contact (seed 001 eqs. 16–23) and the on-line controller."""

import numpy as np
import pytest

from rollrl.dynamics import (
    Circle,
    ContactController,
    ContactSensors,
    DiskEffector,
    Ellipse,
    Line,
    PlanarContactDynamics,
    SineBump,
    TactileNoise,
    ThreeLinkArm,
)
from rollrl.errors import InvalidInputError, SingularConfigurationError
from rollrl.geometry.planar_curves import rot90

ARM = ThreeLinkArm(base=(0.0, 0.6))
EFF = DiskEffector(0.05, center=(0.01, -0.005))


def _rk4(dyn, q, qd, U, h):
    """One classical RK4 step of the constrained dynamics (h may be negative)."""

    def f(y):
        return np.concatenate([y[3:], dyn.solve(y[:3], y[3:], U).qdd])

    y = np.concatenate([q, qd])
    k1 = f(y)
    k2 = f(y + 0.5 * h * k1)
    k3 = f(y + 0.5 * h * k2)
    k4 = f(y + h * k3)
    y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return y[:3], y[3:]


def test_rolling_disk_on_a_line_matches_the_closed_form_multipliers():
    # Massless links: the arm only transmits a force P at A and a torque τ to the effector
    # (mass m, inertia I), [P; τ] = J⁻ᵀ C U.  A disk rolling on the floor y = 0 (T = (−1, 0)):
    # m ẍ = P_x − λ, 0 = P_y − m g + γ, I θ̈ = τ − ρλ, ẋ = −ρ θ̇, so
    # ẍ = (P_x − τ/ρ)/(m + I/ρ²), γ = m g − P_y, λ = (τ + I ẍ/ρ)/ρ.
    m, I, rho, g = 0.7, 8e-4, 0.05, 9.81
    arm = ThreeLinkArm(m1=0.0, m2=0.0, m3=m, I3=I, base=(0.0, 0.6), gravity=g)
    dyn = PlanarContactDynamics(arm, Line(), DiskEffector(rho), "roll", mu=1.0)
    rng = np.random.default_rng(4)
    for x0, v in ((-0.2, 0.1), (0.15, -0.3), (0.0, 0.0)):
        q, qd = dyn.place(x0, 0.3, speed=v)
        U = rng.normal(size=3)
        sol = dyn.solve(q, qd, U)
        Pt = np.linalg.solve(arm.pose_jacobian(q).T, arm.input_matrix @ U)
        P, tau = Pt[:2], Pt[2]
        xdd = (P[0] - tau / rho) / (m + I / rho**2)
        np.testing.assert_allclose(sol.gamma, m * g - P[1], rtol=1e-10)
        np.testing.assert_allclose(sol.lam, (tau + I * xdd / rho) / rho, rtol=1e-10, atol=1e-12)
        acc = arm.jacobian(q) @ sol.qdd + arm.jacobian_rate(q, qd)
        np.testing.assert_allclose(acc, [xdd, 0.0], atol=1e-10)
        np.testing.assert_allclose(sol.qdd[2], -xdd / rho, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("mode", ["roll", "glide"])
def test_constraint_forces_against_finite_differences(mode):
    # The accelerations of a finely integrated motion, put into the unconstrained equations of
    # motion, must be produced by exactly the multipliers the solver returned, and the
    # constraint must hold to second order along the motion.
    curve = Ellipse(0.3, 0.2, angle=0.1)
    dyn = PlanarContactDynamics(ARM, curve, EFF, mode, mu=0.4)
    q, qd = dyn.place(2.2, 0.2, speed=-0.25)
    ctrl = ContactController(ARM, EFF, mode, -0.25, 3.0)
    sol0 = dyn.solve(q, qd, np.zeros(3))
    m = ContactSensors().measure(0.0, q, qd, sol0, np.zeros(3))
    U = ctrl(m) + np.array([0.3, -0.2, 0.02])  # torques near the contact-keeping ones
    sol = dyn.solve(q, qd, U)
    h = 5e-5
    qp, qdp = _rk4(dyn, q, qd, U, h)
    qm, qdm = _rk4(dyn, q, qd, U, -h)
    qdd_fd = (qdp - qdm) / (2 * h)
    np.testing.assert_allclose(qdd_fd, sol.qdd, rtol=1e-6, atol=1e-6)
    # Multipliers from the unconstrained equations: a_nᵀγ + a_tᵀλ = M q̈ + h + G − C U.
    res = ARM.mass_matrix(q) @ qdd_fd + ARM.coriolis(q, qd) + ARM.gravity_torque(q) - (
        ARM.input_matrix @ U)
    g = sol.geometry
    a_n = g.normal @ g.Jc
    a_t = g.tangent @ g.Jc - EFF.radius * np.array([0.0, 0.0, 1.0])
    f, *_ = np.linalg.lstsq(np.stack([a_n, a_t]).T, res, rcond=None)
    np.testing.assert_allclose(f, [sol.gamma, sol.lam], rtol=1e-5, atol=1e-5)
    assert np.linalg.norm(np.stack([a_n, a_t]).T @ f - res) < 1e-5  # in the constraint span
    if mode == "glide":
        np.testing.assert_allclose(sol.lam, -0.4 * np.sign(sol.slip_rate) * sol.gamma, rtol=1e-6)
    # φ_n(t) = 0 to second order: its second difference vanishes (the curvature term matters:
    # dropping it leaves φ̈ ≈ κ v² ≈ 0.2 m/s²).
    gaps = [dyn.geometry(x).gap for x in (qm, q, qp)]
    assert abs((gaps[0] - 2 * gaps[1] + gaps[2]) / h**2) < 1e-5


def test_long_rolling_run_conserves_the_constraints_and_the_energy_balance():
    # Rolling back and forth on the outside of an ellipse under the controller: with
    # Baumgarte stabilization (α = 5 1/s) the drift stays at the integrator's level.
    curve = Ellipse(0.3, 0.2, angle=0.1)
    dyn = PlanarContactDynamics(ARM, curve, EFF, "roll", mu=0.5)
    q0, qd0 = dyn.place(2.2, 0.0, speed=-0.15)
    ctrl = ContactController(ARM, EFF, "roll", lambda t: -0.15 * np.cos(0.8 * t), 2.0)
    sim = dyn.simulate(q0, qd0, ctrl, 5.0, dt=2e-3)
    assert sim.ok, sim.reason
    assert np.abs(sim.gap).max() < 1e-10  # holonomic drift (m)
    assert np.abs(sim.slip_rate).max() < 1e-10  # rolling drift (m/s)
    assert np.abs(dyn.rolling_slip(sim)).max() < 1e-10  # ρΔθ = Δs + ρΔφ_U, integrated (m)
    # Rolling constraint forces do no work: ΔE = ∫ q̇ᵀ C U dt (U held over each period).
    C = ARM.input_matrix
    work = np.concatenate([[0.0], np.cumsum([
        0.5 * (sim.qd[k] + sim.qd[k + 1]) @ C @ sim.U[k] * (sim.t[k + 1] - sim.t[k])
        for k in range(sim.t.size - 1)])])  # fmt: skip
    dE = sim.energy - sim.energy[0]
    assert np.abs(dE).max() > 1.0  # a real exchange of energy (J) ...
    assert np.abs(dE - work).max() < 2e-4  # ... balanced to the trapezoid rule's error
    # The kinematics of rolling hold along the run: θ̇₃ = v (1/ρ_e + κ_u), v = ds/dt.
    s = curve.arc_length(float(sim.curve_param[0]), sim.curve_param)
    v = np.gradient(s, sim.t)
    np.testing.assert_allclose(sim.qd[1:-1, 2], v[1:-1] * (1 / EFF.radius + sim.curvature[1:-1]),
                               atol=2e-3)
    # The controller held the normal force and the middle of the friction cone.
    assert np.abs(sim.gamma[100:] - 2.0).max() < 0.05
    assert np.all(sim.cone_margin > 0.9)


@pytest.mark.slow
def test_baumgarte_keeps_the_drift_bounded_over_a_long_run():
    def run(alpha):
        dyn = PlanarContactDynamics(ARM, Circle(0.2), EFF, "roll", mu=0.5, baumgarte=alpha)
        q0, qd0 = dyn.place(2.0, 0.0, speed=-0.15)
        ctrl = ContactController(ARM, EFF, "roll", lambda t: -0.15 * np.cos(0.6 * t), 2.0)
        sim = dyn.simulate(q0, qd0, ctrl, 20.0, dt=2e-3)
        assert sim.ok, sim.reason
        early, late = sim.t <= 2.0, sim.t >= 18.0
        return np.abs(sim.gap[early]).max(), np.abs(sim.gap[late]).max()

    e5, l5 = run(5.0)
    e0, l0 = run(0.0)
    assert l5 < 1e-11 and l5 < 3 * e5  # bounded with stabilization
    assert l0 > 10 * e0 and l0 > 10 * l5  # it grows without


def test_gliding_controller_keeps_the_contact_point_on_the_effector():
    curve = Circle(0.2)
    dyn = PlanarContactDynamics(ARM, curve, EFF, "glide", mu=0.3)
    q0, qd0 = dyn.place(2.0, 0.0, speed=-0.1)
    # κ̂ from an oracle here (the speed it regulates is the contact's only when κ̂ = κ_u).
    ctrl = ContactController(ARM, EFF, "glide", -0.1, 2.0, curvature=lambda m: 1 / 0.2)
    sim = dyn.simulate(q0, qd0, ctrl, 2.0, dt=2e-3)
    assert sim.ok, sim.reason
    # Body-frame direction of the contact stays where it started (the same point glides) and
    # the attitude turns at θ̇₃ = v/ρ_u (eq. 8).
    ang = np.unwrap(np.arctan2(-sim.normal[:, 1], -sim.normal[:, 0]) - sim.q[:, 2])
    assert np.abs(ang - ang[0]).max() < 0.05  # the transient, before the integral catches up
    assert np.abs(ang[500:] - ang[0]).max() < 2e-3  # t ≥ 1 s
    np.testing.assert_allclose(sim.slip_rate[200:], -0.1, atol=2e-3)
    np.testing.assert_allclose(sim.qd[200:, 2], -0.1 / 0.2, atol=0.02)
    # Kinetic friction opposes the sliding: λ = −μ γ sgn(ψ).
    np.testing.assert_allclose(sim.lam, 0.3 * sim.gamma, rtol=1e-6)


def test_controller_with_noisy_sensors_keeps_contact():
    curve = SineBump(0.02, 0.4, x_range=(-0.6, 0.6))
    dyn = PlanarContactDynamics(ARM, curve, EFF, "roll", mu=0.5)
    q0, qd0 = dyn.place(-0.2, 0.0, speed=-0.1)
    noise = TactileNoise(q_std=1e-4, qd_std=1e-3, force_std=0.02, normal_std=0.01)
    ctrl = ContactController(ARM, EFF, "roll", -0.1, 2.0)
    sim = dyn.simulate(q0, qd0, ctrl, 3.0, dt=2e-3, sensors=ContactSensors(noise, seed=3))
    assert sim.ok, sim.reason
    assert sim.contact[-1, 0] > 0.05  # it travelled along the bump
    assert sim.gamma.min() > 1.0 and np.all(sim.cone_margin > 0)


# -- diagnosed stops ------------------------------------------------------------------------------
def test_loss_of_contact_is_a_diagnosed_stop():
    dyn = PlanarContactDynamics(ARM, Line(), EFF, "roll", mu=0.5)
    q0, qd0 = dyn.place(-0.1, 0.0)

    def lift(m):  # compensate gravity and pull the effector up by 5 N
        return ARM.torques(m.q, m.qd, np.zeros(3), external=-ARM.jacobian(m.q).T @ [0.0, 5.0])

    sim = dyn.simulate(q0, qd0, lift, 1.0)
    assert sim.status == "contact_lost" and sim.t_stop == 0.0 and "γ = " in sim.reason
    assert np.all(np.isfinite(sim.gamma))


def test_slip_is_a_diagnosed_stop():
    dyn = PlanarContactDynamics(ARM, Line(), EFF, "roll", mu=0.1)
    q0, qd0 = dyn.place(-0.1, 0.0)

    def push(m):  # press down by 2 N and push sideways by 1 N: |λ|/γ ≈ 0.5 > μ
        return ARM.torques(m.q, m.qd, np.zeros(3), external=-ARM.jacobian(m.q).T @ [1.0, -2.0])

    sim = dyn.simulate(q0, qd0, push, 1.0)
    assert sim.status == "slip" and "friction cone" in sim.reason and sim.t_stop == 0.0


def test_singular_arm_and_unfollowable_curvature_are_diagnosed():
    far = PlanarContactDynamics(ARM, Line((0.0, -0.5)), EFF, "roll", mu=0.5)
    with pytest.raises(SingularConfigurationError, match="out of reach"):
        far.place(0.95, 0.0)
    # Rolling towards the edge of the workspace: a diagnosed stop with the time, no NaN.
    dyn = PlanarContactDynamics(ARM, Line((0.0, -0.3)), EFF, "roll", mu=0.8)
    q0, qd0 = dyn.place(-0.4, 0.0, elbow=-1)
    ctrl = ContactController(ARM, EFF, "roll", 0.3, 2.0)  # towards −x, away from the base
    sim = dyn.simulate(q0, qd0, ctrl, 3.0, dt=2e-3)
    assert sim.status in ("singular", "contact_lost") and 0 < sim.t_stop < 3.0, sim.reason
    assert np.all(np.isfinite(sim.q)) and np.all(np.isfinite(sim.gamma))
    # Starting with links 1 and 2 aligned: "singular" at t = 0.
    q0 = np.array([-1.2, -1.2, 0.0])
    floor = Line((0.0, float(ARM.effector_position(q0)[1]) - 0.05))
    dyn = PlanarContactDynamics(ARM, floor, DiskEffector(0.05), "roll", mu=0.8)
    sim = dyn.simulate(q0, np.zeros(3), lambda m: np.zeros(3), 1.0)
    assert sim.status == "singular" and sim.t_stop == 0.0 and "aligned" in sim.reason
    # A trough tighter than the disk: the contact cannot pass it.
    bump = SineBump(0.05, 0.3, x_range=(-0.5, 0.5))
    dyn = PlanarContactDynamics(ARM, bump, DiskEffector(0.05), "roll", mu=0.8)
    q0, qd0 = dyn.place(0.07, 0.0, speed=-0.1)
    sim = dyn.simulate(q0, qd0, ContactController(ARM, DiskEffector(0.05), "roll", -0.1, 2.0),
                       3.0, dt=2e-3)
    assert sim.status == "curvature" and 0.5 < sim.t_stop < 3.0 and "tighter" in sim.reason
    with pytest.raises(SingularConfigurationError, match="cannot touch"):
        dyn.place(0.225, 0.0)  # the trough itself


def test_bad_friction_coefficients_are_rejected():
    for mu in (0.0, -0.1, np.nan):
        with pytest.raises(InvalidInputError, match="friction coefficient"):
            PlanarContactDynamics(ARM, Line(), EFF, "roll", mu=mu)
    with pytest.raises(InvalidInputError, match="friction coefficient"):
        PlanarContactDynamics(ARM, Line(), EFF, "glide", mu=-0.1)
    PlanarContactDynamics(ARM, Line(), EFF, "glide", mu=0.0)  # frictionless gliding (eq. 17)
    with pytest.raises(InvalidInputError, match="mode"):
        PlanarContactDynamics(ARM, Line(), EFF, "slide")


def test_measured_force_components():
    dyn = PlanarContactDynamics(ARM, Circle(0.2), EFF, "roll", mu=0.5)
    q, qd = dyn.place(1.9, 0.0, speed=0.1)
    sol = dyn.solve(q, qd, np.array([1.0, 0.5, 0.01]))
    m = ContactSensors().measure(0.0, q, qd, sol, np.zeros(3))
    assert m.gamma == pytest.approx(sol.gamma) and m.lam == pytest.approx(sol.lam)
    np.testing.assert_allclose(rot90(m.normal), sol.geometry.tangent)
