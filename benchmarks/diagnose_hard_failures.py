"""Where and how a PlateRoll agent fails on elongated bodies (issue 13's diagnosis).

Reads an ``eval.py`` output folder (``episodes.csv``) of a PlateRoll suite and prints, for the
agent and each contender in it:

1. success by the body's aspect ratio ρ_max/ρ_min;
2. on bodies of aspect ≥ ``--aspect`` (default 2.5), success by how upright the *goal* stands
   the body: |a_long · e_z|, a_long the body's long axis (the principal axis of the largest
   second moment ∫ρ(d)² d dᵀ dS of its radial function) carried to the world by the goal
   rotation, e_z the plates' normal (1: the body stands on its ends between the plates);
3. with ``--checkpoint RUN``, the agent's failed episodes on those bodies replayed (mean action,
   the suite's seeded tasks: the same episodes as eval's), and the final error rotation
   E = R_goal Rᵀ split into its component along the contact axis d = c₁ − c₂ (the direction in
   which no plate velocity turns the body at first order: ω = d × (v + ġe_z)/|d|²,
   docs/design.md §3.10) and the rest, with |d| against the body's longest diameter 2ρ_max;
   the nearest approach to the goal, the agent's action size over the episode's second half,
   and the worst |θ̂ − θ| of the estimated error against the true one (sensing agents);
4. with ``--planner N``, the true-shape continuation planner (privileged, as eval's
   ``continuation`` contender) on the first N episodes whose goal stands an elongated body up
   (|a_long·e_z| ≥ 0.8): can they be solved within the time limit at all?
5. with ``--probe N`` (and ``--checkpoint``), the agent on N constructed episodes per cell on
   the suite's elongated bodies: the body starts *upright* (a_long along ±e_z) or *lying*
   (a_long horizontal), and the goal is the start turned by ``--probe-angle`` about the
   vertical (*spin*: the contact axis, reachable only through loops of the plates, §3.10) or
   about a random horizontal axis (*tilt*: first-order reachable).  Which end-game skill is
   missing?  ``--probe-planner M`` runs the true-shape planner on the first M of each cell.

    .venv/bin/python benchmarks/diagnose_hard_failures.py \\
        checkpoints/ablations/plateroll-wide-seed0/eval-plateroll-test-hard \\
        --checkpoint checkpoints/ablations/plateroll-wide-seed0 --replay 10
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
from pathlib import Path

import gymnasium as gym
import numpy as np

import rollrl  # noqa: F401  (registers the envs)
from rollrl.envs.objects import aspect_ratio, elongation, long_axis
from rollrl.evaluation.headtohead import contender_config
from rollrl.evaluation.suites import get_suite
from rollrl.geometry.so3 import matrix_to_quat, quat_to_matrix, quat_to_rotvec
from rollrl.training.config import load_config


def _bins(values, success, edges, label):
    out = []
    for lo, hi in itertools.pairwise(edges):
        m = (values >= lo) & (values < hi)
        if m.any():
            out.append(f"{label} [{lo:g}, {hi:g}): {success[m].mean():.2f} (n={m.sum()})")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("eval_dir", type=Path, help="an eval.py output folder (episodes.csv)")
    ap.add_argument("--suite", default=None, help="its suite (default: from results.json)")
    ap.add_argument("--aspect", type=float, default=2.5, help="elongated: aspect ≥ this")
    ap.add_argument("--checkpoint", type=Path, default=None,
                    help="the agent's run folder: replay its failed elongated episodes")
    ap.add_argument("--replay", type=int, default=10, help="failed episodes to replay")
    ap.add_argument("--planner", type=int, default=0, metavar="N",
                    help="run the true-shape continuation planner (privileged) on the first N "
                         "episodes whose goal stands an elongated body up (|a_long·e_z| ≥ 0.8)")
    ap.add_argument("--probe", type=int, default=0, metavar="N",
                    help="constructed upright/lying × spin/tilt episodes per cell (needs "
                         "--checkpoint)")
    ap.add_argument("--probe-angle", type=float, default=0.3, help="probe goal angle (rad)")
    ap.add_argument("--probe-planner", type=int, default=0, metavar="M",
                    help="the true-shape planner on the first M probe episodes of each cell")
    args = ap.parse_args()

    rows = list(csv.DictReader(open(args.eval_dir / "episodes.csv")))
    suite_name = args.suite
    if suite_name is None:
        suite_name = json.loads((args.eval_dir / "results.json").read_text())["suite"]
    suite = get_suite(suite_name)
    own = None
    if args.checkpoint is not None:
        own = load_config(args.checkpoint / "config.yaml", check_env=False).env.config
    env = gym.make(suite.env_id, config=contender_config(suite, "agent", own))
    core = env.unwrapped.core
    bodies = {o.name: (i, o) for i, o in enumerate(core.objects)}
    axis = {name: long_axis(o) for name, (_, o) in bodies.items()}
    aspect = {name: aspect_ratio(o) for name, (_, o) in bodies.items()}
    print(f"{args.eval_dir} (suite {suite_name}, {len(bodies)} bodies)")
    if args.probe:
        if args.checkpoint is None:
            ap.error("--probe needs --checkpoint")
        _probe(env, suite, args, axis, aspect)
        return
    for contender in dict.fromkeys(r["contender"] for r in rows):
        rr = [r for r in rows if r["contender"] == contender]
        s = np.array([int(r["success"]) for r in rr])
        asp = np.array([aspect[r["object"]] for r in rr])
        up = np.array([abs((quat_to_matrix(np.array(r["goal_orientation"].split(), float))
                            @ axis[r["object"]])[2]) for r in rr])
        print(f"\n{contender}: {s.mean():.3f} ± {np.sqrt(s.mean() * (1 - s.mean()) / len(s)):.3f}"
              f" (n={len(s)})")
        print("  " + " | ".join(_bins(asp, s, [1, 1.5, 2, 2.5, 3, 4.5], "aspect")))
        family = np.array([r["object"].split("/")[0] for r in rr])
        print("  by family: " + " | ".join(
            f"{f} {s[family == f].mean():.2f} (n={(family == f).sum()})"
            for f in dict.fromkeys(sorted(family))))
        m = asp >= args.aspect
        kind = np.array([elongation(bodies[r["object"]][1]) for r in rr])
        if m.any():
            print(f"  aspect ≥ {args.aspect:g}, by the body's form: " + " | ".join(
                f"{k} {s[m & (kind == k)].mean():.2f} (n={(m & (kind == k)).sum()})"
                for k in ("prolate", "oblate") if (m & (kind == k)).any()))
            print(f"  aspect ≥ {args.aspect:g}, by the goal's |a_long·e_z|: " + " | ".join(
                _bins(up[m], s[m], [0, 0.5, 0.8, 0.95, 1.0001], "")))
        if contender == "agent" and args.planner:
            chosen = [(int(r["episode"]), bool(ok)) for r, ok, el, u
                      in zip(rr, s, m, up, strict=True) if el and u >= 0.8][: args.planner]
            _planner_on(suite, chosen)
        if contender != "agent" or args.checkpoint is None:
            continue
        from rollrl.training.checkpoint import load_agent

        agent = load_agent(args.checkpoint)
        failed = [int(r["episode"]) for r, ok, el in zip(rr, s, m, strict=True) if el and not ok]
        print(f"  replaying {min(args.replay, len(failed))} of {len(failed)} failed elongated "
              "episodes: final error θ, its part along the contact axis d, the rest, "
              "|d|/(2ρ_max); the nearest θ and its step; mean |action| over the second half")
        along, rest, nearest, stall, misled = [], [], [], [], []
        for i in failed[: args.replay]:
            seed, options = suite.episode(i, len(core.objects))
            obs, _ = env.reset(seed=seed, options=options)
            done, errors, speeds = False, [], []
            while not done:
                action, _ = agent.predict(obs, deterministic=True)
                obs, _, terminated, truncated, info = env.step(action)
                errors.append(float(info["orientation_error"]))
                if "estimated_orientation_error" in info:
                    misled.append(abs(float(info["estimated_orientation_error"]) - errors[-1]))
                speeds.append(float(np.linalg.norm(action)))
                done = terminated or truncated
            best = int(np.argmin(errors))
            late = float(np.mean(speeds[len(speeds) // 2:]))
            nearest.append(errors[best])
            stall.append(late)
            R = core.physics.rotation()[0]
            rv = quat_to_rotvec(matrix_to_quat(core.R_goal[0] @ R.T))
            top, bottom = core.physics.contacts()
            d = (top - bottom)[0]
            a = float(rv @ d / np.linalg.norm(d))
            along.append(abs(a))
            rest.append(float(np.linalg.norm(rv - a * d / np.linalg.norm(d))))
            body = core.objects[core.physics.object_index[0]]
            print(f"    episode {i:3d} {body.name:26s} θ {np.linalg.norm(rv):.3f}  along d "
                  f"{abs(a):.3f}  rest {rest[-1]:.3f}  |d|/(2ρ_max) "
                  f"{np.linalg.norm(d) / (2 * body.max_radius):.2f}  nearest {errors[best]:.3f} "
                  f"at step {best + 1}  late |a| {late:.3f}")
        if along:
            print(f"  median |along d| {np.median(along):.3f} rad, median rest "
                  f"{np.median(rest):.3f} rad, median nearest θ {np.median(nearest):.3f} rad, "
                  f"median late |a| {np.median(stall):.3f} (a full-speed action: 1 to √2)")
            if misled:
                print(f"  the estimate's error θ̂ against the true θ, worst over every step of "
                      f"these episodes: {max(misled):.2e} rad")


def probe_tasks(axis, aspect, n, angle, min_aspect, seed=0):
    """Constructed end-game tasks: {(start, goal): [(object index, q0, q_goal)] * n}.

    start "upright": R₀ a_long = ±e_z; "lying": R₀ a_long horizontal; each with a uniform
    turn about the vertical and (lying) about a_long.  goal "spin": R_g = Rot(e_z, ±angle) R₀;
    "tilt": R_g = Rot(h, angle) R₀ with h a uniform horizontal unit vector.
    """
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    names = [k for k in axis if aspect[k] >= min_aspect]
    index = {k: i for i, k in enumerate(axis)}
    ez = np.array([0.0, 0.0, 1.0])
    cells = {}
    for start, goal in itertools.product(("upright", "lying"), ("spin", "tilt")):
        tasks = []
        for _ in range(n):
            name = names[rng.integers(len(names))]
            a = axis[name]
            if start == "upright":
                target = ez * rng.choice([-1.0, 1.0])
                pre = Rotation.identity()
            else:
                phi = rng.uniform(0, 2 * np.pi)
                target = np.array([np.cos(phi), np.sin(phi), 0.0])
                pre = Rotation.from_rotvec(a * rng.uniform(0, 2 * np.pi))  # roll about a_long
            R0 = Rotation.align_vectors([target], [a])[0] * pre
            if start == "upright":
                R0 = Rotation.from_rotvec(ez * rng.uniform(0, 2 * np.pi)) * R0
            if goal == "spin":
                turn = Rotation.from_rotvec(ez * angle * rng.choice([-1.0, 1.0]))
            else:
                psi = rng.uniform(0, 2 * np.pi)
                turn = Rotation.from_rotvec(np.array([np.cos(psi), np.sin(psi), 0.0]) * angle)
            q0, qg = R0.as_quat(scalar_first=True), (turn * R0).as_quat(scalar_first=True)
            tasks.append((index[name], q0, qg))
        cells[(start, goal)] = tasks
    return cells


def _run(env, policy, object_index, q0, qg, stateful=False):
    obs, info = env.reset(seed=0, options={"object": object_index, "initial_orientation": q0,
                                           "goal_orientation": qg})
    done, steps, state, best = False, 0, None, np.inf
    while not done:
        if stateful:
            action, state = policy.predict(obs, state=state,
                                           episode_start=np.array([steps == 0]),
                                           deterministic=True)
        else:
            action, _ = policy.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(action)
        best = min(best, float(info["orientation_error"]))
        steps += 1
        done = terminated or truncated
    return bool(info["is_success"]), float(info["orientation_error"]), best, steps


def _probe(env, suite, args, axis, aspect) -> None:
    """The agent (and optionally the true-shape planner) on the constructed end-game tasks."""
    from rollrl.training.checkpoint import load_agent

    agent = load_agent(args.checkpoint)
    cells = probe_tasks(axis, aspect, args.probe, args.probe_angle, args.aspect)
    planner_env = policy = None
    if args.probe_planner:
        from rollrl.evaluation.contenders import make_contender

        planner_env = gym.make(suite.env_id, config=contender_config(suite, "continuation"))
        policy = make_contender("continuation", planner_env)
    print(f"probe: {args.probe} episodes per cell, goal {args.probe_angle} rad from the start, "
          f"bodies of aspect ≥ {args.aspect}; success, median final θ, median nearest θ")
    for (start, goal), tasks in cells.items():
        res = np.array([_run(env, agent, *t) for t in tasks])
        ok = res[:, 0]
        line = (f"  {start:7s} {goal:4s}  agent {ok.mean():.2f} ± "
                f"{np.sqrt(ok.mean() * (1 - ok.mean()) / len(ok)):.2f}  final "
                f"{np.median(res[:, 1]):.3f}  nearest {np.median(res[:, 2]):.3f}")
        if policy is not None:
            pres = np.array([_run(planner_env, policy, *t, stateful=True)
                             for t in tasks[: args.probe_planner]])
            line += (f"  | planner {int(pres[:, 0].sum())}/{len(pres)}, median steps "
                     f"{np.median(pres[:, 3]):.0f}")
        print(line, flush=True)


def _planner_on(suite, chosen) -> None:
    """The true-shape continuation planner on the suite's episodes ``chosen`` [(i, agent ok)]."""
    from rollrl.evaluation.contenders import make_contender

    env = gym.make(suite.env_id, config=contender_config(suite, "continuation"))
    n = len(env.unwrapped.core.objects)
    policy = make_contender("continuation", env)
    wins = 0
    print(f"  the true-shape planner on {len(chosen)} upright goals (episode, agent, planner, "
          "final error, steps):")
    for i, agent_ok in chosen:
        seed, options = suite.episode(i, n)
        obs, info = env.reset(seed=seed, options=options)
        done, steps, state = False, 0, None
        while not done:
            action, state = policy.predict(obs, state=state, episode_start=np.array([steps == 0]),
                                           deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            steps += 1
            done = terminated or truncated
        wins += bool(info["is_success"])
        print(f"    episode {i:3d}  agent {int(agent_ok)}  planner {int(info['is_success'])}  "
              f"{float(info['orientation_error']):.3f} rad  {steps} steps", flush=True)
    print(f"  planner: {wins} of {len(chosen)}")


if __name__ == "__main__":
    main()
