"""The compiled kernels of general bodies against the pure-numpy reference path (issue 16).

Each comparison runs the same inputs through ``rollrl.geometry.compiled`` and through the numpy
code (``compiled.ENABLED`` off) and asks for agreement to round-off: tolerances are a small
multiple of ε times the size of what is summed (jets), times the conditioning of the 2×2 solves
(M⁻¹ near the poles), or the round-off of a converged Newton iterate (support points, far below
the solve's own tolerance of 1e-7 rad, so a different iteration count or a wrong step shows).
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("numba")

from rollrl.envs import make_vec_env
from rollrl.envs.objects import object_set
from rollrl.errors import InvalidInputError
from rollrl.geometry import compiled
from rollrl.geometry.charts import angle_between
from rollrl.geometry.harmonics import real_sph_harm
from rollrl.geometry.support import ShapeBatch, _fast_support, _RowHarmonics
from rollrl.geometry.surface import contact_geometry_from_jet

EPS = np.finfo(float).eps
PLAN_ATOL = 1e-8
"""Controls (m/s) of two plans whose rollouts differ by round-off (tests/test_planning.py)."""


def _rows(seed: int, k: int):
    """Coefficient table of the star and superellipsoid training bodies, and k random queries."""
    objs = object_set("star", "train").objects + object_set("superellipsoids", "train").objects
    F = np.stack([o.coefficients for o in objs])
    rng = np.random.default_rng(seed)
    rows = rng.integers(0, F.shape[0], k)
    # Elevations beyond the poles too (|v| > π/2 reads as the direction d(u, v)).
    uv = np.stack([rng.uniform(-np.pi, np.pi, k), rng.uniform(-1.9, 1.9, k)], axis=-1)
    return F, rows, uv, rng


def _numpy_jet(F, rows, uv, monkeypatch):
    monkeypatch.setattr(compiled, "ENABLED", False)
    j = _RowHarmonics(F[rows], 4).jet(uv)
    monkeypatch.setattr(compiled, "ENABLED", True)
    return j


def test_compiled_path_is_the_default():
    assert compiled.ENABLED  # numba is a dependency: the kernels serve the env unless disabled
    out = subprocess.run(
        [sys.executable, "-c", "import rollrl.geometry.compiled as c; print(c.ENABLED)"],
        env={**os.environ, "ROLLRL_COMPILED": "0"}, capture_output=True, text=True, check=True,
    )
    assert out.stdout.strip() == "False"


def test_row_jets_match_numpy(monkeypatch):
    F, rows, uv, _ = _rows(0, 500)
    J = compiled.row_jets(F, rows, uv, *compiled.tables(4))
    ref = _numpy_jet(F, rows, uv, monkeypatch)
    # Bound of each ρ partial: Σ_k |f_k| |∂Y_k| (25 terms, each rounded), then the product rule
    # with |d| and its partials ≤ 1.
    Y = real_sph_harm(4, uv[:, 0], uv[:, 1], derivatives=2)
    absF = np.abs(F[rows])
    size = sum(np.sum(absF * np.abs(y), axis=1) for y in
               (Y.value, Y.d_u, Y.d_v, Y.d_uu, Y.d_uv, Y.d_vv))
    atol = 64 * 25 * EPS * size[:, None]
    for i, name in enumerate(("c", "c_u", "c_v", "c_uu", "c_uv", "c_vv")):
        diff = np.abs(J[:, i] - getattr(ref, name))
        assert np.all(diff <= atol), (name, float((diff / atol).max()))
    # The jet is not trivially small: a wrong sign or factor would exceed atol by 10⁹.
    assert np.all(np.abs(J[:, 0]).sum(axis=1) > 1e9 * atol[:, 0])
    # Through _RowHarmonics.jet (the compiled path by default) too.
    j = _RowHarmonics(F[rows], 4).jet(uv)
    np.testing.assert_array_equal(j.c_vv, J[:, 5])


def test_row_geometry_matches_numpy(monkeypatch):
    F, rows, uv, _ = _rows(1, 500)
    uv[:, 1] = np.clip(uv[:, 1], -1.5, 1.5)  # |cos v| ≥ 0.07: M well enough conditioned
    point, frame, M, K, T, regular = compiled.row_geometry(F, rows, uv, *compiled.tables(4))
    assert regular.all()
    g = contact_geometry_from_jet(_numpy_jet(F, rows, uv, monkeypatch), strict=False)
    # K and T divide by M twice (M⁻ᵀ II M⁻¹): round-off grows with cond(M)² ≈ 1/cos² v.
    cond2 = 1.0 / np.cos(uv[:, 1]) ** 2
    for ours, theirs in ((point, g.point), (frame, g.frame), (M, g.metric)):
        scale = np.abs(theirs).reshape(len(rows), -1).max(axis=1)
        atol = 1e3 * EPS * scale
        assert np.all(np.abs(ours - theirs).reshape(len(rows), -1).max(axis=1) <= atol)
    for ours, theirs in ((K, g.curvature), (T, g.torsion)):
        scale = np.abs(theirs).reshape(len(rows), -1).max(axis=1)
        atol = 1e3 * EPS * scale * cond2
        assert np.all(np.abs(ours - theirs).reshape(len(rows), -1).max(axis=1) <= atol)
    # The Gauss frame is a rotation and K is positive definite on these convex bodies.
    np.testing.assert_allclose(np.einsum("kji,kjl->kil", frame, frame), np.broadcast_to(
        np.eye(3), frame.shape), atol=1e-14)
    assert np.all(np.linalg.eigvalsh(K) > 0)


@pytest.mark.parametrize("start", ["cold", "warm"])
def test_fast_support_matches_numpy(monkeypatch, start):
    F, rows, uv, rng = _rows(2, 400)
    n = rng.standard_normal((400, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    if start == "warm":  # from the solution of a direction 0.05 rad away
        m = n + 0.05 * rng.standard_normal(n.shape)
        m /= np.linalg.norm(m, axis=1, keepdims=True)
        uv = compiled.fast_support(F, rows, m, uv, 1e-7, 40, *compiled.tables(4))[0]
    surf = _RowHarmonics(F[rows], 4)
    ours = _fast_support(surf, n, uv, 1e-7)
    monkeypatch.setattr(compiled, "ENABLED", False)
    ref = _fast_support(surf, n, uv, 1e-7)
    ok = ref[1]
    assert ok.mean() > 0.9  # almost all rows converge in the fast solve
    np.testing.assert_array_equal(ours[1], ok)
    # A converged iterate carries the round-off of its last Newton step: δc ≈ ε ρ/κ₁ρ_max.
    np.testing.assert_allclose(ours[0][ok], ref[0][ok], rtol=0, atol=1e-12)
    np.testing.assert_allclose(ours[2][ok], ref[2][ok], rtol=0, atol=1e-14)
    np.testing.assert_allclose(ours[3][ok], ref[3][ok], rtol=0, atol=1e-12)
    np.testing.assert_allclose(ours[4][ok], ref[4][ok], rtol=1e-11, atol=0)
    # And the points are support points: the normal there is n to the solve's tolerance.
    g = contact_geometry_from_jet(surf.jet(ours[0]), strict=False)
    angle = np.arccos(np.clip(np.sum(g.normal * n, axis=1), -1, 1))
    assert np.all(angle[ok] < 2e-7)


def _batch_pair(name: str, seed: int, B: int = 96):
    """Two ShapeBatch of the same B random bodies of set ``name`` (train), and the rng after."""
    objs = object_set(name, "train").objects
    rng = np.random.default_rng(seed)
    assign = rng.integers(0, len(objs), B)
    return ShapeBatch(objs, assign), ShapeBatch(objs, assign), rng


def _query_both(monkeypatch, fast, ref, rng, rounds: int, signs: tuple[int, ...]) -> None:
    """Query ``fast`` (compiled) and ``ref`` (numpy) along a rolling sequence of directions.

    Each round adds 0.03·N(0, I) to n and asks ``sign · n`` for each sign (cold, warm,
    repeated and antipodal queries); the points must agree to round-off.
    """
    n = rng.standard_normal((fast.size, 3))
    for _ in range(rounds):
        n = n + 0.03 * rng.standard_normal((fast.size, 3))
        for sign in signs:
            q = sign * n
            s = fast.support_point(q)
            monkeypatch.setattr(compiled, "ENABLED", False)
            s_ref = ref.support_point(q)
            monkeypatch.setattr(compiled, "ENABLED", True)
            np.testing.assert_allclose(s, s_ref, rtol=0, atol=1e-14)


def test_shape_batch_queries_match_numpy(monkeypatch):
    """The whole compiled query (closed forms, slots, symmetric rows, predictor, fallbacks)."""
    fast, ref, rng = _batch_pair("mixed", 4)
    _query_both(monkeypatch, fast, ref, rng, 6, (1, -1, 1))
    np.testing.assert_array_equal(fast._slot_ok, ref._slot_ok)
    np.testing.assert_array_equal(fast._slot_pred, ref._slot_pred)
    np.testing.assert_allclose(fast._slot_uv, ref._slot_uv, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast._slot_inv, ref._slot_inv, rtol=1e-11, atol=1e-14)


def test_env_rollout_matches_numpy(monkeypatch):
    """20 steps of PlateRoll (sensing, mixed set) give the same rollout on both paths."""
    def rollout():
        venv = make_vec_env("rollrl/PlateRoll-v0", 12, seed=5)
        obs = [venv.reset()]
        rng = np.random.default_rng(6)
        rewards = []
        for _ in range(20):
            o, r, _, _ = venv.step(rng.uniform(-1, 1, (12, 2)).astype(np.float32))
            obs.append(o)
            rewards.append(r)
        return np.array(obs), np.array(rewards), venv.core.physics.state()

    obs, rew, x = rollout()
    monkeypatch.setattr(compiled, "ENABLED", False)
    obs_ref, rew_ref, x_ref = rollout()
    # States (m, rad) differ by the round-off of the support points, carried through 20 CF4
    # steps; the float32 observations by at most a rounding of that.
    np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(obs, obs_ref, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(rew, rew_ref, rtol=0, atol=1e-6)


# -- the compiled CF4 step of Plates(ShapeBatch) and the per-row degree ---------------------------
def _plates_pair(name: str, B: int, seed: int):
    """Two Plates(ShapeBatch) of the same bodies with equal (cold) warm starts, and a state."""
    from rollrl.geometry.so3 import matrix_to_quat, random_rotations
    from rollrl.kinematics.plates import Plates

    objs = object_set(name, "train").objects
    rng = np.random.default_rng(seed)
    assign = rng.integers(0, len(objs), B)
    q = matrix_to_quat(random_rotations(B, rng))
    x = Plates(ShapeBatch(objs, assign)).initial_state(q, np.zeros((B, 2)))
    a, b = (Plates(ShapeBatch(objs, assign), min_gap_ratio=0.05) for _ in range(2))
    return a, b, x, rng


@pytest.mark.parametrize("name", ["mixed", "wide"])
def test_plates_cf4_kernel_matches_numpy(monkeypatch, name):
    """Doubling trials and plain steps in one compiled call against the numpy model.

    ``wide`` mixes degrees 4 and 6 (per-row degree in one padded table).  Along 6 trials each
    path keeps its own warm starts; they agree to the round-off of converged Newton iterates
    (1e-12, far below the solve's 1e-7 rad, so a missed or extra query shows).
    """
    fast, ref, x, rng = _plates_pair(name, 48, 7)
    x_ref = x.copy()
    for k in range(6):
        u = rng.uniform(-0.1, 0.1, (48, 2))
        h = rng.uniform(0.002, 0.05, 48)
        assert fast._compiled_cf4(x, u, h, k % 2 == 0) is not None  # the kernel served it
        fast.surface.restore_slots(ref.surface.save_slots())  # undo: compare from equal slots
        if k % 2 == 0:
            ours = fast.doubling_step(x, u, h)
            monkeypatch.setattr(compiled, "ENABLED", False)
            theirs = ref.doubling_step(x_ref, u, h)
            monkeypatch.setattr(compiled, "ENABLED", True)
            np.testing.assert_allclose(ours[1], theirs[1], rtol=1e-9, atol=1e-16)
            assert theirs[1].max() > 1e-9  # the estimate is not trivially zero
            ours, theirs = ours[0], theirs[0]
        else:
            ours = fast.step(x, u, h[0], validate=False)
            monkeypatch.setattr(compiled, "ENABLED", False)
            theirs = ref.step(x_ref, u, h[0], validate=False)
            monkeypatch.setattr(compiled, "ENABLED", True)
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-12)
        assert np.abs(ours - x).max() > 1e-4  # the state moved
        x, x_ref = ours, theirs
    np.testing.assert_array_equal(fast.surface._slot_ok, ref.surface._slot_ok)
    np.testing.assert_allclose(fast.surface._slot_uv, ref.surface._slot_uv, rtol=0, atol=1e-10)


def test_plates_cf4_kernel_gives_up_and_restores_the_warm_starts():
    """A stage that breaks the singularity rule: the whole call goes back to the numpy path."""
    from rollrl.errors import SingularConfigurationError
    from rollrl.kinematics import plates
    from rollrl.kinematics.plates import Plates

    fast, _, x, rng = _plates_pair("mixed", 16, 8)
    strict = Plates(fast.surface, min_gap_ratio=0.999)  # every contact axis is "singular"
    before = strict.surface.save_slots()
    u, h = rng.uniform(-0.1, 0.1, (16, 2)), np.full(16, 0.01)
    plates.KERNEL_COUNTS.clear()
    assert strict._compiled_cf4(x, u, h, True) is None
    assert plates.KERNEL_COUNTS["whole_calls"] == 1 and not plates.KERNEL_COUNTS["fallback_rows"]
    for a, b in zip(strict.surface.save_slots(), before, strict=True):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(SingularConfigurationError):
        strict.doubling_step(x, u, h)


def test_mixed_degree_batch_is_served_by_the_kernel(monkeypatch):
    """The wide set (degrees 4 and 6) goes through one compiled query, equal to the numpy one."""
    fast, ref, rng = _batch_pair("wide", 9)
    assert {4, 6} <= set(fast._degree.tolist())
    numpy_support = ShapeBatch._harmonic_support
    served_by_numpy = []

    def spy(self, *args):
        served_by_numpy.append(compiled.ENABLED)
        return numpy_support(self, *args)

    monkeypatch.setattr(ShapeBatch, "_harmonic_support", spy)
    _query_both(monkeypatch, fast, ref, rng, 4, (1, -1))
    assert served_by_numpy and not any(served_by_numpy)  # only the reference took that path
    np.testing.assert_array_equal(fast._slot_ok, ref._slot_ok)
    np.testing.assert_allclose(fast._slot_uv, ref._slot_uv, rtol=0, atol=1e-12)


@pytest.mark.parametrize("kwargs", [{"object_set": "wide"}, {"object_set": "mixed"},
                                    {"object_set": "mixed", "privileged": True},
                                    {"object_set": "mixed", "step_tolerance": None}])
def test_env_rollout_matches_numpy_on_every_physics_path(monkeypatch, kwargs):
    """20 steps of PlateRoll: the doubling trials, the a-priori/fixed steps, mixed degrees.

    ``wide`` and the first ``mixed`` run the default env (sensing on, step-controlled truth).
    """
    def rollout():
        venv = make_vec_env("rollrl/PlateRoll-v0", 12, seed=5, **kwargs)
        obs = [venv.reset()]
        rng = np.random.default_rng(6)
        for _ in range(20):
            obs.append(venv.step(rng.uniform(-1, 1, (12, 2)).astype(np.float32))[0])
        return np.array(obs), venv.core.physics.state()

    from rollrl.kinematics.plates import Plates

    served = []

    def spying(kernel):
        def spy(self, *args):
            res = kernel(self, *args)
            served.append(res is not None)
            return res
        return spy

    for name in ("_compiled_cf4", "controlled_period"):
        monkeypatch.setattr(Plates, name, spying(getattr(Plates, name)))
    obs, x = rollout()
    assert sum(served) >= 20  # the compiled steps served the physics calls
    monkeypatch.setattr(compiled, "ENABLED", False)
    obs_ref, x_ref = rollout()
    np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(obs, obs_ref, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("doubling", [True, False])
def test_plates_cf4_redoes_only_the_rows_that_need_the_generic_solve(monkeypatch, doubling):
    """One row left to the generic support solve: only it takes the numpy path.

    Row 0 holds an axis-aligned superellipsoid upright (n = e_z: its support point sits on the
    pole of the chart) and barely moves, so every stage's solve starts within 1e-3 rad of the
    pole and the fast solve gives it up; the other rows roll normally.  The mixed batch must
    equal each row computed alone on the numpy path (its own ShapeBatch), to the round-off of
    converged Newton iterates (1e-12, as above), and the kernel must have kept the other rows.
    """
    from rollrl.geometry.so3 import matrix_to_quat, random_rotations
    from rollrl.kinematics import plates

    objs = object_set("mixed", "train").objects
    harm = [i for i, o in enumerate(objs) if o.semi_axes is None]
    assert objs[harm[0]].name.startswith("superellipsoids/")
    B = 8
    assign = np.array(harm[:B])
    rng = np.random.default_rng(0)
    q = matrix_to_quat(random_rotations(B, rng))
    q[0] = (1.0, 0.0, 0.0, 0.0)
    u = rng.uniform(-0.1, 0.1, (B, 2))
    u[0] = (1e-4, 0.0)
    h = rng.uniform(0.005, 0.02, B)
    system = plates.Plates(ShapeBatch(objs, assign), min_gap_ratio=0.05)
    x = system.initial_state(q, np.zeros((B, 2)))
    plates.KERNEL_COUNTS.clear()
    fine, coarse, err = system._compiled_cf4(x, u, h, doubling)
    counts = dict(plates.KERNEL_COUNTS)
    assert counts.get("fallback_rows") == 1 and not counts.get("whole_calls")

    monkeypatch.setattr(compiled, "ENABLED", False)
    for i in range(B):
        alone = plates.Plates(ShapeBatch(objs, assign[i:i + 1]), min_gap_ratio=0.05)
        xi = alone.initial_state(q[i:i + 1], np.zeros((1, 2)))
        np.testing.assert_allclose(xi, x[i:i + 1], rtol=0, atol=1e-14)
        if doubling:
            ref, ref_coarse = alone._doubling_pair(xi, u[i:i + 1], h[i:i + 1])
            np.testing.assert_allclose(coarse[i:i + 1], ref_coarse, rtol=0, atol=1e-12)
            np.testing.assert_allclose(err[i:i + 1], alone.doubling_error(ref, ref_coarse),
                                       rtol=1e-9, atol=1e-16)
        else:
            ref = alone._fixed_steps(xi, u[i:i + 1], h[i:i + 1], 1)
        np.testing.assert_allclose(fine[i:i + 1], ref, rtol=0, atol=1e-12)
        # The warm starts left behind are the row's own (a solve written to the wrong row or
        # not restored before the redo would show here).
        np.testing.assert_array_equal(system.surface._slot_ok[i], alone.surface._slot_ok[0])
        np.testing.assert_allclose(system.surface._slot_uv[i], alone.surface._slot_uv[0],
                                   rtol=0, atol=1e-10)
    assert np.abs(fine[1:] - x[1:]).max() > 1e-4  # the other rows rolled


# -- the planner's rollouts on one body: Plates(surface) through a private ShapeBatch -----------
def _one_body(kind: str):
    from rollrl.geometry import Ellipsoid, FittedEllipsoid, StarSurface
    from rollrl.geometry.so3 import random_rotations

    if kind == "ellipsoid":
        return Ellipsoid((0.035, 0.03, 0.022))
    if kind == "fitted":  # turned and moved off the origin: the reconstruction's ellipsoids
        R = random_rotations(1, np.random.default_rng(7))[0]
        return FittedEllipsoid((0.002, -0.001, 0.003), (0.035, 0.03, 0.022), R)
    star = StarSurface.random(6, seed=2, amplitude=0.15)
    assert star.is_convex
    return star


@pytest.mark.parametrize("kind", ["ellipsoid", "fitted", "star"])
def test_one_body_support_batch_matches_the_surface(kind):
    """ShapeBatch.of_surface answers as the surface's own support map, to round-off.

    Both solves converge by Newton to 1e-12 rad; the point then moves by at most the radius of
    curvature (≤ 0.1 m here) times that angle, 1e-13 m (closed form: a few ε times the radius).
    """
    surface = _one_body(kind)
    rng = np.random.default_rng(4)
    n = rng.normal(size=(64, 3))
    batch = ShapeBatch.of_surface(surface, 64)
    for _ in range(3):  # cold, then warm-started from the last answer
        np.testing.assert_allclose(batch.support_point(n), surface.support_point(n), rtol=0,
                                   atol=1e-13)
        n = n + 0.05 * rng.normal(size=n.shape)
    assert not batch.take_failures().any()


@pytest.mark.parametrize("kind", ["ellipsoid", "fitted",
                                  pytest.param("star", marks=pytest.mark.slow)])
def test_planner_rollouts_on_one_body_are_compiled_and_match_numpy(monkeypatch, kind):
    """The endpoint map of Plates(Ellipsoid) / Plates(StarSurface) in the compiled plates step
    against the numpy model: the endpoints, their Jacobian, and a plan on each.

    The support points agree to 1e-13 m (above), so the states after 10 CF4 doubling trials
    agree to ~1e-12 and the forward differences (step 1e-6) to 2·1e-12/1e-6 = 2e-6; the plans to
    the round-off of their Jacobians carried along the path (``PLAN_ATOL``, derived in
    tests/test_planning.py).  The star's numpy plan (cold generic solves) takes minutes on a
    loaded machine, hence ``slow``; its rollouts and Jacobian are checked by the default run
    (:func:`test_planner_jacobian_on_a_star_body_matches_numpy`).
    """
    from rollrl.kinematics import plates
    from rollrl.planning import ContinuationPlanner

    maps, x0, lam, goal = _one_body_maps(kind)
    calls = plates.KERNEL_COUNTS["rollout_calls"]
    fast = [maps[0].endpoint(x0, lam), ContinuationPlanner(maps[0]).plan(x0, goal)]
    assert plates.KERNEL_COUNTS["rollout_calls"] > calls  # the kernel served the rollouts
    monkeypatch.setattr(compiled, "ENABLED", False)
    ref = [maps[1].endpoint(x0, lam), ContinuationPlanner(maps[1]).plan(x0, goal)]
    np.testing.assert_allclose(fast[0], ref[0], rtol=0, atol=1e-12)
    assert fast[1].success and ref[1].success
    np.testing.assert_allclose(fast[1].controls, ref[1].controls, rtol=0, atol=PLAN_ATOL)


def test_planner_jacobian_on_a_star_body_matches_numpy(monkeypatch):
    """Residual and forward-difference Jacobian (the default) of a star body, compiled against
    numpy.

    States to 1e-12 (above), so J, a difference of two rows over h = 1e-6, to
    2·1e-12 / 1e-6 = 2e-6 at the most.
    """
    maps, x0, lam, goal = _one_body_maps("star")
    fast = maps[0].residual_and_jacobian(x0, lam[0], goal)
    monkeypatch.setattr(compiled, "ENABLED", False)
    ref = maps[1].residual_and_jacobian(x0, lam[0], goal)
    np.testing.assert_allclose(fast[0], ref[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast[1], ref[1], rtol=0, atol=2e-6)
    assert np.abs(ref[1]).max() > 1.0  # the Jacobian is not trivially small


def _one_body_maps(kind: str):
    """Three endpoint maps of Plates(body) (10 steps, 1 harmonic), a state, 12 λ and a goal."""
    from rollrl.geometry.so3 import matrix_to_quat, random_rotations
    from rollrl.kinematics.plates import Plates
    from rollrl.planning import EndpointMap, FourierBasis, OrientationGoal

    surface = _one_body(kind)
    rng = np.random.default_rng(5)
    maps = [EndpointMap(Plates(surface), FourierBasis(2, 1, 0.5), n_steps=10) for _ in range(3)]
    x0 = maps[0].system.initial_state(matrix_to_quat(random_rotations(1, rng)))
    lam = rng.normal(size=(13, 6)) * 0.05
    # A reachable goal: where another control takes the body.
    goal = OrientationGoal(maps[2].system.rotation(maps[2].endpoint(x0, lam[:1]))[0])
    return maps, x0, lam[1:], goal


@pytest.mark.parametrize("enabled", [True, False])
def test_generic_support_solve_shrinks_per_row_bodies_with_their_own_coefficients(
        monkeypatch, enabled):
    # Rows of a _RowHarmonics are different bodies (per-row operands F[b]).  The generic solve
    # drops the rows that converged; the jets of the rest must come from their own rows of F
    # (a shrunk uv against the full F is the einsum mismatch of an env reset, issue 16).
    monkeypatch.setattr(compiled, "ENABLED", enabled)
    F, rows, _, rng = _rows(5, 60)
    n = rng.standard_normal((60, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    surf = _RowHarmonics(F[rows], 4)

    def alone(uv0):  # the unshrunk reference: each row solved in a batch of its own
        return np.concatenate([_RowHarmonics(F[rows[i : i + 1]], 4).support_parameters(
            n[i : i + 1], uv0[i : i + 1]) for i in range(60)])

    uv0 = surf.initial_parameters(n)
    uv0[:35] = alone(uv0)[:35]  # these converge at the first jet; the other 25 iterate
    ref = alone(uv0)
    sizes = []
    jet_rows = _RowHarmonics.jet_rows

    def recording(self, act, uv):
        sizes.append(len(act))
        return jet_rows(self, act, uv)

    monkeypatch.setattr(_RowHarmonics, "jet_rows", recording)
    uv = surf.support_parameters(n, uv0)
    assert sizes and max(sizes) <= 25 and min(sizes) < 25  # the batch shrank, then shrank again
    np.testing.assert_array_equal(uv[:35], uv0[:35])
    # Each row's iterates are the same Newton steps as alone (its jet does not depend on the
    # other rows), so they differ by the rounding of a 25-term sum (64·25 ε with margin) carried
    # through the step δα = (K M)⁻¹ δn.
    g = contact_geometry_from_jet(surf.jet(uv), strict=False)
    cond = np.linalg.norm(np.linalg.inv(g.curvature @ g.metric), ord=2, axis=(1, 2))
    atol = 64 * 25 * EPS * cond.max()
    np.testing.assert_allclose(uv, ref, rtol=0, atol=atol)
    # And they are support points to the solve's tolerance, each of its own body.
    assert np.all(angle_between(g.normal, n) < 1e-12)


# -- the compiled step computes Plates' own kinematics only --------------------------------------
def _normal_spin_plates():
    """A Plates subclass with another contact law (ω_z = 0, soft fingers), and a plain one."""
    from rollrl.geometry.so3 import cross
    from rollrl.kinematics.plates import Plates

    class NormalSpin(Plates):
        def rates(self, x, u):
            r = super().rates(x, u)
            dh = r["d"] / np.linalg.norm(r["d"], axis=-1, keepdims=True)
            omega = r["omega"] - (r["omega"][..., 2] / dh[..., 2])[..., None] * dh
            return {**r, "omega": omega, "odot": cross(omega, x[..., 9:12] - r["c_bot"])}

    class Plain(Plates):
        """Adds nothing the kernel computes: still compiled."""

    return Plates, NormalSpin, Plain


@pytest.mark.parametrize("surface", ["ellipsoid", "env batch"])
def test_a_plates_subclass_with_its_own_rates_is_not_stepped_by_the_kernel(monkeypatch, surface):
    """Plates(Ellipsoid) and an env's ShapeBatch step in the kernel, which computes Plates.rates;
    a subclass redefining ``rates`` must step with its own law (the numpy path), a subclass
    redefining nothing the kernel computes keeps the kernel."""
    from rollrl.geometry import Ellipsoid
    from rollrl.kinematics import plates

    Plates, NormalSpin, Plain = _normal_spin_plates()
    rng = np.random.default_rng(7)
    B = 8
    if surface == "ellipsoid":
        make = lambda: Ellipsoid((0.035, 0.03, 0.022))  # noqa: E731
    else:
        objs = object_set("mixed", "train").objects
        assign = rng.integers(0, len(objs), B)
        make = lambda: ShapeBatch(objs, assign)  # noqa: E731
    from rollrl.geometry.so3 import matrix_to_quat, random_rotations

    q = matrix_to_quat(random_rotations(B, rng))
    u = 0.05 * rng.normal(size=(B, 2))
    out = {}
    for cls in (Plates, NormalSpin, Plain):
        for enabled in (True, False):
            monkeypatch.setattr(compiled, "ENABLED", enabled)
            model = cls(make())
            x0 = model.initial_state(q)
            calls = plates.KERNEL_COUNTS["calls"]
            out[cls, enabled] = model.step(x0, u, 0.2, substeps=4)
            out[cls, enabled, "kernel"] = plates.KERNEL_COUNTS["calls"] > calls
    assert out[Plates, True, "kernel"] and out[Plain, True, "kernel"]
    assert not out[NormalSpin, True, "kernel"]
    assert not any(out[cls, False, "kernel"] for cls in (Plates, NormalSpin, Plain))
    # Each class as its own numpy model: kernel and numpy support points agree to ~1e-13 m (a
    # few ε of the radius), the states after 4 steps to well within 1e-11.
    for cls in (Plates, NormalSpin, Plain):
        np.testing.assert_allclose(out[cls, True], out[cls, False], rtol=0, atol=1e-11)
    # The laws differ by ω_z ≈ |ω| (an O(1) rotation rate): far beyond round-off.
    assert np.abs(out[NormalSpin, True][:, :9] - out[Plates, True][:, :9]).max() > 1e-3


def test_a_surface_subclass_that_redefines_its_body_has_no_shape_batch_form():
    from rollrl.geometry import Ellipsoid, StarSurface

    class Flattened(Ellipsoid):  # another support map on the same axes
        def support_point(self, n, uv0=None):
            return 0.5 * super().support_point(n, uv0)

    class Named(StarSurface):  # the same body under another name
        pass

    star = StarSurface.random(6, seed=2, amplitude=0.15)
    assert ShapeBatch.of_surface(Ellipsoid((0.035, 0.03, 0.022)), 4) is not None
    assert ShapeBatch.of_surface(Flattened((0.035, 0.03, 0.022)), 4) is None
    assert ShapeBatch.of_surface(Named(star.coefficients), 4) is not None


# -- the whole control step compiled: the physics call, the batched readings, the pose ----------
def _headline_rollout(steps: int, B: int, **kwargs):
    """``steps`` seeded random steps of the headline config's env (configs/plateroll.yaml).

    Returns (observations, rewards, terminations, states, singular flags), one row per step.
    """
    from rollrl.training.config import load_config

    env_kwargs = {**load_config("configs/plateroll.yaml", check_env=False).env.kwargs, **kwargs}
    venv = make_vec_env("rollrl/PlateRoll-v0", B, seed=11, **env_kwargs)
    obs, rew, done, xs, flags = [venv.reset()], [], [], [], []
    rng = np.random.default_rng(12)
    for _ in range(steps):
        o, r, d, _ = venv.step(rng.uniform(-1, 1, (B, 2)).astype(np.float32))
        obs.append(o)
        rew.append(r)
        done.append(d)
        xs.append(venv.core.physics.state())
        flags.append(venv.last_infos["singular"])  # before the auto-reset
    return tuple(np.array(a) for a in (obs, rew, done, xs, flags))


@pytest.mark.parametrize("kwargs", [{}, {"singular_ratio": 0.6, "max_steps": 15}])
def test_headline_env_rollout_matches_numpy_over_many_steps(monkeypatch, kwargs):
    """60 steps of the headline env on the compiled control step against the numpy path.

    The default, and a singularity threshold of 0.6 with 15-step episodes, so that episodes end
    by the rule and reset within the run: the kernel hands such calls back to the numpy path
    (a stage breaking the rule) or holds rows itself (at the end of a call); both are counted.
    Tolerances: a round-off difference of the paths (a few ε per support point, ~10⁻¹⁶ m·rad)
    grows about 3× over 25 steps here (docs/performance.md, the ``--perturb`` run), so over 60
    steps of 10 physics calls it stays below 600 · 4 ε · 3 ≈ 1e-12; the observations amplify a
    state difference by ≤ 10⁴ (the refit) and are float32, hence rtol 1e-5 (a missed or extra
    support query shows as the solve's 1e-7 rad, a wrong factor as more).
    """
    from rollrl.kinematics import plates

    plates.KERNEL_COUNTS.clear()
    ours = _headline_rollout(60, 12, **kwargs)
    counts = dict(plates.KERNEL_COUNTS)
    assert counts["period_calls"] == 600  # every physics call went to the compiled step
    if kwargs:
        assert ours[4].any() and ours[2].sum() > 24  # rule-ended and reset episodes
        assert counts.get("period_handed_back", 0) > 0
    monkeypatch.setattr(compiled, "ENABLED", False)
    ref = _headline_rollout(60, 12, **kwargs)
    obs, rew, done, x, flag = ours
    np.testing.assert_array_equal(flag, ref[4])
    np.testing.assert_array_equal(done, ref[2])
    np.testing.assert_allclose(x, ref[3], rtol=0, atol=1e-12)
    np.testing.assert_allclose(obs, ref[0], rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(rew, ref[1], rtol=0, atol=1e-6)


def test_seeded_headline_rollouts_are_identical():
    """The same seed gives the same rollout, bit for bit, on the compiled control step."""
    a, b = _headline_rollout(12, 8), _headline_rollout(12, 8)
    for u, v in zip(a, b, strict=True):
        np.testing.assert_array_equal(u, v)


@pytest.mark.parametrize("kwargs", [{}, {"singular_ratio": 0.6, "max_steps": 15}])
def test_compiled_control_step_is_the_same_on_any_number_of_threads(monkeypatch, kwargs):
    """The control step's row chunks (``compiled.map_row_chunks``) on 1 or 3 threads, bit for bit.

    40 rows are 3 chunks (16, 16, 8); with the singularity threshold of 0.6 rows are held (the
    kernel's re-query of a chunk's contacts) and episodes reset within the run.
    """
    from rollrl.kinematics import plates

    runs = []
    for threads in (1, 3):
        monkeypatch.setattr(compiled, "THREADS", threads)
        plates.KERNEL_COUNTS.clear()
        runs.append(_headline_rollout(20, 40, **kwargs))
        assert plates.KERNEL_COUNTS["period_calls"] == 200
    if kwargs:
        assert runs[0][4].any()
    for a, b in zip(*runs, strict=True):
        np.testing.assert_array_equal(a, b)


def test_row_chunks_cover_the_rows_in_order(monkeypatch):
    monkeypatch.setattr(compiled, "THREADS", 2)
    assert compiled.map_row_chunks(lambda lo, hi: (lo, hi), 40) == [(0, 16), (16, 32), (32, 40)]
    assert compiled.map_row_chunks(lambda lo, hi: (lo, hi), 5) == [(0, 5)]
    for text in ("0", "two", "-1"):
        monkeypatch.setenv("ROLLRL_THREADS", text)
        with pytest.raises(InvalidInputError, match="ROLLRL_THREADS must be a whole number ≥ 1"):
            compiled._threads_from_env()
    monkeypatch.setenv("ROLLRL_THREADS", "3")
    assert compiled._threads_from_env() == 3
    # A forked child starts its own pool (the parent's threads do not exist there).
    compiled.map_row_chunks(lambda lo, hi: hi, 40)
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child
        os.write(write, bytes(compiled.map_row_chunks(lambda lo, hi: hi, 40)))
        os._exit(0)
    import select
    import signal

    ready = select.select([read], [], [], 20)[0]
    if not ready:  # the child hangs on the parent's dead pool
        os.kill(pid, signal.SIGKILL)
    os.waitpid(pid, 0)
    assert ready and os.read(read, 3) == bytes([16, 32, 40])


def test_controlled_period_holds_a_row_at_the_end_like_numpy(monkeypatch):
    """A row whose contact axis ends within the threshold is held by the kernel itself.

    One physics call of a batch with a threshold just above one row's final d_z/|d| (and
    below every stage's, which the model's own check sees at min_gap_ratio): the kernel flags
    and holds that row and queries the held contacts, as the numpy path; equal to it.
    """
    from rollrl.envs.objects import object_set as sets
    from rollrl.envs.physics import AnalyticPhysics
    from rollrl.geometry.so3 import matrix_to_quat, random_rotations

    objs = sets("wide", "train").objects
    rng = np.random.default_rng(3)
    B = 10
    q = matrix_to_quat(random_rotations(B, rng))
    u = rng.uniform(-0.1, 0.1, (B, 2))

    def physics(ratio):
        p = AnalyticPhysics(B, objs, singular_ratio=ratio)
        p.reset(np.arange(B), q, np.zeros((B, 2)), np.arange(B) % len(objs))
        return p

    probe = physics(0.05)
    probe.step(u, 0.015)
    c_top, c_bot = probe.contacts()
    d = c_top - c_bot
    ratio_end = d[:, 2] / np.linalg.norm(d, axis=1)
    row = int(np.argmin(np.where(probe.singular(), np.inf, ratio_end)))
    threshold = float(ratio_end[row]) * (1 + 1e-9)
    assert threshold > 0.05
    from rollrl.kinematics import plates

    out = []
    for enabled in (True, False):
        monkeypatch.setattr(compiled, "ENABLED", enabled)
        p = physics(0.05)
        p.singular_ratio = threshold  # the hold's threshold; the stages keep 0.05
        plates.KERNEL_COUNTS.clear()
        p.step(u, 0.015)
        if enabled:  # the kernel made the call and held the row itself
            assert plates.KERNEL_COUNTS["period_calls"] == 1
            assert not plates.KERNEL_COUNTS["period_handed_back"]
        out.append((p.state(), *p.contacts(), p.singular(), p.last_substeps))
    monkeypatch.setattr(compiled, "ENABLED", True)
    (x, ct, cb, flag, steps), ref = out
    assert flag[row] and flag.sum() == ref[3].sum()
    np.testing.assert_array_equal(flag, ref[3])
    np.testing.assert_array_equal(steps, ref[4])
    np.testing.assert_allclose(x, ref[0], rtol=0, atol=1e-14)
    np.testing.assert_allclose(ct, ref[1], rtol=0, atol=1e-14)
    np.testing.assert_allclose(cb, ref[2], rtol=0, atol=1e-14)


def test_batched_readings_draw_and_locate_as_successive_readings():
    """The k readings of a step in one sensor call equal k single readings, bit for bit.

    Per-reading noise streams (reading j takes the j-th pair of draws), the sensor model and
    the contact location are element-wise, so the batched call must give exactly the same
    numbers.
    """
    from rollrl.envs.sensing_estimate import SensingConfig, SensingEstimate
    from rollrl.sensing.ft_sensor import NANO17

    B, k = 9, 10
    rng = np.random.default_rng(2)
    c_top = rng.normal(0, 0.01, (B, k, 3)) + np.array([0, 0, 0.05])
    c_bot = rng.normal(0, 0.01, (B, k, 3)) * [1, 1, 0]
    s = c_top + rng.normal(0, 0.002, (B, k, 3)) * [1, 1, 0]
    F = 5.0 * (c_top - c_bot) / (c_top - c_bot)[..., 2:3]
    F[3, 4] = 0.0  # a reading without contact
    M = np.cross(c_top - s, F)
    key, counter = rng.integers(0, 2**62, B).astype(np.uint64), np.arange(B, dtype=np.uint64)
    single = SensingEstimate(B, SensingConfig(), NANO17)
    single.begin_step(key, counter)
    ests = [single._locate(F[:, j], M[:, j], s[:, j]) for j in range(k)]
    batched = SensingEstimate(B, SensingConfig(), NANO17)
    batched.begin_step(key, counter)
    est = batched._locate(F, M, s)
    assert batched.noise.call == single.noise.call == 2 * k
    for name in ("upper", "lower", "valid", "force_norm"):
        np.testing.assert_array_equal(getattr(est, name),
                                      np.stack([getattr(e, name) for e in ests], axis=1))
    assert not est.valid[3, 4] and est.valid.sum() == B * k - 1


@pytest.mark.parametrize("k", [1, 2, 7, 10])
def test_pose_readings_kernel_matches_numpy(monkeypatch, k):
    """``PoseIntegrator.update_readings`` compiled against numpy, readings without contact too.

    5 steps of k readings (each a trapezoid update and, per pair, a Magnus step): R entries
    are O(1) and each update adds a few ε of rounding, so ≤ 5·k·16 ε apart; o (≤ 0.1 m) the
    same relative to its size; the held contacts and flags are copies, so equal.
    """
    from rollrl.sensing.pose import PoseIntegrator

    B = 40
    out = []
    for enabled in (True, False):
        monkeypatch.setattr(compiled, "ENABLED", enabled)
        rng = np.random.default_rng(k)
        p = PoseIntegrator(B)
        p.reset(rng.random(B) < 0.9, np.tile([0.0, 0.0, 0.05], (B, 1)), np.zeros((B, 3)))
        for _ in range(5):
            up = rng.normal(0, 0.01, (B, k, 3)) + np.array([0, 0, 0.05])
            lo = rng.normal(0, 0.01, (B, k, 3))
            valid = rng.random((B, k)) < 0.85
            up[~valid], lo[~valid] = np.nan, np.nan
            vu = rng.normal(0, 0.1, (B, k, 3))
            vu[:, :, :2] = vu[:, :1, :2]  # one plate velocity per step
            p.update_readings(up, lo, valid, vu, np.zeros_like(vu), 0.015)
        out.append((p.R, p.o, p._c1, p._c2, p._ok))
    monkeypatch.setattr(compiled, "ENABLED", True)
    (R, o, c1, c2, ok), ref = out
    bound = 5 * k * 16 * EPS
    np.testing.assert_allclose(R, ref[0], rtol=0, atol=bound)
    np.testing.assert_allclose(o, ref[1], rtol=0, atol=bound * 0.1)
    np.testing.assert_array_equal(c1, ref[2])
    np.testing.assert_array_equal(c2, ref[3])
    np.testing.assert_array_equal(ok, ref[4])
    assert not np.allclose(R, np.eye(3))  # the pose moved


def test_row_loops_are_compiled_without_reference_counting():
    """The kernels' row loops run without numba's runtime (compiled._njit_bare).

    Under it, each array handed to an inlined helper is counted (an atomic increment and
    decrement), which was 87 % of the plates step on closed-form rows (docs/performance.md);
    the results are the same either way, so only this option shows a regression.  A kernel
    compiled so that allocates fails to compile, which the rollout tests above would show.
    """
    from rollrl.kinematics import plates
    from rollrl.sensing import pose

    loops = (compiled._support_rows, compiled._solve_rows, compiled._point_jet,
             plates._cf4_rows, plates._period_rows, pose._readings_rows)
    for fn in loops:
        assert fn.targetoptions.get("_nrt") is False, fn.py_func.__name__
    # The wrappers that allocate the scratch keep the runtime.
    for fn in (compiled.batch_support, compiled.fast_support, plates._plates_cf4,
               plates._plates_period, pose._readings_kernel):
        assert fn.targetoptions.get("_nrt", True) is not False, fn.py_func.__name__


@pytest.mark.parametrize("kind", ["ellipsoid", "star"])
def test_compiled_rollout_equals_the_interval_loop(monkeypatch, kind):
    """Plates.controlled_rollout (the endpoint map's interval loop in one kernel) against the
    loop of per-trial kernel calls it replaces (EndpointMap._advance): the same support queries
    per row and the same arithmetic, so the same states bit for bit, and the same step counts;
    with controls large enough that intervals need n = 2 and 4 (the plain-step branch), then a
    second call from the remembered counts (the halving branch).
    """
    from rollrl.kinematics import plates
    from rollrl.kinematics.plates import Plates

    maps, x0, lam, _ = _one_body_maps(kind)
    for scale in (1.0, 12.0, 1.0):  # gentle, fast (doubled counts), gentle again (halved)
        calls = plates.KERNEL_COUNTS["rollout_calls"]
        fast = maps[0].endpoint(x0, scale * lam)
        assert plates.KERNEL_COUNTS["rollout_calls"] == calls + 1
        with monkeypatch.context() as m:
            m.setattr(Plates, "controlled_rollout", lambda self, *a, **k: None)
            loop = maps[1].endpoint(x0, scale * lam)
        np.testing.assert_array_equal(fast, loop)
        np.testing.assert_array_equal(maps[0].interval_substeps, maps[1].interval_substeps)
        np.testing.assert_array_equal(maps[0].executed_substeps(), maps[1].executed_substeps())
        if scale > 1:
            assert maps[0].interval_substeps.max() >= 2  # the plain-step branch was taken


def test_compiled_rollout_hands_a_singular_rollout_back_to_the_loop(monkeypatch):
    """A rollout whose stage breaks the singularity rule is handed back whole: the slots and
    counts restored, and the loop raises as it did without the kernel."""
    from rollrl.errors import SingularConfigurationError
    from rollrl.kinematics import plates
    from rollrl.kinematics.plates import Plates
    from rollrl.planning import EndpointMap, FourierBasis

    maps, x0, lam, _ = _one_body_maps("ellipsoid")
    # The rule at d_z < 0.999 |d|: the tilted start breaks it at the first stage.
    strict = [EndpointMap(Plates(maps[0].system.surface, min_gap_ratio=0.999),
                          FourierBasis(2, 1, 0.5), n_steps=10) for _ in range(2)]
    counts = strict[0].interval_substeps.copy()
    back = plates.KERNEL_COUNTS["rollout_handed_back"]
    with pytest.raises(SingularConfigurationError):
        strict[0].endpoint(x0, lam)
    assert plates.KERNEL_COUNTS["rollout_handed_back"] == back + 1
    np.testing.assert_array_equal(strict[0].interval_substeps, counts)
    with monkeypatch.context() as m:
        m.setattr(Plates, "controlled_rollout", lambda self, *a, **k: None)
        with pytest.raises(SingularConfigurationError):
            strict[1].endpoint(x0, lam)
