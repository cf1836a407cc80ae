"""Rolling polyhedra (rollrl.geometry.polyhedron, rollrl.polyhedra): defects and Theorem 4 on
closed forms, exact roll maps (two derivations that must agree), the cube's lattice, reachable
sets and the tipping planner.

Tolerances: the roll maps compose planar rigid motions exactly up to rounding, ~1e-16 per
roll on unit-size bodies, so 1e-12 leaves a margin of 10⁴ while any wrong sign, angle or
offset is O(1).
"""

from __future__ import annotations

import math
import pickle
from fractions import Fraction

import numpy as np
import pytest

from rollrl.errors import InvalidInputError, NonConvexSurfaceError
from rollrl.polyhedra import (
    Configuration,
    PlanningError,
    Polyhedron,
    RollingPolyhedron,
    UnreachableTargetError,
    covering_radius,
    density_report,
    enumerate_reachable,
    lattice_structure,
    plan_rolls,
    rational_approximation,
    reachable_set_is_dense,
    target_grid,
    vertex_curvatures,
    wrap_angle,
)

PI = np.pi
# (solid, κ/π at every vertex, V, E, F, dihedral angle, volume for edge 1, heading order N)
PLATONIC = {
    "tetrahedron": (Fraction(1), 4, 6, 4, math.acos(1 / 3), 1 / (6 * math.sqrt(2)), 2),
    "cube": (Fraction(1, 2), 8, 12, 6, PI / 2, 1.0, 4),
    "octahedron": (Fraction(2, 3), 6, 12, 8, math.acos(-1 / 3), math.sqrt(2) / 3, 3),
    "icosahedron": (Fraction(1, 3), 12, 30, 20, math.acos(-math.sqrt(5) / 3),
                    5 * (3 + math.sqrt(5)) / 12, 6),
    "dodecahedron": (Fraction(1, 5), 20, 30, 12, math.acos(-1 / math.sqrt(5)),
                     (15 + 7 * math.sqrt(5)) / 4, 10),
}


def prism_345(height: float = 1.0) -> Polyhedron:
    """Right prism over the 3-4-5 triangle: κ = π − (angle of the triangle) at each vertex.

    The triangle's angles are π/2, atan(3/4), atan(4/3); tan of a rational multiple of π is
    rational only for multiples of π/4 (Niven), so atan(3/4)/π is irrational: dense.
    """
    tri = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 3.0]]) / 4.0
    return Polyhedron.from_vertices(np.concatenate([np.column_stack([tri, np.zeros(3)]),
                                                    np.column_stack([tri, np.full(3, height)])]))


def random_polyhedra(n: int = 6):
    return [Polyhedron.random(np.random.default_rng(seed)) for seed in range(n)]


def random_configuration(rp: RollingPolyhedron, rng) -> Configuration:
    return Configuration(int(rng.integers(rp.n_faces)), *rng.uniform(-1, 1, 2),
                         rng.uniform(-PI, PI))


# -- polyhedra and their curvature ----------------------------------------------------------------
@pytest.mark.parametrize("name", list(PLATONIC))
def test_platonic_solids_closed_forms(name):
    ratio, V, E, F, dihedral, volume, _ = PLATONIC[name]
    P = getattr(Polyhedron, name)(1.0)
    assert (P.n_vertices, P.n_edges, P.n_faces) == (V, E, F)
    np.testing.assert_allclose(P.vertex_defects, float(ratio) * PI, atol=1e-12)
    np.testing.assert_allclose(P.edge_lengths, 1.0, atol=1e-12)
    np.testing.assert_allclose(P.dihedral_angles, dihedral, atol=1e-12)
    assert P.volume == pytest.approx(volume, rel=1e-12)
    np.testing.assert_allclose(P.centroid, 0.0, atol=1e-12)
    assert abs(P.gauss_bonnet_residual()) < 1e-12
    # The public entry point, on the raw vertices, in input order.
    np.testing.assert_allclose(vertex_curvatures(P.vertices), P.vertex_defects, atol=1e-15)
    for face_angles in P.face_angles:  # regular faces
        np.testing.assert_allclose(face_angles, PI - 2 * PI / len(face_angles), atol=1e-12)


