"""The typed env configurations (rollrl.envs.task.EnvConfig) and their flat-argument view."""

from __future__ import annotations

import dataclasses
import re

import gymnasium as gym
import numpy as np
import pytest

import rollrl  # noqa: F401  (registers the envs)
from rollrl.envs import (
    ENV_IDS,
    PlateBallConfig,
    PlateBallEnv,
    PlateRollConfig,
    PlateRollEnv,
    PlateRollMuJoCoEnv,
    PolyRollConfig,
    PolyRollEnv,
    env_class,
)
from rollrl.envs.task import TaskConfig
from rollrl.envs.vector import ENV_CLASSES, make_vec_env
from rollrl.errors import InvalidInputError
from rollrl.evaluation.suites import SUITES
from rollrl.geometry.so3 import matrix_to_quat, quat_to_rotvec


def _table_arguments(cls: type) -> set[str]:
    """The backticked names in the first column of the class doc's ``## Arguments`` table."""
    doc = cls.__doc__.split("## Arguments", 1)[1].split("##", 1)[0]
    names: set[str] = set()
    for line in doc.splitlines():
        cells = line.strip().split("|")
        if len(cells) > 2:
            names.update(re.findall(r"`(\w+)`", cells[1]))
    return names


@pytest.mark.parametrize("cls", [PlateBallEnv, PlateRollEnv, PolyRollEnv])
def test_the_argument_tables_list_exactly_the_config_arguments(cls):
    assert _table_arguments(cls) - {"render_mode"} == set(cls.argument_names())


NONDEFAULT = {
    PlateBallConfig: {"radius": 0.04, "dt": 0.1, "max_steps": 30, "position_goal": True,
                      "clock_periods": [5], "reward": {"success": 2.0}, "planner": "continuation",
                      "residual": True},
    PlateRollConfig: {"object_set": "star", "split": "test", "objects_per_family": 3,
                      "privileged": True, "world_shape": True, "critic_state": True, "dt": 0.1,
                      "max_steps": 20, "shape_degree": 2, "shape_every": 3,
                      "sensor_rate": 20.0, "pose_correction": True, "sensor_noise": None,
                      "grasp_force": 4.0, "substeps": 2, "step_tolerance": None,
                      "singular_ratio": 0.1, "physics": "mujoco", "mujoco_timestep": 0.002},
    PolyRollConfig: {"object_set": "regular", "split": "test", "size": 0.04,
                     "success_threshold": 0.02, "goal_rolls": (3, 5), "max_steps": 12,
                     "reward": {"step": 0.1}},
}


@pytest.mark.parametrize("cls", [PlateBallConfig, PlateRollConfig, PolyRollConfig])
def test_flat_arguments_land_in_their_component_and_round_trip(cls):
    flat = NONDEFAULT[cls]
    c = cls.from_kwargs(**flat)
    got = c.to_kwargs()
    assert set(got) == set(cls.argument_names())
    for k, v in flat.items():
        if k in ("reward", "planner", "clock_periods"):
            continue  # normalized to their own types (checked below)
        assert got[k] == v, k
    assert c.task.clock_periods == (5,) if cls is PlateBallConfig else True
    assert cls.from_kwargs(**got) == c
    assert cls.from_kwargs() == cls()  # no arguments: the defaults
    if cls is PlateRollConfig:
        assert (c.physics.backend, c.physics.substeps, c.sensing.shape_degree,
                c.objects.split, c.observation.critic_state) == ("mujoco", 2, 2, "test", True)
        assert c.task.max_steps == 20 and c.task.dt == 0.1
    if cls is PolyRollConfig:
        assert c.reward.step == 0.1 and c.task.success_threshold == 0.02
        assert PolyRollConfig(size=0.04).task.success_threshold == 0.25 * 0.04  # None: 0.25ℓ


