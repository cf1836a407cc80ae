"""Planar gliding/rolling kinematics (seed 001 eqs. 5–12) and the three-link arm (eqs. 13–16)."""

import numpy as np
import pytest

from rollrl.dynamics import (
    Circle,
    DiskEffector,
    Ellipse,
    EllipseEffector,
    Line,
    PolynomialCurve,
    SineBump,
    ThreeLinkArm,
    glide,
    gliding_rate,
    roll,
    rolling_rate,
)
from rollrl.errors import ConvergenceError, InvalidInputError, SingularConfigurationError
from rollrl.geometry.planar_curves import rot


# -- curves -----------------------------------------------------------------------------------
def test_curve_frames_and_curvature_signs():
    # Outside of a circle: convex, κ = 1/R; inside: concave, κ = −1/R; N into the free side.
    R = 0.2
    out, ins = Circle(R), Circle(R, outside=False)
    t = np.array([0.3, 2.0])
    np.testing.assert_allclose(out.curvature(t), 1 / R)
    np.testing.assert_allclose(ins.curvature(t), -1 / R)
    e = np.stack([np.cos(t), np.sin(t)], -1)
    np.testing.assert_allclose(out.frame(t).normal, e, atol=1e-15)
    np.testing.assert_allclose(ins.frame(t).normal, -e, atol=1e-15)
    # T = J N (seed eq. 29) for every curve.
    for c in (out, ins, Line(), Ellipse(0.3, 0.2, (0.05, -0.02), 0.4), SineBump(0.05, 0.4)):
        fr = c.frame(np.linspace(0.1, 0.5, 5))
        np.testing.assert_allclose(fr.tangent, np.stack([-fr.normal[:, 1], fr.normal[:, 0]], -1))
    # A graph y = f(x) with the free side above: κ = −f''/(1 + f'²)^{3/2} (a bump is convex).
    c = PolynomialCurve([0.0, 0.3, -2.0])
    x = np.array([-0.2, 0.1, 0.4])
    f1, f2 = 0.3 - 4.0 * x, -4.0
    np.testing.assert_allclose(c.curvature(x), -f2 / (1 + f1**2) ** 1.5, rtol=1e-14)
    assert np.all(c.frame(x).normal[:, 1] > 0)


def test_closest_point_and_arc_length():
    e = Ellipse(0.3, 0.2, (0.02, -0.01), 0.3)
    t = np.array([0.4, 2.5, 4.0])
    fr = e.frame(t)
    X = fr.point + 0.07 * fr.normal  # points at distance 0.07 on the free side
    delta, tc = e.signed_distance(X)
    np.testing.assert_allclose(delta, 0.07, atol=1e-13)
    np.testing.assert_allclose(tc, t, atol=1e-12)
    # Warm-started Newton agrees with the grid start.
    np.testing.assert_allclose(e.closest_parameter(X, t + 0.05), t, atol=1e-12)
    # Arc length: the circle's closed form, and an ellipse's perimeter (Ramanujan II ~1e-10).
    np.testing.assert_allclose(Circle(0.2).arc_length(0.0, np.array([1.0, 3.0])), [0.2, 0.6])
    a, b = 0.3, 0.2
    h = ((a - b) / (a + b)) ** 2
    ramanujan = np.pi * (a + b) * (1 + 3 * h / (10 + np.sqrt(4 - 3 * h)))
    assert abs(Ellipse(a, b).arc_length(0.0, np.array(2 * np.pi)) - ramanujan) < 1e-9
    # Beyond the centre of curvature there is no unique foot.
    with pytest.raises(ConvergenceError):
        Circle(0.2).closest_parameter(np.zeros(2))