def test_cuboid_faces_are_merged_rectangles_with_outward_ccw_cycles():
    P = Polyhedron.cuboid(1.0, 2.0, 3.0)
    assert sorted(len(f) for f in P.faces) == [4] * 6
    np.testing.assert_allclose(sorted(P.face_areas), [2, 2, 3, 3, 6, 6], atol=1e-12)
    assert P.volume == pytest.approx(6.0)
    for cyc, n, d in zip(P.faces, P.normals, P.offsets, strict=True):
        p = P.vertices[cyc]
        np.testing.assert_allclose(p @ n, d, atol=1e-12)
        # Counter-clockwise seen from outside: the polygon's area vector points along n.
        assert np.cross(p, np.roll(p, -1, axis=0)).sum(axis=0) @ n > 0
        assert np.all(P.vertices @ n <= d + 1e-12)
    # Faces around each vertex are in cyclic (counter-clockwise from outside) order.
    for v, ring in enumerate(P.vertex_faces):
        normals = P.normals[ring]
        outward = P.vertices[v] - P.centroid
        turns = [np.cross(normals[i], normals[(i + 1) % 3]) @ outward for i in range(3)]
        assert all(t > 0 for t in turns)


def test_irregular_prism_closed_form_defects_and_density():
    P = prism_345()
    tri_angles = [PI / 2, math.atan2(3, 4), math.atan2(4, 3)]
    expected = np.array([PI - a for a in tri_angles] * 2)
    np.testing.assert_allclose(P.vertex_defects, expected, atol=1e-12)
    assert reachable_set_is_dense(P.vertices)
    report = density_report(P)
    assert report.dense and report.heading_order is None
    assert report.ratios[0] == Fraction(1, 2) and report.ratios[1] is None
    assert set(report.irrational_vertices.tolist()) == {1, 2, 4, 5}


def test_gauss_bonnet_and_euler_on_random_polyhedra():
    for seed in range(12):
        P = Polyhedron.random(np.random.default_rng(seed), n_points=int(5 + seed % 6))
        assert abs(P.gauss_bonnet_residual()) < 1e-12
        assert P.n_vertices - P.n_edges + P.n_faces == 2
        assert np.all(P.vertex_defects > 0)
        assert P.length_scale == pytest.approx(1.0)
        assert np.all((P.dihedral_angles > 0) & (P.dihedral_angles < PI))


def test_density_criterion_on_regular_and_irregular_solids():
    for name, (ratio, *_, order) in PLATONIC.items():
        P = getattr(Polyhedron, name)(0.03)
        report = density_report(P)
        assert not reachable_set_is_dense(P.vertices), name
        assert all(r == ratio for r in report.ratios), (name, report.ratios)
        assert report.heading_order == order
    for P in random_polyhedra():
        assert reachable_set_is_dense(P.vertices)
    # The cube stays rational under any rigid motion of its vertices.
    rng = np.random.default_rng(5)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    assert not reachable_set_is_dense(Polyhedron.cube(0.05).vertices @ q.T + rng.normal(size=3))


def test_rational_approximation_tolerance_and_denominator_bound():
    assert rational_approximation(1 / 3) == Fraction(1, 3)
    assert rational_approximation(1 / 3 + 1e-8) is None
    assert rational_approximation(1 / 3 + 1e-8, tol=1e-7) == Fraction(1, 3)
    assert rational_approximation(1 / 1009) is None  # denominator above the bound
    assert rational_approximation(1 / 1009, max_denominator=2000) == Fraction(1, 1009)
    assert rational_approximation(math.sqrt(2)) is None
    with pytest.raises(InvalidInputError, match="max_denominator"):
        rational_approximation(0.5, max_denominator=0)


