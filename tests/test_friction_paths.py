"""The friction bottleneck of reorientations between plates, the mesh centroid, the friction cost.

Closed forms (rollrl/dynamics/friction_paths.py's module doc): an ellipsoid of revolution with
semi-axes a (the symmetry axis) and c has ρ(φ) = (a² − c²)|sin φ cos φ| / (a² sin²φ + c² cos²φ)
without gravity, whose maximum (a² − c²)/(2ac) on a ring separates the lying from the standing
poses; with the weight m g at the centre (the midpoint of the contact axis) the upper contact
carries (f_g + m g/2)/f_g times that ratio.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rollrl  # noqa: F401
from rollrl.dynamics.friction_paths import (
    friction_bottleneck,
    friction_path,
    upright_friction_ratios,
)
from rollrl.dynamics.plates_forces import GraspSpec
from rollrl.errors import InvalidInputError
from rollrl.geometry.analytic import Ellipsoid, Sphere
from rollrl.geometry.mesh import TriangleMesh, surface_mesh
from rollrl.geometry.so3 import quat_to_matrix

NO_WEIGHT = GraspSpec(grasp_force=5.0, mu=1.0)
# Grid error beyond the reported estimate: a path between vertices can cross the ridge below its
# peak by about h²|ρ''|/8 (h ≈ 0.035 rad at subdivision 5, |ρ''| ≲ 5 for these bodies): 1e-3.
RIDGE = 1e-3


def _peak(a: float, c: float) -> float:
    return (a * a - c * c) / (2 * a * c)


@pytest.mark.parametrize("phi", [0.2, 0.5, 0.9, 1.3])
def test_the_ratio_of_an_ellipsoid_of_revolution_is_the_closed_form(phi):
    a, c = 0.05, 0.02
    body = Ellipsoid([a, c, c])
    # φ from the plane ⟂ the symmetry axis x, at an azimuth 0.4 rad about x (the ratio ignores it)
    n = np.array([np.sin(phi), np.cos(phi) * np.cos(0.4), np.cos(phi) * np.sin(0.4)])
    rho = upright_friction_ratios(body, n, NO_WEIGHT)[0]
    expected = (a * a - c * c) * abs(np.sin(phi) * np.cos(phi)) / (
        a * a * np.sin(phi) ** 2 + c * c * np.cos(phi) ** 2)
    assert rho == pytest.approx(expected, rel=1e-10)


def test_the_upper_contact_carries_the_weight_on_the_axis_midpoint():
    a, c, phi = 0.05, 0.02, 0.5
    body = Ellipsoid([a, c, c])
    n = np.array([np.sin(phi), 0.0, np.cos(phi)])
    m = 0.08
    g = GraspSpec(grasp_force=5.0, mu=1.0, mass=m)
    geometric = upright_friction_ratios(body, n, NO_WEIGHT)[0]
    with_weight = upright_friction_ratios(body, n, g)[0]
    assert with_weight == pytest.approx((5.0 + m * 9.81 / 2) / 5.0 * geometric, rel=1e-10)


@pytest.mark.parametrize("axes, start, goal, expected", [
    # prolate: lying (x horizontal) to standing (x up) must cross the ring
    ((0.05, 0.02, 0.02), (0, 0, 1), (1, 0, 0), _peak(0.05, 0.02)),
    # oblate: flat on its face to standing on its rim
    ((0.045, 0.045, 0.015), (0, 0, 1), (1, 0, 0), _peak(0.045, 0.015)),
    # triaxial: the way round through the middle axis, the larger of its two legs
    ((0.05, 0.03, 0.02), (0, 0, 1), (1, 0, 0), max(_peak(0.03, 0.02), _peak(0.05, 0.03))),
])
def test_the_bottleneck_is_the_closed_form(axes, start, goal, expected):
    b = friction_bottleneck(Ellipsoid(list(axes)), start, goal, NO_WEIGHT)
    assert abs(b.value - expected) <= 2 * b.grid_error + RIDGE
    assert b.start == pytest.approx(0.0, abs=1e-12) and b.goal == pytest.approx(0.0, abs=1e-12)
    assert b.feasible == (expected <= 1.0)


def test_the_bottleneck_with_the_weight_and_a_path_that_needs_none():
    a, c, m = 0.05, 0.02, 0.08
    body = Ellipsoid([a, c, c])
    g = GraspSpec(grasp_force=5.0, mu=1.1, mass=m)
    b = friction_bottleneck(body, [0, 0, 1], [1, 0, 0], g)
    assert abs(b.value - (1 + m * 9.81 / 10.0) * _peak(a, c)) <= 2 * b.grid_error + RIDGE
    assert b.value > 1.12 and b.mu == 1.1 and not b.feasible
    # Lying to lying (turned about the axis): along the equator ρ = 0 throughout.  ρ is steep
    # across that valley (slope (a² − c²)/c² = 5.25), so grid paths beside it overestimate ρ*
    # by about the slope times their distance from it; the estimate says so and it shrinks.
    flat = [friction_bottleneck(body, [0, 0, 1], [0, 1, 0], g, s) for s in (5, 6)]
    for f in flat:
        assert f.value <= 2 * f.grid_error + RIDGE and f.feasible
    assert flat[1].value < 0.6 * flat[0].value
    assert friction_bottleneck(Sphere(0.03), [0, 0, 1], [1, 0, 0], g).value < 1e-12


def _edge(subdivisions: int) -> float:
    """The longest edge of the subdivided icosahedron (rad): the grid's step."""
    from rollrl.dynamics.friction_paths import _grid
    v, e = _grid(subdivisions)
    return float(np.max(np.arccos(np.einsum("ei,ei->e", v[e[:, 0]], v[e[:, 1]]))))


