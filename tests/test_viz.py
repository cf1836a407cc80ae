"""rerun recordings: written atomically and read back with rerun's own reader."""

import numpy as np

from rollrl.geometry import Ellipsoid
from rollrl.geometry.mesh import surface_mesh
from rollrl.viz import RolloutRecorder, read_recording_entities, read_scalar_series


def test_recording_round_trip(tmp_path):
    path = tmp_path / "episode.rrd"
    rec = RolloutRecorder(path)
    mesh = surface_mesh(Ellipsoid((0.03, 0.02, 0.02)), 2)
    rec.start_episode(mesh, [1.0, 0.0, 0.0, 0.0], reconstruction=mesh)
    errors = np.linspace(1.0, 0.1, 7)
    for k, e in enumerate(errors):
        rec.log_step(
            k,
            0.1 * k,
            [1, 0, 0, 0],
            [0.001 * k, 0, 0.02],
            [0.002 * k, 0, 0.04],
            [[0.002 * k, 0, 0.04], [np.nan, np.nan, np.nan]],
            e,
        )
    assert not path.exists()  # only a .partial until closed
    rec.close()
    assert path.exists() and not path.with_name("episode.rrd.partial").exists()
    entities = read_recording_entities(path)
    for name in (
        "world/object",
        "world/object/mesh",
        "world/object/reconstruction",
        "world/upper_plate",
        "world/goal",
        "world/contacts",
        "metrics/orientation_error",
    ):
        assert f"/episode_0/{name}" in entities, entities
    assert entities["/episode_0/world/object"] == 7
    np.testing.assert_allclose(
        read_scalar_series(path, "episode_0/metrics/orientation_error"), errors
    )
    # The lower contact was never known: its trail was never logged.
    assert "/episode_0/world/contact_trail/lower" not in entities
