"""Named, seeded task suites: the same tasks for every contender and every run.

A suite fixes the environment (id, and a typed config whose task-defining fields, ``pinned``,
override a checkpoint's own), the number of episodes and, per episode i, the reset seed and
options (initial and goal orientation drawn from ``numpy.random.default_rng([suite.seed, i])``,
and for PlateRoll the held-out object ``i mod n_objects`` of the test split).  Two runs of the
same suite see the same tasks.

PolyRoll suites (:class:`PolyRollSuite`) give the part ``i mod n_objects`` and the reset seed,
from which the env draws the start and the goal (a random walk of rolls); their error is the
task distance ``final_error`` in m (:class:`~rollrl.envs.poly_roll.PolyRollEnv`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, replace

import numpy as np

from rollrl.envs import env_class
from rollrl.envs.plate_ball import PlateBallConfig
from rollrl.envs.plate_roll import PlateRollConfig, PlateRollMuJoCoEnv
from rollrl.envs.poly_roll import PolyRollConfig
from rollrl.envs.task import EnvConfig
from rollrl.errors import InvalidInputError
from rollrl.geometry.so3 import matrix_to_quat, random_rotations


@dataclass(frozen=True)
class Suite:
    """A seeded task suite.

    Raises:
        InvalidInputError: ``config`` is not the env's config, or differs from the env's
            defaults in a field that is not pinned (a checkpoint's own value would replace it).
    """

    name: str
    """Suite name (``--suite``)."""
    env_id: str
    """Gymnasium id."""
    config: EnvConfig
    """The suite's env: the env's defaults with the suite's changes (``dataclasses.replace``)."""
    pinned: tuple[str, ...]
    """The fields of ``config`` that define the task (``"task.dt"``, ``"radius"``: a component's
    field or a plain option), which override a checkpoint's own (:meth:`env_config`): the
    plate suites fix the time limit, tolerance, goals and object set, whatever the agent was
    trained on."""
    episodes: int = 200
    """Default number of episodes."""
    seed: int = 0
    """Base seed of the episodes' tasks."""
    description: str = ""
    """One line for tables and ``--help``."""
    error_key: str = "orientation_error"
    """The ``info`` entry whose last value is an episode's final error."""
    error_unit: str = "rad"
    """Its unit (for tables and plots)."""
    recordable: bool = True
    """Whether ``--rerun`` can record its episodes (the plate envs)."""

    def __post_init__(self):
        own = env_class(self.env_id).make_config()
        if not isinstance(self.config, type(own)):
            raise InvalidInputError(f"suite {self.name!r}: config must be a "
                                    f"{type(own).__name__}, got {type(self.config).__name__}")
        if self.env_config(own) != self.config:
            raise InvalidInputError(f"suite {self.name!r}: its config changes a field that is "
                                    f"not pinned (pinned: {', '.join(self.pinned)})")

    def env_config(self, own: EnvConfig | None = None) -> EnvConfig:
        """The config an episode of this suite runs: ``own`` with the pinned fields replaced.

        Args:
            own: a checkpoint's own typed env config (``ExperimentConfig.env.config``: its
                flat ``env.kwargs`` are read there); None: the env's defaults (then the result
                is ``config``).

        Raises:
            InvalidInputError: ``own`` is not this env's config class, or the result is not a
                valid config of the env (named).
        """
        cls = env_class(self.env_id)
        if own is None:
            own = cls.make_config()
        elif not isinstance(own, type(self.config)):
            raise InvalidInputError(f"suite {self.name!r} ({self.env_id}): an own env config "
                                    f"must be a {type(self.config).__name__}, got "
                                    f"{type(own).__name__}")
        changes: dict[str, dict] = {}
        for path in self.pinned:
            part, _, name = path.rpartition(".")
            holder = getattr(self.config, part) if part else self.config
            changes.setdefault(part, {})[name] = getattr(holder, name)
        top = changes.pop("", {})
        for part, values in changes.items():
            top[part] = replace(getattr(own, part), **values)
        # Checked after the pinned fields are in: a PlateRoll agent's analytic physics becomes
        # the MuJoCo suite's backend before PlateRollMuJoCo-v0 checks it.
        return cls.make_config(replace(own, **top))

    def override(self, own: EnvConfig | None, flat: dict) -> EnvConfig:
        """``own`` (None: this suite's config) with the flat env arguments ``flat`` replaced.

        For evaluating a checkpoint under a changed setting that is not the task's (e.g. the
        carriage guard ``max_lift_change`` or the sensor noise).

        Raises:
            InvalidInputError: an unknown argument, a bad value (named by the env's config),
                or one of the suite's pinned fields (the task is the suite's).
        """
        cls = type(self.config)
        inside = cls._components()
        for key in flat:
            comp = inside.get(key)
            path = f"{comp}.{cls.RENAME.get(key, key)}" if comp else key
            if path in self.pinned:
                raise InvalidInputError(
                    f"env argument {key!r} is pinned by suite {self.name!r} (its task: "
                    f"{', '.join(self.pinned)}); choose another suite for another task")
        return cls.from_kwargs(self.config if own is None else own, **flat)

    def episode(self, i: int, n_objects: int | None = None) -> tuple[int, dict]:
        """(reset seed, reset options) of episode i."""
        rng = np.random.default_rng([self.seed, int(i)])
        q = matrix_to_quat(random_rotations(2, rng))
        options = {"initial_orientation": q[0], "goal_orientation": q[1]}
        if n_objects:
            options["object"] = int(i) % int(n_objects)
        return int(rng.integers(2**31)), options


@dataclass(frozen=True)
class PolyRollSuite(Suite):
    """A suite of ``rollrl/PolyRoll-v0``: part i mod n_objects; the seed draws start and goal."""

    error_key: str = "final_error"
    """The task distance D (m) of PolyRoll."""
    error_unit: str = "m"
    """D is in m."""
    recordable: bool = False
    """No rerun recording for PolyRoll."""

    def episode(self, i: int, n_objects: int | None = None) -> tuple[int, dict]:
        """(reset seed, reset options) of episode i."""
        rng = np.random.default_rng([self.seed, int(i)])
        return int(rng.integers(2**31)), ({"object": int(i) % int(n_objects)} if n_objects
                                          else {})


# What defines a plate task (a checkpoint's own values are overridden, so every agent and
# planner is judged on the same episodes, time limit and tolerance); the values are the envs'
# defaults (written once, in their configs) unless a suite replaces them.
_PLATE_TASK = tuple(f"task.{name}" for name in ("dt", "max_speed", "goal_max_angle",
                                                 "position_goal", "max_steps",
                                                 "success_threshold", "spin_fraction",
                                                 "max_friction_ratio"))
_PLATEBALL_PINNED = (*_PLATE_TASK, "radius")
_OBJECTS = ("objects.object_set", "objects.objects_per_family", "objects.hard_weight",
            "objects.objects")
# The backend too: an agent fine-tuned in MuJoCo runs the analytic suites analytically.
_PLATEROLL_PINNED = (*_PLATE_TASK, *_OBJECTS, "objects.split", "physics.backend")


def _ball(**task) -> PlateBallConfig:
    """The plate–ball's defaults with these task fields replaced."""
    c = PlateBallConfig()
    return replace(c, task=replace(c.task, **task))


def _roll(config: PlateRollConfig | None = None, **objects) -> PlateRollConfig:
    """PlateRoll's defaults (or ``config``) with these object-set fields replaced."""
    c = PlateRollConfig() if config is None else config
    return replace(c, objects=replace(c.objects, **objects))


_MUJOCO = PlateRollMuJoCoEnv.make_config()

SUITES: dict[str, Suite] = {
    s.name: s
    for s in (
        Suite(
            "plateball-test",
            "rollrl/PlateBall-v0",
            _ball(),
            _PLATEBALL_PINNED,
            200,
            1001,
            "sphere r = 30 mm, start and goal uniform on SO(3), success < 0.1 rad",
        ),
        Suite(
            "plateball-tight-test",
            "rollrl/PlateBall-v0",
            _ball(max_steps=120, success_threshold=0.02),
            _PLATEBALL_PINNED,
            200,
            1002,
            "sphere, uniform SO(3) goals, success < 0.02 rad, 120 steps",
        ),
        Suite(
            "plateroll-test",
            "rollrl/PlateRoll-v0",
            _roll(split="test"),
            _PLATEROLL_PINNED,
            200,
            2001,
            "held-out convex objects (test split), sensing observations, success < 0.1 rad",
        ),
        Suite(
            "plateroll-test-wide",
            "rollrl/PlateRoll-v0",
            _roll(split="test", objects_per_family=128),
            _PLATEROLL_PINNED,
            384,
            2003,
            "384 held-out objects (the test stream at 128 per family; plateroll-test's 24 "
            "first), one episode each: less dependent on a few hard shapes",
        ),
        Suite(
            "plateroll-test-hard",
            "rollrl/PlateRoll-v0",
            _roll(object_set="hard", split="test", objects_per_family=64),
            _PLATEROLL_PINNED,
            200,
            2004,
            "held-out bodies of the wide families' test stream (64 per family) that are hard: "
            "aspect ratio ≥ 2.5 or a radius below 12.5 mm or above 50 mm",
        ),
        Suite(
            "plateroll-train",
            "rollrl/PlateRoll-v0",
            _roll(split="train"),
            _PLATEROLL_PINNED,
            200,
            2002,
            "training objects, sensing observations, success < 0.1 rad",
        ),
        Suite(
            "plateroll-mujoco-test",
            "rollrl/PlateRollMuJoCo-v0",
            _roll(_MUJOCO, split="test"),
            _PLATEROLL_PINNED,
            50,
            2001,
            "plateroll-test's first tasks in MuJoCo physics (same spaces: PlateRoll agents run)",
        ),
        PolyRollSuite(
            "polyroll-test",
            "rollrl/PolyRoll-v0",
            PolyRollConfig(split="test"),
            ("split",),
            200,
            3001,
            "held-out polyhedral parts (a box, 8 irregular), goals 2–8 rolls away, D ≤ 0.25ℓ",
        ),
        PolyRollSuite(
            "polyroll-train",
            "rollrl/PolyRoll-v0",
            PolyRollConfig(split="train"),
            ("split",),
            200,
            3002,
            "training parts (cube, box, tetrahedron, octahedron, 24 irregular), D ≤ 0.25ℓ",
        ),
    )
}


#: A checkpoint trained on the key may be evaluated on suites of these envs (same spaces).
COMPATIBLE_ENVS = {
    "rollrl/PlateBall-v0": ("rollrl/PlateBall-v0",),
    "rollrl/PlateRoll-v0": ("rollrl/PlateRoll-v0", "rollrl/PlateRollMuJoCo-v0"),
    "rollrl/PlateRollMuJoCo-v0": ("rollrl/PlateRollMuJoCo-v0", "rollrl/PlateRoll-v0"),
}


def object_suite(base: Suite, path) -> Suite:
    """``base``'s tasks (time limit, tolerance, goals, seeds) on the bodies of an object file.

    The bodies are checked now (a bad file fails before any episode runs); episode i holds
    body i mod n, with base's orientations and reset seeds.  Only PlateRoll suites (analytic
    or MuJoCo) take objects.
    """
    from pathlib import Path

    from rollrl.envs.object_files import load_objects

    if "objects" not in getattr(env_class(base.env_id), "argument_names", tuple)():
        raise InvalidInputError(
            f"--objects: suite {base.name!r} is for {base.env_id}; object files are for the "
            "PlateRoll suites (e.g. plateroll-test, plateroll-mujoco-test)"
        )
    bodies = load_objects(path)
    # The file's bodies (all of them: split None, whatever a checkpoint's own split) replace
    # the set; the task and the hard-body weight stay base's.
    pinned = (*(p for p in base.pinned if not p.startswith("objects.")),
              "objects.hard_weight", "objects.objects", "objects.split")
    default = env_class(base.env_id).make_config().objects
    objects = replace(default, hard_weight=base.config.objects.hard_weight, objects=str(path))
    return dataclasses.replace(
        base, name=f"{base.name}-{Path(path).stem}", pinned=pinned,
        config=replace(base.config, objects=objects),
        description=f"{base.description.split(',')[0]} tasks on the {len(bodies)} bodies of "
                    f"{Path(path).name}",
    )


def get_suite(name: str) -> Suite:
    """The suite called ``name``; an unknown name raises, listing the known ones."""
    if name not in SUITES:
        raise InvalidInputError(f"unknown suite {name!r}; known suites: {', '.join(SUITES)}")
    return SUITES[name]
