"""``rollrl/PolyRoll-v0``: bring a polyhedral part to a goal face, place and heading by tipping.

Notation (:mod:`rollrl.polyhedra.rolling`, docs/design.md §3.9): configurations (f, x, y, θ): face f
down on the plane, (x, y) the ground projection of the centroid (m), θ the heading (rad) —
changes only by rolling over an edge of the bottom face (an exact map).  R is the body's
rotation, R_g the goal's, E = R_g Rᵀ the rotation still to go (world frame), θ_E = |log E| its
angle; ℓ the mean edge length, the same for every object (``size``).  The task distance is

    D = sqrt(|p_g − p|² + (ℓ·θ_E)²)   (m),

which is the rolling metric sqrt(|Δp|² + (ℓ·Δθ)²) when the goal face is down (θ_E = |Δθ|),
and stays meaningful with another face down.

Also here: the object sets (:func:`poly_object_set`) and :class:`TippingPolicy`, the search
planner of :func:`rollrl.polyhedra.plan_rolls` as a policy with SB3's ``predict`` (the
contender ``tipping`` of :mod:`rollrl.evaluation`).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import ClassVar

import gymnasium as gym
import numpy as np

from rollrl._validation import integer, positive
from rollrl.envs.render import (
    AVAILABLE_RENDER_MODES,
    RenderView,
    SceneRenderer,
    check_render_mode,
    polyhedron_mesh,
    show_frame,
)
from rollrl.envs.task import ConfiguredEnv, EnvConfig, Weights
from rollrl.errors import InvalidInputError
from rollrl.polyhedra import (
    Configuration,
    PlanningError,
    Polyhedron,
    RollingPolyhedron,
    UnreachableTargetError,
    lattice_structure,
    plan_rolls,
    wrap_angle,
)

__all__ = ["POLY_OBJECT_SETS", "PolyObject", "PolyRewardWeights", "PolyRollConfig",
           "PolyRollEnv", "PolyRollTask", "TippingPolicy", "poly_object_set"]

POLY_OBJECT_SETS = ("mixed", "regular", "random")
"""Object sets of PolyRoll (:func:`poly_object_set`)."""

POLY_SPLITS = ("train", "test", "all")
"""Splits: fixed training objects, held-out test objects, or both."""

RESET_OPTIONS = ("object", "initial", "goal")
"""Keys accepted by ``PolyRollEnv.reset(options=...)``."""

_N_RANDOM = {"train": 24, "test": 8}

_HEAD = 10  # goal position (2), distance, heading error (2), goal-face normal (3), flag, time
_FEATURES = 5  # per action: valid, Δx/ℓ, Δy/ℓ, goal-face normal z after, progress after


@dataclass(frozen=True, eq=False)
class PolyObject:
    """One polyhedral part of an object set.

    Attributes:
        name: e.g. ``"cube"`` or ``"random/test/2"``.
        rolling: its rolling maps (``rolling.polyhedron`` the body, mean edge length = size).
    """

    name: str
    rolling: RollingPolyhedron


def _named_solids(size: float) -> dict[str, Polyhedron]:
    solids = {
        "cube": Polyhedron.cube(1.0),
        "cuboid": Polyhedron.cuboid(1.0, 1.4, 0.7),
        "tetrahedron": Polyhedron.tetrahedron(1.0),
        "octahedron": Polyhedron.octahedron(1.0),
        "cuboid/test": Polyhedron.cuboid(0.8, 1.25, 1.0),
    }
    return {k: p.scaled(size / p.length_scale) for k, p in solids.items()}


def _random_solids(split: str, n: int, size: float) -> list[tuple[str, Polyhedron]]:
    rng = np.random.default_rng(np.random.SeedSequence([7, POLY_SPLITS.index(split)]))
    out = []
    for i in range(n):
        poly = Polyhedron.random(rng, n_points=int(rng.integers(6, 11)))
        out.append((f"random/{split}/{i}", poly.scaled(size)))
    return out


@functools.lru_cache(maxsize=32)
def poly_object_set(name: str = "mixed", split: str = "train", size: float = 0.03):
    """The parts of object set ``name`` and ``split``, each scaled to mean edge length ``size``.

    - ``"regular"``: cube, tetrahedron, octahedron (lattices; the same in both splits);
    - ``"random"``: irregular convex polyhedra (hulls of 6–10 random points, dense reachable
      sets): 24 for training, 8 held out, drawn from fixed seeds;
    - ``"mixed"``: train = cube, a 1 × 1.4 × 0.7 box, tetrahedron, octahedron and the 24 random
      training parts; test = a 0.8 × 1.25 × 1 box and the 8 held-out random parts.

    ``"all"`` joins both splits.  Cached (drawing the random parts takes about a second).

    Returns:
        A tuple of :class:`PolyObject`.

    Raises:
        InvalidInputError: an unknown set or split, or a size that is not positive.
    """
    if name not in POLY_OBJECT_SETS:
        raise InvalidInputError(f"object_set must be one of {POLY_OBJECT_SETS}, got {name!r}")
    if split not in POLY_SPLITS:
        raise InvalidInputError(f"split must be one of {POLY_SPLITS}, got {split!r}")
    size = positive("size", size)
    if split == "all":
        return poly_object_set(name, "train", size) + poly_object_set(name, "test", size)
    solids = _named_solids(size)
    regular = [(k, solids[k]) for k in ("cube", "tetrahedron", "octahedron")]
    if name == "regular":
        parts = regular
    elif name == "random":
        parts = _random_solids(split, _N_RANDOM[split], size)
    elif split == "train":
        parts = [regular[0], ("cuboid", solids["cuboid"]), *regular[1:],
                 *_random_solids("train", _N_RANDOM["train"], size)]
    else:
        parts = [("cuboid/test", solids["cuboid/test"]),
                 *_random_solids("test", _N_RANDOM["test"], size)]
    return tuple(PolyObject(n, RollingPolyhedron(p)) for n, p in parts)


@dataclass(frozen=True)
class PolyRewardWeights(Weights):
    """Weights of PolyRoll's reward terms (class doc of :class:`PolyRollEnv`); all ≥ 0."""

    progress: float = 1.0
    """Per ℓ of decrease of the task distance D."""
    success: float = 5.0
    """Bonus on the step that reaches the goal."""
    invalid: float = 0.1
    """Penalty for an action index past the bottom face's edges (a no-op)."""
    step: float = 0.05
    """Cost of every step (shorter roll sequences are better)."""