def test_the_friction_path_goes_round_through_the_middle_axis():
    # Triaxial a > b > c, lying on c to standing on a: the direct way crosses the ridge at
    # _peak(a, c) = 1.05, the way round through b (the closed forms above) reaches only the
    # larger of its legs, 0.533; the path is that way, its largest ratio is the bottleneck.
    a, b, c = 0.05, 0.03, 0.02
    body = Ellipsoid([a, b, c])
    start, goal = np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0])
    p = friction_path(body, start, goal, NO_WEIGHT)
    expected = max(_peak(b, c), _peak(a, b))
    assert abs(p.value - expected) <= 2 * friction_bottleneck(
        body, start, goal, NO_WEIGHT, 4).grid_error + RIDGE
    assert p.value == pytest.approx(friction_bottleneck(body, start, goal, NO_WEIGHT, 4).value,
                                    abs=1e-12)
    assert p.ratios.max() == pytest.approx(p.value, abs=1e-12) and p.value < 0.6 < _peak(a, c)
    np.testing.assert_allclose(p.points[0], start, atol=1e-15)
    np.testing.assert_allclose(p.points[-1], goal, atol=1e-15)
    # ρ recomputed at the points, and the points a chain of grid neighbours
    np.testing.assert_allclose(p.ratios, upright_friction_ratios(body, p.points, NO_WEIGHT),
                               rtol=1e-12, atol=1e-15)
    steps = np.arccos(np.clip(np.einsum("ki,ki->k", p.points[1:], p.points[:-1]), -1, 1))
    assert steps.max() <= _edge(4) * (1 + 1e-9)
    # Round towards b: the direct way (the x–z great circle, y = 0) crosses 1.05, so the path
    # must leave it far: near the x–z plane ρ is within a grid step's slope of the ridge.
    assert np.abs(p.points[:, 1]).max() > 0.5


