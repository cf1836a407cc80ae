"""train.py never loses a run, never unpickles from a run folder, and says what is wrong.

Kill points are real: a child process runs train.py and sends itself SIGKILL (nothing of ours
runs after it) at a chosen moment, found by wrapping one function of rollrl in the child.
"""

import hashlib
import json
import os
import pathlib
import shutil
import signal
import sys
import time
import zipfile

import pytest
import torch
import yaml

import train as train_cli
from rollrl.training import ConfigError, RunError, config_from_dict, load_config, train

ROOT = pathlib.Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"

# Evaluations at 512, 1024, 1536 and the final one at 2048; checkpoints at 1024 and 2048: a run
# killed in its final evaluation has an evaluation (1536) after its last checkpoint (1024).
KILL_TINY = """
inherit: {base}
name: tiny
policy: {{net_arch: [16, 16]}}
ppo: {{n_steps: 16, batch_size: 128, n_epochs: 2}}
train: {{total_timesteps: 2048, n_envs: 16, eval_every: 512, eval_episodes: 8,
        checkpoint_every: 1024}}
eval: {{episodes: 3, compare: [random]}}
"""


def _in_child(point: str, argv: list[str], stderr: str) -> None:
    """Body of the child process: arm the kill point, then run train.py with ``argv``."""
    import rollrl.training.runfolder as runfolder
    import rollrl.training.runner as runner
    import rollrl.training.state as state

    # Ctrl-C as in a terminal, even when the test run itself was started in the background
    # (a shell starts background jobs with SIGINT ignored, and children inherit that).
    signal.signal(signal.SIGINT, signal.default_int_handler)
    fd = os.open(stderr, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
    os.dup2(fd, 2)
    sys.stderr = os.fdopen(2, "w", buffering=1)

    def die():
        os.kill(os.getpid(), signal.SIGKILL)

    if point == "final-evaluation":  # in the final evaluation, after the last mid-run checkpoint
        evaluate = runner._evaluate_model

        def in_final_evaluation(model, cfg):
            if model.num_timesteps >= cfg.train.total_timesteps:
                die()
            return evaluate(model, cfg)

        runner._evaluate_model = in_final_evaluation
    elif point == "final-checkpoint-write":  # half-way through writing the final checkpoint
        save = state.save_normalization

        def in_checkpoint_write(venv, path):
            if ".step_2048.tmp" in str(path):
                die()
            return save(venv, path)

        state.save_normalization = in_checkpoint_write
    elif point == "before-rename":  # everything written, the folder not yet renamed
        runfolder.RunLock.complete = lambda self: die()
    sys.exit(train_cli.main([*argv, "--no-progress"]))


def _child(tmp_path, point, *argv, wait=True):
    """A child process (forked: it needs no imports of its own) running train.py ``argv``."""
    import multiprocessing

    stderr = tmp_path / f"stderr-{point}-{time.monotonic_ns()}.txt"
    proc = multiprocessing.get_context("fork").Process(
        target=_in_child, args=(point, list(argv), str(stderr)))
    proc.start()
    proc.stderr_path = stderr
    if wait:
        proc.join(300)
    return proc


def _snapshot(folder: pathlib.Path) -> dict[str, str]:
    """Every file under ``folder`` → a hash of its bytes (and the folder's own name)."""
    return {
        str(p.relative_to(folder.parent)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def _weights(path):
    return torch.load(path, weights_only=True)


def _same_weights(a, b):
    wa, wb = _weights(a), _weights(b)
    return wa.keys() == wb.keys() and all(torch.equal(wa[k], wb[k]) for k in wa)


def test_a_killed_run_resumes_from_any_point_to_the_uninterrupted_result(tmp_path, capsys):
    """Kills after the last mid-run checkpoint, inside a checkpoint write and before the final
    rename all resume to the uninterrupted run's files; a finished run is left untouched."""
    cfg_path = tmp_path / "tiny.yaml"
    cfg_path.write_text(KILL_TINY.format(base=CONFIGS / "plateball.yaml"))
    reference = train(load_config(cfg_path), tmp_path / "ref", progress=False)

    out = tmp_path / "killed"
    first = _child(tmp_path, "final-evaluation", "--config", str(cfg_path), "--out", str(out))
    assert first.exitcode == -signal.SIGKILL, first.stderr_path.read_text()
    run = out / "tiny-seed0.partial"
    rows = [r.split(",")[0] for r in (run / "metrics.csv").read_text().splitlines()[1:]]
    assert rows == ["512", "1024", "1536"]  # 1536: evaluated after the last checkpoint (1024)
    assert json.loads((run / "metadata.json").read_text())["status"] == "running"
    # As if the discarded evaluation at 1536 had been the best: other weights as the best model.
    shutil.copyfile(reference / "policy.pt", run / "best_policy.pt")
    shutil.copyfile(reference / "normalization.npz", run / "best_normalization.npz")

    second = _child(tmp_path, "final-checkpoint-write", "--resume", str(run))
    assert second.exitcode == -signal.SIGKILL, second.stderr_path.read_text()
    assert (run / "checkpoints" / ".step_2048.tmp").is_dir()  # a half-written checkpoint
    third = _child(tmp_path, "before-rename", "--resume", str(run))
    assert third.exitcode == -signal.SIGKILL, third.stderr_path.read_text()
    assert (run / "policy.pt").is_file() and run.exists()

    done = train(None, resume=run, progress=False)
    assert done == out / "tiny-seed0" and not run.exists()
    # The same metrics.csv (no row of a discarded trajectory, one row per step) and weights.
    assert (done / "metrics.csv").read_text() == (reference / "metrics.csv").read_text()
    steps = [r.split(",")[0] for r in (done / "metrics.csv").read_text().splitlines()[1:]]
    assert steps == ["512", "1024", "1536", "2048"]  # the final evaluation once
    for name in ("policy.pt", "best_policy.pt"):
        assert _same_weights(done / name, reference / name), name
    for name in ("normalization.npz", "best_normalization.npz"):
        assert (done / name).read_bytes() == (reference / name).read_bytes(), name
    assert sorted(p.name for p in (done / "checkpoints").iterdir()) == ["step_1024", "step_2048"]
    meta = json.loads((done / "metadata.json").read_text())
    assert meta["status"] == "complete" and [r["from_step"] for r in meta["resumes"]] == [
        1024, 1024, 2048]

    before = _snapshot(done)
    capsys.readouterr()
    assert train_cli.main(["--resume", str(done), "--no-progress"]) == 0
    assert "already complete, nothing to do" in capsys.readouterr().out
    assert _snapshot(done) == before and done.exists()


def test_sigint_marks_the_run_interrupted_and_a_second_process_is_kept_out(tiny_path, tmp_path):
    """A run in progress: the same command and a --resume of its folder are refused (its files
    stay); Ctrl-C ends it with one line and status "interrupted"; then it resumes."""
    long = tmp_path / "long.yaml"
    long.write_text(tiny_path.read_text().replace("total_timesteps: 2048", "total_timesteps: "
                                                  "100000000").replace("eval_every: 1024",
                                                                       "eval_every: 0"))
    out = tmp_path / "o"
    child = _child(tmp_path, "none", "--config", str(long), "--out", str(out), wait=False)
    run = out / "tiny-seed0.partial"
    try:
        deadline = time.monotonic() + 240
        while not (run / "checkpoints" / "step_1024").is_dir():
            assert child.is_alive(), child.stderr_path.read_text()
            assert time.monotonic() < deadline, "no checkpoint after 240 s"
            time.sleep(0.2)
        with pytest.raises(RunError, match=r"exists already.*--resume"):
            train(load_config(long), out, progress=False)
        with pytest.raises(RunError, match=r"is in use: another train\.py process"):
            train(None, resume=run, progress=False)
        assert child.is_alive()  # still training, its folder intact
        os.kill(child.pid, signal.SIGINT)
        child.join(120)
    finally:
        if child.is_alive():
            child.kill()
            child.join()
    err = child.stderr_path.read_text()
    assert child.exitcode == 130, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "interrupted at" in lines[0] and "--resume" in lines[0], err
    meta = json.loads((run / "metadata.json").read_text())
    assert meta["status"] == "interrupted" and meta["interrupted_at"] >= 1024
    steps = sorted(int(p.name[5:]) for p in (run / "checkpoints").glob("step_*"))
    with pytest.raises(RunError, match=r"is at \d+ steps already"):
        train(None, resume=run, total_timesteps=steps[-1] - 1, progress=False)
    done = train(None, resume=run, total_timesteps=steps[-1], progress=False)
    assert json.loads((done / "metadata.json").read_text())["timesteps"] == steps[-1]


def _fake_partial(tmp_path, tiny_config) -> pathlib.Path:
    run = tmp_path / "runs" / "tiny-seed0.partial"
    (run / "checkpoints").mkdir(parents=True)
    (run / "config.yaml").write_text(yaml.safe_dump(tiny_config.to_dict()))
    (run / "notes.txt").write_text("the user's own file")
    return run


@pytest.fixture
def tiny_config(tiny_path):
    return load_config(tiny_path)


def test_an_existing_run_folder_is_never_replaced(tiny_config, tmp_path):
    run = _fake_partial(tmp_path, tiny_config)
    before = _snapshot(run)
    with pytest.raises(RunError, match=r"tiny-seed0\.partial exists already.*--resume"):
        train(tiny_config, tmp_path / "runs", progress=False)
    assert _snapshot(run) == before
    finished = tmp_path / "runs" / "tiny-seed0"
    run.rename(finished)
    with pytest.raises(RunError, match="tiny-seed0 exists already"):
        train(tiny_config, tmp_path / "runs", progress=False)
    assert _snapshot(finished) == {k.replace(".partial", ""): v for k, v in before.items()}


def test_a_locked_run_folder_is_refused(tiny_config, tmp_path):
    from rollrl.training.runfolder import RunLock

    run = _fake_partial(tmp_path, tiny_config)
    lock = RunLock(run)  # as the process training in it holds it
    try:
        with pytest.raises(RunError, match="is in use"):
            train(None, resume=run, progress=False)
    finally:
        lock.release()
    with pytest.raises(RunError, match="no complete checkpoint"):  # unlocked: the next check
        train(None, resume=run, progress=False)
    assert (run / "notes.txt").read_text() == "the user's own file"


class Payload:
    """Unpickling this writes a marker file: the proof that a loader ran code."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return exec, (f"open({self.marker!r}, 'w').write('code ran')",)


def test_resume_never_unpickles_a_checkpoint(tiny_config, tmp_path):
    import base64
    import pickle

    marker = tmp_path / "marker"
    run = _fake_partial(tmp_path, tiny_config)
    # An SB3 zip (the old format) whose data would unpickle the payload when PPO.load reads it.
    data = {"policy_class": {":type:": "<class 'type'>", ":serialized:": base64.b64encode(
        pickle.dumps(Payload(marker))).decode()}}
    with zipfile.ZipFile(run / "checkpoints" / "step_1024.zip", "w") as zf:
        zf.writestr("data", json.dumps(data))
        zf.writestr("_stable_baselines3_version", "2.9.2")
    with pytest.raises(RunError, match=r"SB3 \.zip.*unpickles"):
        train(None, resume=run, progress=False)
    assert not marker.exists()
    # The plain-data format with a pickled object in model.pt, then in normalization.npz.
    ckpt = run / "checkpoints" / "step_1024"
    ckpt.mkdir()
    (ckpt / "state.json").write_text(json.dumps({"format": 1, "num_timesteps": 1024}))
    torch.save({"policy": Payload(marker), "optimizer": {}, "torch_rng": torch.get_rng_state()},
               ckpt / "model.pt")
    with pytest.raises(RunError, match=r"model\.pt is not plain tensors"):
        train(None, resume=run, progress=False)
    assert not marker.exists()
    torch.save({"policy": {}, "optimizer": {}, "torch_rng": torch.get_rng_state()},
               ckpt / "model.pt")
    import numpy as np

    np.savez(ckpt / "normalization.npz", mean=np.array([Payload(marker)], dtype=object))
    with pytest.raises(RunError, match=r"normalization\.npz: not readable"):
        train(None, resume=run, progress=False)
    assert not marker.exists()


def test_resume_of_a_committed_agent_is_an_error_and_touches_nothing(tmp_path):
    committed = tmp_path / "plateball-seed0"
    shutil.copytree(ROOT / "checkpoints" / "plateball-seed0", committed)
    before = _snapshot(committed)
    with pytest.raises(RunError, match=r"no checkpoints/ folder.*eval\.py --checkpoint"):
        train(None, resume=committed, progress=False)
    assert _snapshot(committed) == before and committed.exists()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("name: ../../escaped\n", "name must be a plain file name"),
        ("env:\n  kwargs: {radius: -0.03}\n", "radius must be a positive finite number"),
        ("env:\n  id: rollrl/PlateRollMuJoCo-v0\n  kwargs: {}\n",
         r"train.n_envs must be ≤ 64 for rollrl/PlateRollMuJoCo-v0"),
        ("ppo:\n  ent_coef: .nan\n", "ppo.ent_coef must be a finite number"),
        ("ppo:\n  max_grad_norm: -1\n", "ppo.max_grad_norm must be > 0"),
        ("eval:\n  suite: nope\n", "eval.suite must be one of"),
        ("eval:\n  compare: [random, oracle]\n", r"eval.compare\[1\] must be one of"),
        ("train:\n  seed: -1\n", r"train.seed must be in \[0, 4294967295\]"),
        ("ppo:\n  n_steps: 1\ntrain:\n  n_envs: 1\n", r"ppo.n_steps × train.n_envs must be > 1"),
    ],
)
def test_config_values_are_checked_at_load(tmp_path, text, message):
    path = tmp_path / "c.yaml"
    path.write_text(f"inherit: {CONFIGS / 'plateball.yaml'}\n{text}")
    with pytest.raises(ConfigError, match=message):
        load_config(path)


def test_train_checks_a_config_made_in_code_before_making_a_folder(tiny_config, tmp_path):
    data = tiny_config.to_dict()
    data["env"]["kwargs"]["radius"] = -0.03
    cfg = config_from_dict(data)  # the dataclasses alone cannot see the env's own checks
    with pytest.raises(ConfigError, match="radius"):
        train(cfg, tmp_path / "o", progress=False)
    assert not (tmp_path / "o").exists()


def test_cli_bad_flags_get_a_message_and_leave_no_folder(tiny_path, tmp_path, capsys):
    out = tmp_path / "o"
    blocker = tmp_path / "file"
    blocker.write_text("a regular file: nothing can be created under it, not even by root")
    cases = [
        (["--timesteps", "0"], "--timesteps: train.total_timesteps must be ≥ 1, got 0"),
        (["--timesteps", "-5"], "--timesteps: train.total_timesteps must be ≥ 1, got -5"),
        (["--seed", "-1"], "--seed: train.seed must be in"),
        (["--out", str(blocker / "runs")], "cannot create the run folder"),
    ]
    for flags, message in cases:
        argv = ["--config", str(tiny_path), "--out", str(out), *flags, "--no-progress"]
        assert train_cli.main(argv) == 2, flags
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err, (flags, err)
        assert not out.exists() and blocker.is_file()
    for flags in (["--config", str(tiny_path)], ["--seed", "3"]):
        with pytest.raises(SystemExit) as exc:
            train_cli.main(["--resume", str(out), *flags])
        assert exc.value.code == 2
        assert "--resume continues with the run's own config.yaml" in capsys.readouterr().err


def test_a_recurrent_run_with_a_curriculum_resumes_to_the_uninterrupted_result(tmp_path):
    """The LSTM state and the task schedule are restarted at the checkpoint as in the run."""
    pytest.importorskip("sb3_contrib")
    cfg_path = tmp_path / "lstm.yaml"
    cfg_path.write_text(f"""
inherit: {CONFIGS / 'plateball.yaml'}
name: lstm
policy: {{net_arch: [16], recurrent: true, lstm_hidden_size: 8}}
ppo: {{n_steps: 16, batch_size: 64, n_epochs: 2}}
train: {{total_timesteps: 1024, n_envs: 8, eval_every: 256, eval_episodes: 4,
        checkpoint_every: 512}}
curriculum: {{field: goal_max_angle, start: 0.3, end: 2.0, steps: 768}}
eval: {{episodes: 2, compare: [random]}}
""")
    reference = train(load_config(cfg_path), tmp_path / "ref", progress=False)
    out = tmp_path / "killed"
    child = _child(tmp_path, "final-evaluation", "--config", str(cfg_path), "--out", str(out))
    assert child.exitcode == -signal.SIGKILL, child.stderr_path.read_text()
    run = out / "lstm-seed0.partial"
    assert [r.split(",")[0] for r in (run / "metrics.csv").read_text().splitlines()[1:]] == [
        "256", "512", "768"]
    done = train(None, resume=run, progress=False)
    assert (done / "metrics.csv").read_text() == (reference / "metrics.csv").read_text()
    assert _same_weights(done / "policy.pt", reference / "policy.pt")