# -- rolling: closed forms ------------------------------------------------------------------
def test_disk_rolling_on_a_line_is_a_cycloid():
    rho, v = 0.05, 0.1
    # Line y = 0, free side above: T = (−1, 0), so v < 0 rolls towards +x.
    m = roll(Line(), DiskEffector(rho), speed=-v, duration=1.5, t0=0.1, n_samples=61)
    assert m.status == "ok"
    np.testing.assert_allclose(m.theta_dot, -v / rho, rtol=1e-12)  # |θ̇| = v/ρ_e, clockwise
    np.testing.assert_allclose(m.position[:, 1], rho, atol=1e-12)  # centre at height ρ_e
    np.testing.assert_allclose(m.position[:, 0], 0.1 + v * m.t, atol=1e-11)
    # The body point that touched first traces the cycloid x = x₀ + ρ(φ − sin φ), y = ρ(1 − cos φ).
    phi = v * m.t / rho
    P = m.body_point([0.0, -rho])
    np.testing.assert_allclose(P[:, 0], 0.1 + rho * (phi - np.sin(phi)), atol=1e-11)
    np.testing.assert_allclose(P[:, 1], rho * (1 - np.cos(phi)), atol=1e-11)
    assert m.closure_error < 1e-11


@pytest.mark.parametrize("outside", [True, False])
def test_disk_rolling_on_a_circle_is_an_epicycloid_or_hypocycloid(outside):
    R, rho, v = 0.2, 0.05, 0.12
    m = roll(Circle(R, outside=outside), DiskEffector(rho), v, 2.0, t0=0.0, n_samples=81)
    sgn = 1 if outside else -1
    # θ̇ = v (1/ρ_e ± 1/R) (eqs. 9 and 12).
    np.testing.assert_allclose(m.theta_dot, v * (1 / rho + sgn / R), rtol=1e-12)
    np.testing.assert_allclose(np.gradient(m.theta, m.t, edge_order=2), m.theta_dot, rtol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(m.position, axis=1), R + sgn * rho, atol=1e-11)
    # The body point that touched at t = 0 (on the x-axis) traces the closed-form curve.
    phi = m.s / R if outside else -m.s / R  # the centre's polar angle
    P = m.body_point([-sgn * rho, 0.0])
    if outside:
        x = (R + rho) * np.cos(phi) - rho * np.cos((R + rho) / rho * phi)
        y = (R + rho) * np.sin(phi) - rho * np.sin((R + rho) / rho * phi)
    else:
        x = (R - rho) * np.cos(phi) + rho * np.cos((R - rho) / rho * phi)
        y = (R - rho) * np.sin(phi) - rho * np.sin((R - rho) / rho * phi)
    np.testing.assert_allclose(P, np.stack([x, y], -1), atol=1e-10)


def test_elliptic_effector_rolling_on_a_line_keeps_its_support_height():
    a, b = 0.06, 0.03
    m = roll(Line(), EllipseEffector(a, b), -0.1, 1.0, theta0=0.3, n_samples=2001)
    # Centre height = support function of the body in direction R(θ)ᵀ(0, −1).
    n = np.einsum("nji,j->ni", rot(m.theta), [0.0, -1.0])
    h = np.sqrt((a * n[:, 0]) ** 2 + (b * n[:, 1]) ** 2)
    np.testing.assert_allclose(m.position[:, 1], h, atol=1e-10)
    # θ̇ = v κ_e with the effector's varying curvature; the rates match the positions.
    np.testing.assert_allclose(m.theta_dot, -0.1 * m.kappa_e, rtol=1e-12)
    np.testing.assert_allclose(np.gradient(m.position, m.t, axis=0, edge_order=2), m.velocity,
                               atol=2e-5)
    assert m.closure_error < 1e-9


def test_rolling_on_an_ellipse_agrees_with_the_contact_geometry():
    e = Ellipse(0.3, 0.2, angle=0.2)
    m = roll(e, DiskEffector(0.04), 0.1, 3.0, t0=1.0, theta0=0.5, n_samples=121)
    np.testing.assert_allclose(m.theta_dot, 0.1 * (1 / 0.04 + m.kappa_u), rtol=1e-12)
    assert m.closure_error < 1e-9  # the integrated rates stay on the geometric pose
    np.testing.assert_allclose(m.s, 0.1 * m.t, atol=1e-9)  # v = ds/dt