@dataclass(frozen=True)
class PolyRollTask:
    """The task settings of a PolyRoll env (read by planners and the evaluation)."""

    size: float
    """ℓ: the mean edge length of every part (m)."""
    success_threshold: float
    """Success when the goal face is down and D ≤ this (m)."""
    max_steps: int
    """Time limit (steps)."""
    goal_rolls: tuple[int, int]
    """Goals are the end of a random walk of this many rolls (inclusive range)."""
    reward: PolyRewardWeights
    """Reward weights."""


@dataclass(frozen=True)
class PolyRollConfig(EnvConfig):
    """The typed configuration of ``rollrl/PolyRoll-v0`` (flat arguments: the env's table)."""

    object_set: str = "mixed"
    """"mixed", "regular" or "random" (:func:`poly_object_set`)."""
    split: str = "train"
    """"train", "test" (held out) or "all"."""
    size: float = 0.03
    """ℓ, the mean edge length of every part (m)."""
    success_threshold: float | None = None
    """Success when the goal face is down and D ≤ this (m); None: 0.25·size."""
    goal_rolls: tuple[int, int] = (2, 8)
    """Range of the goal walk's length L (inclusive)."""
    max_steps: int = 30
    """Time limit (steps)."""
    reward: PolyRewardWeights | None = None
    """Reward weights (None: the defaults; a mapping of their fields is accepted)."""

    def __post_init__(self):
        if self.object_set not in POLY_OBJECT_SETS:
            raise InvalidInputError(f"object_set must be one of {POLY_OBJECT_SETS}, got "
                                    f"{self.object_set!r}")
        if self.split not in POLY_SPLITS:
            raise InvalidInputError(f"split must be one of {POLY_SPLITS}, got {self.split!r}")
        object.__setattr__(self, "size", positive("size", self.size))
        if self.success_threshold is not None:
            object.__setattr__(self, "success_threshold",
                               positive("success_threshold", self.success_threshold))
        rolls = tuple(self.goal_rolls) if isinstance(self.goal_rolls, Sequence) else ()
        if len(rolls) != 2 or not all(isinstance(r, int | np.integer) and not isinstance(r, bool)
                                      for r in rolls) or not 1 <= rolls[0] <= rolls[1]:
            raise InvalidInputError(
                f"goal_rolls must be two integers 1 ≤ min ≤ max, got {self.goal_rolls!r}"
            )
        object.__setattr__(self, "goal_rolls", (int(rolls[0]), int(rolls[1])))
        object.__setattr__(self, "max_steps", integer("max_steps", self.max_steps, 1))
        object.__setattr__(self, "reward", PolyRewardWeights.from_value(self.reward))

    @property
    def task(self) -> PolyRollTask:
        """The task settings (the success threshold resolved)."""
        threshold = 0.25 * self.size if self.success_threshold is None else \
            self.success_threshold
        return PolyRollTask(self.size, threshold, self.max_steps, self.goal_rolls, self.reward)


