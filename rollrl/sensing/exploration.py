"""Exploring an unknown object by rolling it (seed 000 §3): the sensing-only sample stream.

The procedure of the seed: the plates close on the object, the grasp force is regulated while
the upper plate follows pseudo-random trajectories in its plane, the F/T sensor locates both
contacts, and integrating ω, ȯ, Ṙ from them gives the pose and so body-frame samples of the
surface.  Here the true surface drives the analytic plates model (ground truth), the sensor
sees the quasi-static squeeze force, and everything downstream uses the sensor's readings and
the commanded plate velocities only.

Pseudo-random plate velocity (:func:`pseudo_random_velocities`): loops of random, slowly
changing size and sense inside a bounded workspace; plain back-and-forth motion would only rock
the object over one band of its surface.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from rollrl._validation import positive
from rollrl.geometry.mesh import surface_mesh
from rollrl.geometry.so3 import rotation_angle_between
from rollrl.geometry.surface import Surface
from rollrl.kinematics.plates import Plates
from rollrl.sensing.coverage import DirectionCoverage
from rollrl.sensing.ft_sensor import ForceTorqueSensor, SensorNoise, squeeze_force
from rollrl.sensing.pose import PoseIntegrator


def pseudo_random_velocities(
    steps: int,
    dt: float,
    max_speed: float,
    rng: np.random.Generator,
    n_terms: int = 4,
    turn_rate: float = 1.5,
    workspace: float = 0.05,
    batch: int = 1,
) -> np.ndarray:
    """Smooth pseudo-random plate velocities [steps, batch, 2] (m/s), |v| ≤ max_speed.

    The speed is max_speed·(0.6 + 0.4 s(t)) and the heading turns at θ̇ = turn_rate·w(t), with
    s, w ∈ [−1, 1] sums of ``n_terms`` random sinusoids (0.05–0.5 Hz): the plate draws loops of
    changing size and sense, which roll the object about changing axes (loops turn it about the
    vertical), so the samples cover the sphere of directions.  A heading correction towards the
    start keeps the plate within about ``workspace`` (m) of it.
    """
    t = (np.arange(steps) + 0.5) * dt

    def series():
        f = rng.uniform(0.05, 0.5, (batch, n_terms))
        ph = rng.uniform(0, 2 * np.pi, (batch, n_terms))
        a = rng.uniform(0.3, 1.0, (batch, n_terms))
        return np.sum(a * np.sin(2 * np.pi * f * t[:, None, None] + ph), axis=-1) / a.sum(-1)

    speed = max_speed * (0.6 + 0.4 * series())
    turn = turn_rate * series()
    heading = rng.uniform(-np.pi, np.pi, batch)
    pos = np.zeros((batch, 2))
    out = np.empty((steps, batch, 2))
    for k in range(steps):  # sequential by nature (heading feedback); batched over envs
        r = np.linalg.norm(pos, axis=-1)
        home = np.arctan2(-pos[:, 1], -pos[:, 0])
        pull = np.clip(r / workspace - 1.0, 0.0, 1.0)
        diff = (home - heading + np.pi) % (2 * np.pi) - np.pi
        heading = heading + dt * (turn[k] + 3.0 * pull * diff)
        out[k] = speed[k][:, None] * np.stack([np.cos(heading), np.sin(heading)], axis=-1)
        pos = pos + dt * out[k]
    return out


@dataclass
class ExplorationResult:
    """What an exploration produced.

    Attributes:
        points: body-frame samples from sensing, in the estimate's frame, [N, 3] (m).
        true_points: the same contacts mapped by the true pose into the estimate's frame [N, 3].
        coverage: covered fraction of the sphere of directions after each step, [T].
        orientation_drift: angle between the estimated and true orientation (relative to the
            start) after each step, [T] (rad).
        position_drift: distance between estimated and true origin motion, [T] (m).
        reference_rotation: R₀ of the true body at the start, [3, 3]: true body frame →
            estimate's frame is p ↦ R₀ p + reference_offset.
        reference_offset: [3] (m).
        valid_fraction: share of readings that located contacts.
        surface: the true surface (for metrics).
        normals: the body's outward normal at each sample of ``points`` (the plate's, in the
            estimate's frame: R̂ᵀe_z at the upper contact, its opposite at the lower), [N, 3].
    """

    points: np.ndarray
    true_points: np.ndarray
    coverage: np.ndarray
    orientation_drift: np.ndarray
    position_drift: np.ndarray
    reference_rotation: np.ndarray
    reference_offset: np.ndarray
    valid_fraction: float
    surface: Surface
    normals: np.ndarray | None = None

    def reference_points(self, subdivisions: int = 4) -> np.ndarray:
        """Points of the true surface expressed in the estimate's frame, [V, 3] (mesh vertices)."""
        v = surface_mesh(self.surface, subdivisions).vertices
        return v @ self.reference_rotation.T + self.reference_offset


