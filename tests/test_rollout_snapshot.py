"""Seeded sensing rollouts equal the ones recorded before the code moved (issue 17).

PlateRoll-v0, mixed set, 4 sub-envs, seed 11, 30 seeded random actions through the batched
vector env (auto-reset included): the observations, rewards, dones and every info array after
each step, in two variants: ``plain`` (sensing, pose integration, streaming reconstruction)
and ``corrected`` (the same with pose correction, its coverage gate lowered to 0.2 so that
updates happen within the 30 steps).  ``tests/data/sensing_rollout.npz`` was written from main
before the sensing estimator left ``RollingCore`` (``python tests/test_rollout_snapshot.py
--write``); after the move both variants were bitwise equal to it.

Another BLAS, CPU or thread count may round differently.  The plain rollout is smooth in its
start (a start rotated by δ moves it by ≲ 15 δ, ``test_the_tolerance_separates_round_off``),
so it is compared within ``SENSITIVITY`` ulps of each value's scale (plus one float32 spacing for
the float32 observations and rewards).  The corrected one is not: its accept/reject decisions
(gate, trust, revisit) make an δ of 1e-12 move the observations by ~1e-5, as much as a real
change; it is compared bitwise where the plain one is bitwise equal (this platform rounds as
the recording's did) and skipped, saying so, where not.
"""

from __future__ import annotations

import dataclasses
import pathlib
import sys

import numpy as np
import pytest

SNAPSHOT = pathlib.Path(__file__).parent / "data" / "sensing_rollout.npz"
STEPS, N_ENVS, SEED = 30, 4, 11
VARIANTS = ("plain", "corrected")

SENSITIVITY = 1e4
"""Tolerance of the plain rollout in units of ε · max(1, |value|), ε = 2.2e-16: a start rotated
by δ moves it by ≲ 15 δ (measured on the observations and the progress reward), so this admits
a start some 600 ulps off, far more than a different rounding of the same code gives."""


def rollout(variant: str, perturb: float = 0.0) -> dict[str, np.ndarray]:
    """The arrays of one variant (module doc); ``perturb`` rotates each object by that angle
    (rad) about its x axis after the first reset."""
    from rollrl.envs.plate_roll import PlateRollConfig, PlateRollEnv
    from rollrl.envs.vector import RollingVecEnv

    corrected = variant == "corrected"
    config = PlateRollConfig.from_kwargs(object_set="mixed", pose_correction=corrected,
                                         observe_pose_residual=corrected)
    if corrected:
        config = dataclasses.replace(config, sensing=dataclasses.replace(
            config.sensing, correction_coverage=0.2))
    venv = RollingVecEnv(PlateRollEnv.build_core(N_ENVS, config), seed=SEED)
    observations = [venv.reset()]
    if perturb:
        c, s = np.cos(perturb), np.sin(perturb)
        Q = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
        x = venv.core.physics.x
        x[:, :9] = (x[:, :9].reshape(-1, 3, 3) @ Q).reshape(-1, 9)
    rng = np.random.default_rng(SEED)
    steps = []
    for _ in range(STEPS):
        obs, reward, done, _ = venv.step(rng.uniform(-1, 1, (N_ENVS, 2)).astype(np.float32))
        observations.append(obs)
        steps.append({"reward": reward, "done": done,
                      **{f"info_{k}": np.asarray(v) for k, v in venv.last_infos.items()}})
    out = {"obs": np.array(observations), "corrections": venv.core.sensing.corrections.copy()}
    for key in steps[0]:
        out[key] = np.array([s[key] for s in steps])
    return out


def _recorded(variant: str) -> dict[str, np.ndarray]:
    prefix = f"{variant}/"
    with np.load(SNAPSHOT) as f:
        return {k[len(prefix):]: f[k] for k in f.files if k.startswith(prefix)}


def _mismatches(got: dict, want: dict) -> list[str]:
    """Keys of ``got`` outside the plain rollout's round-off tolerance of ``want``."""
    assert sorted(got) == sorted(want)
    bad = []
    for key, w in want.items():
        g = got[key]
        assert g.shape == w.shape and g.dtype == w.dtype, key
        if w.dtype.kind in "biu":
            ok = np.array_equal(g, w)
        else:
            tol = SENSITIVITY * np.finfo(float).eps * max(1.0, float(np.abs(w).max()))
            if w.dtype == np.float32:
                tol = tol + np.spacing(np.abs(w))
            ok = bool(np.all(np.abs(g.astype(float) - w) <= tol))
        if not ok:
            bad.append(key)
    return bad


@pytest.fixture(scope="module")
def plain():
    return rollout("plain")


def test_the_plain_rollout_equals_the_recorded_one(plain):
    assert _mismatches(plain, _recorded("plain")) == []


def test_the_corrected_rollout_is_bitwise_the_recorded_one(plain):
    want = _recorded("plain")
    if not all(np.array_equal(plain[k], want[k]) for k in want):
        pytest.skip("this platform rounds the plain rollout differently from the recording's; "
                    "the corrected rollout is only comparable bitwise (module doc)")
    got, want = rollout("corrected"), _recorded("corrected")
    assert want["corrections"].sum() > 0  # the correction path ran
    assert sorted(got) == sorted(want)
    assert [k for k in want if not np.array_equal(got[k], want[k])] == []


@pytest.mark.slow
def test_the_tolerance_separates_round_off_from_a_real_change():
    """A start rotated by 1e-14 rad (45 ulps) stays inside the tolerance, one rotated by 1e-6
    leaves it."""
    want = _recorded("plain")
    assert _mismatches(rollout("plain", 1e-14), want) == []
    assert "obs" in _mismatches(rollout("plain", 1e-6), want)


if __name__ == "__main__":
    if sys.argv[1:] == ["--write"]:
        arrays = {f"{v}/{k}": a for v in VARIANTS for k, a in rollout(v).items()}
        np.savez_compressed(SNAPSHOT, **arrays)
        print("wrote", SNAPSHOT)
