"""The three-link planar arm of seed 001 (eqs. 13–16): kinematics, Jacobians and dynamics.

Notation (seed 001 Fig. 2, eqs. 13–16; world frame (x, y), gravity g along −y):

- q = (θ₁, θ₂, θ₃): *absolute* link angles, measured from the x-axis, as in the seed:
  links 1 and 2 (lengths l₁, l₂) carry the end effector's centre of gravity A to
  X_A = X₀ + l₁ e(θ₁) + l₂ e(θ₂) (eq. 13), e(θ) = (cos θ, sin θ); θ₃ = θ is the effector's
  orientation (the third link is the effector itself).
- J_A = ∂X_A/∂q = [[−l₁ sin θ₁, −l₂ sin θ₂, 0], [l₁ cos θ₁, l₂ cos θ₂, 0]] (eq. 14); the
  pose Jacobian [Ẋ_A; θ̇] = J q̇ (eq. 15) has det J = l₁ l₂ sin(θ₂ − θ₁): the arm is singular
  when links 1 and 2 are aligned (stretched out or folded back).
- Dynamics (eq. 16, the seed's J(θ)θ̈ + B(θ)θ̇² + E(θ) = C U):

      M(q) q̈ + h(q, q̇) + G(q) = C U,

  link i a rigid body of mass mᵢ with its centre of mass at rᵢ along it and inertia Iᵢ about
  it; the effector of mass m₃ and inertia I₃ about A.  With k = (m₂ r₂ + m₃ l₂) l₁:
  M₁₁ = m₁r₁² + I₁ + (m₂ + m₃) l₁², M₂₂ = m₂r₂² + I₂ + m₃l₂², M₃₃ = I₃,
  M₁₂ = k cos(θ₁ − θ₂), M₁₃ = M₂₃ = 0; the Coriolis/centrifugal terms (absolute angles)
  h = (k sin(θ₁ − θ₂) θ̇₂², −k sin(θ₁ − θ₂) θ̇₁², 0); gravity
  G = g (cos θ₁ (m₁r₁ + (m₂ + m₃) l₁), cos θ₂ (m₂r₂ + m₃l₂), 0).
- U = (u₁, u₂, u₃): the motor torques at the base, elbow and wrist joints, which act on the
  relative angles (θ₁, θ₂ − θ₁, θ₃ − θ₂); the generalized forces are C U with
  C = [[1, −1, 0], [0, 1, −1], [0, 0, 1]].

All functions take q, q̇ [..., 3] and broadcast over the leading axes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rollrl._validation import as_array, positive
from rollrl.errors import InvalidInputError, SingularConfigurationError

__all__ = ["ThreeLinkArm"]

_C = np.array([[1.0, -1.0, 0.0], [0.0, 1.0, -1.0], [0.0, 0.0, 1.0]])


def _nonneg(name: str, value: float) -> float:
    v = float(value)
    if not (np.isfinite(v) and v >= 0):
        raise InvalidInputError(f"{name} must be a finite number ≥ 0, got {value}")
    return v


@dataclass(frozen=True)
class ThreeLinkArm:
    """A planar arm of two links and an end effector (module doc for the model).

    Attributes:
        l1: length of link 1 (m).
        l2: length of link 2 (m).
        m1: mass of link 1 (kg).
        m2: mass of link 2 (kg).
        m3: mass of the end effector (kg).
        I1: inertia of link 1 about its centre of mass (kg m²).
        I2: inertia of link 2 about its centre of mass (kg m²).
        I3: inertia of the effector about A (kg m²), > 0.
        r1: distance of link 1's centre of mass from the base (m); default l₁/2.
        r2: distance of link 2's centre of mass from the elbow (m); default l₂/2.
        base: X₀, the base joint (m).
        gravity: g (m/s², along −y; 0 for an arm in a horizontal plane).
        min_sin: |sin(θ₂ − θ₁)| below which the arm counts as singular.
    """

    l1: float = 0.5
    l2: float = 0.5
    m1: float = 1.0
    m2: float = 1.0
    m3: float = 0.5
    I1: float | None = None
    I2: float | None = None
    I3: float = 5e-4
    r1: float | None = None
    r2: float | None = None
    base: tuple[float, float] = (0.0, 0.0)
    gravity: float = 9.81
    min_sin: float = 1e-3

    def __post_init__(self):
        set_ = object.__setattr__
        for name in ("l1", "l2", "I3", "min_sin"):
            set_(self, name, positive(name, getattr(self, name)))
        for name in ("m1", "m2", "m3", "gravity"):
            set_(self, name, _nonneg(name, getattr(self, name)))
        # Uniform rods by default.
        set_(self, "r1", 0.5 * self.l1 if self.r1 is None else _nonneg("r1", self.r1))
        set_(self, "r2", 0.5 * self.l2 if self.r2 is None else _nonneg("r2", self.r2))
        set_(self, "I1", self.m1 * self.l1**2 / 12 if self.I1 is None else _nonneg("I1", self.I1))
        set_(self, "I2", self.m2 * self.l2**2 / 12 if self.I2 is None else _nonneg("I2", self.I2))
        set_(self, "base", tuple(as_array("base", self.base, (2,)).tolist()))

    # -- kinematics (eqs. 13–15) -----------------------------------------------------------
    @property
    def input_matrix(self) -> np.ndarray:
        """C, [3, 3]: generalized forces C U of the joint motor torques U."""
        return _C.copy()

    @property
    def _k(self) -> float:
        return (self.m2 * self.r2 + self.m3 * self.l2) * self.l1

    def effector_position(self, q) -> np.ndarray:
        """X_A = X₀ + l₁ e(θ₁) + l₂ e(θ₂) (eq. 13), [..., 3] -> [..., 2]."""
        q = np.asarray(q, dtype=np.float64)
        X = np.empty((*q.shape[:-1], 2))
        X[..., 0] = self.base[0] + self.l1 * np.cos(q[..., 0]) + self.l2 * np.cos(q[..., 1])
        X[..., 1] = self.base[1] + self.l1 * np.sin(q[..., 0]) + self.l2 * np.sin(q[..., 1])
        return X

    def elbow_position(self, q) -> np.ndarray:
        """The elbow X₀ + l₁ e(θ₁), [..., 2] (for plots)."""
        q = np.asarray(q, dtype=np.float64)
        return np.asarray(self.base) + self.l1 * np.stack([np.cos(q[..., 0]),
                                                            np.sin(q[..., 0])], -1)

    def jacobian(self, q) -> np.ndarray:
        """J_A = ∂X_A/∂q (eq. 14), [..., 2, 3]."""
        q = np.asarray(q, dtype=np.float64)
        J = np.zeros((*q.shape[:-1], 2, 3))
        J[..., 0, 0] = -self.l1 * np.sin(q[..., 0])
        J[..., 0, 1] = -self.l2 * np.sin(q[..., 1])
        J[..., 1, 0] = self.l1 * np.cos(q[..., 0])
        J[..., 1, 1] = self.l2 * np.cos(q[..., 1])
        return J

    def jacobian_rate(self, q, qd) -> np.ndarray:
        """J̇_A q̇ = −(l₁ θ̇₁² e(θ₁) + l₂ θ̇₂² e(θ₂)), [..., 2] (the velocity-product part of Ẍ_A)."""
        q, qd = np.asarray(q, dtype=np.float64), np.asarray(qd, dtype=np.float64)
        a1, a2 = self.l1 * qd[..., 0] ** 2, self.l2 * qd[..., 1] ** 2
        out = np.empty((*q.shape[:-1], 2))
        out[..., 0] = -(a1 * np.cos(q[..., 0]) + a2 * np.cos(q[..., 1]))
        out[..., 1] = -(a1 * np.sin(q[..., 0]) + a2 * np.sin(q[..., 1]))
        return out

    def pose_jacobian(self, q) -> np.ndarray:
        """J with [Ẋ_A; θ̇] = J q̇ (eq. 15), [..., 3, 3]."""
        JA = self.jacobian(q)
        row = np.broadcast_to(np.array([0.0, 0.0, 1.0]), (*JA.shape[:-2], 1, 3))
        return np.concatenate([JA, row], axis=-2)

    def manipulability(self, q) -> np.ndarray:
        """sin(θ₂ − θ₁) = det J/(l₁ l₂), [...]: 0 at the singular configurations."""
        q = np.asarray(q, dtype=np.float64)
        return np.sin(q[..., 1] - q[..., 0])

    def check_regular(self, q) -> None:
        """Raise :class:`SingularConfigurationError` at a singular arm configuration.

        Raises:
            SingularConfigurationError: |sin(θ₂ − θ₁)| < ``min_sin`` (links 1 and 2 aligned:
                the effector cannot move along them, and J has no inverse).
        """
        m = np.abs(self.manipulability(q))
        if np.any(m < self.min_sin):
            i = np.unravel_index(np.argmin(m), m.shape)
            qi = np.asarray(q, dtype=np.float64)[i]
            raise SingularConfigurationError(
                f"ThreeLinkArm: singular configuration q = {np.round(qi, 6).tolist()} "
                f"(|sin(θ₂ − θ₁)| = {m[i]:.3g} < {self.min_sin:g}: links 1 and 2 are aligned)"
            )

    def inverse_kinematics(self, position, theta, elbow: int = 1) -> np.ndarray:
        """Q with X_A(q) = ``position`` [..., 2] and θ₃ = ``theta`` [...].

        Args:
            position: X_A (m).
            theta: the effector's orientation (rad).
            elbow: +1 for sin(θ₂ − θ₁) > 0 (elbow to the right of the base-to-A line, seen
                from the base), −1 for the other branch.

        Raises:
            SingularConfigurationError: X_A out of reach or at the edge of the workspace.
        """
        if elbow not in (1, -1):
            raise InvalidInputError(f"elbow must be +1 or −1, got {elbow}")
        P = np.asarray(position, dtype=np.float64) - np.asarray(self.base)
        r2 = np.sum(P * P, axis=-1)
        # cos of the relative angle θ₂ − θ₁ by the law of cosines.
        c = (r2 - self.l1**2 - self.l2**2) / (2 * self.l1 * self.l2)
        s2 = 1.0 - c * c
        if np.any(s2 < self.min_sin**2):
            i = np.unravel_index(np.argmin(s2), s2.shape)
            raise SingularConfigurationError(
                f"ThreeLinkArm: X_A = {np.round(P[i] + self.base, 6).tolist()} is "
                f"{'out of reach' if s2[i] < 0 else 'at the edge of the workspace'} "
                f"(distance {np.sqrt(r2[i]):.4g} m from the base; reach "
                f"[{abs(self.l1 - self.l2):.4g}, {self.l1 + self.l2:.4g}] m)"
            )
        rel = np.arctan2(elbow * np.sqrt(s2), c)  # θ₂ − θ₁
        th1 = np.arctan2(P[..., 1], P[..., 0]) - np.arctan2(
            self.l2 * np.sin(rel), self.l1 + self.l2 * np.cos(rel)
        )
        th = np.broadcast_to(np.asarray(theta, dtype=np.float64), th1.shape)
        return np.stack([th1, th1 + rel, th], -1)

    def joint_rates(self, q, position_rate, theta_rate) -> np.ndarray:
        """q̇ = J⁻¹ [Ẋ_A; θ̇] (eq. 15), [..., 3].

        Raises:
            SingularConfigurationError: the arm is singular at q.
        """
        self.check_regular(q)
        rhs = np.concatenate(
            [np.asarray(position_rate, dtype=np.float64),
             np.asarray(theta_rate, dtype=np.float64)[..., None]], -1
        )  # fmt: skip
        return np.linalg.solve(self.pose_jacobian(q), rhs[..., None])[..., 0]

    # -- dynamics (eq. 16) -----------------------------------------------------------------
    def mass_matrix(self, q) -> np.ndarray:
        """M(q), [..., 3, 3] (kg m²), symmetric positive definite away from singularities."""
        q = np.asarray(q, dtype=np.float64)
        M = np.zeros((*q.shape[:-1], 3, 3))
        M[..., 0, 0] = self.m1 * self.r1**2 + self.I1 + (self.m2 + self.m3) * self.l1**2
        M[..., 1, 1] = self.m2 * self.r2**2 + self.I2 + self.m3 * self.l2**2
        M[..., 2, 2] = self.I3
        M[..., 0, 1] = M[..., 1, 0] = self._k * np.cos(q[..., 0] - q[..., 1])
        return M

    def coriolis(self, q, qd) -> np.ndarray:
        """h(q, q̇) = (k sin(θ₁ − θ₂) θ̇₂², −k sin(θ₁ − θ₂) θ̇₁², 0), [..., 3] (N m)."""
        q, qd = np.asarray(q, dtype=np.float64), np.asarray(qd, dtype=np.float64)
        s = self._k * np.sin(q[..., 0] - q[..., 1])
        h = np.zeros((*q.shape[:-1], 3))
        h[..., 0] = s * qd[..., 1] ** 2
        h[..., 1] = -s * qd[..., 0] ** 2
        return h

    def gravity_torque(self, q) -> np.ndarray:
        """G(q) = ∂V/∂q, [..., 3] (N m)."""
        q = np.asarray(q, dtype=np.float64)
        g = self.gravity
        G = np.zeros((*q.shape[:-1], 3))
        G[..., 0] = g * (self.m1 * self.r1 + (self.m2 + self.m3) * self.l1) * np.cos(q[..., 0])
        G[..., 1] = g * (self.m2 * self.r2 + self.m3 * self.l2) * np.cos(q[..., 1])
        return G

    def potential_energy(self, q) -> np.ndarray:
        """V(q), [...] (J), zero with the links horizontal."""
        q = np.asarray(q, dtype=np.float64)
        g = self.gravity
        return g * (
            (self.m1 * self.r1 + (self.m2 + self.m3) * self.l1) * np.sin(q[..., 0])
            + (self.m2 * self.r2 + self.m3 * self.l2) * np.sin(q[..., 1])
        )

    def energy(self, q, qd) -> np.ndarray:
        """Total energy ½ q̇ᵀ M q̇ + V, [...] (J)."""
        qd = np.asarray(qd, dtype=np.float64)
        kin = 0.5 * np.einsum("...i,...ij,...j->...", qd, self.mass_matrix(q), qd)
        return kin + self.potential_energy(q)

    def forward_dynamics(self, q, qd, U, external=None) -> np.ndarray:
        """q̈ = M⁻¹ (C U + Q_ext − h − G), [..., 3] (free motion plus given generalized forces)."""
        rhs = np.einsum("ij,...j->...i", _C, np.asarray(U, dtype=np.float64))
        rhs = rhs - self.coriolis(q, qd) - self.gravity_torque(q)
        if external is not None:
            rhs = rhs + np.asarray(external, dtype=np.float64)
        return np.linalg.solve(self.mass_matrix(q), rhs[..., None])[..., 0]

    def torques(self, q, qd, qdd, external=None) -> np.ndarray:
        """U = C⁻¹ (M q̈ + h + G − Q_ext) (inverse dynamics), [..., 3] (N m)."""
        tau = np.einsum("...ij,...j->...i", self.mass_matrix(q), np.asarray(qdd, dtype=np.float64))
        tau = tau + self.coriolis(q, qd) + self.gravity_torque(q)
        if external is not None:
            tau = tau - np.asarray(external, dtype=np.float64)
        return np.linalg.solve(_C, tau[..., None])[..., 0]
