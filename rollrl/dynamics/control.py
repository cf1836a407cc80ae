"""An on-line controller that keeps gliding or rolling contact along an unknown curve (seed 001).

Notation (:mod:`rollrl.dynamics.constrained`): measured q̂, q̂̇ (encoders), F̂ (force sensor,
the contact force on the effector), N̂ (tactile sensor: the contact location on the known
effector gives the normal), T̂ = J N̂, γ̂ = F̂·N̂, λ̂ = F̂·T̂; κ̂ an estimate of U's curvature at the
contact (0 when none is given: the controller does not know U).

Hybrid force/velocity control by computed torque.  From the measurements alone the
controller builds the constraint rows a_n = N̂ᵀ J_c, a_t = T̂ᵀ J_c − ρ e₃ᵀ and the velocity-product
terms with κ̂ (Ĥ = κ̂/(1 + κ̂ρ)), chooses a desired acceleration q̈_d from three rows

- normal:       a_n q̈_d = −ĉ_n − 2 α v̂_n       (stay on U; v̂_n = N̂ᵀJ_c q̂̇),
- rolling:      a_t q̈_d = −ĉ_t − α ψ̂           (no slip), or, when gliding,
  attitude:     θ̈₃ = k_θ e + k_I ∫e dt + k_ω (κ̂ v̂ − θ̇₃), e = θ_ref − θ₃, θ_ref = ∠(−N̂) − ψ_B
                (the same effector point ψ_B stays in contact, seed eq. 8; the integral removes
                the lag k_ω κ v/k_θ that an unknown κ would leave),
- speed:        T̂ᵀJ_c q̈_d = k_v ((1 + ρκ̂) v_d − v̂_t) + Ĥ v̂_t v̂_n − T̂ᵀ J̇_c q̂̇  (the contact
                moves along U at v_d; v̂_t = T̂ᵀ J_c q̂̇ = (1 + ρκ) v),

and the contact force it wants, γ_cmd = γ_d + k_i ∫(γ_d − γ̂) dt (and, rolling,
λ_cmd = k_i ∫(λ_d − λ̂) dt with λ_d = 0, the middle of the friction cone; gliding, the kinetic
friction is fed forward with the measured ratio, λ_cmd = γ_cmd λ̂/γ̂), and applies

    U = C⁻¹ (M q̈_d + h + G − a_nᵀ γ_cmd − a_tᵀ λ_cmd).

With exact measurements and κ̂ = κ_u the arm then moves with q̈ = q̈_d and feels f = f_cmd
exactly (the KKT system has one solution); an error in κ̂ shifts the force by
(A M⁻¹ Aᵀ)⁻¹ (b − b̂), of order m κ v², which the integral force loop removes.  (No proportional
force term: the measured force is that of the torques of the last period, which the computed
torque already aimed at γ_cmd, so only the model error is left to integrate away; the
integrators start at the second call, the first measurement being of torques the controller
did not choose.)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rollrl._validation import positive
from rollrl.dynamics.arm import ThreeLinkArm
from rollrl.dynamics.constrained import MODES, Measurement
from rollrl.dynamics.planar import DiskEffector
from rollrl.errors import InvalidInputError
from rollrl.geometry.planar_curves import rot, rot90, wrap_angle

__all__ = ["ContactController", "ControlGains"]

_E3 = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class ControlGains:
    """Gains of :class:`ContactController` (all ≥ 0)."""

    speed: float = 20.0
    """k_v, speed tracking (1/s)."""
    constraint: float = 20.0
    """α, damping of the measured constraint velocities (1/s)."""
    force_integral: float = 40.0
    """k_i, integral force feedback (1/s; k_i·dt < 1)."""
    attitude: float = 400.0
    """k_θ, attitude stiffness when gliding (1/s²)."""
    attitude_rate: float = 40.0
    """k_ω, attitude damping when gliding (1/s)."""
    attitude_integral: float = 2000.0
    """k_I, integral attitude feedback when gliding (1/s³; k_ω k_θ > k_I for stability)."""
    integral_limit: float = 5.0
    """|∫| clamp of the force integrators (N)."""

    def __post_init__(self):
        for name in self.__dataclass_fields__:
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise InvalidInputError(f"ControlGains.{name} must be a finite number ≥ 0, got {v}")


class ContactController:
    """Keeps gliding or rolling contact along an unknown curve from measurements (module doc).

    Args:
        arm: the arm model (known).
        effector: the effector's disk (known).
        mode: "roll" or "glide".
        speed: v_d, the contact's speed along T (m/s), a number or a function of time.
        normal_force: γ_d (N), > 0.
        gains: the :class:`ControlGains`.
        curvature: optional ``curvature(measurement) -> κ̂`` (1/m), e.g. the filtered
            differential surface model or the current surface estimate; None: κ̂ = 0 (the
            force loop still holds γ_d, but the speed regulated is then the disk centre's,
            (1 + ρκ_u) times the contact's, and a gliding attitude lags until the integral
            catches up).
        contact_angle: ψ_B, the effector-frame angle of the contact point to keep when
            gliding (rad); None: the one at the first call.

    Attributes:
        kappa_hat: the last κ̂ used (1/m).
    """

    def __init__(
        self,
        arm: ThreeLinkArm,
        effector: DiskEffector,
        mode: str,
        speed,
        normal_force: float,
        gains: ControlGains | None = None,
        curvature: Callable[[Measurement], float] | None = None,
        contact_angle: float | None = None,
    ):
        if mode not in MODES:
            raise InvalidInputError(f"mode must be one of {MODES}, got {mode!r}")
        self.arm = arm
        self.effector = effector
        self.mode = mode
        self.speed = speed if callable(speed) else (lambda t, v=float(speed): v)
        self.normal_force = positive("normal_force", normal_force)
        self.gains = gains or ControlGains()
        self.curvature = curvature
        self.contact_angle = contact_angle
        self._angle_given = contact_angle is not None
        self.rho = effector.radius
        self.kappa_hat = 0.0
        self._int = np.zeros(3)  # ∫ of the γ, λ and attitude errors
        self._t_prev: float | None = None

    def reset(self) -> None:
        """Forget the integrators (and, gliding, the held contact angle if it was not given)."""
        self._int[:] = 0.0
        self._t_prev = None
        if not self._angle_given:
            self.contact_angle = None

    def __call__(self, m: Measurement) -> np.ndarray:
        """Torques U [3] (N m) from the measurement ``m``."""
        arm, k, rho = self.arm, self.gains, self.rho
        q, qd = m.q, m.qd
        N = m.normal / np.linalg.norm(m.normal)
        T = rot90(N)
        RYc = rot(q[2]) @ self.effector.center
        Jc = arm.jacobian(q).copy()
        Jc[:, 2] += rot90(RYc)
        Jc_rate = arm.jacobian_rate(q, qd) - qd[2] ** 2 * RYc
        kap = 0.0 if self.curvature is None else float(self.curvature(m))
        if not np.isfinite(kap) or 1.0 + kap * rho <= 0.05:
            kap = self.kappa_hat  # keep the last admissible estimate
        self.kappa_hat = kap
        H = kap / (1.0 + kap * rho)
        vc = Jc @ qd
        vt, vn = float(T @ vc), float(N @ vc)
        a_n = N @ Jc
        a_t = T @ Jc - rho * _E3
        a_v = T @ Jc
        v_d = float(self.speed(m.t))
        dt = 0.0 if self._t_prev is None else max(m.t - self._t_prev, 0.0)
        self._t_prev = m.t
        rows = [a_n]
        rhs = [-(H * vt * vt + float(N @ Jc_rate)) - 2 * k.constraint * vn]
        if self.mode == "roll":
            psi = float(a_t @ qd)
            rows.append(a_t)
            rhs.append(-(-H * vt * vn + float(T @ Jc_rate)) - k.constraint * psi)
        else:
            phi_n = float(np.arctan2(-N[1], -N[0]))  # world angle of the effector's normal −N
            if self.contact_angle is None:
                self.contact_angle = float(wrap_angle(phi_n - q[2]))
            e_th = float(wrap_angle(phi_n - self.contact_angle - q[2]))
            self._int[2] += dt * e_th
            v_hat = vt / (1.0 + rho * kap)
            rows.append(_E3)
            rhs.append(k.attitude * e_th + k.attitude_integral * self._int[2]
                       + k.attitude_rate * (kap * v_hat - qd[2]))
        rows.append(a_v)
        rhs.append(k.speed * ((1.0 + rho * kap) * v_d - vt) + H * vt * vn - float(T @ Jc_rate))
        qdd_d = np.linalg.solve(np.stack(rows), np.array(rhs))
        # Force loop.
        e_g = self.normal_force - m.gamma
        lim = k.integral_limit
        self._int[0] = np.clip(self._int[0] + k.force_integral * dt * e_g, -lim, lim)
        gamma_cmd = self.normal_force + self._int[0]
        if self.mode == "roll":
            self._int[1] = np.clip(self._int[1] - k.force_integral * dt * m.lam, -lim, lim)
            lam_cmd = self._int[1]
        else:
            # Kinetic friction is not controllable: feed forward the measured ratio λ̂/γ̂.
            lam_cmd = gamma_cmd * m.lam / m.gamma if m.gamma > 1e-6 else 0.0
        Q = a_n * gamma_cmd + a_t * lam_cmd
        return arm.torques(q, qd, qdd_d, external=Q)
