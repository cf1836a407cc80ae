"""eval.py never deletes what it did not write, and bad inputs stop it with a message.

The fast paths only: the ``random`` contender on a few PlateBall episodes, the committed
``checkpoints/plateball-seed0`` (copied) where a run folder is needed.
"""

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from rollrl.errors import InvalidInputError
from rollrl.evaluation import evaluate
from rollrl.evaluation.output import MANIFEST
from rollrl.training import RunError

ROOT = Path(__file__).resolve().parents[1]
RUN = ROOT / "checkpoints" / "plateball-seed0"


def _quick(out, **kwargs):
    kwargs = {"suite": "plateball-test", "compare": ["random"], "episodes": 2, **kwargs}
    return evaluate(out=out, progress=False, **kwargs)


def _snapshot(folder: Path) -> dict[str, str]:
    """Every file under ``folder`` (relative path → sha256 of its bytes)."""
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


@pytest.fixture
def run_copy(tmp_path):
    """A copy of a committed run folder (config, weights, normalization, its eval output)."""
    return Path(shutil.copytree(RUN, tmp_path / "plateball-seed0"))


def test_a_folder_with_foreign_files_is_refused_and_left_alone(tmp_path):
    notes = tmp_path / "D"
    notes.mkdir()
    (notes / "notes.txt").write_text("mine")
    runs = tmp_path / "runs"
    (runs / "some-run-seed0").mkdir(parents=True)
    (runs / "some-run-seed0" / "policy.pt").write_bytes(b"weights")
    for folder in (notes, runs):
        before = _snapshot(folder)
        with pytest.raises(InvalidInputError, match=r"not a previous output of eval\.py"):
            _quick(folder)
        assert _snapshot(folder) == before
    # An eval output with a file of the user's added is not eval.py's to replace either.
    _, out = _quick(tmp_path / "ev")
    (out / "my-plot.png").write_bytes(b"png")
    with pytest.raises(InvalidInputError, match=r"my-plot\.png"):
        _quick(out)
    assert (out / "my-plot.png").read_bytes() == b"png"


def test_a_run_folder_as_out_keeps_every_file(run_copy):
    before = _snapshot(run_copy)
    with pytest.raises(InvalidInputError, match="not a previous output"):
        evaluate(checkpoint=run_copy, out=run_copy, episodes=1, compare=[], progress=False)
    assert _snapshot(run_copy) == before
    # The default output is the run's eval-SUITE subfolder; the committed one (written before
    # eval.py wrote manifests) is recognised as eval.py's and replaced; nothing else changes.
    _, out = evaluate(checkpoint=run_copy, episodes=1, compare=[], progress=False)
    assert out == run_copy / "eval-plateball-test"
    after = _snapshot(run_copy)
    assert {k: v for k, v in after.items() if not k.startswith("eval-plateball-test/")} == {
        k: v for k, v in before.items() if not k.startswith("eval-plateball-test/")
    }
    assert json.loads((out / "results.json").read_text())["episodes"] == 1
    assert sorted(os.listdir(run_copy)) == sorted(os.listdir(RUN))  # no temporary siblings