def test_bad_vertex_sets_are_reported_clearly():
    cube = Polyhedron.cube(1.0).vertices
    cases = [
        (cube[:3], InvalidInputError, "at least 4 vertices"),
        (np.zeros((5, 2)), InvalidInputError, r"shape \(\.\.\., 3\)"),
        (np.vstack([cube, [np.nan, 0, 0]]), InvalidInputError, "non-finite"),
        (np.vstack([cube, cube[3]]), InvalidInputError, "vertices 3 and 8 coincide"),
        (np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.0]]), InvalidInputError,
         "coplanar"),
        (np.outer(np.arange(5.0), [1, 2, 3]), InvalidInputError, "collinear"),
        (np.vstack([cube, [0.1, 0.0, 0.2]]), NonConvexSurfaceError,
         "vertex 8 at .* strictly inside the hull"),
        (np.vstack([cube, [0.1, 0.2, 0.5]]), NonConvexSurfaceError, "vertex 8 .* on a face"),
        (np.vstack([cube, [0.5, 0.5, 0.1]]), NonConvexSurfaceError, "vertex 8 .* on an edge"),
    ]
    for points, error, match in cases:
        with pytest.raises(error, match=match):
            Polyhedron.from_vertices(points)
    with pytest.raises(NonConvexSurfaceError, match="strictly inside"):
        vertex_curvatures(np.vstack([cube, [0.0, 0.0, 0.0]]))
    # strict=False takes the hull and keeps its corners only.
    cloud = np.vstack([cube, [0.1, 0.0, 0.2], [0.1, 0.2, 0.5], [0.5, 0.5, 0.1]])
    hull = Polyhedron.from_vertices(cloud, strict=False)
    np.testing.assert_array_equal(hull.vertices, cube)
    assert [len(f) for f in hull.faces] == [4] * 6


# -- roll maps -----------------------------------------------------------------------------------
SOLIDS = {"cube": Polyhedron.cube(0.03), "tetrahedron": Polyhedron.tetrahedron(),
          "cuboid": Polyhedron.cuboid(1.0, 1.4, 0.7), "prism345": prism_345(0.8),
          "random": Polyhedron.random(np.random.default_rng(11), 9)}


@pytest.mark.parametrize("name", list(SOLIDS))
def test_planar_roll_agrees_with_the_physical_rotation_about_the_edge(name):
    """Two derivations: the unfolding T·E (planar) and Rodrigues' rotation of (R, p) about the
    edge line by π − φ_e; during the roll no vertex goes below the plane."""
    rp = RollingPolyhedron(SOLIDS[name])
    P = rp.polyhedron
    rng = np.random.default_rng(0)
    scale = P.length_scale
    for _ in range(4):
        c = random_configuration(rp, rng)
        R, p = rp.pose(c)
        z = P.vertices @ R[2] + p[2]
        assert abs(z.min()) < 1e-12 * scale and np.sum(np.abs(z) < 1e-12 * scale) >= 3
        np.testing.assert_allclose(R @ P.normals[c.face], [0, 0, -1], atol=1e-12)
        for k in range(rp.n_edges[c.face]):
            after = rp.roll(c, k)
            R1, p1 = rp.pose(after)
            R2, p2 = rp.tip(c, k)
            np.testing.assert_allclose(R1, R2, atol=1e-12)
            np.testing.assert_allclose(p1, p2, atol=1e-12 * scale)
            for fraction in np.linspace(0, 1, 9):
                Rf, pf = rp.tip(c, k, fraction)
                assert (P.vertices @ Rf[2] + pf[2]).min() > -1e-12 * scale
            back = rp.configuration_from_pose(R1, p1)
            assert back.face == after.face
            np.testing.assert_allclose(back.pose2d, after.pose2d, atol=1e-12 * scale)
            # The reference point's arc is longer than its ground displacement.
            step = np.linalg.norm(rp.world_displacements(c)[k])
            assert step <= rp.arc_length[c.face, k] + 1e-12