def test_plateball_length_scale_follows_the_radius_unless_given():
    assert PlateBallConfig.from_kwargs(radius=0.05).task.length_scale == 0.05
    assert PlateBallConfig.from_kwargs(radius=0.05, length_scale=None).task.length_scale == 0.05
    assert PlateBallConfig.from_kwargs(radius=0.05, length_scale=0.02).task.length_scale == 0.02
    assert PlateBallConfig().task.length_scale == PlateBallConfig().radius
    env = gym.make("rollrl/PlateBall-v0", radius=0.05)
    assert env.unwrapped.task.length_scale == 0.05


@pytest.mark.parametrize("env_id, bad, match", [
    ("rollrl/PlateBall-v0", {"radios": 0.03}, "unknown argument 'radios'"),
    ("rollrl/PlateRoll-v0", {"shape_degre": 3}, "unknown argument 'shape_degre'"),
    ("rollrl/PlateBall-v0", {"radius": -1.0}, "radius"),
    ("rollrl/PlateRoll-v0", {"dt": 0.0}, "dt must be a positive"),
    ("rollrl/PlateRoll-v0", {"physics": "bullet"}, "physics must be one of"),
    ("rollrl/PlateRoll-v0", {"objects_per_family": 0}, "objects_per_family"),
    ("rollrl/PlateRoll-v0", {"hard_weight": 0.0}, "hard_weight must be a finite number > 0, "
                                                   "got 0.0"),
    ("rollrl/PlateRoll-v0", {"hard_weight": float("nan")}, "hard_weight .* got nan"),
    ("rollrl/PlateRoll-v0", {"hard_weight": "4"}, "hard_weight .* got '4'"),
    ("rollrl/PlateRoll-v0", {"spin_fraction": 1.5}, r"spin_fraction must be a number in \[0, 1\], "
     "got 1.5"),
    ("rollrl/PlateBall-v0", {"spin_max_angle": 0.05}, r"spin_max_angle .* \(success_threshold = "
     r"0.1, π\] rad, got 0.05"),
    ("rollrl/PlateRoll-v0", {"max_friction_ratio": 0.0}, "max_friction_ratio must be None or a "
     "finite number > 0, got 0.0"),
    ("rollrl/PlateBall-v0", {"max_friction_ratio": float("inf")}, "max_friction_ratio .* inf"),
    ("rollrl/PlateRoll-v0", {"max_friction_ratio": True}, "max_friction_ratio .* got True"),
    ("rollrl/PlateRoll-v0", {"soft_friction_ratio": 0.0}, "soft_friction_ratio must be a finite "
     "number > 0, got 0.0"),
    ("rollrl/PlateBall-v0", {"soft_friction_ratio": float("nan")}, "soft_friction_ratio .* nan"),
    ("rollrl/PlateRoll-v0", {"substeps": 0}, "substeps"),
    ("rollrl/PlateRoll-v0", {"sensor_noise": "loud"}, "sensor_noise"),
    ("rollrl/PlateRoll-v0", {"shape_degree": 11}, "shape_degree"),
    ("rollrl/PlateRoll-v0", {"physics": "mujoco", "mujoco_timestep": 0.004},
     "mujoco_timestep"),
    ("rollrl/PlateRollMuJoCo-v0", {"physics": "analytic"}, "runs on MuJoCo"),
    ("rollrl/PolyRoll-v0", {"goal_roll": (2, 3)}, "unknown argument 'goal_roll' of "
                                                  "PolyRollConfig"),
    ("rollrl/PolyRoll-v0", {"success_threshold": 0.0}, "success_threshold"),
    ("rollrl/PolyRoll-v0", {"split": "val"}, "split must be one of"),
])
def test_bad_flat_arguments_are_named_everywhere(env_id, bad, match):
    with pytest.raises(InvalidInputError, match=match):
        gym.make(env_id, **bad)
    if env_id in ENV_CLASSES:
        with pytest.raises(InvalidInputError, match=match):
            make_vec_env(env_id, 2, **bad)


