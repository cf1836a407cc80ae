"""Batched vector envs of the analytic rolling envs: SB3's ``VecEnv`` and gymnasium's form.

Notation: B sub-envs; everything is one :class:`~rollrl.envs.core.RollingCore` of B rows, so a
step of all sub-envs (and a reset of any subset) is a handful of array operations.

- :class:`RollingVecEnv` (stable-baselines3 ``VecEnv``): auto-resets a sub-env in the step that
  ends its episode, like SB3's ``DummyVecEnv``: ``infos[i]["terminal_observation"]`` holds the
  last observation of the finished episode, ``infos[i]["TimeLimit.truncated"]`` whether it was a
  time limit (bootstrap) rather than a termination, and the observation returned is the new
  episode's first.  ``infos[i]`` is a lazy view of the batched info arrays (building B dicts
  per step would cost more than the physics); it behaves like a dict (``get``, ``[]``,
  assignment, ``copy()``).  ``last_infos`` has the batched arrays themselves.
- :class:`RollingVectorEnv` (``gymnasium.vector.VectorEnv``, autoreset mode ``SAME_STEP``):
  infos are a dict of arrays with ``_key`` masks; a finished episode's observation and info are
  in ``infos["final_obs"]`` and ``infos["final_info"]``.

Seeding: sub-env b of a vector env seeded s follows the episode stream of a single env reset
with seed s + b, so identical seeds give identical rollouts and the vector env reproduces
single envs step for step.
"""

from __future__ import annotations

from collections.abc import Iterator, MutableMapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from rollrl._validation import integer
from rollrl.envs.core import RollingCore
from rollrl.envs.render import AVAILABLE_RENDER_MODES, CoreRenderer, check_render_mode
from rollrl.errors import InvalidInputError

__all__ = ["ENV_CLASSES", "RollingVecEnv", "RollingVectorEnv", "make_vec_env",
           "make_vector_env"]


def _env_classes() -> dict[str, type]:
    """The env classes of :data:`ENV_CLASSES`, by id (their registered entry points)."""
    return {env_id: gym.envs.registration.load_env_creator(gym.spec(env_id).entry_point)
            for env_id in ENV_CLASSES}


ENV_CLASSES = tuple(k for k, s in gym.registry.items()
                    if k.startswith("rollrl/") and s.vector_entry_point is not None)
"""The env ids with a batched vector form (registered with a vector entry point, one place:
``rollrl._register_envs``)."""


def _core(env_id: str, n_envs: int, env_kwargs: dict) -> RollingCore:
    classes = _env_classes()
    if env_id not in classes:
        raise InvalidInputError(
            f"env_id {env_id!r} has no batched vector env; choose one of {sorted(classes)} "
            "(for the others, e.g. PlateRollMuJoCo-v0, make_vec_env(..., processes=True) steps "
            "single envs in worker processes)"
        )
    if isinstance(n_envs, bool) or not isinstance(n_envs, int | np.integer) or n_envs < 1:
        raise InvalidInputError(f"n_envs must be an integer ≥ 1, got {n_envs!r}")
    env_kwargs = {k: v for k, v in env_kwargs.items() if k not in ("render_mode",
                                                                    "render_index")}
    return classes[env_id].build_core(int(n_envs), **env_kwargs)