@pytest.mark.parametrize("name", list(SOLIDS))
def test_rolling_forward_then_back_restores_the_state(name):
    rp = RollingPolyhedron(SOLIDS[name])
    rng = np.random.default_rng(1)
    scale = rp.polyhedron.length_scale
    start = random_configuration(rp, rng)
    for k in range(rp.n_edges[start.face]):
        back = rp.roll(rp.roll(start, k), rp.back_edge(start.face, k))
        assert back.face == start.face
        np.testing.assert_allclose(back.pose2d, start.pose2d, atol=1e-12 * scale)
    # A long random sequence, then the back edges in reverse order.
    c, backs = start, []
    for _ in range(60):
        k = int(rng.integers(rp.n_edges[c.face]))
        backs.append(rp.back_edge(c.face, k))
        c = rp.roll(c, k)
    for k in reversed(backs):
        c = rp.roll(c, k)
    assert c.face == start.face
    assert abs(wrap_angle(c.heading - start.heading)) < 1e-12
    np.testing.assert_allclose(c.position, start.position, atol=1e-12 * scale)


@pytest.mark.parametrize("name", list(SOLIDS))
def test_rolling_around_a_vertex_turns_by_its_curvature(name):
    """The closed form behind Theorem 4: around vertex v the first face comes back turned
    by +κ_v about v's ground point (a wrong defect or sign moves it by O(1))."""
    rp = RollingPolyhedron(SOLIDS[name])
    P = rp.polyhedron
    c = Configuration(0, 0.2, -0.1, 0.3)
    for v in rp.vertex_cycle[0]:
        seq = rp.around_vertex(c, v)
        assert len(seq) == len(P.vertex_faces[v])
        out = rp.reach(c, seq)
        pv, kappa = rp.vertex_position(c, v), P.vertex_defects[v]
        rot = np.array([[np.cos(kappa), -np.sin(kappa)], [np.sin(kappa), np.cos(kappa)]])
        assert out.face == c.face
        np.testing.assert_allclose(out.position, rot @ (c.position - pv) + pv, atol=1e-12)
        assert abs(wrap_angle(out.heading - c.heading - kappa)) < 1e-12
        np.testing.assert_allclose(rp.vertex_position(out, v), pv, atol=1e-12)


def test_cube_rolls_by_one_edge_and_batched_rolls_match():
    a = 0.03
    rp = RollingPolyhedron(Polyhedron.cube(a))
    c = Configuration(0, 0.1, 0.2, 0.0)
    steps = rp.world_displacements(c)
    np.testing.assert_allclose(np.sort(np.linalg.norm(steps, axis=1)), a, atol=1e-15)
    np.testing.assert_allclose(np.abs(steps).sum(axis=1), a, atol=1e-15)  # axis-aligned
    np.testing.assert_allclose(rp.arc_length[0, :4], a / math.sqrt(2) * PI / 2)
    # The outward edge directions point where the rolls go.
    ang = rp.edge_directions(c)
    np.testing.assert_allclose(np.column_stack([np.cos(ang), np.sin(ang)]) * a, steps,
                               atol=1e-15)
    rng = np.random.default_rng(2)
    faces = rng.integers(rp.n_faces, size=50)
    poses = rng.uniform(-1, 1, (50, 3))
    edges = rng.integers(4, size=50)
    nf, npose = rp.roll_batch(faces, poses, edges)
    for i in range(50):
        one = rp.roll(Configuration.from_pose2d(faces[i], poses[i]), int(edges[i]))
        assert one.face == nf[i]
        np.testing.assert_allclose(one.pose2d, npose[i], atol=1e-15)


def test_roll_input_errors_and_pickling():
    rp = RollingPolyhedron(Polyhedron.tetrahedron())
    with pytest.raises(InvalidInputError, match="face 0 has 3 edges"):
        rp.roll(rp.start(), 3)
    with pytest.raises(InvalidInputError, match=r"face must be a face index in 0\.\.3"):
        rp.roll(Configuration(7), 0)
    with pytest.raises(InvalidInputError, match="non-finite"):
        rp.roll(Configuration(0, np.nan), 0)
    with pytest.raises(InvalidInputError, match="must be a Polyhedron"):
        RollingPolyhedron(np.eye(3))
    with pytest.raises(InvalidInputError, match="no face flat"):
        rp.configuration_from_pose(np.eye(3), np.array([0.0, 0.0, 1.0]))
    clone = pickle.loads(pickle.dumps(rp))
    assert clone.roll(rp.start(), 1) == rp.roll(rp.start(), 1)