def test_a_config_is_exclusive_with_flat_arguments_and_of_the_right_type():
    with pytest.raises(InvalidInputError, match="either config or flat"):
        PlateRollEnv(config=PlateRollConfig(), dt=0.1)
    with pytest.raises(InvalidInputError, match="must be a PlateRollConfig"):
        PlateRollEnv(config=PlateBallConfig())
    with pytest.raises(InvalidInputError, match=r"physics\.backend = 'mujoco'"):
        PlateRollMuJoCoEnv(config=PlateRollConfig())


def _rollout(env, steps=12):
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(0)
    out = [obs]
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, 2))
        out.append(np.append(obs, [r, term, trunc, info["orientation_error"]]))
        if term or trunc:
            break
    return out


def test_a_typed_config_gives_the_env_of_its_flat_arguments():
    flat = {"object_set": "ellipsoids", "split": "test", "dt": 0.1, "max_steps": 8,
            "shape_degree": 2, "world_shape": True, "sensor_rate": 20.0}
    a = _rollout(gym.make("rollrl/PlateRoll-v0", **flat))
    b = _rollout(gym.make("rollrl/PlateRoll-v0", config=PlateRollConfig.from_kwargs(**flat)))
    assert len(a) == len(b) == 9  # truncated by the config's time limit
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)


def test_a_typed_polyroll_config_gives_the_env_of_its_flat_arguments():
    flat = {"object_set": "regular", "max_steps": 6, "goal_rolls": [3, 4], "reward": {"step": 1}}
    a = gym.make("rollrl/PolyRoll-v0", **flat)
    b = gym.make("rollrl/PolyRoll-v0", config=PolyRollConfig.from_kwargs(**flat))
    assert a.unwrapped.task == b.unwrapped.task
    rng = np.random.default_rng(0)
    obs_a, _ = a.reset(seed=4)
    obs_b, _ = b.reset(seed=4)
    np.testing.assert_array_equal(obs_a, obs_b)
    for action in rng.integers(4, size=6):
        ra, rb = a.step(int(action)), b.step(int(action))
        np.testing.assert_array_equal(ra[0], rb[0])
        assert ra[1:4] == rb[1:4]
    with pytest.raises(InvalidInputError, match="either config or flat"):
        PolyRollEnv(config=PolyRollConfig(), size=0.04)
    with pytest.raises(InvalidInputError, match="must be a PolyRollConfig"):
        PolyRollEnv(config=PlateBallConfig())


def test_dataclasses_replace_overrides_a_setting():
    base = PlateBallConfig()
    short = dataclasses.replace(base, task=dataclasses.replace(base.task, max_steps=4))
    env = PlateBallEnv(config=short)
    assert env.task.max_steps == 4 and len(_rollout(env)) == 5
    assert PlateBallEnv().task.max_steps == 80


def test_env_ids_come_from_the_one_registry():
    assert ENV_IDS == tuple(k for k in gym.registry if k.startswith("rollrl/"))
    assert set(ENV_CLASSES) == {"rollrl/PlateBall-v0", "rollrl/PlateRoll-v0"}
    assert env_class("rollrl/PlateRoll-v0") is PlateRollEnv
    with pytest.raises(InvalidInputError, match="not registered"):
        env_class("rollrl/Nope-v0")


