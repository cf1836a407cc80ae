"""The worked example (examples/tactile_exploration.py) runs and produces its figure."""

import subprocess
import sys
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "tactile_exploration.py"


def test_tactile_exploration_example_produces_its_figure(tmp_path):
    out = tmp_path / "tactile_exploration.png"
    res = subprocess.run(
        [sys.executable, str(EXAMPLE), "--quick", "--out", str(out)],
        capture_output=True, text=True, timeout=300, check=False,
    )
    assert res.returncode == 0, res.stderr[-2000:]
    assert out.stat().st_size > 50_000  # a real figure, four rows of four panels
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for name in ("ellipse, roll", "ellipse, glide", "sine bump, roll", "sine bump, glide"):
        assert name in res.stdout
    assert "semi-axes" in res.stdout and "figure:" in res.stdout