class PolyRollEnv(ConfiguredEnv, gym.Env):
    """Tip a polyhedral part over its edges to a goal face, position and heading.

    ## Description

    A convex polyhedron (an industrial part with edges and vertices) lies on a plane with one
    face down; each step tips it over one edge of that face onto the neighbouring face
    (graspless manipulation by rolling, seed 000 §2.2, docs/design.md §3.9). Rolls are exact maps on
    the configurations (face, position of the centroid's projection, heading).  The task is to
    reach a goal configuration within ``success_threshold`` in the task distance D (module
    doc).  Whether every configuration can be approached depends on the part (Theorem 4): the
    cube, tetrahedron, octahedron and commensurate boxes reach a lattice, irregular parts a
    dense set.  Goals are the end of a random walk of rolls, so each is exactly reachable.

    ## Action space

    `Discrete(K)`, K = the most edges any face of the object set has (4 for "mixed").  Action
    k rolls over the k-th edge of the bottom face counted counter-clockwise (seen from above)
    from the world's +x direction, by the direction of the edge's outward normal.  An index
    k ≥ the bottom face's edge count (a triangle offers 3 of 4) is a **no-op** that costs
    ``reward.invalid`` and a step; the observation flags which actions are valid.

    ## Observation space

    `Box(low, high, (10 + 5K,), float32)`, world frame, lengths in ℓ:

    | index | field | meaning | min | max | unit |
    |---|---|---|---|---|---|
    | 0–1 | `goal_position` | (p_g − p)/ℓ | −10 | 10 | ℓ |
    | 2 | `goal_distance` | ‖p_g − p‖/ℓ | 0 | 15 | ℓ |
    | 3–4 | `heading_error` | cos, sin of the twist of E about z ¹ | −1 | 1 | – |
    | 5–7 | `goal_face_normal` | R n_g: the goal face's outward normal now ² | −1 | 1 | – |
    | 8 | `on_goal_face` | 1 when the goal face is down | 0 | 1 | – |
    | 9 | `time_left` | 1 − t/max_steps | 0 | 1 | – |
    | 10 + 5k | `valid_k` | action k rolls over an edge | 0 | 1 | – |
    | 11–12 + 5k | `step_k` | the centroid's ground step of that roll / ℓ | −2 | 2 | ℓ |
    | 13 + 5k | `goal_normal_z_k` | z of R' n_g after that roll | −1 | 1 | – |
    | 14 + 5k | `progress_k` | (D − D')/ℓ for that roll | −5 | 5 | ℓ |

    ¹ θ_g − θ when the goal face is down; ² (0, 0, −1) when it is down.
    Invalid actions have zero features.  Entries are clipped into the bounds.

    ## Rewards

    r = w_progress·(D_prev − D)/ℓ + w_success·[success] − w_invalid·[invalid action] − w_step,
    weights ``reward`` (:class:`PolyRewardWeights`: 1, 5, 0.1, 0.05).  The terms are in
    ``info`` as ``reward_progress``, ``reward_success``, ``reward_invalid``, ``reward_step``
    and sum to the reward.

    ## Starting state

    Part uniform over the set and split; a uniform face down at the origin with a uniform
    heading.  Goal: the configuration after a non-backtracking random walk of L rolls, L uniform
    in ``goal_rolls`` (redrawn if it is already within the threshold).  ``reset(options=...)``
    overrides `object` (index into the split, or its name), `initial` and `goal` (a
    :class:`~rollrl.polyhedra.Configuration` or (face, x, y, heading)); a goal that the part
    cannot reach within the threshold (off its lattice) raises
    :class:`~rollrl.polyhedra.UnreachableTargetError`, naming the nearest reachable
    configuration; an unknown key raises an error naming it.

    ## Episode end

    Terminated on success: the goal face down and D ≤ ``success_threshold``.  Truncated after
    ``max_steps`` steps (a time limit: bootstrap on it).

    ## Info

    `final_error` (D, m: the metric of the evaluation), `position_error` (‖p_g − p‖, m),
    `orientation_error` (θ_E, rad), `is_success`, `plate_travel` (length of the centroid's
    path, the arcs of its rolls, m), `configuration` and `goal` ((face, x, y, θ)), `object`,
    `object_name`, `rolls`, `steps`, `invalid_action` and the reward terms.

    ## Arguments

    | argument | default | meaning |
    |---|---|---|
    | `object_set` | "mixed" | "mixed", "regular" or "random" (:func:`poly_object_set`) |
    | `split` | "train" | "train", "test" (held out) or "all" |
    | `size` | 0.03 | ℓ, the mean edge length of every part, m |
    | `success_threshold` | None | m; None: 0.25·size |
    | `goal_rolls` | (2, 8) | range of the goal walk's length L |
    | `max_steps` | 30 | time limit, steps |
    | `reward` | None | :class:`PolyRewardWeights` or a dict of its fields |
    | `render_mode` | None | None, `"rgb_array"` or `"human"` (`rollrl.envs.render`) |

    Flat keyword arguments, or ``config=`` a :class:`PolyRollConfig` (typed, frozen; each
    default written once there).

    ## Version history

    - v0: first version.
    """

    metadata = {"render_modes": list(AVAILABLE_RENDER_MODES), "render_fps": 2}  # noqa: RUF012

    Config: ClassVar[type[PolyRollConfig]]  # set below the class

    def __init__(self, render_mode: str | None = None, config: PolyRollConfig | None = None,
                 **kwargs):
        c = self.make_config(config, **kwargs)
        self.config = c
        self.render_mode = check_render_mode(render_mode)
        self._renderer: SceneRenderer | None = None
        self._window = None
        self._has_reset = False
        self.objects = poly_object_set(c.object_set, c.split, c.size)
        every = poly_object_set(c.object_set, "all", c.size)
        self.task = c.task
        self.n_actions = max(o.rolling.max_edges for o in every)
        K = self.n_actions
        self.action_space = gym.spaces.Discrete(K)
        low = [-10, -10, 0, -1, -1, -1, -1, -1, 0, 0] + [0, -2, -2, -1, -5] * K
        high = [10, 10, 15, 1, 1, 1, 1, 1, 1, 1] + [1, 2, 2, 1, 5] * K
        self.observation_space = gym.spaces.Box(np.array(low, dtype=np.float32),
                                                np.array(high, dtype=np.float32),
                                                dtype=np.float32)
        self.episode_id = 0
        self._object = 0
        self.configuration = self.objects[0].rolling.start()
        self.goal = self.configuration
        self._steps = 0
        self._rolls = 0
        self._travel = 0.0
        self._distance = 0.0
        self._goal_R = np.eye(3)
        self._R = np.eye(3)
        self._edges = np.zeros(0, dtype=np.int64)
        self._D = self._dp = self._th = 0.0

    # -- state ----------------------------------------------------------------------------------
    @property
    def rolling(self) -> RollingPolyhedron:
        """The rolling maps of the current part."""
        return self.objects[self._object].rolling

    @property
    def object_index(self) -> int:
        """Index of the current part in :attr:`objects`."""
        return self._object

    def action_edges(self, config: Configuration | None = None) -> np.ndarray:
        """[k_f] local edge index of each valid action (class doc's ordering)."""
        if config is None:
            return self._edges.copy()
        return np.argsort(self.rolling.edge_directions(config), kind="stable")

    def action_of_edge(self, edge: int) -> int:
        """The action that rolls over local edge ``edge`` of the current bottom face."""
        return int(np.flatnonzero(self._edges == int(edge))[0])

    def _rotation(self, config: Configuration) -> np.ndarray:
        return self.rolling.rotations(np.array([config.face]), np.array([config.heading]))[0]

    def _errors(self, R: np.ndarray, xy):
        """(D, |Δp|, θ_E) of rotations R [..., 3, 3] at positions xy = (x, y), against the goal.

        θ_E = atan2(sin, cos) from E's skew part and trace: accurate at every angle.
        """
        E = self._goal_R @ np.swapaxes(R, -1, -2)
        sin = 0.5 * np.sqrt((E[..., 2, 1] - E[..., 1, 2]) ** 2 + (E[..., 0, 2] - E[..., 2, 0]) ** 2
                            + (E[..., 1, 0] - E[..., 0, 1]) ** 2)
        cos = 0.5 * (E[..., 0, 0] + E[..., 1, 1] + E[..., 2, 2] - 1.0)
        th = np.arctan2(sin, cos)
        dp = np.hypot(self.goal.x - xy[0], self.goal.y - xy[1])
        return np.sqrt(dp**2 + (self.task.size * th) ** 2), dp, th

    def _update(self) -> None:
        """Recompute the current rotation and errors (after a reset or a roll)."""
        c = self.configuration
        self._edges = self.action_edges(c)
        self._R = self._rotation(c)
        self._D, self._dp, self._th = (float(v) for v in self._errors(self._R, (c.x, c.y)))

    def _observation(self) -> np.ndarray:
        ell = self.task.size
        c, g, R, D = self.configuration, self.goal, self._R, self._D
        E = self._goal_R @ R.T
        # Twist of E about z (swing-twist): 2·atan2(q_z, q_w) = 2·atan2(E₁₀ − E₀₁, 1 + tr E).
        twist = 2.0 * np.arctan2(E[1, 0] - E[0, 1], 1.0 + np.trace(E))
        n_goal = R @ self.rolling.polyhedron.normals[g.face]
        head = [(g.x - c.x) / ell, (g.y - c.y) / ell, self._dp / ell, np.cos(twist),
                np.sin(twist), *n_goal, float(c.face == g.face),
                1.0 - self._steps / self.task.max_steps]
        feats = np.zeros((self.n_actions, _FEATURES))
        edges = self._edges
        rp = self.rolling
        n = len(edges)
        faces, poses = rp.roll_batch(np.full(n, c.face), np.tile(c.pose2d, (n, 1)), edges)
        R_next = rp.rotations(faces, poses[:, 2])
        D_next = self._errors(R_next, (poses[:, 0], poses[:, 1]))[0]
        feats[:n, 0] = 1.0
        feats[:n, 1:3] = (poses[:, :2] - c.position) / ell
        feats[:n, 3] = (R_next @ rp.polyhedron.normals[g.face])[:, 2]
        feats[:n, 4] = (D - D_next) / ell
        obs = np.concatenate([np.array(head), feats.ravel()]).astype(np.float32)
        return np.clip(obs, self.observation_space.low, self.observation_space.high)

    def _info(self, terms: dict[str, float] | None = None) -> dict:
        c, g = self.configuration, self.goal
        info = {
            "final_error": self._D,
            "position_error": self._dp,
            "orientation_error": self._th,
            "is_success": self._success(self._D),
            "plate_travel": float(self._travel),
            "configuration": np.array([c.face, c.x, c.y, c.heading]),
            "goal": np.array([g.face, g.x, g.y, g.heading]),
            "object": self._object,
            "object_name": self.objects[self._object].name,
            "rolls": self._rolls,
            "steps": self._steps,
            "invalid_action": False,
        }
        terms = terms or {"reward_progress": 0.0, "reward_success": 0.0, "reward_invalid": 0.0,
                          "reward_step": 0.0}
        info.update(terms)
        return info

    def _success(self, D: float) -> bool:
        return bool(self.configuration.face == self.goal.face
                    and D <= self.task.success_threshold)

    # -- gymnasium API ----------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode (class doc: starting state and the ``options`` keys).

        Raises:
            InvalidInputError: an unknown option or a bad value, naming it.
            UnreachableTargetError: a ``goal`` the part cannot reach within the threshold.
        """
        super().reset(seed=seed)
        options = {} if options is None else options
        if not isinstance(options, Mapping):
            raise InvalidInputError(f"reset options must be a dict, got {type(options).__name__}")
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise InvalidInputError(
                f"unknown reset option(s) {unknown}; PolyRoll accepts {list(RESET_OPTIONS)}"
            )
        rng = self.np_random
        self._object = self._object_option(options.get("object"), rng)
        rp = self.rolling
        if "initial" in options:
            self.configuration = self._configuration_option(options["initial"], "initial")
        else:
            self.configuration = Configuration(int(rng.integers(rp.n_faces)), 0.0, 0.0,
                                               float(wrap_angle(rng.uniform(-np.pi, np.pi))))
        if "goal" in options:
            self.goal = self._configuration_option(options["goal"], "goal")
            structure = lattice_structure(rp, self.configuration, length_scale=self.task.size)
            if structure.heading_order is not None:
                nearest = structure.nearest(self.goal)
                if nearest.distance > self.task.success_threshold:
                    raise UnreachableTargetError(self.goal, nearest,
                                                 self.task.success_threshold)
        else:
            self.goal = self._random_goal(rng)
        self._goal_R = self._rotation(self.goal)
        self._steps = self._rolls = 0
        self._travel = 0.0
        self._update()
        self._distance = self._D
        self.episode_id += 1
        self._has_reset = True
        if self.render_mode == "human":
            self.render()
        return self._observation(), self._info()

    def _object_option(self, value, rng) -> int:
        n = len(self.objects)
        if value is None:
            return int(rng.integers(n))
        if isinstance(value, str):
            names = [o.name for o in self.objects]
            if value not in names:
                raise InvalidInputError(f"object {value!r} is not in this split; its parts: "
                                        f"{names}")
            return names.index(value)
        if isinstance(value, bool) or not isinstance(value, int | np.integer) \
                or not 0 <= value < n:
            raise InvalidInputError(f"object must be an index in 0..{n - 1} or a name, got "
                                    f"{value!r}")
        return int(value)

    def _configuration_option(self, value, name: str) -> Configuration:
        if not isinstance(value, Configuration):
            try:
                face, x, y, heading = value
            except (TypeError, ValueError) as exc:
                raise InvalidInputError(
                    f"{name} must be a Configuration or (face, x, y, heading), got {value!r}"
                ) from exc
            if isinstance(face, float) and face.is_integer():
                face = int(face)
            value = Configuration(face, x, y, heading)
        return self.rolling.check(value, name)

    def _random_goal(self, rng) -> Configuration:
        rp = self.rolling
        lo, hi = self.task.goal_rolls
        for _ in range(100):
            c, back = self.configuration, -1
            for _ in range(int(rng.integers(lo, hi + 1))):
                choices = [k for k in range(rp.n_edges[c.face]) if k != back]
                k = choices[int(rng.integers(len(choices)))]
                back = rp.back_edge(c.face, k)
                c = rp.roll(c, k)
            if c.face != self.configuration.face or rp.distance(
                    c, self.configuration, self.task.size) > self.task.success_threshold:
                return c
        raise InvalidInputError(  # pragma: no cover - a walk always leaves eventually
            "could not draw a goal away from the start"
        )

    def step(self, action):
        """Roll over the edge that ``action`` names (class doc); returns gymnasium's 5-tuple.

        Raises:
            InvalidInputError: an action that is not an integer in 0..K − 1.
        """
        a = np.asarray(action)
        if a.shape not in ((), (1,)) or not np.issubdtype(a.dtype, np.integer):
            raise InvalidInputError(
                f"action must be an integer in 0..{self.n_actions - 1} (which edge to roll "
                f"over), got {action!r}"
            )
        k = int(a.reshape(()))
        if not 0 <= k < self.n_actions:
            raise InvalidInputError(f"action must be in 0..{self.n_actions - 1}, got {k}")
        w = self.task.reward
        edges = self._edges
        invalid = k >= len(edges)
        if not invalid:
            f = self.configuration.face
            edge = int(edges[k])
            self._travel += float(self.rolling.arc_length[f, edge])
            self.configuration = self.rolling.roll(self.configuration, edge)
            self._rolls += 1
        self._steps += 1
        self._update()
        D = self._D
        success = self._success(D)
        terms = {
            "reward_progress": w.progress * (self._distance - D) / self.task.size,
            "reward_success": w.success * float(success),
            "reward_invalid": -w.invalid * float(invalid),
            "reward_step": -w.step,
        }
        self._distance = D
        info = self._info(terms)
        info["invalid_action"] = bool(invalid)
        truncated = not success and self._steps >= self.task.max_steps
        if self.render_mode == "human":
            self.render()
        return self._observation(), float(sum(terms.values())), bool(success), truncated, info

    def render(self):
        """The current frame (``"rgb_array"``: uint8 [H, W, 3]; ``"human"``: also shown).

        The part on the plane (no upper plate) with its body triad and the goal orientation's
        triad (:mod:`rollrl.envs.render`).

        Raises:
            InvalidInputError: no render mode was given at construction, or no reset yet.
        """
        if self.render_mode is None:
            raise InvalidInputError(
                "render(): this env was made with render_mode=None; make it with "
                "render_mode='rgb_array' (or 'human')")
        if not self._has_reset:
            raise InvalidInputError("render(): call reset() before render()")
        if self._renderer is None:
            self._renderer = SceneRenderer(plates=False, contacts=0)
        P = self.rolling.polyhedron
        R, p = self.rolling.pose(self.configuration)
        # The body frame's origin is the polyhedron's; its triad sits at the reference point.
        ref = self.rolling.reference
        mesh = polyhedron_mesh(P.vertices - ref, P.faces)
        view = RenderView(
            mesh=mesh, mesh_key=self._object, rotation=R, position=p + R @ ref,
            goal_rotation=self._goal_R,
            text=[f"rollrl/PolyRoll-v0  {self.objects[self._object].name}",
                  f"step {self._steps}   distance {self._D / self.task.size:.2f} size"],
        )
        frame = self._renderer.render(view)
        if self.render_mode == "human":
            show_frame(self, frame, self.metadata["render_fps"])
        return frame

    def close(self):
        """Release the renderer (if any)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