def explore(
    surface: Surface,
    duration: float = 60.0,
    dt: float = 0.02,
    max_speed: float = 0.03,
    grasp_force: float = 5.0,
    noise: SensorNoise | None = None,
    orientation=(1.0, 0.0, 0.0, 0.0),
    seed: int = 0,
    substeps: int = 2,
    progress: bool = False,
) -> ExplorationResult:
    """Roll an object with a pseudo-random plate motion and collect body-frame samples.

    Args:
        surface: the true (unknown to the estimator) strictly convex surface.
        duration: exploration time (s).
        dt: sensing and control period (s).
        max_speed: bound of the upper plate's speed (m/s).
        grasp_force: regulated normal force (N).
        noise: F/T sensor noise; default noiseless.
        orientation: true initial orientation (w, x, y, z).
        seed: seeds the plate trajectory and the sensor noise.
        substeps: integrator steps of the true model per period.
        progress: show a progress bar.

    Returns:
        An :class:`ExplorationResult`.
    """
    duration = positive("duration", duration)
    dt = positive("dt", dt)
    rng = np.random.default_rng(seed)
    true = Plates(surface)
    sensor = ForceTorqueSensor(noise, seed=int(rng.integers(2**31)))
    x = true.initial_state(orientation)
    steps = round(duration / dt)
    vel = pseudo_random_velocities(steps, dt, max_speed, rng)
    est = PoseIntegrator(1)
    cov = DirectionCoverage(1)

    def sense(x):
        c_top, c_bot = true.contacts(x)
        F = squeeze_force(c_top, c_bot, grasp_force)
        origin = np.concatenate([x[:, 12:14], x[:, 14:15]], axis=1)
        wrench = sensor.measure(origin, c_top, F)
        return sensor.locate_contacts(wrench, origin, x[:, 14]), (c_top, c_bot)

    meas, _ = sense(x)
    if not meas.valid[0]:
        raise RuntimeError("explore: no contact measured at the start; raise the grasp force")
    est.reset([True], meas.upper, meas.lower)
    R_true0 = true.rotation(x)[0].copy()
    o_true0 = x[0, 9:12].copy()
    offset = o_true0 - est.o[0]
    pts, nrm, tpts, coverage, drift_r, drift_p = [], [], [], [], [], []
    n_valid = 1
    iterator = tqdm(range(steps), desc="exploring", disable=not progress)
    for k in iterator:
        gap_before = x[:, 14].copy()
        x = true.step(x, vel[k], dt, substeps)
        gdot = (x[:, 14] - gap_before) / dt
        v_up = np.concatenate([vel[k], gdot[:, None]], axis=1)
        meas, (c_top, c_bot) = sense(x)
        est.update(meas.upper, meas.lower, meas.valid, v_up, np.zeros((1, 3)), dt)
        p, mask = est.body_points(meas.upper, meas.lower, meas.valid)
        cov.add(p, mask)
        if meas.valid[0]:
            n_valid += 1
            pts.append(p[0])
            nrm.append(np.stack([est.R[0, 2], -est.R[0, 2]]))  # R̂ᵀe_z and −R̂ᵀe_z
            R, o = true.rotation(x)[0], x[0, 9:12]
            body = (np.stack([c_top[0], c_bot[0]]) - o) @ R  # true body frame
            tpts.append(body @ R_true0.T + offset)
        coverage.append(cov.fraction[0])
        R_rel_true = true.rotation(x)[0] @ R_true0.T
        drift_r.append(float(rotation_angle_between(est.R[0], R_rel_true)))
        drift_p.append(float(np.linalg.norm(est.o[0] - (x[0, 9:12] - offset))))
    return ExplorationResult(
        points=np.concatenate(pts) if pts else np.zeros((0, 3)),
        true_points=np.concatenate(tpts) if tpts else np.zeros((0, 3)),
        coverage=np.array(coverage),
        orientation_drift=np.array(drift_r),
        position_drift=np.array(drift_p),
        reference_rotation=R_true0,
        reference_offset=offset,
        valid_fraction=n_valid / (steps + 1),
        surface=surface,
        normals=np.concatenate(nrm) if nrm else np.zeros((0, 3)),
    )
