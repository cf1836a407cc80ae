"""The gymnasium face of a :class:`~rollrl.envs.core.RollingCore` with one sub-env.

Notation: as :mod:`rollrl.envs.core`.  Every rolling env (PlateBall, PlateRoll) is a
:class:`RollingEnv` with a typed configuration ``Config`` (a frozen dataclass,
:class:`~rollrl.envs.task.EnvConfig`) whose constructor builds its core through
``build_core(num_envs, config)``; the vector envs (:mod:`rollrl.envs.vector`) call the same
``build_core`` with n sub-envs.  Flat keyword arguments (``gymnasium.make``, YAML
``env.kwargs``) become the config through ``make_config``
(:class:`~rollrl.envs.task.ConfiguredEnv`), so an argument means the same thing everywhere and
is validated once.
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from rollrl.envs import _streams
from rollrl.envs.core import RollingCore
from rollrl.envs.render import AVAILABLE_RENDER_MODES, CoreRenderer, check_render_mode
from rollrl.envs.task import ConfiguredEnv, EnvConfig
from rollrl.errors import InvalidInputError

__all__ = ["RollingEnv"]


def info_row(info: dict[str, np.ndarray], i: int) -> dict[str, Any]:
    """Row i of batched info arrays as a dict of Python scalars and fresh arrays."""
    out: dict[str, Any] = {}
    for k, v in info.items():
        out[k] = v[i].item() if v.ndim == 1 else v[i].copy()
    return out


class RollingEnv(ConfiguredEnv, gym.Env):
    """A rolling env with one sub-env (subclasses document the task; see the module doc).

    Args:
        core: the batched core, with ``core.num_envs == 1``.
        render_mode: None, ``"rgb_array"`` (:meth:`render` returns a frame) or ``"human"``
            (also shown in a window; needs a display) — :mod:`rollrl.envs.render`.
    """

    metadata = {"render_modes": list(AVAILABLE_RENDER_MODES), "render_fps": 1}  # noqa: RUF012
    Config: ClassVar[type[EnvConfig]]
    """The env's typed configuration (subclasses set it)."""

    def __init__(self, core: RollingCore, render_mode: str | None = None):
        render_mode = check_render_mode(render_mode)
        if core.num_envs != 1:
            raise InvalidInputError(f"RollingEnv needs a core with one sub-env, got "
                                    f"{core.num_envs}")
        self.core = core
        self.render_mode = render_mode
        # gymnasium's RecordVideo reads the frame rate from the instance's metadata: 1/dt.
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / float(core.task.dt)}
        self._renderer: CoreRenderer | None = None
        self._has_reset = False
        L = core.layout
        self.observation_space = gym.spaces.Box(L.low, L.high, dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._seeded = False
        self.episode_id = 0

    # -- gymnasium API ----------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode; ``options`` as documented in the class (unknown keys raise).

        Args:
            seed: seeds this env's episode stream (the next episodes follow from it).
            options: reset options (``initial_orientation``, ``goal_orientation`` as
                quaternions (w, x, y, z), ``initial_position``, ``goal_position`` (m),
                ``object``).

        Returns:
            (observation, info).
        """
        super().reset(seed=seed)
        if seed is not None:
            self.core.seed([0], [seed])
            self._seeded = True
        elif not self._seeded:
            self.core.key[0] = _streams.seed_key(self.np_random.integers(0, 2**62))
            self.core.episode[0] = 0
            self._seeded = True
        if options is not None and not isinstance(options, dict):
            raise InvalidInputError(f"reset options must be a dict, got {type(options).__name__}")
        self.core.reset(np.array([0]), [options])
        self.episode_id += 1
        self._has_reset = True
        if self.render_mode == "human":
            self.render()
        return self.core.observe()[0], info_row(self.core.info(), 0)

    def step(self, action):
        """Apply an action: upper-plate velocity / max_speed, shape (2,) (see the class doc).

        Raises:
            InvalidInputError: a wrong shape or a NaN/inf entry (out-of-range values are
                clipped to [−1, 1]).
        """
        a = np.asarray(action) if not isinstance(action, np.ndarray) else action
        if a.shape != (2,):
            raise InvalidInputError(
                f"action must have shape (2,) (upper-plate velocity (v_x, v_y) / max_speed), "
                f"got {a.shape}"
            )
        reward, terminated, truncated, info = self.core.step(a[None])
        if self.render_mode == "human":
            self.render()
        return (
            self.core.observe()[0],
            float(reward[0]),
            bool(terminated[0]),
            bool(truncated[0]),
            info_row(info, 0),
        )

    def render(self):
        """The current frame (``"rgb_array"``: uint8 [H, W, 3]; ``"human"``: also shown).

        Raises:
            InvalidInputError: no render mode was given at construction, or no reset yet.
            RenderUnavailableError: no OpenGL backend (the message says what to set).
        """
        if self.render_mode is None:
            raise InvalidInputError(
                "render(): this env was made with render_mode=None; make it with "
                "render_mode='rgb_array' (or 'human')"
            )
        if not self._has_reset:
            raise InvalidInputError("render(): call reset() before render()")
        if self._renderer is None:
            self._renderer = CoreRenderer(self.core, self.spec.id if self.spec else
                                          type(self).__name__, self.render_mode)
        return self._renderer.render(0)

    def close(self):
        """Release the renderer (if any)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # -- for planners and evaluation --------------------------------------------------------------
    @property
    def task(self):
        """The task settings (:class:`~rollrl.envs.task.TaskConfig`)."""
        return self.core.task

    @property
    def observation_fields(self) -> dict[str, slice]:
        """Slices of the named observation fields."""
        return dict(self.core.layout.slices)

    def estimated_state(self) -> np.ndarray:
        """x̂ [17] in the Plates layout: what the gripper knows (the truth when privileged)."""
        return self.core.estimated_state()[0]

    def planner_goal(self):
        """The goal for a planner in the frame of :meth:`estimated_state`."""
        return self.core.planner_goal(0)

    def planner_model(self):
        """The kinematic model a planner should use (true, reconstructed or a sphere)."""
        return self.core.planner_model(0)
