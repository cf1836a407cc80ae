"""Cui–Dai's ω from the plates' contact curves near a pole of the object's chart.

For ``Plates(Ellipsoid((0.035, 0.03, 0.022)))`` with the lower support point a few degrees
from the south pole of the azimuth–elevation chart (three azimuths, three plate velocities
of 5 cm/s), at the default difference step of
:func:`rollrl.kinematics.cuidai.plates_contact_curves`: the no-slip speed mismatch
|σ − σ′|/σ and the relative error of ω against the model's rates,

- ``point``: as ``plates_contact_curves`` does it, by differences of the contact point in the
  body frame turned into chart rates (:meth:`ChartCurve.from_point_derivatives`);
- ``chart``: by differences of the chart parameters themselves (what it did before), which
  lose accuracy as u̇ ∝ 1/cos v grows towards the pole.

    .venv/bin/python benchmarks/diagnose_cuidai_pole.py
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from rollrl.geometry import Ellipsoid
from rollrl.geometry.so3 import matrix_to_quat
from rollrl.kinematics.cuidai import (
    ChartCurve,
    RollingContactCurves,
    plates_contact_curves,
    rolling_angular_velocity,
)
from rollrl.kinematics.plates import Plates

AXES = np.array([0.035, 0.03, 0.022])
DT = 2e-3  # plates_contact_curves' default
INPUTS = np.array([[0.05, 0.0], [0.0, 0.05], [0.035, -0.035]])


def states_near_the_pole(model: Plates, degrees: float) -> np.ndarray:
    """Nine states: three azimuths × three inputs, the lower support point `degrees` off."""
    v = np.radians(degrees) - np.pi / 2
    az = np.repeat([0.4, 2.5, -1.2], len(INPUTS))
    cv = np.cos(v)
    d = np.column_stack([cv * np.cos(az), cv * np.sin(az), np.full(az.size, np.sin(v))])
    R = [Rotation.align_vectors([[0.0, 0.0, -1.0]], [m])[0].as_matrix() for m in d / AXES]
    return model.initial_state(matrix_to_quat(np.stack(R)))


def by_chart_differences(model: Plates, x: np.ndarray, u: np.ndarray, base: RollingContactCurves):
    """The object's curve from five-point differences of its chart parameters instead."""
    shifted = [model.step(model.step(x, -u, DT), -u, DT), model.step(x, -u, DT), x,
               model.step(x, u, DT), model.step(model.step(x, u, DT), u, DT)]
    alpha = [model.surface.support_parameters(-model.rotation(s)[:, 2, :]) for s in shifted]
    moving = ChartCurve.from_samples(np.stack(alpha), DT, unwrap=True)
    return RollingContactCurves(base.fixed_surface, base.fixed, base.moving_surface, moving)


def errors(curves: RollingContactCurves, omega: np.ndarray) -> tuple[float, float]:
    fixed, moving = curves.invariants()
    speed = np.max(np.abs(fixed.sigma - moving.sigma) / fixed.sigma)
    w = rolling_angular_velocity(fixed, moving, rtol=1.0)  # report the mismatch, do not raise
    return float(speed), float(np.max(np.linalg.norm(w - omega, axis=1)
                                      / np.linalg.norm(omega, axis=1)))


def main() -> None:
    model = Plates(Ellipsoid(AXES))
    u = np.tile(INPUTS, (3, 1))
    print("deg from pole | speed mismatch: point  chart | ω rel. error: point  chart")
    for degrees in (10.0, 5.0, 3.0, 1.0, 0.5, 0.1):
        x = states_near_the_pole(model, degrees)
        omega = model.rates(x, u)["omega"]
        curves = plates_contact_curves(model, x, u, contact="bottom")
        sp, wp = errors(curves, omega)
        sc, wc = errors(by_chart_differences(model, x, u, curves), omega)
        print(f"{degrees:13.1f} | {sp:21.1e} {sc:6.1e} | {wp:19.1e} {wc:6.1e}")


if __name__ == "__main__":
    main()
