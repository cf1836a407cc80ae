"""A planner as a policy: the same ``predict()`` interface as a trained stable-baselines3 agent.

Two modes:

- ``"open_loop"``: plan once at :meth:`PlannerPolicy.reset`, then execute the plan's controls
  step by step whatever is observed (zero action once the plan is used up).
- ``"replan"``: re-plan from the measured state every ``replan_every`` steps over the time that
  is left of the first plan's horizon (a shrinking horizon; at least ``min_steps``), and, once
  that is used up while the goal is not reached, over a fresh full horizon; so model errors and
  disturbances are corrected.  The policy holds still once the goal is within tolerance.

Observations: by default the observation *is* the system state [S] (or [1, S]); an environment
passes ``state_from_observation`` to extract the (estimated) state from its own observation.
Actions: the plan's controls divided by ``max_speed`` (the environments' action scale, so the
action lies in [−1, 1] when the plan respects the speed limit), or raw controls if None.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from rollrl.errors import InvalidInputError
from rollrl.planning.plan import Plan


class PlannerPolicy:
    """Wraps a planner (``.plan(x0, goal) -> Plan``) as a policy with ``predict``.

    Args:
        planner: a continuation, shooting or flatness planner.
        mode: "open_loop" or "replan".
        replan_every: steps between re-plans in "replan" mode.
        max_speed: action scale (m/s); None returns raw controls.
        state_from_observation: maps an observation to the system state; identity by default.
        min_steps: shortest horizon (control steps) a re-plan may use.
        refresh: called before each re-plan; returns the planner to plan with from then on
            (e.g. one on a reconstruction that improved during the episode), or None to keep
            the current one.
    """

    def __init__(
        self,
        planner,
        mode: str = "open_loop",
        replan_every: int = 10,
        max_speed: float | None = None,
        state_from_observation: Callable[[np.ndarray], np.ndarray] | None = None,
        min_steps: int = 10,
        refresh: Callable[[], object | None] | None = None,
    ):
        if mode not in ("open_loop", "replan"):
            raise InvalidInputError(f"mode must be 'open_loop' or 'replan', got {mode!r}")
        if int(replan_every) < 1:
            raise InvalidInputError(f"replan_every must be ≥ 1, got {replan_every}")
        self.planner = planner
        self.refresh = refresh
        self.min_steps = int(min_steps)
        self._planners: dict[int, object] = {}
        self.mode = mode
        self.replan_every = int(replan_every)
        self.max_speed = max_speed
        self.state_from_observation = state_from_observation or (lambda obs: obs)
        self.goal = None
        self.plan: Plan | None = None
        self.plans: list[Plan] = []
        self._k = 0  # steps executed from the current plan
        self._steps = 0
        self._holding = False

    def reset(self, x0, goal) -> Plan:
        """Start an episode from state x₀ towards ``goal``: plan, and return the plan."""
        self.goal = goal
        self.plans = []
        self._steps = 0
        self._holding = False
        return self._replan(x0)

    def _planner_for(self, n_steps: int):
        full = self.planner.emap.n_steps
        if n_steps == full:
            return self.planner
        if n_steps not in self._planners:
            self._planners[n_steps] = self.planner.with_endpoint_map(
                self.planner.emap.with_steps(n_steps)
            )
        return self._planners[n_steps]

    def _replan(self, x) -> Plan:
        full = self.planner.emap.n_steps
        left = full - self._steps % full if self._steps else full
        n_steps = left if left >= self.min_steps else full
        self.plan = self._planner_for(n_steps).plan(x, self.goal)
        self.plans.append(self.plan)
        self._k = 0
        return self.plan

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """Next action for ``observation``; returns (action [m], state) like SB3's predict.

        Raises:
            InvalidInputError: if called before :meth:`reset`.
        """
        if self.plan is None:
            raise InvalidInputError("PlannerPolicy.predict called before reset(x0, goal)")
        x = np.asarray(self.state_from_observation(observation), dtype=np.float64)
        if self.mode == "replan" and self._steps > 0:
            used_up = self._k >= self.plan.controls.shape[0]
            if self._k % self.replan_every == 0 or used_up:
                system = self.planner.emap.system
                residual = np.linalg.norm(self.goal.residual(system, np.atleast_2d(x))[0])
                if residual < self.planner_tol:
                    self._holding = True  # at the goal: stop moving
                elif not self._holding:
                    fresh = self.refresh() if self.refresh is not None else None
                    if fresh is not None:
                        self.planner, self._planners = fresh, {}
                    self._replan(x)
        if self._k < self.plan.controls.shape[0] and not self._holding:
            u = self.plan.controls[self._k]
        else:
            u = np.zeros(self.plan.controls.shape[1])
        self._k += 1
        self._steps += 1
        action = u if self.max_speed is None else u / self.max_speed
        return action, state

    @property
    def planner_tol(self) -> float:
        """The wrapped planner's success tolerance on |r|."""
        cfg = getattr(self.planner, "config", None)
        return float(getattr(cfg, "tol", getattr(self.planner, "tol", 1e-6)))