PolyRollEnv.Config = PolyRollConfig


class TippingPolicy:
    """The tipping planner as a policy: plans the shortest roll sequence, then executes it.

    At each new episode (and whenever the part is off the plan) it calls
    :func:`rollrl.polyhedra.plan_rolls` from the env's true configuration to its goal with the
    env's threshold, and returns the action of the plan's next edge.  If no plan is found within
    ``max_depth`` rolls and ``max_nodes`` configurations, it rolls greedily (the action of
    largest one-step progress) and counts a failure in :attr:`failures`.

    Args:
        env: a PolyRoll env (wrappers are looked through with ``env.unwrapped``).
        max_depth: the longest sequence searched.
        max_nodes: the search budget.
    """

    def __init__(self, env, max_depth: int = 16, max_nodes: int = 300_000):
        if not isinstance(env.unwrapped, PolyRollEnv):
            raise InvalidInputError(
                f"the tipping planner drives rollrl/PolyRoll-v0, not {type(env.unwrapped).__name__}"
            )
        self.env = env
        self.max_depth, self.max_nodes = int(max_depth), int(max_nodes)
        self.failures = 0
        self._episode = None
        self._plan: list[Configuration] = []
        self._edges: list[int] = []
        self._expected: Configuration | None = None

    def _off_plan(self, u: PolyRollEnv) -> bool:
        c, e = u.configuration, self._expected
        return e is None or u.rolling.distance(c, e, u.task.size) > 1e-9 * u.task.size

    def _replan(self, u: PolyRollEnv) -> None:
        self._episode = u.episode_id
        self._expected = u.configuration
        try:
            plan = plan_rolls(u.rolling, u.configuration, u.goal,
                              u.task.success_threshold * (1.0 - 1e-9),
                              length_scale=u.task.size, max_depth=self.max_depth,
                              max_nodes=self.max_nodes)
        except (PlanningError, UnreachableTargetError):
            self.failures += 1
            self._edges, self._plan = [], []
            return
        self._edges, self._plan = list(plan.edges), list(plan.configurations[1:])

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """The next action of the plan (SB3's signature)."""
        u = self.env.unwrapped
        if self._episode != u.episode_id or not self._edges or self._off_plan(u):
            self._replan(u)
        if not self._edges:
            progress = np.asarray(observation, dtype=np.float64)[_HEAD:].reshape(-1, _FEATURES)
            score = np.where(progress[:, 0] > 0, progress[:, 4], -np.inf)
            return np.int64(np.argmax(score)), state
        edge = self._edges.pop(0)
        self._expected = self._plan.pop(0)
        return np.int64(u.action_of_edge(edge)), state