class _Rendering:
    """Frames of chosen sub-envs (``render_index``) for both vector forms."""

    def _init_render(self, env_id: str, render_mode: str | None, render_index) -> None:
        self.render_mode = check_render_mode(render_mode)
        idx = np.atleast_1d(np.asarray(render_index))
        if (idx.size == 0 or idx.dtype.kind not in "iu"
                or idx.min() < 0 or idx.max() >= self.core.num_envs):
            raise InvalidInputError(
                f"render_index must be a sub-env index (or list of them) in "
                f"[0, {self.core.num_envs}), got {render_index!r}"
            )
        self.render_index = [int(i) for i in idx]
        self._env_id = env_id
        self._renderer: CoreRenderer | None = None
        self._has_reset = False

    def _frames(self) -> list[np.ndarray]:
        if self.render_mode is None:
            raise InvalidInputError(
                "render(): this vector env was made with render_mode=None; pass "
                "render_mode='rgb_array' (and render_index=i for sub-env i)"
            )
        if not self._has_reset:
            raise InvalidInputError("render(): call reset() before render()")
        if self._renderer is None:
            self._renderer = CoreRenderer(self.core, self._env_id, self.render_mode)
        return [self._renderer.render(i) for i in self.render_index]

    def _close_renderer(self) -> None:
        if getattr(self, "_renderer", None) is not None:
            self._renderer.close()
            self._renderer = None


def _spaces(core: RollingCore) -> tuple[gym.spaces.Box, gym.spaces.Box]:
    L = core.layout
    return (gym.spaces.Box(L.low, L.high, dtype=np.float32),
            gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32))


class InfoView(MutableMapping):
    """Sub-env i's info as a mapping over the batched info arrays (values read on access).

    Args:
        arrays: the step's batched info arrays (not modified).
        i: the sub-env.
        extra: keys of this sub-env only (e.g. ``terminal_observation``).
    """

    __slots__ = ("_arrays", "_extra", "_i")

    def __init__(self, arrays: dict[str, np.ndarray], i: int, extra: dict | None = None):
        self._arrays = arrays
        self._i = i
        self._extra = extra if extra is not None else {}

    def __getitem__(self, key: str) -> Any:
        if key in self._extra:
            return self._extra[key]
        v = self._arrays[key]
        return v[self._i].item() if v.ndim == 1 else v[self._i].copy()

    def __setitem__(self, key: str, value) -> None:
        self._extra[key] = value

    def __delitem__(self, key: str) -> None:
        if key in self._extra:
            del self._extra[key]
        else:
            raise KeyError(f"{key!r} is a batched info entry and cannot be deleted")

    def __iter__(self) -> Iterator[str]:
        yield from self._arrays
        yield from (k for k in self._extra if k not in self._arrays)

    def __len__(self) -> int:
        return len(set(self._arrays) | set(self._extra))

    def copy(self) -> dict:
        """A plain dict of this sub-env's info."""
        return dict(self.items())

    def __repr__(self) -> str:
        return f"InfoView({self.copy()!r})"

    def __reduce__(self):
        return dict, (self.copy(),)


