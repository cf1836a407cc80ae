"""Constrained dynamics of the arm in gliding or rolling contact with a curve (seed 001 §4).

Notation (seed 001 eqs. 16–23; :mod:`rollrl.geometry.planar_curves`, :mod:`rollrl.dynamics.planar`,
:mod:`rollrl.dynamics.arm`):

- The effector's contact boundary is a disk of radius ρ (= ρ_e) centred at Y_c in the effector
  frame (:class:`~rollrl.dynamics.planar.DiskEffector`); X_c = X_A + R(θ₃) Y_c its centre,
  J_c = ∂X_c/∂q = J_A + (J R(θ₃) Y_c) e₃ᵀ, and J̇_c q̇ = J̇_A q̇ − θ̇₃² R(θ₃) Y_c.
- d(X): the signed distance from U (> 0 on the free side), δ = d(X_c); its gradient is the
  normal N at the foot X_B of X_c on U and its Hessian ∇²d = κ_u/(1 + κ_u δ) T Tᵀ.
- Holonomic contact constraint (eq. 18): φ_n(q) = d(X_c(q)) − ρ = 0; its velocity form
  (eqs. 19, 24) a_n q̇ = 0 with a_n = Nᵀ J_c (no velocity along N).
- Rolling constraint (eq. 22: no motion of the effector's contact point along T):
  ψ = a_t q̇ = 0, a_t = Tᵀ J_c − ρ e₃ᵀ (the material point X_c − ρN moves at
  J_c q̇ − ρ θ̇₃ J N, and Tᵀ J N = 1).
- Contact force on the effector F = γ N + λ T at its contact point (γ normal, λ tangential);
  its generalized force is a_nᵀ γ + a_tᵀ λ (eqs. 17, 21: the rows of the constraint matrix
  A = [a_n; a_t] are the contact point's Jacobian projected on N and T).
- Equations of motion (eqs. 17, 21): M q̈ + h + G = C U + Aᵀ f, f = (γ, λ).  The second time
  derivatives of the constraints (eqs. 26, 30) are A q̈ + c = 0 with
  c_n = κ_u/(1 + κ_u δ) (Tᵀ J_c q̇)² + Nᵀ J̇_c q̇ and
  c_t = −κ_u/(1 + κ_u δ) (Tᵀ J_c q̇)(Nᵀ J_c q̇) + Tᵀ J̇_c q̇.
  (The OCR of eqs. 26–28 is garbled; these are rederived from d(X_c(q)) and ψ.)
- Drift control: Baumgarte stabilization.  The solver imposes φ̈_n + 2α φ̇_n + α² φ_n = 0
  (critically damped) and ψ̇ + α ψ = 0 instead of φ̈_n = 0 and ψ̇ = 0, so errors of the
  integrator decay at rate α instead of accumulating; the constraint values are recorded so
  the drift can be checked.  α is kept small against 1/dt (default 5 1/s): the Runge–Kutta
  stages leave the constraint manifold by O(h²), and a stiff α turns those stage violations
  into an error that grows like α² h⁴.  Measured (the setup of the slow test in
  ``tests/test_dynamics_constrained.py``: 20 s of rolling on a circle, dt = 2 ms): max |φ_n|
  2.1e-12 m with α = 5, 2.2e-11 m with α = 20, and without stabilization growing from
  4e-12 m (2 s) to 2.2e-10 m (20 s).  The forces then solve the KKT system
  [[M, −Aᵀ], [A, 0]] [q̈; f] = [C U − h − G; b], f = (A M⁻¹ Aᵀ)⁻¹ (b − A M⁻¹ (C U − h − G)).
- Friction (eq. 23, seed 002 §2.1.5): rolling needs an inward normal force and a force inside
  the Coulomb cone, γ ≥ 0 and |λ| ≤ μ γ (the seed writes 0 ≤ λ ≤ μγ for one direction of
  travel).  Gliding has only the contact constraint; the tangential force is kinetic
  friction λ = −μ γ sgn(ψ) (μ = 0: frictionless, as in the seed's eq. 17), so
  γ = (b_n − a_n M⁻¹ r) / (a_n M⁻¹ (a_n − μ sgn(ψ) a_t)ᵀ) (a non-positive denominator is the
  Painlevé paradox and is diagnosed).

:meth:`PlanarContactDynamics.simulate` integrates with the classical fixed-step Runge–Kutta
method under a zero-order-hold digital controller and stops with a diagnosis (``status``,
``reason``, ``t_stop``) on loss of contact (γ < 0), slip (|λ| > μγ), a curvature the effector
cannot follow (the contact reaching a stretch with 1 + κ_u ρ ≤ 0, found by sampling κ_u between
consecutive contacts, since the foot of the normal jumps across such a stretch), a singular
arm, or a failed closest-point search, never with NaNs.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from rollrl._validation import as_array, positive
from rollrl.dynamics.arm import ThreeLinkArm
from rollrl.dynamics.planar import DiskEffector
from rollrl.errors import (
    ConvergenceError,
    InvalidInputError,
    RollrlError,
    SingularConfigurationError,
)
from rollrl.geometry.planar_curves import PlanarCurve, rot, rot90

__all__ = [
    "MODES",
    "ContactGeometry",
    "ContactSensors",
    "ContactSolution",
    "Measurement",
    "PlanarContactDynamics",
    "Simulation",
    "TactileNoise",
]

MODES = ("roll", "glide")
"""Contact modes: rolling (contact + rolling constraints) and gliding (contact constraint)."""

_E3 = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class ContactGeometry:
    """The contact at a configuration q (module doc for the symbols).

    Attributes:
        curve_param: t of the foot X_B on U.
        point: X_B on U, [2] (m).
        normal: N, [2].
        tangent: T = J N, [2].
        curvature: κ_u at X_B (1/m).
        center: X_c, the effector disk's centre, [2] (m).
        distance: δ = d(X_c) (m).
        gap: φ_n = δ − ρ (m; 0 in contact, > 0 separated, < 0 penetrating).
        Jc: J_c, [2, 3].
        Jc_rate: J̇_c q̇, [2] (m/s²) (only when q̇ was given, else zeros).
    """

    curve_param: float
    point: np.ndarray
    normal: np.ndarray
    tangent: np.ndarray
    curvature: float
    center: np.ndarray
    distance: float
    gap: float
    Jc: np.ndarray
    Jc_rate: np.ndarray


@dataclass(frozen=True)
class ContactSolution:
    """The constrained dynamics at (q, q̇, U).

    Attributes:
        qdd: q̈, [3] (rad/s²).
        gamma: γ, the normal contact force on the effector (N).
        lam: λ, its tangential component along T (N).
        A: the constraint rows [k, 3] (k = 2 rolling, 1 gliding).
        geometry: the :class:`ContactGeometry`.
        gap_rate: φ̇_n = a_n q̇ (m/s).
        slip_rate: ψ = a_t q̇, the tangential velocity of the effector's contact point (m/s).
    """

    qdd: np.ndarray
    gamma: float
    lam: float
    A: np.ndarray
    geometry: ContactGeometry
    gap_rate: float
    slip_rate: float

    @property
    def force(self) -> np.ndarray:
        """F = γN + λT, the contact force on the effector, world frame, [2] (N)."""
        g = self.geometry
        return self.gamma * g.normal + self.lam * g.tangent


@dataclass(frozen=True)
class TactileNoise:
    """Gaussian noise of the measurements the controller and the estimator see (all ≥ 0)."""

    q_std: float = 0.0
    """Joint angle noise (rad)."""
    qd_std: float = 0.0
    """Joint rate noise (rad/s)."""
    force_std: float = 0.0
    """Noise on each component of the contact force (N)."""
    normal_std: float = 0.0
    """Noise on the angle of the measured contact normal (rad)."""

    def __post_init__(self):
        for name in ("q_std", "qd_std", "force_std", "normal_std"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise InvalidInputError(f"TactileNoise.{name} must be a finite number ≥ 0, got {v}")


@dataclass(frozen=True)
class Measurement:
    """What the sensors report at time t: encoders, a force sensor and a tactile sensor.

    Attributes:
        t: time (s).
        q: joint angles, [3] (rad).
        qd: joint rates, [3] (rad/s).
        force: the contact force on the effector, world frame, [2] (N) (of the torques held
            during the last control period).
        normal: the unit contact normal N (world), [2], from the tactile sensor's contact
            location on the known effector and θ₃.
        U: the torques held during the last period, [3] (N m).
    """

    t: float
    q: np.ndarray
    qd: np.ndarray
    force: np.ndarray
    normal: np.ndarray
    U: np.ndarray

    @property
    def gamma(self) -> float:
        """Measured γ = F·N (N)."""
        return float(self.force @ self.normal)

    @property
    def lam(self) -> float:
        """Measured λ = F·T (N)."""
        return float(self.force @ rot90(self.normal))


class ContactSensors:
    """Noisy encoders, force sensor and tactile normal (see :class:`TactileNoise`).

    Args:
        noise: the noise levels (default: exact).
        seed: seed of the noise (measurements are reproducible).
    """

    def __init__(self, noise: TactileNoise | None = None, seed: int | None = 0):
        self.noise = noise or TactileNoise()
        self.rng = np.random.default_rng(seed)

    def measure(self, t: float, q, qd, solution: ContactSolution, U) -> Measurement:
        """A measurement of the true state (q, q̇) and the contact ``solution``."""
        nz, rng = self.noise, self.rng
        q = np.asarray(q, dtype=np.float64) + nz.q_std * rng.standard_normal(3)
        qd = np.asarray(qd, dtype=np.float64) + nz.qd_std * rng.standard_normal(3)
        F = solution.force + nz.force_std * rng.standard_normal(2)
        N = solution.geometry.normal
        if nz.normal_std > 0:
            N = rot(nz.normal_std * rng.standard_normal()) @ N
        return Measurement(float(t), q, qd, F, N, np.asarray(U, dtype=np.float64).copy())


@dataclass
class Simulation:
    """A simulated run, sampled at the control period (arrays [n] or [n, k]).

    Attributes:
        mode: "roll" or "glide".
        t: times (s).
        q: joint angles, [n, 3].
        qd: joint rates, [n, 3].
        U: torques applied from each sample on, [n, 3] (N m).
        gamma: γ (N).
        lam: λ (N).
        mu: the friction coefficient.
        contact: X_B on U, [n, 2] (m).
        normal: N, [n, 2].
        curve_param: t of X_B on U.
        curvature: κ_u at X_B (1/m).
        gap: φ_n (m), the holonomic drift.
        gap_rate: φ̇_n (m/s).
        slip_rate: ψ (m/s): the rolling drift (the sliding speed when gliding).
        energy: ½ q̇ᵀMq̇ + V (J).
        input_power: q̇ᵀ C U (W).
        measurements: what the controller saw at each sample.
        status: "ok", or why the run stopped: "contact_lost", "slip", "curvature",
            "singular", "painleve", "projection".
        reason: a sentence with the numbers ("" when ok).
        t_stop: time of the stop (s), None when ok.
    """

    mode: str
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    U: np.ndarray
    gamma: np.ndarray
    lam: np.ndarray
    mu: float
    contact: np.ndarray
    normal: np.ndarray
    curve_param: np.ndarray
    curvature: np.ndarray
    gap: np.ndarray
    gap_rate: np.ndarray
    slip_rate: np.ndarray
    energy: np.ndarray
    input_power: np.ndarray
    measurements: list[Measurement] = field(repr=False)
    status: str = "ok"
    reason: str = ""
    t_stop: float | None = None

    @property
    def ok(self) -> bool:
        """True when the run reached its end without a diagnosed stop."""
        return self.status == "ok"

    @property
    def cone_margin(self) -> np.ndarray:
        """μγ − |λ| (N): ≥ 0 inside the friction cone."""
        return self.mu * self.gamma - np.abs(self.lam)


class _Stop(RollrlError):
    def __init__(self, status: str, reason: str):
        super().__init__(reason)
        self.status = status


class PlanarContactDynamics:
    """The arm with its disk effector in gliding or rolling contact with a curve U.

    Args:
        arm: the :class:`~rollrl.dynamics.arm.ThreeLinkArm`.
        curve: U (:mod:`rollrl.dynamics.planar`).
        effector: the disk (radius ρ, centre Y_c in the effector frame).
        mode: "roll" (contact + rolling constraints) or "glide" (contact constraint and
            kinetic friction).
        mu: friction coefficient; > 0 for rolling (the cone |λ| ≤ μγ), ≥ 0 for gliding.
        baumgarte: α (1/s) of the stabilization (0: none; module doc for the choice).
        force_tol: γ < −force_tol counts as loss of contact, |λ| > μγ + force_tol as slip (N).
        glide_eps: speed (m/s) under which sgn(ψ) of the gliding friction is smoothed,
            ψ/√(ψ² + ε²).

    Raises:
        InvalidInputError: an unknown mode, μ ≤ 0 for rolling or μ < 0, or a bad effector.
    """

    def __init__(
        self,
        arm: ThreeLinkArm,
        curve: PlanarCurve,
        effector: DiskEffector,
        mode: str = "roll",
        mu: float = 0.5,
        baumgarte: float = 5.0,
        force_tol: float = 1e-9,
        glide_eps: float = 1e-4,
    ):
        if mode not in MODES:
            raise InvalidInputError(f"mode must be one of {MODES}, got {mode!r}")
        if not isinstance(effector, DiskEffector):
            raise InvalidInputError(
                f"the dynamics model a disk contact boundary (DiskEffector), got {effector!r}"
            )
        mu = float(mu)
        if not np.isfinite(mu) or mu < 0 or (mode == "roll" and mu <= 0):
            raise InvalidInputError(
                f"friction coefficient μ = {mu}: rolling needs μ > 0 (without friction nothing "
                "stops the contact from sliding), gliding μ ≥ 0"
            )
        if not (np.isfinite(baumgarte) and baumgarte >= 0):
            raise InvalidInputError(f"baumgarte must be ≥ 0 (1/s), got {baumgarte}")
        self.arm = arm
        self.curve = curve
        self.effector = effector
        self.mode = mode
        self.mu = mu
        self.alpha = float(baumgarte)
        self.force_tol = float(force_tol)
        self.glide_eps = positive("glide_eps", glide_eps)
        self.rho = effector.radius
        self._t_last: float | None = None  # warm start of the closest-point search

    # -- geometry ------------------------------------------------------------------------------
    def geometry(self, q, qd=None) -> ContactGeometry:
        """The contact at configuration q [3] (and J̇_c q̇ when q̇ [3] is given).

        Raises:
            ConvergenceError: no closest point on U (X_c near an evolute of U).
        """
        q = np.asarray(q, dtype=np.float64)
        arm = self.arm
        RYc = rot(q[2]) @ self.effector.center
        Xc = arm.effector_position(q) + RYc
        Jc = arm.jacobian(q).copy()
        Jc[:, 2] += rot90(RYc)
        if qd is None:
            Jc_rate = np.zeros(2)
        else:
            qd = np.asarray(qd, dtype=np.float64)
            Jc_rate = arm.jacobian_rate(q, qd) - qd[2] ** 2 * RYc
        delta, t = self.curve.signed_distance(Xc, self._t_last)
        t = float(t)
        self._t_last = t
        fr = self.curve.frame(np.array(t))
        return ContactGeometry(
            t, fr.point, fr.normal, fr.tangent, float(fr.curvature), Xc, float(delta),
            float(delta) - self.rho, Jc, Jc_rate,
        )  # fmt: skip

    def constraint_rows(self, g: ContactGeometry) -> np.ndarray:
        """A = [a_n; a_t] (rolling) or [a_n] (gliding), [k, 3]."""
        a_n = g.normal @ g.Jc
        a_t = g.tangent @ g.Jc - self.rho * _E3
        return np.stack([a_n, a_t]) if self.mode == "roll" else a_n[None]

    # -- the dynamics ----------------------------------------------------------------------------
    def solve(self, q, qd, U) -> ContactSolution:
        """q̈ and the contact forces γ, λ at (q, q̇) under torques U (module doc).

        Raises:
            SingularConfigurationError: 1 + κ_u δ ≤ 0 (X_c at or beyond U's centre of curvature:
                the effector cannot follow U), a singular constraint matrix, or the Painlevé
                paradox when gliding.
            ConvergenceError: no closest point on U.
        """
        q = np.asarray(q, dtype=np.float64)
        qd = np.asarray(qd, dtype=np.float64)
        arm = self.arm
        g = self.geometry(q, qd)
        den = 1.0 + g.curvature * g.distance
        if den <= 0:
            raise SingularConfigurationError(
                f"the effector disk (ρ = {self.rho:.4g} m) cannot follow {self.curve.name} here: "
                f"κ_u = {g.curvature:.4g} 1/m, 1 + κ_u δ = {den:.3g} ≤ 0 (a concave stretch with "
                f"|ρ_u| = {1 / abs(g.curvature):.4g} m ≤ ρ_e)"
            )
        H = g.curvature / den
        vc = g.Jc @ qd
        vt, vn = float(g.tangent @ vc), float(g.normal @ vc)
        a_n = g.normal @ g.Jc
        a_t = g.tangent @ g.Jc - self.rho * _E3
        psi = float(a_t @ qd)
        al = self.alpha
        c_n = H * vt * vt + float(g.normal @ g.Jc_rate)
        b_n = -c_n - 2 * al * vn - al * al * g.gap
        M = arm.mass_matrix(q)
        r = arm.input_matrix @ np.asarray(U, dtype=np.float64) - arm.coriolis(q, qd) - (
            arm.gravity_torque(q)
        )
        if self.mode == "roll":
            c_t = -H * vt * vn + float(g.tangent @ g.Jc_rate)
            b = np.array([b_n, -c_t - al * psi])
            A = np.stack([a_n, a_t])
            MiA = np.linalg.solve(M, A.T)  # M⁻¹Aᵀ
            Mir = np.linalg.solve(M, r)
            S = A @ MiA
            if abs(np.linalg.det(S)) < 1e-14 * max(1.0, np.abs(S).max()) ** 2:
                raise SingularConfigurationError(f"singular constraint matrix A M⁻¹ Aᵀ = {S}")
            f = np.linalg.solve(S, b - A @ Mir)
            qdd = Mir + MiA @ f
            gamma, lam = float(f[0]), float(f[1])
        else:
            sgn = psi / np.hypot(psi, self.glide_eps)
            w = a_n - self.mu * sgn * a_t  # generalized direction of γN + λT, λ = −μ sgn γ
            Mir = np.linalg.solve(M, r)
            Miw = np.linalg.solve(M, w)
            den_g = float(a_n @ Miw)
            if den_g <= 1e-12:
                raise SingularConfigurationError(
                    f"gliding with μ = {self.mu:g}: a_n M⁻¹ (a_n − μ sgn a_t)ᵀ = {den_g:.3g} ≤ 0, "
                    "the contact force is not determined (Painlevé paradox): lower μ"
                )
            gamma = (b_n - float(a_n @ Mir)) / den_g
            lam = -self.mu * sgn * gamma
            qdd = Mir + Miw * gamma
            A = a_n[None]
        return ContactSolution(qdd, gamma, lam, A, g, vn, psi)

    def check(self, sol: ContactSolution) -> None:
        """Raise a diagnosed stop (internal) if the forces leave the admissible set.

        Contact needs γ ≥ 0 (an inward normal force); rolling also |λ| ≤ μγ (eq. 23).
        """
        if sol.gamma < -self.force_tol:
            raise _Stop(
                "contact_lost",
                f"loss of contact: the normal force γ = {sol.gamma:.4g} N < 0 (the effector "
                f"would lift off {self.curve.name} at X_B = {np.round(sol.geometry.point, 5)})",
            )
        if self.mode == "roll" and abs(sol.lam) > self.mu * sol.gamma + self.force_tol:
            raise _Stop(
                "slip",
                f"slip: |λ| = {abs(sol.lam):.4g} N > μγ = {self.mu * sol.gamma:.4g} N (μ = "
                f"{self.mu:g}): the contact force leaves the friction cone",
            )

    def _check_path(self, t_prev: float, t_new: float) -> None:
        """Stop if the contact passed over a stretch the disk cannot follow (1 + κ_u ρ ≤ 0).

        A closest point always has 1 + κ_u δ ≥ 0, so in a concave stretch tighter than the disk
        the foot of the normal jumps from one flank to the other (the disk would bridge it with
        two contacts); the jump is caught by sampling κ_u between consecutive contacts.
        """
        if self.curve.periodic:  # the short way round
            period = self.curve.t_range[1] - self.curve.t_range[0]
            t_new = t_prev + (t_new - t_prev + period / 2) % period - period / 2
        ts = np.linspace(t_prev, t_new, 17)
        rel = 1.0 + self.rho * self.curve.frame(ts).curvature
        i = int(np.argmin(rel))
        if rel[i] <= 0:
            raise _Stop(
                "curvature",
                f"the contact reached a concave stretch of {self.curve.name} tighter than the "
                f"effector (κ_u = {(rel[i] - 1) / self.rho:.4g} 1/m at p = "
                f"{np.round(self.curve.point(ts[i]), 5).tolist()}: |ρ_u| < ρ_e = {self.rho:g} m)",
            )

    # -- initial states ------------------------------------------------------------------------
    def place(self, curve_param: float, theta: float, speed: float = 0.0,
              elbow: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """A consistent state (q, q̇) with the disk touching U at p(curve_param).

        Args:
            curve_param: t of the contact on U.
            theta: the effector's orientation θ₃ (rad).
            speed: the contact's speed v along T (m/s); the effector rolls
                (θ̇₃ = v (1/ρ + κ_u)) or glides keeping its attitude (θ̇₃ = v κ_u).
            elbow: the inverse-kinematics branch (:meth:`ThreeLinkArm.inverse_kinematics`).

        Raises:
            SingularConfigurationError: the contact is out of the arm's reach, the arm is
                singular there, or the effector cannot follow U's curvature there.
        """
        fr = self.curve.frame(np.array(float(curve_param)))
        k = float(fr.curvature)
        if 1.0 + k * self.rho <= 0:
            raise SingularConfigurationError(
                f"the effector disk (ρ = {self.rho:g} m) cannot touch {self.curve.name} at "
                f"t = {curve_param}: κ_u = {k:.4g} 1/m (|ρ_u| < ρ_e on a concave stretch)"
            )
        Xc = fr.point + self.rho * fr.normal
        RYc = rot(theta) @ self.effector.center
        q = self.arm.inverse_kinematics(Xc - RYc, theta, elbow)
        thd = speed * (1.0 / self.rho + k) if self.mode == "roll" else speed * k
        Xc_dot = speed * (1.0 + self.rho * k) * fr.tangent
        qd = self.arm.joint_rates(q, Xc_dot - thd * rot90(RYc), thd)
        self._t_last = float(curve_param)
        return q, qd

    # -- simulation ----------------------------------------------------------------------------
    def simulate(
        self,
        q0,
        qd0,
        controller: Callable[[Measurement], np.ndarray],
        duration: float,
        dt: float = 1e-3,
        substeps: int = 1,
        sensors: ContactSensors | None = None,
    ) -> Simulation:
        """Integrate under a digital controller (zero-order hold) and record the contact.

        Args:
            q0: initial joint angles [3] (rad), consistent with the contact (see :meth:`place`).
            qd0: initial joint rates [3].
            controller: ``controller(measurement) -> U`` [3], called every ``dt``.
            duration: (s).
            dt: control period (s).
            substeps: Runge–Kutta steps per control period.
            sensors: the measurement model (default exact).

        Returns:
            A :class:`Simulation`, stopped early with ``status``, ``reason`` and ``t_stop`` on
            loss of contact, slip, a curvature the effector cannot follow, a singular arm or a
            failed closest-point search.
        """
        q = as_array("q0", q0, (3,)).copy()
        qd = as_array("qd0", qd0, (3,)).copy()
        duration = positive("duration", duration)
        dt = positive("dt", dt)
        if int(substeps) < 1:
            raise InvalidInputError(f"substeps must be ≥ 1, got {substeps}")
        sensors = sensors or ContactSensors()
        n = round(duration / dt)
        h = dt / int(substeps)
        rec: dict[str, list] = {k: [] for k in (
            "t", "q", "qd", "U", "gamma", "lam", "contact", "normal", "curve_param",
            "curvature", "gap", "gap_rate", "slip_rate", "energy", "input_power")}  # fmt: skip
        meas: list[Measurement] = []
        U_prev = np.zeros(3)
        status, reason, t_stop = "ok", "", None
        C = self.arm.input_matrix

        def deriv(y, U):
            s = self.solve(y[:3], y[3:], U)
            return np.concatenate([y[3:], s.qdd])

        for k in range(n + 1):
            t = k * dt
            try:
                self.arm.check_regular(q)
                sol_prev = self.solve(q, qd, U_prev)
                m = sensors.measure(t, q, qd, sol_prev, U_prev)
                U = np.asarray(controller(m), dtype=np.float64).reshape(3)
                if not np.all(np.isfinite(U)):
                    raise InvalidInputError(f"the controller returned non-finite torques {U}")
                sol = self.solve(q, qd, U)
                if k > 0:  # first: a jump of the contact explains any force that follows
                    self._check_path(rec["curve_param"][-1], sol.geometry.curve_param)
                self.check(sol)
            except _Stop as stop:
                status, reason, t_stop = stop.status, f"t = {t:.4g} s: {stop}", t
                break
            except SingularConfigurationError as exc:
                msg = str(exc)
                status = "singular" if msg.startswith("ThreeLinkArm") else (
                    "painleve" if "Painlevé" in msg else "curvature"
                )
                reason, t_stop = f"t = {t:.4g} s: {msg}", t
                break
            except ConvergenceError as exc:
                status, reason, t_stop = "projection", f"t = {t:.4g} s: {exc}", t
                break
            g = sol.geometry
            rec["t"].append(t)
            rec["q"].append(q.copy())
            rec["qd"].append(qd.copy())
            rec["U"].append(U)
            rec["gamma"].append(sol.gamma)
            rec["lam"].append(sol.lam)
            rec["contact"].append(g.point)
            rec["normal"].append(g.normal)
            rec["curve_param"].append(g.curve_param)
            rec["curvature"].append(g.curvature)
            rec["gap"].append(g.gap)
            rec["gap_rate"].append(sol.gap_rate)
            rec["slip_rate"].append(sol.slip_rate)
            rec["energy"].append(float(self.arm.energy(q, qd)))
            rec["input_power"].append(float(qd @ C @ U))
            meas.append(m)
            if k == n:
                break
            # Classical RK4 over the period (the first stage is the solution just checked).
            y = np.concatenate([q, qd])
            try:
                for j in range(int(substeps)):
                    k1 = np.concatenate([y[3:], sol.qdd]) if j == 0 else deriv(y, U)
                    k2 = deriv(y + 0.5 * h * k1, U)
                    k3 = deriv(y + 0.5 * h * k2, U)
                    k4 = deriv(y + h * k3, U)
                    y = y + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
            except SingularConfigurationError as exc:
                status, reason, t_stop = "curvature", f"t = {t:.4g} s: {exc}", t
                break
            except ConvergenceError as exc:
                status, reason, t_stop = "projection", f"t = {t:.4g} s: {exc}", t
                break
            q, qd = y[:3], y[3:]
            U_prev = U
        arr = {k: np.asarray(v, dtype=np.float64) for k, v in rec.items()}
        if arr["t"].size == 0:
            for key, shape in (("q", (0, 3)), ("qd", (0, 3)), ("U", (0, 3)),
                               ("contact", (0, 2)), ("normal", (0, 2))):
                arr[key] = np.zeros(shape)
        return Simulation(
            self.mode, arr["t"], arr["q"], arr["qd"], arr["U"], arr["gamma"], arr["lam"],
            self.mu, arr["contact"], arr["normal"], arr["curve_param"], arr["curvature"],
            arr["gap"], arr["gap_rate"], arr["slip_rate"], arr["energy"], arr["input_power"],
            meas, status, reason, t_stop,
        )  # fmt: skip

    def rolling_slip(self, sim: Simulation) -> np.ndarray:
        """Position-level rolling drift ρ Δθ₃ − Δs − ρ Δφ_U along a run (m).

        Rolling without slip integrates (in the plane) to ρ θ₃ = s + ρ φ_U + const, with s the
        arc length of the contact along U and φ_U the angle of T; the velocity-level
        constraint ψ = 0 is all the solver imposes, so this measures accumulated drift.
        """
        if sim.t.size == 0:
            return np.zeros(0)
        tp = np.unwrap(sim.curve_param) if self.curve.periodic else sim.curve_param
        s = self.curve.arc_length(float(tp[0]), tp)
        T = rot90(sim.normal)
        phi = np.unwrap(np.arctan2(T[:, 1], T[:, 0]))
        th = sim.q[:, 2]
        return self.rho * (th - th[0]) - s - self.rho * (phi - phi[0])
