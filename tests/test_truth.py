"""The analytic truth against an independent fine integration (issue 19).

The reference is scipy's DOP853 with tight tolerances on the plates ODE in a quaternion
parametrization (q̇ = ½(0, ω) ⊗ q, with the model's rates :meth:`Plates.velocity`): it shares
the model with the env, not the integrator (CF4 on SO(3)) nor the step control.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import rollrl  # noqa: F401  (registers the envs)
from rollrl.envs.objects import RollingObject, object_set
from rollrl.envs.physics import AnalyticPhysics, phi_skip, rate_bound
from rollrl.errors import InvalidInputError
from rollrl.geometry import Ellipsoid
from rollrl.geometry.so3 import matrix_to_quat, quat_to_matrix
from rollrl.kinematics.base import CF4_ORDER
from rollrl.kinematics.plates import Plates

AIM = 1e-4
"""Issue 19's aim: orientation error per control step against the continuous kinematics (rad)."""
DT, SPEED = 0.15, 0.1  # the env's defaults


def _ellipsoid(a: float, b: float, c: float) -> RollingObject:
    axes = (a, b, c)
    return RollingObject(f"ell{axes}", "ellipsoids", Ellipsoid(axes), axes, np.zeros(1),
                         max(axes), True)


ASPECT4 = _ellipsoid(0.012, 0.015, 0.048)
HELD_OUT = object_set("ellipsoids", "test")[5]  # 15/38/41 mm


