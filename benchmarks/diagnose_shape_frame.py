"""Does the best one-step PlateRoll action depend on the body's pose when the error E is fixed?

Issue 13's hypothesis: the observation holds E = ΔR_g R̂ᵀ but not where the body's shape is in
the world, so a policy cannot know which plate motion turns an elongated body which way.  For
each body, goal rotations E and body poses R (goal R_g = E R, so every pose has the same E),
every one of 16 full-speed actions is stepped once (dt 0.15 s, true kinematics, privileged
env); reported: the mean best one-step progress, the loss ("regret") of the single action that
is best on average over the poses (all a policy that knows only E can do), and the circular
variance of the best action's direction over the poses (0: one direction for every pose).

    .venv/bin/python benchmarks/diagnose_shape_frame.py
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from rollrl.envs.plate_roll import PlateRollEnv

BODIES = {  # semi-axes (m)
    "sphere 30 mm": (0.03, 0.03, 0.03),
    "ellipsoid 20/30/40 mm": (0.02, 0.03, 0.04),
    "disc 40/42/14 mm": (0.040, 0.042, 0.014),
    "cigar 12.5/15/45 mm": (0.0125, 0.015, 0.045),
}
ACTIONS, POSES, GOALS = 16, 40, 5


def main() -> None:
    angle = 2 * np.pi * np.arange(ACTIONS) / ACTIONS
    actions = np.stack([np.cos(angle), np.sin(angle)], axis=1)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bodies.yaml"
        path.write_text("bodies:\n" + "".join(
            f"  - name: b{i}\n    ellipsoid: {{semi_axes: {list(a)}}}\n"
            for i, a in enumerate(BODIES.values())))
        print("| body | best progress (rad/step) | regret knowing only E | circular variance |")
        print("|---|---|---|---|")
        for index, name in enumerate(BODIES):
            core = PlateRollEnv.build_core(ACTIONS * POSES, objects=str(path), privileged=True)
            rows = []
            for trial in range(GOALS):
                E = Rotation.random(random_state=trial)
                E = Rotation.from_rotvec(E.as_rotvec() / np.pi)  # a goal ≤ 1 rad away
                poses = Rotation.random(POSES, random_state=100 + trial)
                options = [
                    {"initial_orientation": poses[i].as_quat(scalar_first=True),
                     "goal_orientation": (E * poses[i]).as_quat(scalar_first=True),
                     "object": index}
                    for i in range(POSES) for _ in range(ACTIONS)
                ]
                core.reset(np.arange(ACTIONS * POSES), options)
                before = core.error.copy()
                core.step(np.tile(actions, (POSES, 1)))
                progress = (before - core.error).reshape(POSES, ACTIONS)
                best = progress.max(axis=1)
                common = progress.mean(axis=0).argmax()
                spread = 1 - np.abs(np.exp(1j * angle[progress.argmax(axis=1)]).mean())
                rows.append((best.mean(), (best - progress[:, common]).mean(), spread))
            b, r, c = np.mean(rows, axis=0)
            print(f"| {name} | {b:.4f} | {r:.4f} ({r / b:.0%}) | {abs(c):.2f} |")


if __name__ == "__main__":
    main()