def test_gliding_keeps_the_attitude_relative_to_the_surface():
    R, v = 0.2, 0.1
    eff = DiskEffector(0.03, center=(0.01, 0.02))
    m = glide(Circle(R), eff, v, 2.0, t0=0.5, theta0=0.2, n_samples=41)
    np.testing.assert_allclose(m.theta_dot, v / R, rtol=1e-12)  # eq. 8: θ̇ = v/ρ_u
    # The same body point slides along U with Ẋ_B = vT: it stays on the circle.
    tau = m.effector_param[0]
    np.testing.assert_allclose(m.effector_param, tau)
    P = m.body_point(eff.boundary(tau))
    np.testing.assert_allclose(P, m.contact, atol=1e-10)
    np.testing.assert_allclose(np.linalg.norm(P, axis=1), R, atol=1e-10)
    assert m.closure_error < 1e-10
    np.testing.assert_allclose(gliding_rate(v, 1 / R), v / R)


def test_curvature_the_effector_cannot_follow_is_diagnosed():
    # A concave circle tighter than the disk: no contact at all.
    with pytest.raises(SingularConfigurationError, match="cannot follow"):
        roll(Circle(0.04, outside=False), DiskEffector(0.05), 0.1, 1.0)
    with pytest.raises(SingularConfigurationError, match="relative curvature"):
        rolling_rate(0.1, 1 / 0.05, -1 / 0.04)
    # A sine bump whose troughs have ρ_u = 1/(A k²) < ρ_e: the motion stops there, with a time.
    bump = SineBump(0.05, 0.3, x_range=(-0.5, 0.5))
    rho = 0.05
    m = roll(bump, DiskEffector(rho), -0.1, 3.0, t0=0.075, n_samples=301)
    assert m.status == "curvature" and "t = " in m.reason
    assert np.all(np.isfinite(m.position)) and m.t[-1] <= m.t_stop + 1e-12
    x_stop = m.contact[-1, 0]
    assert abs(bump.curvature(np.array(x_stop)) + 1 / rho) < 0.5  # where κ_u = −1/ρ_e
    assert 0.075 < x_stop < 0.225  # before the trough at x = 0.225
    with pytest.raises(InvalidInputError):
        roll(Line(), DiskEffector(0.05), 0.1, -1.0)


# -- the arm --------------------------------------------------------------------------------------
@pytest.fixture
def arm():
    return ThreeLinkArm(l1=0.5, l2=0.4, m1=1.2, m2=0.8, m3=0.5, I3=6e-4, r1=0.22, r2=0.18,
                        base=(0.1, 0.6), gravity=9.81)


def test_arm_jacobians_against_finite_differences(arm):
    rng = np.random.default_rng(0)
    q = rng.uniform(-2, 2, size=(5, 3))
    qd = rng.normal(size=(5, 3))
    h = 1e-6
    J = arm.jacobian(q)
    for j in range(3):
        dq = np.zeros(3)
        dq[j] = h
        fd = (arm.effector_position(q + dq) - arm.effector_position(q - dq)) / (2 * h)
        np.testing.assert_allclose(J[:, :, j], fd, atol=1e-9)
    # J̇ q̇ = d/dt (J(q(t)) q̇) along q(t) = q + t q̇.
    fd = (np.einsum("nij,nj->ni", arm.jacobian(q + h * qd), qd)
          - np.einsum("nij,nj->ni", arm.jacobian(q - h * qd), qd)) / (2 * h)
    np.testing.assert_allclose(arm.jacobian_rate(q, qd), fd, atol=1e-8)


def test_arm_inverse_kinematics_and_singularities(arm):
    X, th = np.array([0.5, 0.1]), 0.7
    for elbow in (1, -1):
        q = arm.inverse_kinematics(X, th, elbow)
        np.testing.assert_allclose(arm.effector_position(q), X, atol=1e-14)
        assert np.sign(arm.manipulability(q)) == elbow and q[2] == th
        qd = arm.joint_rates(q, [0.1, -0.2], 0.3)
        np.testing.assert_allclose(arm.pose_jacobian(q) @ qd, [0.1, -0.2, 0.3], atol=1e-14)
    with pytest.raises(SingularConfigurationError, match="out of reach"):
        arm.inverse_kinematics([2.0, 0.6], 0.0)
    with pytest.raises(SingularConfigurationError, match="aligned"):
        arm.check_regular([0.3, 0.3, 0.0])  # stretched out
    with pytest.raises(SingularConfigurationError, match="aligned"):
        arm.joint_rates([0.3, 0.3 + np.pi, 0.0], [0.1, 0.0], 0.0)  # folded back