def _qmul(p, q):
    w1, x1, y1, z1 = p
    w2, x2, y2, z2 = q
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def reference(model: Plates, x: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
    """One row [17] under u [2] for dt by DOP853 (rtol 1e-12) on (q, o, p_top, p_bot)."""

    def rhs(_t, y):
        q = y[:4] / np.linalg.norm(y[:4])
        v = model.velocity(model.pack(quat_to_matrix(q)[None], y[None, 4:]), u[None])[0]
        return np.concatenate([0.5 * _qmul(np.concatenate([[0.0], v[:3]]), q), v[3:]])

    y0 = np.concatenate([matrix_to_quat(model.rotation(x[None]))[0], model.vector_part(x)])
    sol = solve_ivp(rhs, (0.0, dt), y0, method="DOP853", rtol=1e-12, atol=1e-14)
    assert sol.success
    y = sol.y[:, -1]
    return model.pack(quat_to_matrix(y[:4] / np.linalg.norm(y[:4])), y[4:])


def angle(model: Plates, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Geodesic angle between the orientations of states a, b ([B, 17] or [17]) (rad)."""
    return np.linalg.norm(model.difference(np.atleast_2d(a), np.atleast_2d(b))[:, :3], axis=1)


def lying_flat(obj: RollingObject) -> np.ndarray:
    """Quaternion with the shortest axis vertical and the longest along world x (tilted 0.1)."""
    order = np.argsort(obj.semi_axes)  # shortest, middle, longest
    R = np.zeros((3, 3))
    R[2, order[0]], R[1, order[1]], R[0, order[2]] = 1.0, 1.0, 1.0
    if np.linalg.det(R) < 0:
        R[1, order[1]] = -1.0
    c, s = np.cos(0.1), np.sin(0.1)
    tilt = np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])
    return matrix_to_quat(tilt @ R)


def _start(obj: RollingObject, rows: int, seed: int):
    """Orientations [rows, 4] (the first lying flat, rolled along its length) and actions."""
    rng = np.random.default_rng(seed)
    q = rng.standard_normal((rows, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[0] = lying_flat(obj)
    a = rng.uniform(-1.0, 1.0, (6, rows, 2))
    a[:, 0] = (1.0, 0.15)  # the first row rolls along its long axis, over its flat side
    return q, SPEED * a


def per_step_errors(obj: RollingObject, rows: int = 4, seed: int = 0, **kwargs) -> np.ndarray:
    """Per-step orientation errors [steps, rows] of AnalyticPhysics against the reference."""
    q, v = _start(obj, rows, seed)
    phys = AnalyticPhysics(rows, [obj], **kwargs)
    phys.reset(np.arange(rows), q, np.zeros((rows, 2)), np.zeros(rows, dtype=int))
    model = Plates(obj.surface)
    out = []
    for u in v:
        x0 = phys.state()
        phys.step(u, DT)
        assert not phys.singular().any()
        ref = np.stack([reference(model, x0[i], u[i], DT) for i in range(rows)])
        out.append(angle(model, phys.state(), ref))
    return np.array(out)


# -- the env's truth at its default settings --------------------------------------------------
@pytest.mark.parametrize("obj", [ASPECT4, HELD_OUT], ids=["aspect4", "ellipsoids-test-5"])
def test_default_truth_is_within_the_aim_of_a_fine_integration(obj):
    err = per_step_errors(obj)
    assert err.max() <= AIM, f"max per-step error {err.max():.2e} rad"


@pytest.mark.parametrize("obj", [ASPECT4, HELD_OUT], ids=["aspect4", "ellipsoids-test-5"])
def test_one_fixed_step_misses_the_aim(obj):
    """The old default (one CF4 step per control period) fails the same comparison."""
    err = per_step_errors(obj, step_tolerance=None)
    assert err.max() > 10 * AIM


def test_a_control_that_ignores_its_estimate_fails(monkeypatch):
    """With the error estimate zeroed the controller accepts one step: the test must see it."""
    monkeypatch.setattr(Plates, "doubling_error",
                        lambda self, fine, coarse: np.zeros(fine.shape[0]))
    err = per_step_errors(ASPECT4, rows=1)
    assert err.max() > 10 * AIM


def test_the_error_follows_the_tolerance():
    """Tighter tolerances give smaller errors, each near its tolerance.

    Outside the asymptotic regime (large accepted steps, loose tolerances) the doubling estimate
    can fall short of the true error by a few times (measured: 3.5× at 1e-3 on this row, 1.7×
    at 1e-5 in the benchmark), hence the factor 4 at the loose end.
    """
    loose = per_step_errors(ASPECT4, rows=1, step_tolerance=1e-4)
    tight = per_step_errors(ASPECT4, rows=1, step_tolerance=1e-7)
    assert loose.max() <= 4e-4 and tight.max() <= 2e-7
    assert loose.max() > 30 * tight.max()


@pytest.mark.parametrize("privileged", [True, False], ids=["privileged", "sensing"])
def test_the_env_passes_the_tolerance_and_is_accurate_on_a_held_out_body(privileged):
    """The env at its defaults; with sensing the truth is stepped in the sensor's short calls."""
    env = gym.make("rollrl/PlateRoll-v0", object_set="ellipsoids", split="test",
                   privileged=privileged)
    physics = env.unwrapped.core.physics
    assert physics.step_tolerance == 1e-5
    env.reset(seed=3, options={"object": HELD_OUT.name,
                               "initial_orientation": lying_flat(HELD_OUT)})
    model = Plates(HELD_OUT.surface)
    for a in ((1.0, 0.2), (1.0, -0.3), (-0.5, 1.0)):
        x0 = physics.state()[0]
        env.step(np.array(a, dtype=np.float32))
        ref = reference(model, x0, SPEED * np.array(a, dtype=np.float32).astype(float), DT)
        assert angle(model, physics.state()[0], ref)[0] <= AIM
    fixed = gym.make("rollrl/PlateRoll-v0", step_tolerance=None, substeps=3)
    assert fixed.unwrapped.core.physics.step_tolerance is None
    assert fixed.unwrapped.core.physics.substeps == 3


# -- the error estimate ---------------------------------------------------------------------------
def test_the_doubling_estimate_has_the_order_of_cf4_and_estimates_the_error():
    """ε(h) ∝ h^{p+1} (local error of CF4, p = 4), and ε ≈ the true error of the half steps."""
    model = Plates(ASPECT4.surface)
    x = model.initial_state(lying_flat(ASPECT4))
    u = np.array([[SPEED, 0.015]])
    # Phase per step |v|·h·K ≤ 0.17 on this body: the asymptotic regime of the estimate.
    hs = np.array([0.005, 0.0025, 0.00125])
    eps, true = [], []
    for h in hs:
        f = lambda y: model.velocity(y, u)  # noqa: E731
        fine = model._cf4(model._cf4(x, f, h / 2), f, h / 2)  # what the estimate is about
        _, e = model.doubling_step(x, u, h)
        eps.append(e[0])
        true.append(angle(model, fine, reference(model, x[0], u[0], h))[0])
    eps, true = np.array(eps), np.array(true)
    slopes = np.log2(eps[:-1] / eps[1:])
    # Asymptotic order p + 1 = 5 and ε/true → 1; what is allowed is the next term's share,
    # O(|v|·h·K) ≤ 0.17 (an order lower by one gives slope 4, a missing 1/15 a ratio of 15).
    assert np.all(np.abs(slopes - (CF4_ORDER + 1)) < 0.25), slopes
    np.testing.assert_allclose(eps / true, 1.0, atol=0.2)


# -- batching, the a-priori rule, validation ----------------------------------------------------
def test_rows_take_their_own_substeps_and_match_the_row_alone():
    easy = _ellipsoid(0.055, 0.05, 0.04)
    objs = [ASPECT4, easy]
    q = np.stack([lying_flat(ASPECT4), lying_flat(easy)])
    u = np.array([[SPEED, 0.015], [SPEED, 0.015]])
    both = AnalyticPhysics(2, objs)
    both.reset(np.arange(2), q, np.zeros((2, 2)), np.array([0, 1]))
    both.step(u, DT)
    assert both.last_substeps[0] >= 4 and both.last_substeps[1] == 1
    for i in range(2):
        alone = AnalyticPhysics(1, [objs[i]])
        alone.reset(np.arange(1), q[i : i + 1], np.zeros((1, 2)), np.zeros(1, dtype=int))
        alone.step(u[i : i + 1], DT)
        np.testing.assert_allclose(both.state()[i], alone.state()[0], rtol=0, atol=1e-14)


def test_each_row_chooses_the_a_priori_path_for_itself():
    """A slower row beside a fast one takes its three plain steps of dt/3 (no estimate) while
    the fast row runs the doubling control, and each ends where it ends alone (to round-off:
    the two paths differ by the steps' errors, ~1e-7 here): the choice is the row's own.
    """
    easy = _ellipsoid(0.055, 0.05, 0.04)
    objs = [ASPECT4, easy]
    q = np.stack([lying_flat(ASPECT4), lying_flat(easy)])
    phys = AnalyticPhysics(2, objs)
    slow = 0.25 * phi_skip(phys.step_tolerance) / 0.1 / (DT * rate_bound(easy))  # φ = 0.25
    u = np.array([[SPEED, 0.015], [0.8 * slow, 0.6 * slow]])
    phys.reset(np.arange(2), q, np.zeros((2, 2)), np.array([0, 1]))
    x0 = phys.state()
    phys.step(u, DT)
    assert phys.last_rounds >= 4 and phys.last_substeps[0] >= 4
    assert phys.last_substeps[1] == 3
    for i, obj in enumerate(objs):
        model = Plates(obj.surface)
        ref = reference(model, x0[i], u[i], DT)
        assert angle(model, phys.state()[i], ref)[0] <= phys.step_tolerance
        alone = AnalyticPhysics(1, [obj])
        alone.reset(np.arange(1), q[i : i + 1], np.zeros((1, 2)), np.zeros(1, dtype=int))
        alone.step(u[i : i + 1], DT)
        assert alone.last_substeps[0] == phys.last_substeps[i]
        np.testing.assert_allclose(phys.state()[i], alone.state()[0], rtol=0, atol=1e-14)


def test_rate_bound_bounds_the_contact_axis_rate():
    """|ḋ_body|/|d| ≤ |v|·K on random states of an aspect-4 ellipsoid and a star body."""
    rng = np.random.default_rng(5)
    for obj in (ASPECT4, object_set("star", "test")[0]):
        model = Plates(obj.surface)
        B = 64
        q = rng.standard_normal((B, 4))
        x = model.initial_state(q / np.linalg.norm(q, axis=1, keepdims=True))
        u = SPEED * rng.uniform(-1.0, 1.0, (B, 2))

        def d_body(y, model=model):
            c_top, c_bot = model.contacts(y)
            return np.einsum("bji,bj->bi", model.rotation(y), c_top - c_bot)

        eps = 1e-6
        d0 = d_body(x)
        rate = np.linalg.norm(d_body(model.step(x, u, eps)) - d0, axis=1) / eps
        rate /= np.linalg.norm(d0, axis=1)
        assert np.all(rate <= rate_bound(obj) * np.linalg.norm(u, axis=1) * 1.01)
    a, c = 0.012, 0.048
    assert rate_bound(ASPECT4) == pytest.approx(2 * (c * c / a) / (2 * a) ** 2)


def test_short_calls_take_the_a_priori_path_within_the_tolerance():
    """A sensor-rate call (dt/75) needs no estimate: no doubling rounds, error within tol."""
    dt = DT / 75
    q, v = _start(ASPECT4, 3, 1)
    phys = AnalyticPhysics(3, [ASPECT4])
    phys.reset(np.arange(3), q, np.zeros((3, 2)), np.zeros(3, dtype=int))
    model = Plates(ASPECT4.surface)
    x0 = phys.state()
    phys.step(v[0], dt)
    assert phys.last_rounds == 0 and np.all(phys.last_substeps <= 3)
    ref = np.stack([reference(model, x0[i], v[0, i], dt) for i in range(3)])
    assert angle(model, phys.state(), ref).max() <= phys.step_tolerance
    assert phi_skip(1e-5) == pytest.approx(0.1)


def test_generic_controlled_step_of_the_model():
    """Plates.step(..., tolerance=) (the controller without the env's bookkeeping)."""
    model = Plates(ASPECT4.surface)
    q, v = _start(ASPECT4, 2, 2)
    x = model.initial_state(q)
    out = model.step(x, v[0], DT, tolerance=1e-6)
    ref = np.stack([reference(model, x[i], v[0, i], DT) for i in range(2)])
    assert angle(model, out, ref).max() <= 1e-6
    with pytest.raises(InvalidInputError, match="tolerance"):
        model.step(x, v[0], DT, tolerance=-1.0)


@pytest.mark.parametrize("bad", [0.0, -1e-5, float("nan"), float("inf"), "tight", 0.5])
def test_bad_step_tolerance_names_itself(bad):
    with pytest.raises(InvalidInputError, match="step_tolerance"):
        AnalyticPhysics(1, [ASPECT4], step_tolerance=bad)


def test_bad_substep_limits_name_themselves():
    with pytest.raises(InvalidInputError, match="max_substeps"):
        AnalyticPhysics(1, [ASPECT4], substeps=4, max_substeps=2)
    with pytest.raises(InvalidInputError, match="substeps"):
        AnalyticPhysics(1, [ASPECT4], substeps=1.5)
    with pytest.raises(InvalidInputError, match="step_tolerance"):
        gym.make("rollrl/PlateRoll-v0", step_tolerance=-1.0)


# -- the planner's model ------------------------------------------------------------------------
def _emap(**kwargs):
    from rollrl.planning import EndpointMap, FourierBasis

    basis = FourierBasis(2, 2, horizon=10 * DT)
    return EndpointMap(Plates(ASPECT4.surface), basis, n_steps=10, **kwargs)


def _lam(em) -> np.ndarray:
    lam = np.zeros(em.basis.n_coefficients)
    lam[0], lam[em.basis.size] = SPEED, 0.2 * SPEED  # a constant push along the long axis
    return lam


@pytest.mark.parametrize("tol", [1e-5, None])
def test_endpoint_map_against_a_fine_integration(tol):
    """The planner's endpoint on an aspect-4 body rolled over its flat side vs DOP853."""
    em = _emap(step_tolerance=tol)
    model = em.system
    x = model.initial_state(lying_flat(ASPECT4))
    lam = _lam(em)
    end = em.endpoint(x, lam[None])
    u = em.grid_controls(lam[None])[:, 0]
    ref = x[0]
    for t in range(em.n_steps):
        ref = reference(model, ref, u[t], em.dt)
    err = angle(model, end, ref)[0]
    if tol is None:
        assert err > 10 * AIM  # the fixed single step: what the step control removes
    else:
        assert err <= em.n_steps * tol
        assert em.executed_substeps().max() > 2  # some intervals needed more than one pair


def test_endpoint_map_counts_adapt_and_the_parameter_is_validated():
    em = _emap()
    x = em.system.initial_state(lying_flat(ASPECT4))
    em.endpoint(x, _lam(em)[None])
    hard = em.executed_substeps()
    assert hard.max() > 2
    for _ in range(4):  # an easy control: the counts come down again, call by call
        em.endpoint(x, 0.01 * _lam(em)[None])
    assert em.executed_substeps().max() < hard.max()
    assert em.with_steps(4).step_tolerance == em.step_tolerance
    with pytest.raises(InvalidInputError, match="step_tolerance"):
        _emap(step_tolerance=0.0)
