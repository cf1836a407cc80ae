"""Object files: bodies from YAML (ellipsoid, superellipsoid, harmonics, mesh) in every env."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import trimesh

import rollrl  # noqa: F401
from rollrl.envs import load_bodies, load_objects, object_set
from rollrl.errors import InvalidInputError
from rollrl.geometry import ellipsoid_radius
from rollrl.geometry.mesh import icosphere

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "objects" / "objects.yaml"


def _write(tmp_path: Path, text: str, name: str = "bodies.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_a_file_ellipsoid_rolls_exactly_as_the_same_built_in_ellipsoid(tmp_path):
    builtin = object_set("ellipsoids", "test")[5]
    a, b, c = builtin.semi_axes
    path = _write(tmp_path, f"bodies:\n  - name: mine\n    ellipsoid: {{semi_axes: [{a!r}, "
                            f"{b!r}, {c!r}]}}\n")
    (mine,) = load_objects(path).objects
    np.testing.assert_array_equal(mine.coefficients, builtin.coefficients)
    q0, qg = (0.9, 0.1, -0.3, 0.2), (0.2, 0.5, 0.6, -0.1)
    runs = []
    for kwargs, index in (({"objects": str(path)}, 0),
                          ({"object_set": "ellipsoids", "split": "test"}, 5)):
        env = gym.make("rollrl/PlateRoll-v0", **kwargs)
        obs, info = env.reset(seed=3, options={"object": index, "initial_orientation": q0,
                                               "goal_orientation": qg})
        rng = np.random.default_rng(0)
        trace = [obs]
        for _ in range(12):
            obs, _, _, _, info = env.step(rng.uniform(-1, 1, 2))
            trace.append(np.concatenate([obs, info["orientation"], info["object_position"]]))
        runs.append(np.concatenate(trace))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_a_mesh_of_an_ellipsoid_gives_that_ellipsoid_within_the_meshing_and_fit_error(tmp_path):
    axes = (0.02, 0.026, 0.034)
    ico = trimesh.creation.icosphere(4)
    mesh = trimesh.Trimesh(ico.vertices * np.array(axes), ico.faces)  # vertices on the body
    mesh.export(tmp_path / "e.stl")
    path = _write(tmp_path, "bodies:\n  - name: e\n    mesh: e.stl\n")
    (body,) = load_bodies(path)
    assert body.kind == "mesh" and body.fit_degree in (4, 6, 8, 10) and body.fit_rms > 0
    # The mesh's chords lie inside the ellipsoid by at most the sag at the face centroids
    # (the deepest point of a flat triangle inscribed in a convex surface, to first order).
    cen = mesh.triangles_center
    sag = np.max(ellipsoid_radius(axes, cen / np.linalg.norm(cen, axis=1, keepdims=True))
                 - np.linalg.norm(cen, axis=1))
    d = icosphere(3).vertices @ np.linalg.qr(np.random.default_rng(1).normal(size=(3, 3)))[0]
    u, v = np.arctan2(d[:, 1], d[:, 0]), np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1]))
    err = np.abs(body.object.surface.radius(u, v) - ellipsoid_radius(axes, d))
    assert err.max() <= sag + 4 * body.fit_rms, (err.max(), sag, body.fit_rms)
    # ... and that bound is tight enough to tell another ellipsoid apart (1 mm off on one axis).
    other = np.abs(body.object.surface.radius(u, v) - ellipsoid_radius((0.021, 0.026, 0.034),
                                                                        d))
    assert other.max() > 2 * (sag + 4 * body.fit_rms)


def test_the_example_file_loads_and_every_env_runs_its_bodies():
    bodies = load_bodies(EXAMPLE)
    assert [b.kind for b in bodies] == ["ellipsoid", "superellipsoid", "harmonics_file", "mesh"]
    assert bodies[0].object.family == "ellipsoids" and bodies[3].fit_rms < 2e-4
    for env_id in ("rollrl/PlateRoll-v0", "rollrl/PlateRollMuJoCo-v0"):
        env = gym.make(env_id, objects=str(EXAMPLE))
        assert [o.name for o in env.unwrapped.core.objects] == [b.object.name for b in bodies]
        for i in range(len(bodies)) if env_id.endswith("PlateRoll-v0") else (3,):
            env.reset(seed=i, options={"object": i})
            for _ in range(3):
                _, _, _, _, info = env.step(np.array([0.6, -0.4]))
            assert np.isfinite(info["orientation_error"]) and not info["singular"]


def test_split_tags_select_bodies(tmp_path):
    path = _write(tmp_path, "bodies:\n"
                            "  - {name: a, split: train, ellipsoid: {semi_axes: [.02, .03, .03]}}\n"
                            "  - {name: b, split: test, ellipsoid: {semi_axes: [.03, .03, .04]}}\n")
    assert [o.name for o in load_objects(path, split="test").objects] == ["b"]
    assert [o.name for o in load_objects(path).objects] == ["a", "b"]
    env = gym.make("rollrl/PlateRoll-v0", objects=str(path), split="test")
    assert [o.name for o in env.unwrapped.core.objects] == ["b"]
    env = gym.make("rollrl/PlateRoll-v0", objects=str(path))
    assert [o.name for o in env.unwrapped.core.objects] == ["a", "b"]
    with pytest.raises(InvalidInputError, match=r"no body .* has split 'val'"):
        gym.make("rollrl/PlateRoll-v0", objects=str(path), split="val")


def _box_mesh(tmp_path: Path, name: str, mesh: trimesh.Trimesh) -> str:
    mesh.export(tmp_path / name)
    return name


@pytest.mark.parametrize(
    ("body", "match"),
    [
        ("{name: x, ellipsoid: {semi_axes: [.02, -.03, .03]}}", r"semi_axes: must be > 0"),
        ("{name: x, ellipsoid: {semi_axes: [20, 30, 30]}}", r"30 m.*millimetres"),
        ("{name: x, ellipsoid: {semi_axes: [.02, .03]}}", r"semi_axes: must be 3 finite"),
        ("{name: x, ellipsoid: {semi_axes: [.02, .03, .03]}, colour: red}", "colour: unknown key"),
        ("{name: x}", "give exactly one of"),
        ("{ellipsoid: {semi_axes: [.02, .03, .03]}}", "non-empty name"),
        ("{name: x, superellipsoid: {semi_axes: [.02, .03, .03], exponents: [.3, .3]}}",
         "not (strictly|well) convex"),
        ("{name: x, superellipsoid: {semi_axes: [.02, .03, .03], exponents: [2.5, 1]}}",
         r"exponents: must be in \(0, 2\)"),
        ("{name: x, harmonics: {degree: 25, coefficients: [0.1]}}", r"degree: must be .*\[0, 20\]"),
        ("{name: x, harmonics: {degree: 1, coefficients: [0.1, 0, 0]}}", "needs 4 coefficients"),
        ("{name: x, harmonics_file: nothere.npz}", "no such file"),
        ("{name: x, mesh: nothere.stl}", "no such file"),
        ("{name: x, mesh: open.stl}", "not a closed manifold"),
        ("{name: x, mesh: stacked.stl}", "not a closed manifold"),
        ("{name: x, mesh: torus.stl}", "not star-shaped about its centroid"),
        ("{name: x, mesh: ell.stl, degree: 40}", r"degree: must be an integer in \[1, 12\]"),
        ("{name: x, mass: -1, ellipsoid: {semi_axes: [.02, .03, .03]}}", "mass: must be"),
    ],
)
def test_bad_bodies_name_the_body_the_field_and_the_value(tmp_path, body, match):
    sphere = trimesh.creation.icosphere(3, radius=0.03)
    open_mesh = trimesh.Trimesh(sphere.vertices, sphere.faces[:-10])
    _box_mesh(tmp_path, "open.stl", open_mesh)
    _box_mesh(tmp_path, "torus.stl", trimesh.creation.torus(0.03, 0.01))
    _box_mesh(tmp_path, "ell.stl", sphere)
    stacked = np.vstack([sphere.faces, sphere.faces[:1][:, ::-1], sphere.faces[:1]])
    _box_mesh(tmp_path, "stacked.stl", trimesh.Trimesh(sphere.vertices, stacked, process=False))
    path = _write(tmp_path, f"bodies:\n  - {body}\n")
    with pytest.raises(InvalidInputError, match=match) as err:
        load_bodies(path)
    assert str(path) in str(err.value)
    if "name: x" in body:
        assert "body 'x'" in str(err.value)


def test_bad_files_say_what_is_wrong(tmp_path):
    with pytest.raises(InvalidInputError, match="does not exist"):
        load_objects(tmp_path / "none.yaml")
    with pytest.raises(InvalidInputError, match="not valid YAML"):
        load_objects(_write(tmp_path, "bodies: [\n"))
    with pytest.raises(InvalidInputError, match="one key 'bodies'"):
        load_objects(_write(tmp_path, "objects: []\n"))
    with pytest.raises(InvalidInputError, match="used twice"):
        load_objects(_write(tmp_path, "bodies:\n"
                                      "  - {name: a, ellipsoid: {semi_axes: [.02, .03, .03]}}\n"
                                      "  - {name: a, ellipsoid: {semi_axes: [.02, .03, .03]}}\n"))
    with pytest.raises(InvalidInputError, match="objects must be the path"):
        gym.make("rollrl/PlateRoll-v0", objects=3)


def test_eval_on_an_object_file_writes_episodes_that_aggregate_to_the_results(tmp_path):
    import csv
    import json

    from rollrl.evaluation import evaluate

    path = _write(tmp_path, "bodies:\n"
                            "  - {name: a, ellipsoid: {semi_axes: [.02, .03, .035]}}\n"
                            "  - {name: b, ellipsoid: {semi_axes: [.025, .025, .04]}}\n"
                            "  - {name: c, ellipsoid: {semi_axes: [.03, .03, .03]}}\n")
    results, out = evaluate(compare=["random"],
                            suite="plateroll-test", objects=path, episodes=5,
                            out=tmp_path / "ev", progress=False)
    assert results["suite"] == "plateroll-test-bodies" and results["objects"] == str(path)
    rows = list(csv.DictReader((out / "episodes.csv").open()))
    assert [r["object"] for r in rows] == ["a", "b", "c", "a", "b"]  # episode i: body i mod 3
    assert all(r["end"] in ("success", "time-out", "singular") for r in rows)
    saved = json.loads((out / "results.json").read_text())["contenders"]["random"]
    err = np.array([float(r["final_error"]) for r in rows])
    assert saved["success_rate"] == np.mean([int(r["success"]) for r in rows])
    assert saved["final_error_median"] == np.median(err)
    for body in "abc":
        mine = [float(r["final_error"]) for r in rows if r["object"] == body]
        assert saved["per_body"][body]["final_error_median"] == np.median(mine)
        assert saved["per_body"][body]["episodes"] == len(mine)
    # Each episode starts and aims where the suite says (the same tasks as plateroll-test).
    from rollrl.evaluation import get_suite

    _, options = get_suite("plateroll-test").episode(1)
    q0 = np.array([float(x) for x in rows[1]["initial_orientation"].split()])
    assert min(np.abs(q0 - options["initial_orientation"]).max(),
               np.abs(q0 + options["initial_orientation"]).max()) < 1e-12
    assert "Per body" in (out / "results.md").read_text()


def test_eval_refuses_a_bad_object_file_before_any_work(tmp_path):
    from rollrl.evaluation import evaluate

    bad = _write(tmp_path, "bodies:\n  - {name: a, ellipsoid: {semi_axes: [20, 30, 35]}}\n")
    with pytest.raises(InvalidInputError, match="millimetres"):
        evaluate(compare=["random"], suite="plateroll-test", objects=bad, episodes=2,
                 out=tmp_path / "ev", progress=False)
    assert not (tmp_path / "ev").exists()
    good = _write(tmp_path, "bodies:\n  - {name: a, ellipsoid: {semi_axes: [.02, .03, .03]}}\n",
                  "good.yaml")
    with pytest.raises(InvalidInputError, match="object files are for the PlateRoll suites"):
        evaluate(compare=["random"], suite="plateball-test", objects=good, episodes=2,
                 out=tmp_path / "ev", progress=False)