def test_suites_pin_the_env_defaults_and_resolve_to_typed_configs():
    ball, roll = SUITES["plateball-test"], SUITES["plateroll-test"]
    assert ball.env_config() == PlateBallConfig()
    assert roll.env_config() == PlateRollConfig.from_kwargs(split="test")
    # A checkpoint's own task settings are overridden by the suite's; the rest are kept.
    c = roll.env_config(PlateRollConfig.from_kwargs(dt=0.3, max_steps=7, shape_degree=2))
    assert (c.task.dt, c.task.max_steps, c.sensing.shape_degree) == (
        TaskConfig().dt, PlateRollConfig().task.max_steps, 2)
    poly = SUITES["polyroll-test"]
    assert poly.env_config() == PolyRollConfig(split="test")
    # PolyRoll's success threshold is read from its config, with no env built (eval.py).
    assert poly.env_config(PolyRollConfig(size=0.04)).task.success_threshold == 0.01
    # A checkpoint trained with hard bodies oversampled is judged on the suite's own draws,
    # and without its spin episodes, training split or object file.
    own = PlateRollConfig.from_kwargs(hard_weight=4.0, spin_fraction=0.3, split="train",
                                      objects="bodies.yaml")
    assert roll.env_config(own).objects == roll.config.objects
    assert roll.env_config(own).task.spin_fraction == 0.0
    for suite in ("plateroll-test", "plateroll-mujoco-test"):  # a training rule, pinned off
        own = PlateRollConfig.from_kwargs(max_friction_ratio=0.8)
        assert SUITES[suite].env_config(own).task.max_friction_ratio is None
    assert SUITES["plateball-test"].env_config(
        PlateBallConfig.from_kwargs(max_friction_ratio=0.8)).task.max_friction_ratio is None
    # A PlateRoll agent's analytic physics runs the MuJoCo suite in MuJoCo, its grasp kept.
    own = PlateRollConfig.from_kwargs(grasp_force=4.0)
    physics = SUITES["plateroll-mujoco-test"].env_config(own).physics
    assert (physics.backend, physics.grasp_force) == ("mujoco", 4.0)
    with pytest.raises(InvalidInputError, match="must be a PlateRollConfig, got PlateBallConfig"):
        roll.env_config(PlateBallConfig())


def test_a_checkpoints_flat_env_kwargs_are_read_once_with_the_envs_strict_errors():
    from rollrl.training.config import EnvConfig as RunEnv

    own = RunEnv("rollrl/PlateRoll-v0", {"split": "train", "dt": 0.3, "world_shape": True})
    assert own.config == PlateRollConfig.from_kwargs(split="train", dt=0.3, world_shape=True)
    assert RunEnv("rollrl/PlateRollMuJoCo-v0", {}).config.physics.backend == "mujoco"
    with pytest.raises(InvalidInputError, match="unknown argument 'shape_dgree'"):
        _ = RunEnv("rollrl/PlateRoll-v0", {"shape_dgree": 2}).config
    with pytest.raises(InvalidInputError, match="max_steps must be an integer"):
        _ = RunEnv("rollrl/PlateBall-v0", {"max_steps": 0}).config
    with pytest.raises(InvalidInputError, match="not registered"):
        _ = RunEnv("rollrl/Nope-v0", {}).config


def test_each_suite_is_its_envs_defaults_with_its_changes():
    """The suites' configs: the defaults (written once, in the env configs) and their changes."""
    from rollrl.envs import PlateRollMuJoCoEnv

    want = {
        "plateball-test": PlateBallConfig(),
        "plateball-tight-test": PlateBallConfig.from_kwargs(max_steps=120,
                                                            success_threshold=0.02),
        "plateroll-test": PlateRollConfig.from_kwargs(split="test"),
        "plateroll-test-wide": PlateRollConfig.from_kwargs(split="test", objects_per_family=128),
        "plateroll-test-hard": PlateRollConfig.from_kwargs(object_set="hard", split="test",
                                                           objects_per_family=64),
        "plateroll-train": PlateRollConfig.from_kwargs(split="train"),
        "plateroll-mujoco-test": PlateRollMuJoCoEnv.make_config(split="test"),
        "polyroll-test": PolyRollConfig(split="test"),
        "polyroll-train": PolyRollConfig(split="train"),
    }
    assert set(SUITES) == set(want)
    for name, suite in SUITES.items():
        assert suite.config == want[name], name
        assert suite.env_config() == suite.config, name


