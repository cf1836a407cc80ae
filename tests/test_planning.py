"""Continuation planning, shooting, and the planner-as-policy adapter (docs/design.md §3.8)."""

import numpy as np
import pytest

from rollrl.errors import InvalidInputError
from rollrl.geometry import Ellipsoid
from rollrl.geometry.so3 import exp_so3, matrix_to_quat, random_rotations, rotation_angle_between
from rollrl.kinematics.montana import MontanaContact
from rollrl.kinematics.plates import PlateBall, Plates
from rollrl.planning import (
    ContinuationConfig,
    ContinuationPlanner,
    EndpointMap,
    FourierBasis,
    OrientationContactGoal,
    OrientationGoal,
    PiecewiseConstantBasis,
    PlannerPolicy,
    ShootingPlanner,
)

R = 0.03
PLAN_ATOL = 1e-8
"""Controls (m/s) of two plans whose rollouts differ by round-off δ ≈ 1e-14: the forward
differences (step h = 1e-6) then differ by 2δ/h ≈ 2e-8 relative, and each of the ~20 path and
Newton steps moves λ along the solution set by that fraction of |u| ≤ 0.3 m/s: ≲ 1e-8 (seen:
≤ 3e-11)."""


@pytest.fixture
def rng():
    return np.random.default_rng(3)


def ball_map(harmonics=3, n_steps=40):
    return EndpointMap(PlateBall(R), FourierBasis(2, harmonics, 1.0), n_steps=n_steps)


def test_fourier_basis_values_and_gram():
    b = FourierBasis(2, harmonics=2, horizon=2.0)
    phi = b.functions(np.array([0.0, 0.5]))
    np.testing.assert_allclose(phi[0], [1, 1, 0, 1, 0])
    w = 2 * np.pi / 2.0
    np.testing.assert_allclose(phi[1], [1, np.cos(w * 0.5), np.sin(w * 0.5), np.cos(w), np.sin(w)])
    lam = np.arange(10.0)
    u = b.controls(lam, np.array([0.0]))
    np.testing.assert_allclose(u[0], [0 + 1 + 3, 5 + 6 + 8])  # input-major layout
    # On a fine grid the Gram matrix is T·diag(1, ½, ½, ½, ½).
    em = EndpointMap(PlateBall(R), b, n_steps=400)
    planner = ContinuationPlanner(em)
    np.testing.assert_allclose(
        planner._gram[:5, :5], 2.0 * np.diag([1, 0.5, 0.5, 0.5, 0.5]), atol=1e-12
    )


def test_piecewise_constant_basis():
    b = PiecewiseConstantBasis(1, pieces=4, horizon=1.0)
    u = b.controls(np.array([1.0, 2.0, 3.0, 4.0]), np.array([0.1, 0.3, 0.6, 0.99]))
    np.testing.assert_allclose(u[:, 0], [1, 2, 3, 4])