class RollingVecEnv(_Rendering, VecEnv):
    """SB3 ``VecEnv`` over one batched core (module doc).  Built by :func:`make_vec_env`.

    Args:
        core: the batched core of B sub-envs.
        seed: seed of sub-env 0 (sub-env b gets seed + b); None: random.
        env_id: the env's id (shown in rendered frames).
        render_mode: None, ``"rgb_array"`` or ``"human"`` (:mod:`rollrl.envs.render`).
        render_index: the sub-env(s) that :meth:`render` draws (default 0); several are
            tiled side by side.
    """

    def __init__(self, core: RollingCore, seed: int | None = 0, env_id: str = "rolling",
                 render_mode: str | None = None, render_index=0):
        self.core = core
        self._init_render(env_id, render_mode, render_index)
        obs_space, act_space = _spaces(core)
        super().__init__(core.num_envs, obs_space, act_space)
        self.seed(seed)
        self.last_infos: dict[str, np.ndarray] = {}
        self._actions: np.ndarray | None = None

    # -- VecEnv API -------------------------------------------------------------------------------
    def reset(self):
        """Reset every sub-env (with the seeds of :meth:`seed` and options of ``set_options``)."""
        B = self.num_envs
        seeded = [i for i, s in enumerate(self._seeds) if s is not None]
        if seeded:
            self.core.seed(seeded, [self._seeds[i] for i in seeded])
        options = [o or None for o in self._options]
        self.core.reset(np.arange(B), options)
        self._has_reset = True
        self._reset_seeds()
        self._reset_options()
        info = self.core.info()
        self.reset_infos = [InfoView(info, i) for i in range(B)]
        return self.core.observe()

    def step_async(self, actions: np.ndarray) -> None:
        """Store the actions [B, 2] of the next :meth:`step_wait`."""
        self._actions = actions

    def step_wait(self):
        """Step every sub-env, auto-reset the finished ones; (obs, rewards, dones, infos)."""
        if self._actions is None:
            raise InvalidInputError("step_wait called without step_async(actions)")
        actions, self._actions = self._actions, None
        reward, terminated, truncated, info = self.core.step(actions)
        obs = self.core.observe()
        done = terminated | truncated
        info["TimeLimit.truncated"] = truncated
        self.last_infos = info
        extras: list[dict | None] = [None] * self.num_envs
        idx = np.flatnonzero(done)
        if idx.size:
            for i in idx.tolist():
                extras[i] = {"terminal_observation": obs[i].copy()}
            self.core.reset(idx)
            obs[idx] = self.core.observe(idx)
            reset_info = self.core.info()
            for i in idx.tolist():
                self.reset_infos[i] = InfoView(reset_info, i)
        infos = [InfoView(info, i, extras[i]) for i in range(self.num_envs)]
        return obs, reward.astype(np.float32), done, infos

    def get_images(self) -> list[np.ndarray]:
        """Frames of the ``render_index`` sub-envs (SB3's hook for ``render``)."""
        return self._frames()

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """The frame of the ``render_index`` sub-env(s), tiled (SB3's ``VecEnv.render``).

        ``mode`` must be None or the env's ``render_mode``.
        """
        if mode is not None and mode != self.render_mode:
            raise InvalidInputError(
                f"render(mode={mode!r}): this env renders {self.render_mode!r} (set at "
                "construction)")
        frames = self._frames()
        return frames[0] if len(frames) == 1 else np.concatenate(frames, axis=1)

    def close(self) -> None:
        """Release the renderer (if any)."""
        self._close_renderer()

    def set_task(self, **changes):
        """Change task settings from the next reset on (:meth:`RollingCore.set_task`)."""
        return self.core.set_task(**changes)

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        """An attribute of the (shared) env settings, once per sub-env in ``indices``."""
        n = len(self._get_indices(indices))
        if attr_name == "render_mode":
            return [self.render_mode] * n
        for owner in (self.core, self.core.task):
            if hasattr(owner, attr_name):
                return [getattr(owner, attr_name)] * n
        raise AttributeError(f"the rolling vector env has no attribute {attr_name!r}")

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        """Settings are frozen: always raises (build a new env with other arguments)."""
        raise AttributeError(
            f"cannot set {attr_name!r}: the rolling envs' settings are fixed at construction"
        )

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        """Per-sub-env core methods: ``estimated_state``, ``planner_goal``, ``planner_model``."""
        rows = list(self._get_indices(indices))
        if method_name == "estimated_state":
            return list(self.core.estimated_state(rows))
        if method_name in ("planner_goal", "planner_model"):
            return [getattr(self.core, method_name)(r) for r in rows]
        raise AttributeError(f"the rolling vector env has no per-env method {method_name!r}")

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices=None) -> list[bool]:
        """The sub-envs are not gymnasium envs, so never wrapped."""
        return [False] * len(self._get_indices(indices))

    def _get_indices(self, indices) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int | np.integer):
            return [int(indices)]
        return list(indices)