# -- lattices --------------------------------------------------------------------------------------
def test_cube_lattice_closed_form():
    """Cube of edge a: N = 4, same-heading translations {a(m, n): m + n even} (mesh a√2,
    covering radius a), positions of a face the square lattice aℤ² (mesh a); a configuration
    of the start face at a(i, j) has heading (π/2)·m with m ≡ i + j (mod 2), and all of
    those within a few steps are reached."""
    a = 0.03
    rp = RollingPolyhedron(Polyhedron.cube(a))
    start = Configuration(0, 0.01, -0.02, 0.0)
    L = lattice_structure(rp, start)
    assert L.is_lattice and L.heading_order == 4
    b = L.translation_basis
    np.testing.assert_allclose(np.sort(np.abs(b).ravel()), [a] * 4, atol=1e-14)
    assert abs(b[0] @ b[1]) < 1e-15  # (a, a) and (a, −a) up to order and sign
    assert L.translation_mesh == pytest.approx(a * math.sqrt(2))
    assert L.translation_covering_radius == pytest.approx(a)
    assert L.position_mesh(0) == pytest.approx(a)
    np.testing.assert_allclose(np.sort(L.headings(0)), [-PI / 2, 0, PI / 2, PI], atol=1e-12)
    R = enumerate_reachable(rp, start, 10)
    on = R.faces == 0
    ij = (R.poses[on, :2] - start.position) / a
    m = R.poses[on, 2] / (PI / 2)
    np.testing.assert_allclose(ij, np.round(ij), atol=1e-9)
    np.testing.assert_allclose(m, np.round(m), atol=1e-9)
    parity = (np.round(ij).sum(axis=1) - np.round(m)) % 2
    assert np.all(parity == 0)
    found = {(int(i), int(j), int(k) % 4) for (i, j), k in zip(np.round(ij), np.round(m),
                                                                strict=True)}
    expected = {(i, j, k) for i in range(-2, 3) for j in range(-2, 3) for k in range(4)
                if abs(i) + abs(j) <= 2 and (i + j - k) % 2 == 0}
    assert expected <= found
    # Every enumerated configuration of every face lies on the predicted lattice.
    for i in range(0, len(R), 7):
        assert L.nearest(R.configuration(i)).distance < 1e-12


@pytest.mark.parametrize(("name", "order", "mesh"), [
    ("tetrahedron", 2, 2.0), ("octahedron", 3, math.sqrt(3)), ("icosahedron", 6, 1.0)])
def test_regular_solid_lattices_agree_with_enumeration(name, order, mesh):
    rp = RollingPolyhedron(getattr(Polyhedron, name)(1.0))
    L = lattice_structure(rp)
    assert L.is_lattice and L.heading_order == order
    assert L.translation_mesh == pytest.approx(mesh, rel=1e-12)
    R = enumerate_reachable(rp, depth=9)
    for i in range(len(R)):
        assert L.nearest(R.configuration(i)).distance < 1e-12
    # The smallest same-face, same-heading displacement found is the lattice mesh.
    same = []
    for f in range(rp.n_faces):
        sel = np.flatnonzero(R.faces == f)
        p = R.poses[sel]
        d = np.linalg.norm(p[:, None, :2] - p[None, :, :2], axis=-1)
        eq = np.abs(wrap_angle(p[:, None, 2] - p[None, :, 2])) < 1e-9
        d[~eq | (d < 1e-9)] = np.inf
        same.append(d.min())
    assert min(same) == pytest.approx(mesh, rel=1e-9)