def test_the_friction_path_between_lying_poses_stays_in_the_valley():
    # Prolate about x, lying to lying (turned about x): ρ = 0 on the great circle x = 0; the
    # shortest path at the bottleneck keeps within a few grid steps of it, a quarter turn long.
    body = Ellipsoid([0.05, 0.02, 0.02])
    p = friction_path(body, [0, 0, 1], [0, 1, 0], NO_WEIGHT)
    h = _edge(4)
    assert np.abs(p.points[:, 0]).max() <= 2 * h
    length = np.arccos(np.clip(np.einsum("ki,ki->k", p.points[1:], p.points[:-1]), -1, 1)).sum()
    assert np.pi / 2 <= length <= np.pi / 2 * 1.15
    # A sphere: every path is free; the shortest is the great circle's quarter, to the grid
    # (paths along the icosahedron's edges are 6–11 % longer than the geodesic here).
    s = friction_path(Sphere(0.03), [0, 0, 1], [1, 0, 0], NO_WEIGHT)
    assert s.value < 1e-12
    ls = np.arccos(np.clip(np.einsum("ki,ki->k", s.points[1:], s.points[:-1]), -1, 1)).sum()
    assert np.pi / 2 <= ls <= np.pi / 2 * 1.15


def test_bad_arguments_are_named():
    body = Sphere(0.03)
    with pytest.raises(InvalidInputError, match="n_start must be non-zero"):
        friction_bottleneck(body, [0, 0, 0], [1, 0, 0], NO_WEIGHT)
    with pytest.raises(InvalidInputError, match="n_goal must hold 3-vectors"):
        friction_bottleneck(body, [0, 0, 1], [1, 0], NO_WEIGHT)
    for bad in (1, 8, 2.5):
        with pytest.raises(InvalidInputError, match=f"subdivisions .* got {bad}"):
            friction_bottleneck(body, [0, 0, 1], [1, 0, 0], NO_WEIGHT, subdivisions=bad)
        with pytest.raises(InvalidInputError, match=f"subdivisions .* got {bad}"):
            friction_path(body, [0, 0, 1], [1, 0, 0], NO_WEIGHT, subdivisions=bad)
    with pytest.raises(InvalidInputError, match="n_goal must be non-zero"):
        friction_path(body, [0, 0, 1], [0, 0, 0], NO_WEIGHT)


def test_the_mesh_centroid():
    # A unit cube of 12 outward triangles: exactly its centre.
    v = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float)
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    cube = TriangleMesh(v, f, np.zeros_like(v))
    assert cube.volume() == pytest.approx(1.0, rel=1e-14)
    np.testing.assert_allclose(cube.centroid(), [0.5, 0.5, 0.5], rtol=0, atol=1e-15)
    # A shifted ellipsoid's mesh: its centre, to the mesh's error (≪ its 2 cm extent).
    centre = np.array([0.004, -0.002, 0.003])
    mesh = surface_mesh(Ellipsoid([0.03, 0.02, 0.015], center=centre), 4)
    np.testing.assert_allclose(mesh.centroid(), centre, atol=2e-6)


def test_the_env_friction_cost_is_the_excess_of_the_ratio():
    w, soft = 3.0, 0.05
    env = gym.make("rollrl/PlateRoll-v0", reward={"friction": w}, soft_friction_ratio=soft)
    core = env.unwrapped.core
    _, info = env.reset(seed=3, options={"object": 0})
    assert info["reward_friction"] == 0.0
    rng = np.random.default_rng(1)
    costs = []
    for _ in range(6):
        _, r, term, trunc, info = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        # ρ again through the body frame: the support map along n = Rᵀe_z (no weight).
        R = quat_to_matrix(np.asarray(info["orientation"])[None])[0]
        body = core.objects[int(info["object"])].surface
        rho = upright_friction_ratios(body, R.T @ [0.0, 0.0, 1.0], NO_WEIGHT)[0]
        assert info["friction_ratio"] == pytest.approx(rho, rel=1e-6, abs=1e-9)
        assert info["reward_friction"] == pytest.approx(-w * max(0.0, rho - soft) ** 2,
                                                        rel=1e-6, abs=1e-12)
        assert r == pytest.approx(sum(v for k, v in info.items() if k.startswith("reward_")))
        costs.append(info["reward_friction"])
        if term or trunc:
            break
    assert min(costs) < 0  # the test saw the term at work
    _, info = gym.make("rollrl/PlateRoll-v0").reset(seed=3)
    assert "reward_friction" not in info  # off by default