def test_a_suite_may_change_only_what_it_pins():
    from rollrl.evaluation.suites import Suite

    c = PlateBallConfig()
    short = dataclasses.replace(c, task=dataclasses.replace(c.task, max_steps=7))
    Suite("short", "rollrl/PlateBall-v0", short, ("task.max_steps",))
    with pytest.raises(InvalidInputError, match=r"'short'.*not pinned"):
        Suite("short", "rollrl/PlateBall-v0", short, ("task.dt",))
    with pytest.raises(InvalidInputError, match="must be a PlateBallConfig"):
        Suite("short", "rollrl/PlateBall-v0", PlateRollConfig(), ())


def test_hard_weight_draws_hard_bodies_that_much_more_often():
    from rollrl.envs.objects import is_hard

    B, rounds, w = 256, 8, 4.0
    counts = {}
    for weight in (1.0, w):
        core = PlateRollEnv.build_core(B, object_set="wide", hard_weight=weight)
        hard = np.array([is_hard(o) for o in core.objects])
        n = np.zeros(len(hard))
        for _ in range(rounds):
            core.reset(np.arange(B))
            n += np.bincount(core.physics.object_index, minlength=len(hard))
        counts[weight] = n
    assert 0 < hard.sum() < len(hard)
    m = B * rounds
    for weight, n in counts.items():
        p = weight * hard.sum() / (weight * hard.sum() + (~hard).sum())
        # Binomial: the hard fraction of m independent draws is within 5 standard errors.
        assert abs(n[hard].sum() / m - p) < 5 * np.sqrt(p * (1 - p) / m), (weight, p)
    # Every body is still drawn (no body's weight is lost), and the default path is the
    # uniform one of the seeded streams: the same bodies as an env built without the argument.
    assert (counts[w] > 0).sum() > 0.9 * len(hard)
    core = PlateRollEnv.build_core(B, object_set="wide")
    core.reset(np.arange(B))
    again = PlateRollEnv.build_core(B, object_set="wide", hard_weight=1.0)
    again.reset(np.arange(B))
    assert np.array_equal(core.physics.object_index, again.physics.object_index)


def test_spin_episodes_stand_the_body_up_and_ask_for_a_turn_about_the_normal():
    from rollrl.envs.objects import long_axis

    B, f, max_angle = 512, 0.3, 0.5
    core = PlateRollEnv.build_core(B, object_set="wide", spin_fraction=f, spin_max_angle=max_angle)
    core.reset(np.arange(B))
    R0 = core.physics.rotation()
    a = np.array([long_axis(core.objects[i]) for i in core.physics.object_index])
    upright = np.abs(np.einsum("bij,bj->bi", R0, a)[:, 2])
    spin = upright > 1 - 1e-9
    # A uniform start stands a body within 1e-9 of upright with probability ~1e-9.
    assert abs(spin.mean() - f) < 5 * np.sqrt(f * (1 - f) / B)
    E = np.einsum("bij,bkj->bik", core.R_goal, R0)  # R_g R0ᵀ: the asked world rotation
    e = quat_to_rotvec(matrix_to_quat(E))
    # A turn about e_z only, by success_threshold ≤ |ψ| ≤ spin_max_angle, both signs drawn.
    assert np.abs(e[spin, :2]).max() < 1e-12
    psi = e[spin, 2]
    assert psi.min() < 0 < psi.max()
    assert np.all((np.abs(psi) >= core.task.success_threshold) & (np.abs(psi) <= max_angle))
    assert np.allclose(core.error[spin], np.abs(psi), atol=1e-12)
    # The start is on the body: the physics holds exactly the orientation drawn.
    assert np.allclose(core.R_start[spin], R0[spin], atol=1e-15)
    # The other draws are those of an env without spin episodes (their own stream).
    plain = PlateRollEnv.build_core(B, object_set="wide")
    plain.reset(np.arange(B))
    assert np.array_equal(plain.physics.object_index, core.physics.object_index)
    assert np.array_equal(plain.R_start[~spin], core.R_start[~spin])
    assert np.array_equal(plain.R_goal[~spin], core.R_goal[~spin])
    # Explicit tasks (the suites' options) are never replaced.
    q = np.array([1.0, 0.0, 0.0, 0.0])
    core.reset(np.arange(B), [{"initial_orientation": q, "goal_orientation": q}] * B)
    assert np.allclose(core.error, 0.0)