def test_a_previous_output_is_replaced_whole(tmp_path, monkeypatch):
    _, out = _quick(tmp_path / "ev")
    manifest = json.loads((out / MANIFEST).read_text())
    assert sorted(manifest["files"]) == sorted(set(os.listdir(out)) - {MANIFEST})
    assert manifest["files"] == [
        "episodes.csv", "episodes.json", "results.json", "results.md", "results.png"
    ]
    _, again = _quick(out, episodes=3)
    assert again == out and json.loads((out / "results.json").read_text())["episodes"] == 3
    assert os.listdir(tmp_path) == ["ev"]
    # A failure while writing the new output leaves the previous one as it was, and no
    # half-written folder beside it.
    before = _snapshot(out)

    def broken_plot(*_args, **_kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("rollrl.evaluation.headtohead.plot_results", broken_plot)
    with pytest.raises(InvalidInputError, match="No space left"):
        _quick(out, episodes=2)
    assert _snapshot(out) == before
    assert os.listdir(tmp_path) == ["ev"]


def test_unwritable_out_and_rerun_are_refused_before_any_episode(tmp_path, monkeypatch):
    blocker = tmp_path / "a-file"  # root writes anywhere, but not inside a regular file
    blocker.write_text("x")

    def no_episodes(*_args, **_kwargs):
        raise AssertionError("episodes ran before the output was checked")

    monkeypatch.setattr("rollrl.evaluation.run.run_contender", no_episodes)
    with pytest.raises(InvalidInputError, match="a-file is a file"):
        _quick(blocker / "out")
    with pytest.raises(InvalidInputError, match="is a file"):
        _quick(blocker)
    with pytest.raises(InvalidInputError, match=r"rerun recording .*a-file is a file"):
        _quick(tmp_path / "ev", rerun=blocker / "x.rrd")
    with pytest.raises(InvalidInputError, match="not a rerun recording"):
        _quick(tmp_path / "ev", rerun=blocker)
    assert blocker.read_text() == "x"
    with pytest.raises(InvalidInputError, match="inside the output folder"):
        _quick(tmp_path / "ev", rerun=tmp_path / "ev" / "x.rrd")
    assert sorted(os.listdir(tmp_path)) == ["a-file"]


@pytest.mark.parametrize("episodes", [0, -3, True])
def test_episodes_must_be_a_positive_integer(episodes):
    with pytest.raises(InvalidInputError, match="episodes must be an integer ≥ 1"):
        _quick(None, episodes=episodes)


def _rewrite(path: Path, content) -> None:
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        with path.open("wb") as fh:
            np.savez(fh, **content)


@pytest.mark.parametrize(
    "content, says",
    [
        (b"not an archive", "not readable"),
        (b"PK\x03\x04truncated", "not readable"),
        ({"mean": np.array([object()] * 3), "var": np.ones(3), "clip_obs": 10.0,
          "epsilon": 1e-8}, "not readable"),  # an object array: pickled, refused
        ({"mean": np.zeros(3), "var": np.ones(3)}, "not readable"),  # keys missing
        ({"mean": np.zeros(3), "var": np.ones(4), "count": 1.0, "clip_obs": 10.0,
          "epsilon": 1e-8}, "malformed"),
        ({"mean": np.zeros(3), "var": np.ones(3), "count": 1.0, "clip_obs": np.nan,
          "epsilon": 1e-8}, "malformed"),
        ({"mean": np.zeros(3), "var": -np.ones(3), "count": 1.0, "clip_obs": 10.0,
          "epsilon": 1e-8}, "malformed"),
        ({"mean": np.zeros(3), "var": np.ones(3), "count": 1.0, "clip_obs": 10.0,
          "epsilon": 1e-8}, "statistics for observations of shape"),  # not the env's
    ],
)
def test_a_malformed_normalization_file_is_named(run_copy, content, says):
    _rewrite(run_copy / "normalization.npz", content)
    with pytest.raises(RunError, match=rf"normalization\.npz: {says}"):
        evaluate(checkpoint=run_copy, out=run_copy / "ev", episodes=1, compare=[],
                 progress=False)
    assert not (run_copy / "ev").exists()


def test_cli_messages_and_exit_codes(run_copy, tmp_path, capsys):
    import eval as eval_cli

    (run_copy / "normalization.npz").write_bytes(b"garbage")
    assert eval_cli.main(["--checkpoint", str(run_copy), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("eval.py: error:") and "normalization.npz" in err and "\n" not in err
    assert eval_cli.main(["--compare", "random", "--episodes", "0", "--no-progress"]) == 2
    assert "episodes must be an integer ≥ 1, got 0" in capsys.readouterr().err
    assert eval_cli.main(["--compare", "random", "--out", str(run_copy), "--no-progress"]) == 2
    assert "not a previous output of eval.py" in capsys.readouterr().err


def _terminal_ctrl_c() -> None:
    """In the child before exec: Ctrl-C as in a terminal, even when the tests run in a
    background job (started with SIGINT ignored, which a child inherits through exec) or
    under a harness that blocks it (the signal mask is inherited too)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def test_ctrl_c_ends_with_one_line_and_leaves_no_output(tmp_path):
    _, out = _quick(tmp_path / "ev")  # a previous output, which must survive the interruption
    before = _snapshot(out)
    rrd = tmp_path / "episodes.rrd"
    proc = subprocess.Popen(
        # -X faulthandler: SIGABRT dumps every thread's stack (below, should it not end).
        [sys.executable, "-X", "faulthandler", str(ROOT / "eval.py"), "--compare", "random",
         "--suite", "plateball-test", "--episodes", "100000", "--out", str(out), "--rerun",
         str(rrd), "--no-progress"],
        cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=_terminal_ctrl_c,
    )
    partial = tmp_path / "episodes.rrd.partial"  # the recording opens as the episodes start
    deadline = time.monotonic() + 120
    while not partial.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert partial.exists(), proc.communicate(timeout=5)
    proc.send_signal(signal.SIGINT)
    try:
        stdout, stderr = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGABRT)
        stdout, stderr = proc.communicate(timeout=30)
        pytest.fail(f"eval.py did not end within 60 s of Ctrl-C; its stacks:\n{stderr[-8000:]}")
    assert proc.returncode == 130, stderr
    assert stderr.strip().splitlines() == [
        "eval.py: interrupted; no results written (an existing --out is unchanged)"
    ]
    assert stdout == ""
    assert _snapshot(out) == before
    assert sorted(os.listdir(tmp_path)) == ["ev"]  # no recording, partial or temporary folder
