"""Why PlateRoll agents lose success in MuJoCo (issue 13 item 4): figures from replayed episodes.

For each agent (a run folder, its mean action), the first ``--episodes`` tasks of
``plateroll-mujoco-test`` (the tasks of ``plateroll-test``: same seeds, bodies and goals) run
three ways:

1. **MuJoCo, closed loop** (the suite's episode): per control step the action a and its change
   Δa (a₀ = 0: the plate starts at rest), the friction ratio |d_xy|/d_z of MuJoCo's contact
   axis d = c_top − c_bot after every sensor period (what the contacts must transmit
   tangentially per unit of normal force, quasi-statically: a friction cone of μ =
   ``MuJoCoGripperConfig.friction[0]`` holds it up to μ), the slip path at
   both contacts and the physics steps without a contact (``MuJoCoGripper.slip_since_reset``),
   and the sensing estimate's drift: the angle between R̂ (the estimate's rotation since the
   start) and MuJoCo's true R R₀ᵀ, per radian rolled.  A "singular" end is split into its
   cause: a lost contact (the plate without a MuJoCo contact), the d_z/|d| rule, or a
   diverged simulation.
2. **Analytic, open loop**: MuJoCo's action sequence replayed in ``PlateRoll-v0`` from the same
   start; the angle between the two true orientations after each step, per radian rolled
   (does the analytic model differ from MuJoCo's for these actions?).
3. **Analytic, closed loop** (the ``plateroll-test`` episode): success, and the largest friction
   ratio the agent drives the body to in the physics it was trained in (which has no friction
   limit).

Options to test a cause (diagnosis only; the suites and the env's defaults are untouched):
``--friction MU`` sets the sliding friction of the MuJoCo model, ``--carriage-mass KG`` the
upper plate's carriage mass; ``--episodes 0`` runs the analytic closed loop only.
``--oracle-guard TAU`` filters the agent's actions in MuJoCo by the true shape and pose (a
diagnosis, not a policy: no gripper knows them): each action is replaced by the nearest of a
fan of candidates (its direction turned by up to 180°, its length scaled by 1/4 to 1) whose
quasi-static force ratio with the weight (``upright_friction_ratios`` of
:mod:`rollrl.dynamics.friction_paths`), predicted along the step by the plates model's
ω = d × (v + ġ e_z)/|d|², stays at most max(TAU, the ratio now) — does keeping the agent
inside the cone at execution recover its MuJoCo losses?
``--path-guard TAU`` (:class:`PathGuard`) replaces a blocked action instead by the step along
the true body's friction path to the goal's up direction (where the cone's ridge is lowest,
:func:`~rollrl.dynamics.friction_paths.friction_path`), and with ``--commit`` follows that path
to the goal's up direction before handing back; ``--sensed`` runs it on what the gripper knows
(its own streaming fit of degree ``--sensed-degree``, the estimated pose and goal).
``--path-then-plan`` runs, instead of the agent, the privileged :class:`PathThenPlan` (a plan
inside the cone, else the friction path first and a plan from there); ``--hand-over K`` the
agent for K steps, then the true-shape planner inside the cone (:class:`HandOver`).
``--trace I`` runs task I in MuJoCo and prints, for the last ``--trace-ms`` milliseconds before
the episode ended, every physics step: both contacts' normal force and penetration, the upper
contact's slip speed against the plate's speed, the friction ratio and the plate's vertical
velocity (how a contact is lost).  Figures in
docs/results.md, *In MuJoCo physics*.

    .venv/bin/python benchmarks/diagnose_mujoco_gap.py \\
        checkpoints/ablations/plateroll-mixed-seed0 \\
        checkpoints/ablations/plateroll-wide-spin-clock-seed0 --episodes 24
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from collections import Counter
from pathlib import Path

import gymnasium as gym
import numpy as np
from scipy.spatial.transform import Rotation

import rollrl  # noqa: F401  (registers the envs)
from rollrl.dynamics.friction_paths import friction_path, upright_friction_ratios
from rollrl.dynamics.plates_forces import GraspSpec, contact_axis_ratio
from rollrl.envs.mujoco_config import MuJoCoGripperConfig
from rollrl.errors import RollrlError
from rollrl.evaluation.headtohead import contender_config
from rollrl.evaluation.suites import get_suite
from rollrl.geometry.mesh import surface_mesh
from rollrl.geometry.so3 import matrix_to_quat
from rollrl.training.checkpoint import load_agent
from rollrl.training.config import ConfigError, load_config, parse_assignment


def angle(R: np.ndarray) -> float:
    """Geodesic angle of a rotation [3, 3] (rad)."""
    q = matrix_to_quat(R[None])[0]
    return float(2.0 * np.arctan2(np.linalg.norm(q[1:]), abs(q[0])))


def make_env(suite_name: str, run: Path, mujoco_config: MuJoCoGripperConfig | None = None,
             grasp_force: float | None = None, env: dict | None = None,
             contender: str = "agent"):
    """(env, suite) for a suite with a run folder's own env arguments (the suite pins the task),
    with the flat env arguments ``env`` replaced (``--env``, as eval.py's), as ``contender``
    sees it (a planner's privileged env)."""
    suite = get_suite(suite_name)
    own = load_config(run / "config.yaml", check_env=False).env.config
    if env:
        own = suite.override(own, env)
    config = contender_config(suite, contender, own)
    if grasp_force is not None:  # a test of the cause; the suites keep theirs
        config = dataclasses.replace(config, physics=dataclasses.replace(
            config.physics, grasp_force=grasp_force))
    env = gym.make(suite.env_id, config=config)
    if mujoco_config is not None:  # before the first reset builds a model
        env.unwrapped.core.physics.config = mujoco_config
    return env, suite


class OracleGuard:
    """``--oracle-guard``: the agent's action → the nearest candidate inside the cone (doc).

    Args:
        core: the MuJoCo env's core (its true bodies, pose and task).
        tau: the largest force ratio (with the weight) a step may reach, unless the ratio
            already exceeds it (then it may not rise).
        mj: the MuJoCo model's settings (μ, density; the weight and centre of mass of each
            body are those of its mesh, as MuJoCo's).
        substeps: prediction steps per control step.
    """

    TURNS = np.deg2rad([0, 20, -20, 45, -45, 70, -70, 90, -90, 135, -135, 180])
    SCALES = (1.0, 0.75, 0.5, 0.25)

    def __init__(self, core, tau: float, mj: MuJoCoGripperConfig, substeps: int = 6):
        self.core, self.tau, self.mj, self.substeps = core, float(tau), mj, int(substeps)
        self.specs: dict[str, GraspSpec] = {}
        self.guarded = 0

    def reset(self) -> None:
        """A new episode, before the env's reset (this guard keeps no state across steps)."""

    def _grasp(self, surface) -> GraspSpec:
        """The grasp on a body: the env's force, MuJoCo's μ, the weight and centre of mass of
        the body's mesh at MuJoCo's density."""
        mesh = surface_mesh(surface, self.mj.mesh_subdivisions)
        return GraspSpec(grasp_force=self.core.physics.grasp_force, mu=self.mj.friction[0],
                         mass=self.mj.object_density * mesh.volume(), com=tuple(mesh.centroid()))

    def _model(self):
        """(body surface, grasp, orientation R [3, 3], goal's up direction n_g [3]) the guard
        predicts with — here the truth; None: no model (the action passes)."""
        phys = self.core.physics
        obj = self.core.objects[int(phys.object_index[0])]
        if obj.name not in self.specs:
            self.specs[obj.name] = self._grasp(obj.surface)
        return obj.surface, self.specs[obj.name], phys.rotation()[0], self.core.R_goal[0][2]

    def _worst_ratio(self, surface, spec, R, V) -> tuple[np.ndarray, np.ndarray]:
        """(the largest ratio along one step from R [3, 3] at plate velocities V [K, 2], the
        body-frame up direction at the step's end [K, 3])."""
        K = len(V)
        Rs = np.repeat(R[None], K, axis=0)
        worst = np.zeros(K)
        h = self.core.task.dt / self.substeps
        for j in range(self.substeps + 1):
            n = Rs[:, 2, :]  # Rᵀ e_z
            worst = np.maximum(worst, upright_friction_ratios(surface, n, spec))
            if j == self.substeps:
                return worst, n
            d = np.einsum("kij,kj->ki", Rs, surface.support_point(n) - surface.support_point(-n))
            gdot = -np.einsum("ki,ki->k", d[:, :2], V) / d[:, 2]  # the plates model's ġ and ω
            w = np.cross(d, np.concatenate([V, gdot[:, None]], axis=1)) / np.einsum(
                "ki,ki->k", d, d)[:, None]
            Rs = Rotation.from_rotvec(w * h).as_matrix() @ Rs
        return worst, n

    def __call__(self, a: np.ndarray) -> np.ndarray:
        model = self._model()
        if model is None:
            return a
        surface, spec, R, _ = model
        r = float(np.linalg.norm(a))
        base = float(np.arctan2(a[1], a[0])) if r > 1e-9 else 0.0
        turns = base + self.TURNS[:, None]
        fan = max(r, 0.3) * np.stack([np.cos(turns), np.sin(turns)], axis=-1)[:, None, :] * \
            np.array(self.SCALES)[None, :, None]
        cand = np.clip(np.concatenate([a[None], np.zeros((1, 2)), fan.reshape(-1, 2)]), -1, 1)
        rho, _ = self._worst_ratio(surface, spec, R, cand * self.core.task.max_speed)
        now = upright_friction_ratios(surface, R[2][None], spec)[0]
        ok = rho <= max(self.tau, now + 1e-9)
        if ok[0]:
            return cand[0]
        self.guarded += 1
        return self._fallback(a, cand, rho, ok, model, now)

    def _fallback(self, a, cand, rho, ok, model, now) -> np.ndarray:
        """A blocked action's replacement: the nearest allowed candidate, else the lowest."""
        dist = np.linalg.norm(cand - a, axis=1)
        i = int(np.flatnonzero(ok)[np.argmin(dist[ok])]) if ok.any() else int(np.argmin(rho))
        return cand[i]


class PathGuard(OracleGuard):
    """``--path-guard``: a blocked action (as ``--oracle-guard``'s) is replaced by the step that
    brings the up direction furthest along the friction path to the goal's
    (:func:`~rollrl.dynamics.friction_paths.friction_path`: the shortest path whose ratio stays
    at its bottleneck ρ*) without passing max(TAU, ρ now, ρ*) + 0.02; the target is the path's
    first point 0.15 rad or more away.  With ``commit`` the guard, once it blocked an action,
    follows the path until the up direction is within 0.25 rad of the goal's and then hands
    back.  True shape, pose and goal: a diagnosis (does crossing the cone's ridge where it is
    lowest recover the lost contacts?).
    """

    DIRECTIONS = np.linspace(0.0, 2.0 * np.pi, 16, endpoint=False)
    LOOKAHEAD = 0.15  # rad
    HANDBACK = 0.25  # rad

    def __init__(self, core, tau: float, mj: MuJoCoGripperConfig, commit: bool = False):
        super().__init__(core, tau, mj)
        self.commit, self.following = bool(commit), False

    def reset(self) -> None:
        self.following = False

    def __call__(self, a: np.ndarray) -> np.ndarray:
        if self.following:
            model = self._model()
            if model is None:
                return a
            if self.near_goal(model):
                self.following = False
            else:
                self.guarded += 1
                return self.step_along_path(model)
        return super().__call__(a)

    def _fallback(self, a, cand, rho, ok, model, now) -> np.ndarray:
        self.following = self.commit
        return self.step_along_path(model)

    def near_goal(self, model) -> bool:
        """The model's up direction within ``HANDBACK`` of the goal's."""
        _, _, R, n_goal = model
        return bool(np.arccos(np.clip(R[2] @ n_goal, -1.0, 1.0)) < self.HANDBACK)

    def step_along_path(self, model) -> np.ndarray:
        """The step along the model's friction path from now to the goal's up direction."""
        surface, spec, R, n_goal = model
        now = upright_friction_ratios(surface, R[2][None], spec)[0]
        fan = np.stack([np.cos(self.DIRECTIONS), np.sin(self.DIRECTIONS)], axis=-1)
        cand = np.clip((fan[:, None, :] * np.array([1.0, 0.5, 0.25])[None, :, None])
                       .reshape(-1, 2), -1, 1)
        rho, n_end = self._worst_ratio(surface, spec, R, cand * self.core.task.max_speed)
        path = friction_path(surface, R[2], n_goal, spec)
        away = np.arccos(np.clip(path.points @ R[2], -1.0, 1.0))
        far = np.flatnonzero(away >= self.LOOKAHEAD)
        target = path.points[far[0] if len(far) else -1]
        ok = rho <= max(self.tau, now, path.value) + 0.02
        if not ok.any():
            return cand[int(np.argmin(rho))]
        miss = np.arccos(np.clip(n_end @ target, -1.0, 1.0))
        return cand[int(np.flatnonzero(ok)[np.argmin(miss[ok])])]


class SensingPathGuard(PathGuard):
    """``--path-guard TAU --sensed``: :class:`PathGuard` on what the gripper knows — its own
    streaming harmonic fit of degree ``degree`` (the same located contacts, in the estimate's
    frame, that the env's reconstruction takes, whatever degree the agent observes), the
    estimated rotation R̂ and the goal ΔR_g in that frame; MuJoCo's density for the weight.
    Before the fit exists ((N + 1)² samples: the env adds two a step) or while it is not
    convex, actions pass.
    """

    def __init__(self, core, tau: float, mj: MuJoCoGripperConfig, commit: bool = False,
                 degree: int = 4):
        from rollrl.reconstruction.streaming import SHStatistics

        super().__init__(core, tau, mj, commit)
        self.stats = SHStatistics(1, degree)
        self.fits = 0
        sensing = core.sensing
        add = sensing._add

        def fed(valid):  # the env's own samples, also into the guard's statistics
            add(valid)
            pts, mask = sensing.pose.body_points(sensing.upper, sensing.lower, valid)
            self.stats.add(pts, mask)

        sensing._add = fed  # diagnosis only: this env is the guard's

    def reset(self) -> None:
        super().reset()
        self.stats.reset()

    def _model(self):
        try:
            surface = self.stats.to_surface(0, self.core.sensing.config.shape_lambda,
                                            convexity="raise", extrapolation="off")
        except RollrlError:
            return None
        self.fits += 1
        sensing = self.core.sensing
        return (surface, self._grasp(surface), sensing.pose.R[0],
                self.core.goal_rotation[0][2])


class PathThenPlan:
    """``--path-then-plan``: a privileged policy (true shape and state, no agent) that plans
    inside the cone, crossing its ridge where it is lowest when it must: at the start it plans
    with ``continuation-friction`` (μ = 0.9) and runs that plan open loop if it is inside the
    cone; if not, it steps the up direction along the true body's friction path
    (:class:`PathGuard`'s step, bounded by max(ρ now, ρ*) + 0.02) until it is within 0.25 rad of
    the goal's, then plans the rest from the true state there (run open loop whatever its
    margin).  Does a route planned inside the cone for the whole reorientation hold in MuJoCo?
    """

    def __init__(self, env, mj: MuJoCoGripperConfig, horizon_steps: int = 40):
        from rollrl.evaluation.contenders import make_contender

        self.guard = PathGuard(env.unwrapped.core, 0.0, mj)
        self.planner = make_contender("continuation-friction", env, horizon_steps=horizon_steps)
        self.planned = self.started = False
        self.path_steps = 0
        self.direct = 0  # episodes whose direct plan was inside the cone

    def reset(self) -> None:
        self.planned = False
        self.started = False

    def predict(self, obs, deterministic: bool = True):
        if not self.started:  # the direct plan, kept if it is inside the cone
            self.started = True
            self.planner.reset()
            self.planned = bool(self.planner.policy.plan.success)
            self.direct += self.planned
        if not self.planned:
            model = self.guard._model()
            if not self.guard.near_goal(model):
                self.path_steps += 1
                return self.guard.step_along_path(model), None
            self.planner.reset()  # from the true state now to the goal
            self.planned = True
        return self.planner.predict(obs)


class HandOver:
    """``--hand-over K``: the agent acts for its first K steps, then the true-shape planner
    inside the cone (``continuation-friction``'s settings, with its repair) plans from the true
    state to the goal and runs open loop.  How soon must the gripper know the shape, and do the
    agent's own first steps already lose the tasks the planner wins from the start (K = 0:
    the planner alone)?
    """

    def __init__(self, env, agent, k: int, horizon_steps: int = 40):
        from rollrl.envs.planner import PlannerConfig
        from rollrl.evaluation.contenders import FRICTION_MU

        self.env, self.agent, self.k = env, agent, int(k)
        self.config = PlannerConfig(mode="open_loop", horizon_steps=horizon_steps,
                                    friction=FRICTION_MU)
        self.policy = None
        self.t = 0
        self.planned_inside = 0  # episodes whose hand-over plan was inside the cone

    def reset(self) -> None:
        self.t, self.policy = 0, None

    def predict(self, obs, deterministic: bool = True):
        from rollrl.envs.planner import _build_policy

        self.t += 1
        if self.t <= self.k:
            return self.agent.predict(obs, deterministic=True)
        u = self.env.unwrapped
        core = u.core
        if self.policy is None:
            self.policy = _build_policy(core.planner_model(0, truth=True), self.config,
                                        u.task.dt, u.task.max_speed,
                                        0.1 * u.task.success_threshold, core.physics.grasp_force)
            self.policy.reset(core.physics.state()[0], core.planner_goal(0, truth=True))
            self.planned_inside += bool(self.policy.plan.success)
        a, _ = self.policy.predict(core.physics.state()[0])
        return np.clip(np.asarray(a[:2], dtype=np.float32), -1.0, 1.0), None


def mujoco_episode(env, suite, agent, i: int, guard: OracleGuard | None = None) -> dict:
    """Episode i of the MuJoCo suite, closed loop, with the per-step figures of the module doc."""
    core = env.unwrapped.core
    phys = core.physics
    ratios: list[float] = []
    step = phys.step

    def traced(v, dt):  # every sensor period: the friction ratio of MuJoCo's contacts after it
        step(v, dt)
        if not phys.singular()[0]:
            top, bottom = phys.contacts()
            ratios.append(float(contact_axis_ratio(top[0], bottom[0], strict=False)))

    phys.step = traced
    try:
        seed, options = suite.episode(i, len(core.objects))
        if guard is not None:
            guard.reset()
        if hasattr(agent, "reset"):
            agent.reset()
        obs, info = env.reset(seed=seed, options=options)
        sim = phys._sim(0, int(phys.object_index[0]))
        R0 = phys.rotation()[0]
        actions, drift, rolled = [], [], 0.0
        step_ratio = [float(info["friction_ratio"])]  # at the start, then per step
        R_prev = R0
        done = False
        while not done:
            n0 = len(ratios)
            a, _ = agent.predict(obs, deterministic=True)
            a = np.clip(np.asarray(a, dtype=np.float64), -1.0, 1.0)
            if guard is not None:
                a = guard(a.reshape(2))
            obs, _, terminated, truncated, info = env.step(a)
            actions.append(np.asarray(info.get("action", a)))  # executed (after a guard)
            step_ratio.append(max(ratios[n0:], default=np.inf))  # inf: no contact seen
            R = phys.rotation()[0]
            rolled += angle(R @ R_prev.T)
            R_prev = R
            drift.append(np.nan if core.sensing is None else  # a privileged env: no estimate
                         angle(core.sensing.pose.R[0].T @ (R @ R0.T)))
            done = terminated or truncated
    finally:
        phys.step = step
    slip = sim.slip_since_reset
    end = "success" if info["is_success"] else "time-out"
    if info["singular"]:
        con = sim.contacts()
        if not sim._is_reset:
            end = "singular: diverged"
        elif con.upper.count == 0 or con.lower.count == 0:
            end = "singular: lost " + ("upper" if con.upper.count == 0 else "lower") + " contact"
        else:
            end = "singular: d_z rule"
    return {
        "end": end, "success": bool(info["is_success"]), "actions": np.array(actions),
        "ratio": np.array(step_ratio), "drift": np.array(drift), "rolled": rolled,
        "travel": float(info["plate_travel"]), "slip_path": slip.path.copy(),
        "lost_steps": slip.lost_contact_steps, "seed": seed, "options": options,
        "R0": R0, "R_end": phys.rotation()[0],
    }


def analytic_replay(env, ep: dict) -> tuple[float, float]:
    """(angle between MuJoCo's and the analytic true orientation at the end, rad rolled there).

    The analytic env starts as the MuJoCo episode (same seed and options) and takes its actions
    open loop, through the core (no time limit or termination), until the MuJoCo episode ended.
    """
    core = env.unwrapped.core
    env.reset(seed=ep["seed"], options=ep["options"])
    for a in ep["actions"]:
        core.step(a[None])
        if core.physics.singular()[0]:
            return np.nan, np.nan
    R = core.physics.rotation()[0]
    return angle(R @ ep["R_end"].T), angle(ep["R_end"] @ ep["R0"].T)


def analytic_episode(env, suite, agent, i: int) -> dict:
    """Episode i of plateroll-test (analytic), closed loop: success, friction ratios, actions."""
    core = env.unwrapped.core
    seed, options = suite.episode(i, len(core.objects))
    obs, info = env.reset(seed=seed, options=options)
    actions, ratios = [], []
    done = False
    while not done:
        a, _ = agent.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(a)
        actions.append(np.clip(np.asarray(a, dtype=np.float64), -1.0, 1.0))
        ratios.append(float(info["friction_ratio"]))
        done = terminated or truncated
    return {"success": bool(info["is_success"]), "ratio": np.array(ratios),
            "actions": np.array(actions), "object": core.objects[core.physics.object_index[0]]}


def action_stats(episodes: list[dict]) -> str:
    a = np.concatenate([e["actions"] for e in episodes])
    da = np.concatenate([np.diff(np.vstack([np.zeros(2), e["actions"]]), axis=0)
                         for e in episodes])
    return (f"|a| mean {np.linalg.norm(a, axis=1).mean():.2f}, |Δa| mean "
            f"{np.linalg.norm(da, axis=1).mean():.2f} (p90 "
            f"{np.percentile(np.linalg.norm(da, axis=1), 90):.2f}), full speed (max |a_i| ≥ "
            f"0.99) {np.mean(np.abs(a).max(axis=1) >= 0.99):.2f} of {len(a)} steps")


def _mujoco_figures(run: Path, mj: list[dict], mu: float, t0: float) -> None:
    s = np.array([e["success"] for e in mj])
    print(f"\n{run}: MuJoCo success {s.mean():.3f} ± "
          f"{np.sqrt(s.mean() * (1 - s.mean()) / len(s)):.3f} "
          f"({time.perf_counter() - t0:.0f} s)")
    print("  ends: " + ", ".join(f"{k} {v}" for k, v in Counter(e["end"] for e in mj)
                                 .most_common()))
    lost = np.array([e["lost_steps"] > 0 for e in mj])
    print(f"  episodes with a contact-free physics step {lost.sum()} of {len(mj)}")
    top = np.array([e["ratio"][np.isfinite(e["ratio"])].max() for e in mj])
    cut = 0.9 * mu
    print(f"  largest friction ratio |d_xy|/d_z per episode: median {np.median(top):.2f}; "
          f"episodes reaching {cut:.2g} (0.9 μ) {np.sum(top >= cut)}, of them lost a "
          f"contact {np.sum((top >= cut) & lost)}; lost a contact below it "
          f"{np.sum((top < cut) & lost)}")
    ok = [e for e in mj if e["lost_steps"] == 0]
    path = np.array([e["slip_path"].sum() for e in ok])
    travel = np.array([e["travel"] for e in ok])
    print(f"  slip (episodes without a lost contact, n={len(ok)}): path at both contacts "
          f"median {1e6 * np.median(path):.1f} µm, per m of plate travel "
          f"{1e6 * np.sum(path) / max(np.sum(travel), 1e-12):.1f} µm/m")
    rolled = np.array([e["rolled"] for e in mj])
    drift = np.array([e["drift"][-1] for e in mj])
    print(f"  estimate drift |R̂ vs R R₀ᵀ| at the end: median {np.median(drift):.4f} rad, "
          f"max {drift.max():.4f}; per rad rolled {drift.sum() / rolled.sum():.2%}")
    print("  actions in MuJoCo: " + action_stats(mj))


def trace_episode(env, suite, agent, i: int, last_ms: float) -> None:
    """Task i in MuJoCo with a per-physics-step record; prints the end of it (module doc)."""
    from rollrl.envs.mujoco_gripper import MuJoCoGripper

    rows: list[tuple] = []
    original = MuJoCoGripper._after_physics_step

    def recorded(sim, acc, h):  # the contacts of the step just taken, then the model's own work
        original(sim, acc, h)
        if not sim._is_reset:  # settling in reset: not part of the episode
            return
        c = sim.contacts()
        up, lo = c.upper, c.lower
        both = up.count > 0 and lo.count > 0
        sv = sim.slip_velocity() if both else None
        dd = up.point - lo.point
        ratio = float(np.linalg.norm(dd[:2]) / dd[2]) if both else np.nan
        plate_v = np.linalg.norm(sim.data.qvel[0:2])
        rows.append((float(sim.data.time), up.normal_force, 1e6 * up.penetration,
                     lo.normal_force, 1e6 * lo.penetration, ratio,
                     float(np.linalg.norm(sv.upper)) if both else np.nan, plate_v,
                     float(sim.data.qvel[2])))

    MuJoCoGripper._after_physics_step = recorded  # diagnosis only: restored below
    try:
        e = mujoco_episode(env, suite, agent, i)
    finally:
        MuJoCoGripper._after_physics_step = original
    print(f"task {i}: {e['end']}, {len(e['actions'])} steps, friction ratio at the start "
          f"{e['ratio'][0]:.2f}")
    t_end = rows[-1][0]
    print("   t (ms before end)  upper F (N) pen (µm)  lower F (N) pen (µm)  ratio  "
          "upper slip (m/s)  plate |v_xy| (m/s)  plate v_z (m/s)")
    for r in rows:
        if t_end - r[0] <= last_ms * 1e-3:
            print(f"   {1e3 * (r[0] - t_end):8.1f}  {r[1]:10.2f} {r[2]:8.0f}  {r[3]:10.2f} "
                  f"{r[4]:8.0f}  {r[5]:5.2f}  {r[6]:16.4f}  {r[7]:17.4f}  {r[8]:+15.4f}")
    ratio = np.array([r[5] for r in rows])
    held = np.isfinite(ratio)
    if held.any():
        print(f"   friction ratio with both contacts: largest {ratio[held].max():.3f}, last "
              f"{ratio[held][-1]:.3f}")
    slip = np.array([r[6] for r in rows])
    speed = np.array([r[7] for r in rows])
    moving = speed > 1e-3
    if moving.any():
        frac = slip[moving] / speed[moving]
        print(f"   upper slip / plate speed while the plate moves: median "
              f"{np.nanmedian(frac):.3f}, max {np.nanmax(frac):.3f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", type=Path, nargs="+", help="agent run folders")
    ap.add_argument("--episodes", type=int, default=50,
                    help="first N tasks of the MuJoCo suite (0: the analytic runs only)")
    ap.add_argument("--friction", type=float, default=None, help="MuJoCo's sliding μ (test)")
    ap.add_argument("--carriage-mass", type=float, default=None, help="carriage mass, kg (test)")
    ap.add_argument("--analytic-episodes", type=int, default=None,
                    help="tasks for the analytic runs (default --episodes; 0: none)")
    ap.add_argument("--grasp-force", type=float, default=None, help="grasp force, N (test)")
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="a MuJoCoGripperConfig field for the test, e.g. impratio=1 or "
                         "object_gravity=false (YAML value; repeatable)")
    ap.add_argument("--env", action="append", default=[], metavar="KEY=VALUE",
                    help="an env argument replacing the agent's own in both physics (YAML "
                         "value; repeatable), e.g. max_lift_change=0.03 (the carriage guard)")
    ap.add_argument("--oracle-guard", type=float, default=None, metavar="TAU",
                    help="filter the agent's MuJoCo actions to keep the true force ratio ≤ TAU "
                         "(diagnosis; module doc)")
    ap.add_argument("--path-guard", type=float, default=None, metavar="TAU",
                    help="as --oracle-guard, a blocked action replaced by the step along the "
                         "true body's friction path to the goal (diagnosis; PathGuard)")
    ap.add_argument("--commit", action="store_true",
                    help="--path-guard follows the path, once engaged, to the goal's up "
                         "direction (PathGuard)")
    ap.add_argument("--sensed", action="store_true",
                    help="--path-guard on the gripper's own fit, estimated pose and goal "
                         "instead of the truth (SensingPathGuard)")
    ap.add_argument("--sensed-degree", type=int, default=4,
                    help="degree of --sensed's fit ((N + 1)² samples, two a step, before it "
                         "acts)")
    ap.add_argument("--path-then-plan", action="store_true",
                    help="instead of the agent, the privileged PathThenPlan policy: the true "
                         "body's friction path to the goal's up direction, then "
                         "continuation-friction (diagnosis; MuJoCo runs only)")
    ap.add_argument("--hand-over", type=int, default=None, metavar="K",
                    help="the agent for its first K steps, then the true-shape planner inside "
                         "the cone (HandOver; diagnosis; MuJoCo runs only)")
    ap.add_argument("--trace", type=int, default=None, metavar="I",
                    help="print the physics steps before task I's end (first run only)")
    ap.add_argument("--trace-ms", type=float, default=30.0, help="milliseconds --trace prints")
    args = ap.parse_args()
    mj_config = MuJoCoGripperConfig()
    if args.friction is not None:
        mj_config = dataclasses.replace(mj_config, friction=(args.friction,
                                                             *mj_config.friction[1:]))
    if args.carriage_mass is not None:
        mj_config = dataclasses.replace(mj_config, carriage_mass=args.carriage_mass)
    names = {f.name for f in dataclasses.fields(MuJoCoGripperConfig)}
    fields = f"FIELD=VALUE with FIELD one of {sorted(names)}"
    try:
        sets = [parse_assignment(item, "--set", fields) for item in args.set]
        env = dict(parse_assignment(item, "--env") for item in args.env)
    except ConfigError as exc:
        ap.error(str(exc))
    for key, parsed in sets:
        if key not in names:
            ap.error(f"--set {key!r}: expected {fields}")
        mj_config = dataclasses.replace(mj_config, **{key: tuple(parsed) if isinstance(
            parsed, list) else parsed})
    if args.set:
        print("MuJoCo settings changed: " + ", ".join(args.set))
    if env:
        print("env arguments changed: " + ", ".join(args.env))
    mu = mj_config.friction[0]
    print(f"MuJoCo μ = {mu:g}, carriage mass {mj_config.carriage_mass:g} kg; first "
          f"{args.episodes} tasks of plateroll-mujoco-test / plateroll-test")
    if args.trace is not None:
        run = args.runs[0]
        env_m, suite_m = make_env("plateroll-mujoco-test", run, mj_config, args.grasp_force, env)
        trace_episode(env_m, suite_m, load_agent(run), args.trace, args.trace_ms)
        return
    for run in args.runs:
        t0 = time.perf_counter()
        agent = load_agent(run)
        env_m, suite_m = make_env("plateroll-mujoco-test", run, mj_config, args.grasp_force, env,
                                  "continuation-friction" if args.path_then_plan else "agent")
        if args.path_then_plan:
            agent = PathThenPlan(env_m, mj_config)
        if args.hand_over is not None:
            if args.hand_over < 0:
                ap.error(f"--hand-over must be ≥ 0 steps, got {args.hand_over}")
            agent = HandOver(env_m, agent, args.hand_over)
        mj = []
        guard = None
        if args.oracle_guard is not None:
            guard = OracleGuard(env_m.unwrapped.core, args.oracle_guard, mj_config)
        if args.path_guard is not None:
            kind = SensingPathGuard if args.sensed else PathGuard
            extra = {"degree": args.sensed_degree} if args.sensed else {}
            guard = kind(env_m.unwrapped.core, args.path_guard, mj_config, commit=args.commit,
                         **extra)
        for i in range(args.episodes):
            e = mujoco_episode(env_m, suite_m, agent, i, guard)
            r = e["ratio"]
            print(f"  episode {i:2d} {e['end']:28s} steps {len(r) - 1:3d}, friction ratio at the "
                  f"start {r[0]:.2f}, largest {r[np.isfinite(r)].max():.2f}", flush=True)
            mj.append(e)
        if mj:
            _mujoco_figures(run, mj, mu, t0)
            if isinstance(agent, HandOver):
                print(f"  HandOver after {agent.k} agent steps: the plan inside the cone in "
                      f"{agent.planned_inside} of {len(mj)} episodes (the rest ended before the "
                      f"hand-over or ran the plan least outside)")
            if isinstance(agent, PathThenPlan):
                print(f"  PathThenPlan: direct plan inside the cone in {agent.direct} of "
                      f"{len(mj)} episodes; {agent.path_steps} steps along friction paths")
            if guard is not None:
                steps = sum(len(e["actions"]) for e in mj)
                print(f"  {type(guard).__name__} (ratio ≤ {guard.tau:g}): changed {guard.guarded} "
                      f"of {steps} actions")
        n_a = args.episodes if args.analytic_episodes is None else args.analytic_episodes
        cut = 0.9 * mu
        if n_a == 0:
            continue
        env_a, suite_a = make_env("plateroll-test", run, env=env)
        if mj:
            rep = np.array([analytic_replay(env_a, e) for e in mj[:n_a]])
            good = np.isfinite(rep[:, 0])
            print(f"  MuJoCo against the analytic replay of its actions (n={good.sum()}): final "
                  f"orientation apart median {np.median(rep[good, 0]):.4f} rad, p90 "
                  f"{np.percentile(rep[good, 0], 90):.4f}; per rad rolled "
                  f"{rep[good, 0].sum() / rep[good, 1].sum():.2%}")
        an = [analytic_episode(env_a, suite_a, agent, i) for i in range(n_a)]
        print("  analytic closed loop, failed tasks: " + ", ".join(
            f"{i} ({e['object'].name})" for i, e in enumerate(an) if not e["success"]))
        sa = np.array([e["success"] for e in an])
        atop = np.array([e["ratio"].max() for e in an])
        print(f"  analytic closed loop: success {sa.mean():.3f}; largest friction ratio per "
              f"episode median {np.median(atop):.2f}, episodes above μ {np.sum(atop > mu)}, "
              f"above 0.9 μ {np.sum(atop >= cut)}; steps above 0.9 μ "
              f"{np.mean(np.concatenate([e['ratio'] for e in an]) >= cut):.3f}")
        print("  actions analytic: " + action_stats(an))
        if len(mj) >= n_a:
            both = sa & ~np.array([e["success"] for e in mj[:n_a]])
            print(f"  analytic success lost in MuJoCo: {both.sum()} episodes; of them the "
                  f"analytic run reached 0.9 μ in {np.sum(both & (atop >= cut))}")
        print(f"  ({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