def test_the_vector_envs_take_a_typed_config():
    c = PlateBallConfig.from_kwargs(max_steps=5, radius=0.04)
    venv = make_vec_env("rollrl/PlateBall-v0", 2, seed=0, config=c)
    flat = make_vec_env("rollrl/PlateBall-v0", 2, seed=0, max_steps=5, radius=0.04)
    assert venv.core.task == flat.core.task == c.task
    np.testing.assert_array_equal(venv.reset(), flat.reset())
    venv.close()
    flat.close()


def test_elongation_names_cigars_prolate_and_discs_oblate_from_axes_or_moments():
    from rollrl.envs.objects import (
        RollingObject,
        _ellipsoid_rho,
        _project,
        elongation,
        radial_moment,
    )
    from rollrl.geometry import Ellipsoid

    def body(axes):
        return RollingObject("t", "ellipsoids", Ellipsoid(axes), axes,
                             _project(_ellipsoid_rho(*axes), 6), max(axes), True)

    cigar, disc = body((0.012, 0.015, 0.045)), body((0.012, 0.040, 0.045))
    assert elongation(cigar) == "prolate" and elongation(disc) == "oblate"
    # Without the semi-axes the radial moment decides, and agrees on these clear cases.
    for b, want in ((cigar, "prolate"), (disc, "oblate")):
        assert elongation(dataclasses.replace(b, semi_axes=None)) == want
    # The moment's eigenvectors are the semi-axes (the longest last): the disc's two long axes
    # span the y–z plane, its short one is x.
    vals, vecs = radial_moment(disc)
    assert np.all(np.diff(vals) > 0)
    np.testing.assert_allclose(np.abs(vecs[:, 0]), [1.0, 0.0, 0.0], atol=1e-9)


def test_max_friction_ratio_ends_an_episode_where_the_ratio_rises_past_it_and_nothing_else():
    from rollrl.dynamics.plates_forces import contact_axis_ratio

    B, limit = 64, 0.4
    rng = np.random.default_rng(7)
    actions = rng.uniform(-1, 1, (6, B, 2))
    plain = PlateRollEnv.build_core(B, object_set="wide", privileged=True)
    limited = PlateRollEnv.build_core(B, object_set="wide", privileged=True,
                                      max_friction_ratio=limit)
    for core in (plain, limited):
        core.reset(np.arange(B))
    assert np.array_equal(plain.physics.state(), limited.physics.state())  # same draws
    ended = np.zeros(B, dtype=bool)
    ratio0 = contact_axis_ratio(*plain.physics.contacts(), strict=False)
    assert np.any(ratio0 > limit)  # starts above the limit: they may still turn back
    for a in actions:
        before = limited.physics.state()
        _, _, _, info_p = plain.step(a)
        _, terminated, _, info = limited.step(a)
        ratio = contact_axis_ratio(*plain.physics.contacts(), strict=False)
        over = (ratio > limit) & (ratio > ratio0) & ~info_p["singular"] & ~ended
        ratio0 = ratio
        new = info["singular"] & ~ended
        # Ended exactly where the ratio passed the limit (or the physics' own rule), with the
        # singular penalty on that step, and held still afterwards.
        assert np.array_equal(new, over | (info_p["singular"] & ~ended))
        assert np.all(terminated[new])
        assert np.array_equal(info["reward_singular"] < 0, new)
        assert np.array_equal(limited.physics.state()[ended], before[ended])
        live = ~ended & ~new
        assert np.array_equal(limited.physics.state()[live], plain.physics.state()[live])
        ended |= new
    assert 0 < ended.sum() < B  # the limit bites on some bodies, not on all
    limited.reset(np.flatnonzero(ended))
    assert not limited.info()["singular"].any()  # a reset clears it