def _lagrangian_terms(arm, q, qd, h=1e-5):
    """M, h and G derived independently: M = Σ mᵢ Jᵢᵀ Jᵢ + Iᵢ eᵢeᵢᵀ from the links' centres of
    mass (finite-difference Jacobians), h from the Christoffel symbols of M, G = ∂V/∂q."""

    def coms(q):
        e1 = np.array([np.cos(q[0]), np.sin(q[0])])
        e2 = np.array([np.cos(q[1]), np.sin(q[1])])
        b = np.asarray(arm.base)
        return [b + arm.r1 * e1, b + arm.l1 * e1 + arm.r2 * e2, b + arm.l1 * e1 + arm.l2 * e2]

    def mass(q):
        M = np.diag([arm.I1, arm.I2, arm.I3])
        for m_i, k in zip((arm.m1, arm.m2, arm.m3), range(3), strict=True):
            Jk = np.zeros((2, 3))
            for j in range(3):
                dq = np.zeros(3)
                dq[j] = h
                Jk[:, j] = (coms(q + dq)[k] - coms(q - dq)[k]) / (2 * h)
            M = M + m_i * Jk.T @ Jk
        return M

    def potential(q):
        return arm.gravity * sum(m * c[1] for m, c in zip((arm.m1, arm.m2, arm.m3), coms(q),
                                                            strict=True))

    dM = np.zeros((3, 3, 3))  # dM[k] = ∂M/∂q_k
    G = np.zeros(3)
    for k in range(3):
        dq = np.zeros(3)
        dq[k] = 1e-4
        dM[k] = (mass(q + dq) - mass(q - dq)) / 2e-4
        G[k] = (potential(q + dq) - potential(q - dq)) / 2e-4
    hvec = np.array([
        sum((dM[k, i, j] - 0.5 * dM[i, j, k]) * qd[j] * qd[k] for j in range(3) for k in range(3))
        for i in range(3)
    ])
    return mass(q), hvec, G


def test_arm_dynamics_against_an_independent_lagrangian_derivation(arm):
    rng = np.random.default_rng(1)
    for _ in range(4):
        q, qd = rng.uniform(-2, 2, 3), rng.normal(size=3) * 2
        M, h, G = _lagrangian_terms(arm, q, qd)
        np.testing.assert_allclose(arm.mass_matrix(q), M, atol=1e-8)
        np.testing.assert_allclose(arm.coriolis(q, qd), h, atol=1e-6)
        np.testing.assert_allclose(arm.gravity_torque(q), G, atol=1e-6)
    # Inverse and forward dynamics are inverses.
    U = rng.normal(size=3)
    qdd = arm.forward_dynamics(q, qd, U)
    np.testing.assert_allclose(arm.torques(q, qd, qdd), U, atol=1e-12)


def test_free_arm_conserves_energy(arm):
    # U = 0: gravity and the Coriolis terms only, so ½q̇ᵀMq̇ + V is conserved (a dropped or
    # wrong Coriolis term breaks it).
    q, qd = np.array([0.3, -0.8, 0.2]), np.array([1.5, -2.0, 0.5])
    E0 = arm.energy(q, qd)
    dt = 1e-3

    def f(y):
        return np.concatenate([y[3:], arm.forward_dynamics(y[:3], y[3:], np.zeros(3))])

    y = np.concatenate([q, qd])
    for _ in range(2000):
        k1 = f(y)
        k2 = f(y + 0.5 * dt * k1)
        k3 = f(y + 0.5 * dt * k2)
        k4 = f(y + dt * k3)
        y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert abs(arm.energy(y[:3], y[3:]) - E0) < 1e-6  # J (RK4 error; the energy is ~1 J)


def test_arm_rejects_bad_parameters():
    with pytest.raises(InvalidInputError):
        ThreeLinkArm(l1=-1.0)
    with pytest.raises(InvalidInputError):
        ThreeLinkArm(m2=np.nan)
    with pytest.raises(InvalidInputError, match="elbow"):
        ThreeLinkArm().inverse_kinematics([0.3, 0.3], 0.0, elbow=0)