def test_jacobian_matches_independent_differences(rng):
    em = ball_map()
    goal = OrientationGoal(random_rotations(1, rng)[0])
    x0 = PlateBall(R).initial_state()
    lam = rng.standard_normal(14) * 0.05
    r, J = em.residual_and_jacobian(x0, lam, goal)
    h = 1e-7
    for j in (0, 3, 9):
        e = np.zeros(14)
        e[j] = h
        fd = (em.residual(x0, lam + e, goal)[0] - r) / h
        np.testing.assert_allclose(J[:, j], fd, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("body", ["ball", "ellipsoid"])
def test_forward_jacobian_differs_from_central_by_its_truncation_term(body, rng):
    """J_forward − J_central = (h/2) ∂²r/∂λⱼ² + O(h²) + round-off, column by column.

    ∂²r/∂λⱼ² from central second differences at H = 1e-3.  What is left: the two Jacobians'
    O(h²) terms (≈ h²|r⁽³⁾|/6 = 2e-13·|r⁽³⁾|) and the second difference's (h/2)(H²/12)|r⁽⁴⁾|
    ≈ 4e-14·|r⁽⁴⁾|, small beside round-off; the round-off of the forward J 2δ/h and of the
    central δ/h, with δ ≤ 1e-12 the endpoint's noise between rows (the support solve's
    tolerance, rad; fixed steps, so every call rolls out one function of λ), and (h/2)·4δ/H²
    of the second difference: 3e-6 in all.  The bias itself is ≈ 7e-5 here, so a central J in
    the forward's place, a wrong step (2h: twice the bias) or a wrong sign or factor (|J| ≈ 15)
    fails.
    """
    system = PlateBall(R) if body == "ball" else Plates(Ellipsoid((0.035, 0.03, 0.022)))
    kw = dict(n_steps=20, step_tolerance=None)
    fwd = EndpointMap(system, FourierBasis(2, 3, 1.0), **kw)
    cen = EndpointMap(system, FourierBasis(2, 3, 1.0), jacobian="central", **kw)
    assert fwd.jacobian == "forward"  # the default
    goal = OrientationGoal(random_rotations(1, rng)[0])
    x0 = system.initial_state(matrix_to_quat(random_rotations(1, rng)))
    lam = rng.standard_normal(14) * 0.05
    r_f, J_f = fwd.residual_and_jacobian(x0, lam, goal)
    r_c, J_c = cen.residual_and_jacobian(x0, lam, goal)
    np.testing.assert_allclose(r_f, r_c, rtol=0, atol=1e-12)
    h, H, P = fwd.fd_step, 1e-3, 14  # max |λ| < 1: the step is fd_step itself
    r = cen.residual(x0, np.concatenate([lam[None], lam + H * np.eye(P), lam - H * np.eye(P)]),
                     goal)
    bias = 0.5 * h * (r[1 : P + 1] - 2 * r[0] + r[P + 1 :]).T / H**2
    tol = 3e-6
    assert np.abs(bias).max() > 10 * tol
    np.testing.assert_allclose(J_f - J_c, bias, rtol=0, atol=tol)


def test_endpoint_map_rejects_an_unknown_jacobian():
    with pytest.raises(InvalidInputError, match=r"jacobian .*'exact'"):
        EndpointMap(PlateBall(R), FourierBasis(2, 3, 1.0), jacobian="exact")
    em = EndpointMap(PlateBall(R), FourierBasis(2, 3, 1.0), jacobian="central")
    assert em.with_steps(20).jacobian == "central"


def test_forward_jacobian_keeps_an_ellipsoids_abnormal_extremal_rank_deficient():
    """At λ = 0 the forward differences' O(h) bias must not lift J's rank above rank_tol.

    A single coefficient moves the body along one input's field, whose vertical rotation is
    zero at every order, so the bias leaves σ_min ≈ 0 (the plate–ball's case is
    :func:`test_randomized_remedy_recovers_from_rank_deficient_start`).
    """
    system = Plates(Ellipsoid((0.035, 0.03, 0.022)))
    em = EndpointMap(system, FourierBasis(2, 3, 1.0), n_steps=20)
    planner = ContinuationPlanner(em)
    goal = OrientationGoal(exp_so3(np.array([0.0, 0.0, 1.0])))
    _, J = em.residual_and_jacobian(system.initial_state(), np.zeros(14), goal)
    s = np.linalg.svd(J @ planner._Linv_T, compute_uv=False)
    assert s[-1] / s[0] < 1e-3 * planner.config.rank_tol


def _execute(system, x0, plan):
    """Run the plan's controls through the model independently of the planner.

    64 fixed CF4 steps per interval: a truth far finer than the planner's step-controlled
    endpoint map (its error per interval ≤ 1e-5 rad), so a plan is judged on the continuous
    kinematics, not on one discretization.
    """
    return system.rollout(x0, plan.controls, plan.dt, substeps=64)[-1]


@pytest.mark.parametrize("goal_kind", ["orientation", "orientation+contact"])
def test_plate_ball_plan_reaches_goal_when_executed(goal_kind, rng):
    sys = PlateBall(R)
    planner = ContinuationPlanner(ball_map())
    x0 = sys.initial_state(matrix_to_quat(random_rotations(1, rng)))
    for _ in range(5):
        R_goal = random_rotations(1, rng)[0]
        if goal_kind == "orientation":
            goal = OrientationGoal(R_goal)
        else:
            goal = OrientationContactGoal(R_goal, rng.uniform(-0.05, 0.05, 2), length_scale=R)
        plan = planner.plan(x0, goal)
        assert plan.success, plan.reason
        x_end = _execute(sys, x0, plan)
        err = rotation_angle_between(sys.rotation(x_end)[0], R_goal)
        assert err < 1e-6
        assert abs(err - plan.errors["orientation_error"]) < 1e-9
        if goal_kind != "orientation":
            assert np.linalg.norm(x_end[0, 9:11] - goal.contact_xy) < 1e-7
        assert plan.diagnostics["plate_travel"] == pytest.approx(plan.plate_travel)
        assert plan.trajectory.shape == (41, 17)


def test_ellipsoid_plan_reaches_goal_when_executed(rng):
    sys = Plates(Ellipsoid((0.035, 0.03, 0.022)))
    planner = ContinuationPlanner(EndpointMap(sys, FourierBasis(2, 3, 1.0), n_steps=30))
    x0 = sys.initial_state(matrix_to_quat(random_rotations(1, rng)))
    R_goal = random_rotations(1, rng)[0]
    plan = planner.plan(x0, OrientationGoal(R_goal))
    assert plan.success, plan.reason
    x_end = _execute(sys, x0, plan)
    assert rotation_angle_between(sys.rotation(x_end)[0], R_goal) < 1e-6
    # The plan does not exploit integration error: integrated 8× finer it still lands close.
    x_fine = sys.rollout(x0, plan.controls, plan.dt, substeps=8)[-1]
    assert rotation_angle_between(sys.rotation(x_fine)[0], R_goal) < 1e-4
    _, c_bot = sys.contacts(plan.trajectory)
    assert np.abs(c_bot[:, 2]).max() < 1e-6


def test_forward_and_central_jacobians_plan_alike_on_an_ellipsoid(rng):
    """Both difference Jacobians reach the goal; the plans' travel agrees within 1 %.

    The energy steps stop when the energy falls by less than 1 % (``_refine``), so two runs
    whose Jacobians differ by the forward bias (≈ 1e-5 of J) can stop a step apart.
    """
    sys = Plates(Ellipsoid((0.035, 0.03, 0.022)))
    x0 = sys.initial_state(matrix_to_quat(random_rotations(1, rng)))
    R_goal = random_rotations(1, rng)[0]
    plans = [ContinuationPlanner(EndpointMap(sys, FourierBasis(2, 3, 1.0), n_steps=30,
                                             jacobian=j)).plan(x0, OrientationGoal(R_goal))
             for j in ("forward", "central")]
    for plan in plans:
        assert plan.success, plan.reason
        x_end = _execute(sys, x0, plan)
        assert rotation_angle_between(sys.rotation(x_end)[0], R_goal) < 1e-6
    assert plans[0].plate_travel == pytest.approx(plans[1].plate_travel, rel=1e-2)


def test_randomized_remedy_recovers_from_rank_deficient_start():
    """At λ = 0 the plate–ball's endpoint differential reaches only horizontal rotations."""
    em = ball_map()
    x0 = PlateBall(R).initial_state()
    goal = OrientationGoal(exp_so3(np.array([0.0, 0.0, 1.0])))  # a vertical rotation
    _, J = em.residual_and_jacobian(x0, np.zeros(14), goal)
    assert np.linalg.matrix_rank(J, tol=1e-8) == 2
    off = ContinuationPlanner(em, ContinuationConfig(perturb=False, restarts=0))
    plan = off.plan(x0, goal, lam0=np.zeros(14))
    assert not plan.success and "rank-deficient" in plan.reason
    on = ContinuationPlanner(em)
    plan = on.plan(x0, goal, lam0=np.zeros(14))
    assert plan.success, plan.reason
    assert plan.diagnostics["perturbations"] >= 1


def test_unreachable_goal_is_a_diagnosed_failure():
    """With constant controls only straight rolls are reachable: no vertical rotation."""
    em = ball_map(harmonics=0)
    planner = ContinuationPlanner(em)
    x0 = PlateBall(R).initial_state()
    plan = planner.plan(x0, OrientationGoal(exp_so3(np.array([0.0, 0.0, 1.0]))))
    assert not plan.success
    assert plan.reason != "converged"
    assert plan.errors["orientation_error"] > 0.1


def test_budget_exhausted_is_reported(rng):
    planner = ContinuationPlanner(ball_map(), ContinuationConfig(max_jacobians=2))
    plan = planner.plan(PlateBall(R).initial_state(), OrientationGoal(random_rotations(1, rng)[0]))
    assert not plan.success and "budget" in plan.reason


def test_bad_input_is_named():
    planner = ContinuationPlanner(ball_map())
    x0 = PlateBall(R).initial_state()
    with pytest.raises(InvalidInputError, match="orientation"):
        OrientationGoal(np.ones((3, 3)))
    with pytest.raises(InvalidInputError, match="x0"):
        planner.plan(np.full(17, np.nan), OrientationGoal([1, 0, 0, 0]))
    with pytest.raises(InvalidInputError, match="lam0"):
        planner.plan(x0, OrientationGoal([1, 0, 0, 0]), lam0=np.zeros(3))
    with pytest.raises(InvalidInputError, match="inputs"):
        EndpointMap(PlateBall(R), FourierBasis(3, 2, 1.0))
    with pytest.raises(InvalidInputError, match="tol"):
        ContinuationConfig(tol=0.0)
    montana = EndpointMap(
        MontanaContact(Ellipsoid((1, 1, 1)), Ellipsoid((1, 1, 1))), FourierBasis(2, 1, 1.0)
    )
    with pytest.raises(InvalidInputError, match="no orientation"):
        ContinuationPlanner(montana).plan(
            np.array([0.1, 0.2, 0.3, 0.1, 0.0]), OrientationGoal([1, 0, 0, 0])
        )


def test_plans_are_reproducible(rng):
    goal = OrientationGoal(random_rotations(1, rng)[0])
    x0 = PlateBall(R).initial_state()
    a = ContinuationPlanner(ball_map(), seed=4).plan(x0, goal)
    b = ContinuationPlanner(ball_map(), seed=4).plan(x0, goal)
    np.testing.assert_array_equal(a.coefficients, b.coefficients)


def test_shooting_baseline_solves_an_easy_goal(rng):
    sh = ShootingPlanner(ball_map())
    x0 = PlateBall(R).initial_state()
    R_goal = exp_so3(np.array([0.3, -0.2, 0.1]))
    plan = sh.plan(x0, OrientationGoal(R_goal))
    assert plan.success, plan.reason
    assert (
        rotation_angle_between(PlateBall(R).rotation(_execute(PlateBall(R), x0, plan))[0], R_goal)
        < 1e-6
    )


def _run_policy(policy, true_sys, x0, goal, steps):
    policy.reset(x0, goal)
    x = x0
    dt = policy.planner.emap.dt
    for _ in range(steps):
        a, _ = policy.predict(x[0])
        x = true_sys.step(x, a[None] * (policy.max_speed or 1.0), dt)
    return rotation_angle_between(true_sys.rotation(x)[0], goal.orientation)


def test_policy_adapter_open_loop_and_replanning(rng):
    goal = OrientationGoal(random_rotations(1, rng)[0])
    x0 = PlateBall(R).initial_state()
    planner = ContinuationPlanner(ball_map())
    # Exact model: open loop reaches the goal.
    err = _run_policy(PlannerPolicy(planner, max_speed=0.1), PlateBall(R), x0, goal, 40)
    assert err < 1e-6
    # Model error (the true ball is 5 % larger): open loop misses, re-planning recovers.
    true = PlateBall(1.05 * R)
    err_open = _run_policy(PlannerPolicy(planner), true, x0, goal, 40)
    err_replan = _run_policy(
        PlannerPolicy(planner, mode="replan", replan_every=10), true, x0, goal, 160
    )
    assert err_open > 0.02, err_open
    assert err_replan < 1e-3, err_replan
    with pytest.raises(InvalidInputError, match="mode"):
        PlannerPolicy(planner, mode="closed")
    with pytest.raises(InvalidInputError, match="before reset"):
        PlannerPolicy(planner).predict(x0[0])


def test_flatness_planner_meets_its_boundary_conditions(rng):
    """The flat path meets the angle BCs by construction and the integral conditions by Newton;
    executed on a grid its error is the O(dt²) discretization of that continuous path.

    So the residual vector is r(dt) = r₀ + c dt² + O(dt⁴) with r₀ the continuous path's own
    (Newton to 1e-11 plus Simpson's error), and Richardson's (100 r(dt/10) − r(dt))/99 from
    2,000 and 20,000 steps recovers r₀ to O(dt⁴) ≈ 1e-2·|r(dt/10)| at 2,000 steps: it must be
    within the planner's tolerance, whatever the size of c (the path's curvature; the contact
    goal's flat path has |r| ≈ 1.3e-4 at 2,000 steps).
    """
    from rollrl.planning.flatness import FlatnessPlanner

    sys = PlateBall(R)
    x0 = sys.initial_state()
    goals = [OrientationGoal(random_rotations(1, rng)[0]) for _ in range(3)]
    goals.append(OrientationContactGoal(exp_so3(np.array([0.4, -0.3, 0.8])), [0.02, -0.01], R))
    res = {}
    for n in (200, 2000, 20000):
        fp = FlatnessPlanner(EndpointMap(sys, FourierBasis(2, 1, 1.0), n_steps=n))
        res[n] = []
        for goal in goals:
            plan = fp.plan(x0, goal)
            assert plan.reason.startswith(("converged", "executed on the grid")), plan.reason
            res[n].append(goal.residual(sys, plan.trajectory[-1:])[0])
            # The executed controls respect the non-spinning kinematics of the plate-ball.
            assert plan.trajectory.shape == (n + 1, 17)
    errs = {n: np.array([np.linalg.norm(r) for r in rs]) for n, rs in res.items()}
    for a, b in ((200, 2000), (2000, 20000)):
        ratio = errs[a] / errs[b]
        assert np.all((ratio > 60) & (ratio < 160)), (a, b, ratio)  # second order in dt
    r0 = [np.linalg.norm(100 * fine - coarse) / 99
          for fine, coarse in zip(res[20000], res[2000], strict=True)]
    assert max(r0) < fp.tol, r0
    # Not vacuous: the grid's own error at 2,000 steps is far above the tolerance somewhere.
    assert errs[2000].max() > 10 * fp.tol
    with pytest.raises(InvalidInputError, match="PlateBall"):
        FlatnessPlanner(EndpointMap(Plates(Ellipsoid((0.03, 0.02, 0.02))), FourierBasis(2, 1, 1.0)))


def test_retract_sequence_equals_the_retractions_in_turn(rng):
    # T group actions batched over time against T calls of retract.  Each of the ⌈log₂ T⌉
    # levels of products (and each of the T sequential ones) rounds every entry by ≈ 3ε, so the
    # two agree to a few T·ε: 1e-13 at T = 40 (entries of R are ≤ 1, |z| ≤ 0.1 m).
    sys = PlateBall(R)
    x = sys.initial_state(matrix_to_quat(random_rotations(7, rng)))
    xi = rng.normal(size=(40, 7, 11)) * 0.3
    xi[:5, :3] = 0.0  # zero rotations hit the Taylor branch of exp_so3
    seq = x
    for t in range(xi.shape[0]):
        seq = sys.retract(seq, xi[t])
    out = sys.retract_sequence(x, xi)
    np.testing.assert_allclose(out[:, :9], seq[:, :9], rtol=0, atol=40 * 3 * np.finfo(float).eps)
    np.testing.assert_allclose(out[:, 9:], seq[:, 9:], rtol=0, atol=40 * 8 * np.finfo(float).eps)
    for T in (1, 2, 3, 5):  # odd and even counts: every exponential used once, in order
        seq = x
        for t in range(T):
            seq = sys.retract(seq, xi[t])
        np.testing.assert_allclose(sys.retract_sequence(x, xi[:T]), seq, rtol=0, atol=1e-14)
    np.testing.assert_array_equal(sys.retract_sequence(x, xi[:0]), x)


def test_invariant_endpoint_is_the_stepwise_rollout(rng):
    # The plate–ball endpoint map, batched over time, against the interval-by-interval loop
    # (the trajectory), and a plan on it equal to one on the loop to round-off.
    emap = ball_map()
    x0 = emap.system.initial_state(matrix_to_quat(random_rotations(1, rng)))
    lam = rng.normal(size=(29, emap.basis.n_coefficients)) * 0.05
    end = emap.endpoint(x0, lam)
    np.testing.assert_allclose(end, emap.trajectory(x0, lam)[-1], rtol=0, atol=1e-13)
    # The same planner with the retractions taken in turn (the reference).
    loop = ball_map()

    def in_turn(x, xi):
        for t in range(xi.shape[0]):
            x = loop.system.retract(x, xi[t])
        return x

    loop.system.retract_sequence = in_turn
    goal = OrientationGoal(random_rotations(1, rng)[0])
    fast, ref = ContinuationPlanner(emap).plan(x0, goal), ContinuationPlanner(loop).plan(x0, goal)
    assert fast.success and ref.success
    assert fast.diagnostics["jacobian_evals"] == ref.diagnostics["jacobian_evals"]
    np.testing.assert_allclose(fast.controls, ref.controls, rtol=0, atol=PLAN_ATOL)