class RollingVectorEnv(_Rendering, gym.vector.VectorEnv):
    """``gymnasium.vector.VectorEnv`` over one batched core (module doc).

    Args:
        core: the batched core of B sub-envs.
        env_id: the env's id (shown in rendered frames).
        render_mode: None, ``"rgb_array"`` or ``"human"`` (:mod:`rollrl.envs.render`).
        render_index: the sub-env(s) that :meth:`render` draws (default 0).
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP,  # noqa: RUF012
                "render_modes": list(AVAILABLE_RENDER_MODES)}

    def __init__(self, core: RollingCore, env_id: str = "rolling",
                 render_mode: str | None = None, render_index=0):
        self.core = core
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / float(core.task.dt)}
        self.num_envs = core.num_envs
        self.single_observation_space, self.single_action_space = _spaces(core)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._init_render(env_id, render_mode, render_index)
        self._seeded = False

    @staticmethod
    def _with_masks(info: dict[str, np.ndarray], mask: np.ndarray) -> dict[str, Any]:
        out: dict[str, Any] = dict(info)
        for k in info:
            out["_" + k] = mask.copy()
        return out

    def reset(self, *, seed: int | Sequence[int | None] | None = None,
              options: dict | None = None):
        """Reset sub-envs (all, or ``options["reset_mask"]``); returns (obs [B, D], infos).

        Args:
            seed: an int (sub-env b gets seed + b), a list of per-sub-env seeds, or None.
            options: reset options applied to every reset sub-env, plus an optional
                ``reset_mask`` (bool [B]).
        """
        B = self.num_envs
        options = dict(options or {})
        mask = np.asarray(options.pop("reset_mask", np.ones(B, dtype=bool)), dtype=bool)
        if mask.shape != (B,):
            raise InvalidInputError(f"reset_mask must be bool [{B}], got {mask.shape}")
        rows = np.flatnonzero(mask)
        if isinstance(seed, int | np.integer):
            self.core.seed(rows, int(seed) + rows)
        elif seed is not None:
            seeds = list(seed)
            if len(seeds) != B:
                raise InvalidInputError(f"seed must be an int or {B} seeds, got {len(seeds)}")
            given = [i for i in rows.tolist() if seeds[i] is not None]
            self.core.seed(given, [seeds[i] for i in given])
        elif not self._seeded:
            rng = np.random.default_rng()
            self.core.seed(rows, rng.integers(0, 2**62, rows.size))
        self._seeded = True
        self.core.reset(rows, [options or None] * rows.size)
        self._has_reset = True
        return self.core.observe(), self._with_masks(self.core.info(), mask)

    def step(self, actions):
        """Step all sub-envs, auto-resetting finished ones in the same step (SAME_STEP)."""
        reward, terminated, truncated, info = self.core.step(actions)
        obs = self.core.observe()
        done = terminated | truncated
        infos = self._with_masks(info, np.ones(self.num_envs, dtype=bool))
        idx = np.flatnonzero(done)
        if idx.size:
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in idx.tolist():
                final_obs[i] = obs[i].copy()
            self.core.reset(idx)
            obs[idx] = self.core.observe(idx)
            after = self.core.info()
            for k, v in after.items():  # top-level info of a reset sub-env: its reset info
                infos[k][idx] = v[idx]
            infos["final_obs"] = final_obs
            infos["_final_obs"] = done.copy()
            infos["final_info"] = self._with_masks(info, done)
            infos["_final_info"] = done.copy()
        return obs, reward, terminated, truncated, infos

    def render(self) -> tuple[np.ndarray, ...] | None:
        """Frames of the ``render_index`` sub-envs, a tuple (as gymnasium's vector envs)."""
        return tuple(self._frames())

    def close_extras(self, **kwargs) -> None:
        """Release the renderer (if any)."""
        self._close_renderer()


def _is_rolling_env(env_id: str) -> bool:
    """Whether ``env_id`` is one of the rolling envs (a batched form, or none on purpose)."""
    if env_id in ENV_CLASSES:
        return True
    try:
        entry = gym.spec(env_id).entry_point
    except gym.error.Error:
        return True  # unknown: _core's error lists the batched ids
    from rollrl.envs.base import RollingEnv

    cls = gym.envs.registration.load_env_creator(entry) if isinstance(entry, str) else entry
    return isinstance(cls, type) and issubclass(cls, RollingEnv)


def _make_single(env_id: str, **env_kwargs) -> gym.Env:
    """``gymnasium.make(env_id)`` after registering rollrl's envs (in a worker process too)."""
    import rollrl  # noqa: F401  (registers the envs in a fresh worker process)

    return gym.make(env_id, **env_kwargs)


def make_vec_env(env_id: str, n_envs: int, seed: int | None = 0, *, processes: bool = False,
                 **env_kwargs) -> VecEnv:
    """A batched SB3 ``VecEnv`` of ``n_envs`` sub-envs of ``env_id`` (PPO trains on it directly).

    Envs that are not rolling envs (e.g. ``rollrl/PolyRoll-v0``) get SB3's own
    ``make_vec_env``: a ``DummyVecEnv`` of ``gymnasium.make`` instances in ``Monitor``
    wrappers, sub-env b seeded seed + b.  A rolling env without a batched form
    (``rollrl/PlateRollMuJoCo-v0``: MuJoCo simulates one gripper per model) is refused unless
    ``processes`` asks for single envs, one per worker process.

    Args:
        env_id: ``"rollrl/PlateBall-v0"``, ``"rollrl/PlateRoll-v0"`` or a registered env
            that is not a rolling env.
        n_envs: number of sub-envs B.
        seed: sub-env b is seeded seed + b (like SB3's ``make_vec_env``); None: random.
        processes: for an env without a batched form, B single envs in SB3's
            ``SubprocVecEnv`` (one ``forkserver`` worker process each; B = 1: a ``DummyVecEnv``
            in this process), ``Monitor``-wrapped and seeded as above.  Ignored for envs that
            have a batched form.
        **env_kwargs: the env's keyword arguments (as for ``gymnasium.make``).

    Example:
        >>> venv = make_vec_env("rollrl/PlateBall-v0", n_envs=4, seed=0)
        >>> venv.reset().shape
        (4, 8)
    """
    single = env_id not in ENV_CLASSES and env_id in gym.registry and (
        processes or not _is_rolling_env(env_id))
    if single:
        import functools

        from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env
        from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

        n = integer("n_envs", n_envs, 1)
        # SB3 asks for render_mode="rgb_array" unless told: pass the env's own default.
        kwargs = {"render_mode": None, **env_kwargs}
        if processes and n > 1:
            return sb3_make_vec_env(functools.partial(_make_single, env_id), n, seed=seed,
                                    env_kwargs=kwargs, vec_env_cls=SubprocVecEnv,
                                    vec_env_kwargs={"start_method": "forkserver"})
        return sb3_make_vec_env(env_id, n, seed=seed, env_kwargs=kwargs,
                                vec_env_cls=DummyVecEnv)
    return RollingVecEnv(_core(env_id, n_envs, env_kwargs), seed, env_id,
                         env_kwargs.get("render_mode"), env_kwargs.get("render_index", 0))


def make_vector_env(env_id: str, num_envs: int, **env_kwargs) -> RollingVectorEnv:
    """The gymnasium ``VectorEnv`` form (also ``gymnasium.make_vec(env_id, num_envs)``)."""
    return RollingVectorEnv(_core(env_id, num_envs, env_kwargs), env_id,
                            env_kwargs.get("render_mode"), env_kwargs.get("render_index", 0))


def plate_ball_vector(num_envs: int = 1, **env_kwargs) -> RollingVectorEnv:
    """Vector entry point of ``rollrl/PlateBall-v0`` for ``gymnasium.make_vec``."""
    return make_vector_env("rollrl/PlateBall-v0", num_envs, **env_kwargs)


def plate_roll_vector(num_envs: int = 1, **env_kwargs) -> RollingVectorEnv:
    """Vector entry point of ``rollrl/PlateRoll-v0`` for ``gymnasium.make_vec``."""
    return make_vector_env("rollrl/PlateRoll-v0", num_envs, **env_kwargs)
