"""A six-axis force/torque sensor on the upper plate, and contact points from its wrench.

Notation (docs/design.md §3.6, seed 000 §3): world frame z up, lower plate z = 0, upper plate z = g.

- The sensor frame has the world's axes and its origin s on the upper plate's contact face.
- The reading (F, M) is the wrench that the object applies to the upper plate, with the torque
  taken about s: M = (c₁ − s) × F for a single contact at c₁ (the weight of the plate below
  the sensor is assumed compensated; seed 000 neglects all forces on the object but the two
  contact forces, as does this model).
- Quasi-statically the object is then a two-force body: both contact forces lie on the line
  through c₁ (upper contact) and c₂ (lower contact), and the force on the upper plate is
  F = f_g d̂ / d̂_z with d̂ = (c₁ − c₂)/|c₁ − c₂| and f_g the grasp (normal) force.
- The wrench axis {p₀ + λF} with p₀ = F × M / |F|² (relative to s) meets the upper plate
  plane at c₁ and the lower plate plane at c₂.

Noise model (per reading): F̃ = q(F + b_F + ε_F), M̃ = q(M + b_M + ε_M), with ε Gaussian of
standard deviation σ (absolute, N and N·m, plus ``force_rel_std``·|F| relative), b a constant
bias and q(·) rounding to the sensor's resolution.  Readings with |F̃| below ``threshold`` (or a
wrench axis nearly parallel to the plates) are flagged as "no contact", never turned into points.

Default noise (:data:`NANO17`, the envs' ``sensor_noise="nano17"``): the ATI Nano17 six-axis
F/T sensor in its SI-12-0.12 calibration — ranges F_x, F_y ±12 N, F_z ±17 N, T ±120 N·mm,
resolution 1/320 N (force) and 1/64 N·mm (torque) — from ATI Industrial Automation's Nano17
product page, calibration table (https://www.ati-ia.com/products/ft/ft_models.aspx?id=Nano17).
ATI quotes the resolution as the effective resolution once the noise counts are dropped, so the
model takes one resolution step as the standard deviation of white Gaussian noise on each
channel (σ_F = 1/320 N, σ_M = 1/64 N·mm = 1.5625e-5 N·m), independent between readings; the
bias is zero (the sensor is tared before each grasp) and no further quantization is applied
(the raw counts are finer than the quoted resolution).  At the envs' 5 N grasp this locates a
contact to σ_M/|F| ≈ 3 µm along the plate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rollrl._validation import as_array, from_mapping
from rollrl.errors import InvalidInputError
from rollrl.geometry.so3 import cross


@dataclass(frozen=True)
class SensorNoise:
    """Noise of a six-axis F/T sensor (all ≥ 0)."""

    force_std: float = 0.0
    """Gaussian noise on each force component, N."""
    force_rel_std: float = 0.0
    """Gaussian noise proportional to |F| on each force component (0.01 = 1 %)."""
    torque_std: float = 0.0
    """Gaussian noise on each torque component, N·m."""
    force_bias: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Constant force offset, N."""
    torque_bias: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Constant torque offset, N·m."""
    force_resolution: float = 0.0
    """Quantization step of the force channels, N (0: none)."""
    torque_resolution: float = 0.0
    """Quantization step of the torque channels, N·m (0: none)."""

    def __post_init__(self):
        for name in (
            "force_std",
            "force_rel_std",
            "torque_std",
            "force_resolution",
            "torque_resolution",
        ):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise InvalidInputError(f"SensorNoise.{name} must be a finite number ≥ 0, got {v}")
        for name in ("force_bias", "torque_bias"):
            as_array(f"SensorNoise.{name}", getattr(self, name), (3,))


NANO17 = SensorNoise(force_std=1.0 / 320.0, torque_std=1.0 / 64.0 * 1e-3)
"""ATI Nano17, calibration SI-12-0.12: σ = one quoted resolution step per channel (module doc)."""

NOISE_MODELS: dict[str, SensorNoise] = {"nano17": NANO17, "noise-free": SensorNoise()}
"""Named sensor noise models (the envs' ``sensor_noise`` argument): the default ``"nano17"``
and the ``"noise-free"`` ablation."""


def noise_model(value) -> SensorNoise:
    """The :class:`SensorNoise` that ``value`` names.

    ``value`` is a name of :data:`NOISE_MODELS`, a SensorNoise, a dict of its fields, or None
    (noise-free).

    Raises:
        InvalidInputError: an unknown name, an unknown field or a bad value (named).
    """
    if value is None:
        return NOISE_MODELS["noise-free"]
    if isinstance(value, SensorNoise):
        return value
    if isinstance(value, str):
        if value not in NOISE_MODELS:
            raise InvalidInputError(f"sensor_noise: unknown noise model {value!r}; choose one of "
                                    f"{sorted(NOISE_MODELS)}, a SensorNoise or a dict of its "
                                    f"fields")
        return NOISE_MODELS[value]
    if isinstance(value, dict):
        return from_mapping(SensorNoise, value, "sensor_noise")
    raise InvalidInputError(f"sensor_noise must be a noise model name {sorted(NOISE_MODELS)}, a "
                            f"SensorNoise, a dict of its fields or None, got {value!r}")


@dataclass(frozen=True)
class Wrench:
    """A batch of F/T readings in the sensor frame: force [B, 3] (N), torque [B, 3] (N·m)."""

    force: np.ndarray
    torque: np.ndarray


@dataclass(frozen=True)
class ContactEstimate:
    """Contact points located from a wrench (world frame).

    Attributes:
        upper: c₁ on the upper plate, [B, 3] (NaN where not ``valid``).
        lower: c₂ on the lower plate, [B, 3] (NaN where not ``valid``).
        valid: [B] bool, False for "no contact" (|F| below threshold or axis ∥ plates).
        force_norm: |F| of the reading, [B] (N).
    """

    upper: np.ndarray
    lower: np.ndarray
    valid: np.ndarray
    force_norm: np.ndarray


def squeeze_force(c_upper: np.ndarray, c_lower: np.ndarray, grasp_force: float) -> np.ndarray:
    """Quasi-static force on the upper plate of an object squeezed with normal force f_g.

    F = f_g d̂ / d̂_z, d̂ = (c₁ − c₂)/|c₁ − c₂|: along the contact axis (two-force body) with
    vertical component f_g.  [B, 3], [B, 3] -> [B, 3] (N).
    """
    d = np.asarray(c_upper, dtype=np.float64) - np.asarray(c_lower, dtype=np.float64)
    if np.any(d[..., 2] <= 0):
        raise InvalidInputError("squeeze_force: the upper contact must lie above the lower one")
    return grasp_force * d / d[..., 2:3]


class ForceTorqueSensor:
    """Six-axis F/T sensor on the upper plate (module doc for frames and noise).

    Args:
        noise: the noise model.
        threshold: minimum |F| (N) for a reading to count as contact.
        min_axis_z: minimum |F_z|/|F| for the wrench axis to meet both plates reliably.
        seed: seed of the noise generator (readings are reproducible).
    """

    NOISE_DRAWS = 2
    """Calls of ``rng.standard_normal`` per :meth:`measure` (force, then torque): a batch of k
    readings in one call draws as k successive calls would (the envs' per-reading streams)."""

    def __init__(
        self,
        noise: SensorNoise | None = None,
        threshold: float = 0.05,
        min_axis_z: float = 0.05,
        seed: int | None = 0,
    ):
        self.noise = noise or SensorNoise()
        if not threshold >= 0:
            raise InvalidInputError(f"threshold must be ≥ 0 N, got {threshold}")
        self.threshold = float(threshold)
        self.min_axis_z = float(min_axis_z)
        self.rng = np.random.default_rng(seed)

    def measure(self, sensor_origin, contact_point, force_on_plate) -> Wrench:
        """Noisy reading of a single contact force acting on the plate.

        Args:
            sensor_origin: s, world, [B, 3] (m).
            contact_point: c₁, world, [B, 3] (m).
            force_on_plate: F, world axes, [B, 3] (N); zeros mean no contact.
        """
        s = as_array("sensor_origin", sensor_origin, (3,))
        c = as_array("contact_point", contact_point, (3,))
        F = as_array("force_on_plate", force_on_plate, (3,))
        M = cross(c - s, F)
        nz = self.noise
        shape = F.shape
        F_std = nz.force_std + nz.force_rel_std * np.linalg.norm(F, axis=-1, keepdims=True)
        Fm = F + np.asarray(nz.force_bias) + F_std * self.rng.standard_normal(shape)
        Mm = M + np.asarray(nz.torque_bias) + nz.torque_std * self.rng.standard_normal(shape)
        if nz.force_resolution > 0:
            Fm = np.round(Fm / nz.force_resolution) * nz.force_resolution
        if nz.torque_resolution > 0:
            Mm = np.round(Mm / nz.torque_resolution) * nz.torque_resolution
        return Wrench(Fm, Mm)

    def locate_contacts(self, wrench: Wrench, sensor_origin, gap) -> ContactEstimate:
        """Contact points on both plates from the wrench axis.

        Args:
            wrench: readings (sensor frame, torque about the sensor origin).
            sensor_origin: s, world, [B, 3]; the upper plate's face is the plane z = s_z.
            gap: height of the upper plate's face above the lower plate, [B] (m).

        Returns:
            A :class:`ContactEstimate`; entries with |F| < threshold or a wrench axis within
            ``min_axis_z`` of parallel to the plates are flagged invalid (NaN points).
        """
        s = as_array("sensor_origin", sensor_origin, (3,))
        gap = as_array("gap", gap)
        F, M = wrench.force, wrench.torque
        fn = np.linalg.norm(F, axis=-1)
        safe = np.where(fn > 0, fn, 1.0)
        valid = (fn >= max(self.threshold, 1e-300)) & (np.abs(F[..., 2]) >= self.min_axis_z * safe)
        p0 = cross(F, M) / (safe * safe)[..., None]
        Fz = np.where(valid, F[..., 2], 1.0)
        lam_up = -p0[..., 2] / Fz
        lam_low = (-gap - p0[..., 2]) / Fz
        upper = s + p0 + lam_up[..., None] * F
        lower = s + p0 + lam_low[..., None] * F
        upper = np.where(valid[..., None], upper, np.nan)
        lower = np.where(valid[..., None], lower, np.nan)
        return ContactEstimate(upper, lower, valid, fn)