def test_tetrahedron_footprints_tile_the_plane_once_each():
    """The regular tetrahedron unfolds onto the triangular tiling: every footprint is a tile
    and no two configurations share one (face and heading are functions of the tile)."""
    rp = RollingPolyhedron(Polyhedron.tetrahedron(1.0))
    R = enumerate_reachable(rp, depth=8)
    centers = np.array([rp.footprint(R.configuration(i)).mean(axis=0) for i in range(len(R))])
    d = np.linalg.norm(centers[:, None] - centers[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    assert d.min() == pytest.approx(1 / math.sqrt(3), rel=1e-9)  # adjacent tiles' centres


def test_finite_headings_without_a_lattice():
    """Rational curvatures do not make a lattice by themselves: the dodecahedron (N = 10, no
    lattice has 10-fold symmetry) and a box with incommensurable edges have dense positions;
    a box with commensurable edges has a fine lattice."""
    for P in (Polyhedron.dodecahedron(1.0), Polyhedron.cuboid(1.0, math.sqrt(2), PI / 3)):
        L = lattice_structure(RollingPolyhedron(P))
        assert L.heading_order in (10, 4) and not L.translations_discrete
        assert not L.is_lattice and L.translation_mesh == 0.0
    L = lattice_structure(RollingPolyhedron(Polyhedron.cuboid(1.0, 1.5, 0.75)))
    assert L.is_lattice and L.translation_mesh == pytest.approx(0.25 * math.sqrt(2))
    dense = lattice_structure(RollingPolyhedron(prism_345()))
    assert dense.heading_order is None and dense.nearest(Configuration(2, 5.0)).distance == 0


def test_nearest_reachable_configuration_off_the_lattice():
    rp = RollingPolyhedron(Polyhedron.cube(1.0))
    L = lattice_structure(rp)
    # Half a step east: the start itself or one step east (turned) are the nearest.
    near = L.nearest(Configuration(0, 0.5, 0.0, 0.0))
    assert near.exact and near.distance == pytest.approx(0.5)
    # One step east without turning: same heading needs m + n even -> distance 1 (a step
    # north or south of it, or back at the start).
    near = L.nearest(Configuration(0, 1.0, 0.0, 0.0))
    assert near.distance == pytest.approx(1.0)
    # A heading of π/4 anywhere on the lattice: ℓ·π/4 away from both neighbours.
    near = L.nearest(Configuration(0, 0.0, 0.0, PI / 4))
    assert near.distance == pytest.approx(PI / 4)
    assert L.contains(Configuration(0, 1.0, 0.0, PI / 2))


# -- reachable sets and covering radius ---------------------------------------------------------
def test_covering_radius_flat_on_the_cube_shrinking_on_an_irregular_polyhedron():
    cube = RollingPolyhedron(Polyhedron.cube(1.0))
    targets = target_grid([0.0, 0.0], 1.0, 9, 8)
    R = enumerate_reachable(cube, depth=10)
    radii = covering_radius(R, 0, targets, by_depth=True)
    assert np.all(np.diff(radii) <= 1e-15)
    L = lattice_structure(cube)
    exact = max(L.nearest(Configuration.from_pose2d(0, t)).distance for t in targets)
    assert radii[-1] == pytest.approx(exact, rel=1e-12)
    assert radii[-4] == pytest.approx(exact, rel=1e-12)  # already flat
    rp = RollingPolyhedron(Polyhedron.random(np.random.default_rng(0)))
    R = enumerate_reachable(rp, depth=13)
    radii = covering_radius(R, 0, targets, by_depth=True)
    assert np.all(np.diff(radii) <= 1e-15)
    assert radii[13] < 0.75 * radii[8]
    assert len(R) == 1 + sum(3 * 2 ** (d - 1) for d in range(1, 14))  # triangles, no repeats
    seq = R.sequence(len(R) - 1)
    assert len(seq) == 13
    np.testing.assert_allclose(rp.reach(rp.start(), seq).pose2d, R.poses[-1], atol=1e-12)


# -- planner ------------------------------------------------------------------------------------
def test_planner_shortest_sequences_on_the_cube():
    rp = RollingPolyhedron(Polyhedron.cube(1.0))
    s = rp.start()
    assert len(plan_rolls(rp, s, s, 1e-9)) == 0
    # One edge east with a quarter turn: 3 rolls about a corner (1 roll changes the face,
    # 2 rolls give another face or the opposite one).
    for heading in (PI / 2, -PI / 2):
        plan = plan_rolls(rp, s, Configuration(0, 1.0, 0.0, heading), 1e-9)
        assert len(plan) == 3 and plan.error < 1e-12
    # Four edges east, same face and heading: ≥ 4 rolls (a roll moves by one edge), 4 do it.
    plan = plan_rolls(rp, s, Configuration(0, 4.0, 0.0, 0.0), 1e-9)
    assert len(plan) == 4
    np.testing.assert_allclose(rp.reach(s, plan.edges).pose2d, [4.0, 0.0, 0.0], atol=1e-12)


def test_planner_meets_its_tolerance_on_seeded_targets():
    rng = np.random.default_rng(3)
    cube = RollingPolyhedron(Polyhedron.cube(0.03))
    for _ in range(8):  # exact lattice targets: the end of a random walk
        walk = [int(rng.integers(4)) for _ in range(int(rng.integers(1, 9)))]
        target = cube.reach(cube.start(), walk)
        plan = plan_rolls(cube, cube.start(), target, 1e-9)
        assert len(plan) <= len(walk)
        reached = cube.reach(cube.start(), plan.edges)
        assert cube.distance(reached, target) <= 1e-9
    rp = RollingPolyhedron(Polyhedron.random(np.random.default_rng(0)).scaled(0.03))
    tol = 0.3 * rp.polyhedron.length_scale
    for _ in range(4):  # arbitrary targets of a dense polyhedron
        target = Configuration(int(rng.integers(rp.n_faces)), *rng.uniform(-0.045, 0.045, 2),
                               rng.uniform(-PI, PI))
        plan = plan_rolls(rp, rp.start(), target, tol, max_depth=18)
        reached = rp.reach(rp.start(), plan.edges)
        assert reached.face == target.face
        assert rp.distance(reached, target) == pytest.approx(plan.error) and plan.error <= tol


def test_planner_errors_name_the_nearest_configuration():
    rp = RollingPolyhedron(Polyhedron.cube(1.0))
    with pytest.raises(UnreachableTargetError, match=r"nearest reachable configuration is "
                       r"\(face 0, .*\) at distance 0\.5 m") as exc:
        plan_rolls(rp, rp.start(), Configuration(0, 0.5, 0.0, 0.0), 0.1)
    assert exc.value.nearest.distance == pytest.approx(0.5)
    assert lattice_structure(rp).contains(exc.value.nearest.configuration)
    box = RollingPolyhedron(Polyhedron.cuboid(1.0, math.sqrt(2), PI / 3))
    with pytest.raises(UnreachableTargetError, match="come no closer than"):
        plan_rolls(box, box.start(), Configuration(0, 0.0, 0.0, PI / 4), 0.1)
    dense = RollingPolyhedron(Polyhedron.random(np.random.default_rng(0)))
    with pytest.raises(PlanningError, match="no roll sequence of ≤ 3 rolls"):
        plan_rolls(dense, dense.start(), Configuration(0, 2.0, 0.0, 0.0), 0.1, max_depth=3)
    with pytest.raises(PlanningError, match="budget"):
        plan_rolls(dense, dense.start(), Configuration(0, 0.3, 0.0, 1.0), 1e-3, max_nodes=500)
    # With ℓ = 0 the heading is free: one step east with the start face down is reachable
    # (turned by a quarter), in 3 rolls.
    plan = plan_rolls(rp, rp.start(), Configuration(0, 1.0, 0.0, 0.0), 1e-9, length_scale=0.0)
    assert len(plan) == 3
