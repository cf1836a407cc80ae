"""Differential surface models and sequential least squares of the unknown curve (seed 001 §5–6).

Layering: this module imports :mod:`rollrl.reconstruction.least_squares` (the sequential least
squares shared with the quadric fit of the reconstruction layer); :mod:`rollrl.dynamics` as a
whole imports geometry-level code, kinematics-level code and that estimator only, never
planning, envs or training.

Notation (:mod:`rollrl.dynamics.constrained`; seed 001 eqs. 24–34):

- From measured q, q̇, the torques U and the contact force F on the effector, the equations of
  motion give the acceleration q̈ = M⁻¹ (C U − h − G + J_Pᵀ F) (J_P = J_c − ρ J N e₃ᵀ, the
  Jacobian of the effector's contact point: J_Pᵀ F = a_nᵀ γ + a_tᵀ λ).
- First order (eqs. 24–25): the contact does not move along the normal, so the surface
  gradient ∇D ∝ N is normal to the velocity of the disk's centre, Nᵀ J_c q̇ = 0.  With a
  tactile normal N̂ it is measured directly; without one N = ∓J⁻¹(J_c q̇)/|J_c q̇|, with the sign
  that makes the normal force γ = F·N positive.
- Second order, first formulation (eq. 28; the OCR is garbled, rederived): differentiating
  the contact constraint twice and eliminating q̈ by the dynamics gives the Hessian of the
  distance along T, κ_u/(1 + κ_u ρ) = w := −Nᵀ (J̇_c q̇ + J_c q̈)/(Tᵀ J_c q̇)², so
  κ_u = w/(1 − w ρ) (for the implicit surface, κ_u = TᵀHT/|∇D|).  It needs speed: samples
  with |Tᵀ J_c q̇| < ``min_speed`` are flagged invalid.
- Second formulation (eq. 31): the rolling constraint differentiated, ψ̇ = Tᵀ(J̇_c q̇ + J_c q̈)
  − ρ θ̈₃ − κ_u/(1 + κ_u ρ)(Tᵀ J_c q̇)(Nᵀ J_c q̇) = 0 when rolling; its residual checks the
  measured forces (it is the sliding acceleration when gliding).
- A curve linear in unknown parameters β (eq. 32, generalized): D(X) = σ (P(X)ᵀβ − r(X)) with
  known features P [p], r, and σ = ±1 chosen so that D > 0 on the free side.  Each sample
  gives rows linear in β (eq. 33):

      point      P(X_B)ᵀ β = r(X_B)
      normal     Tᵀ ∇P(X_B)ᵀ β = Tᵀ ∇r(X_B)                        (∇D ∥ N)
      curvature  [Tᵀ ∂²P T − κ_u Nᵀ ∇P]ᵀ β = Tᵀ ∂²r T − κ_u Nᵀ ∇r   (TᵀHT = κ_u |∇D|)

  solved by sequential least squares (eq. 34), :class:`SequentialSurfaceEstimator`.  The
  residuals are algebraic (like the quadric fit's); each row type is weighted by 1/σ² of its
  measurement.

Models: :class:`ConicModel` (P = (x², y², xy, x, y), r = 1: an ellipse not through the
origin) and :class:`GraphModel` (y = Σ βᵢ φᵢ(x): :meth:`GraphModel.polynomial`,
:meth:`GraphModel.sine`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from rollrl._validation import as_array, positive
from rollrl.dynamics.arm import ThreeLinkArm
from rollrl.dynamics.constrained import Measurement
from rollrl.dynamics.planar import DiskEffector
from rollrl.errors import InvalidInputError, NonConvexSurfaceError
from rollrl.geometry.planar_curves import Ellipse, GraphCurve, PlanarCurve, rot, rot90
from rollrl.reconstruction.least_squares import RecursiveLeastSquares

__all__ = [
    "ConicModel",
    "CurvatureFilter",
    "DifferentialSurfaceModel",
    "GraphModel",
    "LinearCurveModel",
    "SequentialSurfaceEstimator",
    "SurfaceDifferentials",
]


# -- differential surface models (eqs. 24–31) ------------------------------------------------------
@dataclass(frozen=True)
class SurfaceDifferentials:
    """What the differential surface models give at n samples.

    Attributes:
        point: the contact X_B = X_c − ρN, [n, 2] (m).
        normal: N (the direction of the surface gradient), [n, 2].
        tangent: T = J N, [n, 2].
        curvature: κ_u from eq. 28 (1/m; NaN where not ``valid``).
        speed: Tᵀ J_c q̇ (m/s).
        gamma: γ = F·N (N).
        lam: λ = F·T (N).
        residual: the eq. 31 residual ψ̇ (m/s²): ≈ 0 when rolling.
        valid: [n] bool: speed above ``min_speed`` and an admissible curvature.
    """

    point: np.ndarray
    normal: np.ndarray
    tangent: np.ndarray
    curvature: np.ndarray
    speed: np.ndarray
    gamma: np.ndarray
    lam: np.ndarray
    residual: np.ndarray
    valid: np.ndarray


class DifferentialSurfaceModel:
    """Eqs. 24–31: the surface's normal and curvature at the contact from states and forces.

    Args:
        arm: the arm (its dynamics are known).
        effector: the effector's disk (known).
        min_speed: samples slower than this (m/s) give no curvature (eq. 28 divides by v²).
    """

    def __init__(self, arm: ThreeLinkArm, effector: DiskEffector, min_speed: float = 0.02):
        self.arm = arm
        self.effector = effector
        self.rho = effector.radius
        self.min_speed = positive("min_speed", min_speed)

    def evaluate(self, q, qd, U, force, normal=None) -> SurfaceDifferentials:
        """The differentials at samples q, q̇, U [n, 3], F [n, 2] (and N̂ [n, 2] if measured).

        Args:
            q: joint angles (rad).
            qd: joint rates (rad/s).
            U: joint torques (N m).
            force: the contact force on the effector, world frame (N).
            normal: measured unit normals (tactile); None: from the velocity (eq. 25) and
                the sign of the force.
        """
        q = np.atleast_2d(as_array("q", q, (3,)))
        qd = np.atleast_2d(as_array("qd", qd, (3,)))
        U = np.atleast_2d(as_array("U", U, (3,)))
        F = np.atleast_2d(as_array("force", force, (2,)))
        arm, rho = self.arm, self.rho
        RYc = np.einsum("nij,j->ni", rot(q[:, 2]), self.effector.center)
        Xc = arm.effector_position(q) + RYc
        Jc = arm.jacobian(q)
        Jc[:, :, 2] += rot90(RYc)
        Jc_rate = arm.jacobian_rate(q, qd) - (qd[:, 2] ** 2)[:, None] * RYc
        vc = np.einsum("nij,nj->ni", Jc, qd)
        if normal is None:
            T0 = vc / np.maximum(np.linalg.norm(vc, axis=-1, keepdims=True), 1e-300)
            N = -rot90(T0)  # ⊥ the velocity (eq. 25) ...
            N = N * np.where(np.sum(F * N, axis=-1) >= 0, 1.0, -1.0)[:, None]  # ... γ > 0
        else:
            N = np.atleast_2d(as_array("normal", normal, (2,)))
            N = N / np.linalg.norm(N, axis=-1, keepdims=True)
        T = rot90(N)
        gamma = np.sum(F * N, axis=-1)
        lam = np.sum(F * T, axis=-1)
        # q̈ from the dynamics with the measured contact force (eq. 27).
        JP = Jc.copy()
        JP[:, :, 2] -= rho * rot90(N)
        Q = np.einsum("nij,ni->nj", JP, F)
        qdd = arm.forward_dynamics(q, qd, U, external=Q)
        acc = Jc_rate + np.einsum("nij,nj->ni", Jc, qdd)  # Ẍ_c
        vt = np.sum(T * vc, axis=-1)
        vn = np.sum(N * vc, axis=-1)
        safe = np.where(np.abs(vt) > self.min_speed, vt, np.nan)
        w = -np.sum(N * acc, axis=-1) / safe**2  # κ/(1 + κρ), eq. 28
        den = 1.0 - w * rho
        kappa = np.where(den > 1e-6, w / np.where(den > 1e-6, den, 1.0), np.nan)
        H = np.where(np.isfinite(kappa), kappa / (1.0 + kappa * rho), 0.0)
        residual = np.sum(T * acc, axis=-1) - rho * qdd[:, 2] - H * vt * vn  # eq. 31
        valid = np.isfinite(kappa)
        return SurfaceDifferentials(
            Xc - rho * N, N, T, kappa, vt, gamma, lam, residual, valid
        )

    def from_measurements(self, measurements: Sequence[Measurement],
                          use_normal: bool = True) -> SurfaceDifferentials:
        """:meth:`evaluate` over a list of :class:`Measurement` (their U and force)."""
        if len(measurements) == 0:
            raise InvalidInputError("from_measurements: no measurements")
        ms = measurements
        return self.evaluate(
            np.array([m.q for m in ms]), np.array([m.qd for m in ms]), np.array([m.U for m in ms]),
            np.array([m.force for m in ms]),
            np.array([m.normal for m in ms]) if use_normal else None,
        )  # fmt: skip


class CurvatureFilter:
    """A running curvature estimate for the controller: eq. 28, low-pass filtered.

    Calling it with a :class:`Measurement` evaluates the differential model on that sample and
    updates κ̂ ← κ̂ + (Δt/τ)(κ − κ̂) (first order, time constant τ), skipping invalid samples.

    Args:
        model: the :class:`DifferentialSurfaceModel`.
        time_constant: τ (s).
        initial: κ̂ before the first valid sample (1/m).
    """

    def __init__(self, model: DifferentialSurfaceModel, time_constant: float = 0.1,
                 initial: float = 0.0):
        self.model = model
        self.tau = positive("time_constant", time_constant)
        self.value = float(initial)
        self._t: float | None = None

    def __call__(self, m: Measurement) -> float:
        """Update with measurement m and return κ̂ (1/m)."""
        d = self.model.evaluate(m.q, m.qd, m.U, m.force, m.normal)
        dt = 0.0 if self._t is None else max(m.t - self._t, 0.0)
        self._t = m.t
        if d.valid[0]:
            a = min(dt / self.tau, 1.0)
            self.value += a * (float(d.curvature[0]) - self.value)
        return self.value


# -- curves linear in their parameters (eq. 32) ----------------------------------------------------
@dataclass(frozen=True)
class CurveTerms:
    """P, r and their derivatives at points X [n, 2].

    Shapes: P [n, p], dP [n, p, 2], d2P [n, p, 2, 2], r [n], dr [n, 2], d2r [n, 2, 2].
    """

    P: np.ndarray
    dP: np.ndarray
    d2P: np.ndarray
    r: np.ndarray
    dr: np.ndarray
    d2r: np.ndarray


class LinearCurveModel(ABC):
    """D(X) = σ (P(X)ᵀβ − r(X)) (module doc).

    Attributes:
        n_params: p.
        names: the parameters' names.
        sign: σ = ±1 (D > 0 on the free side).
    """

    n_params: int
    names: tuple[str, ...]
    sign: int

    @abstractmethod
    def terms(self, X) -> CurveTerms:
        """P, r and derivatives at X [n, 2]."""

    @abstractmethod
    def curve(self, beta) -> PlanarCurve:
        """The curve D(X; β) = 0 as a :class:`~rollrl.geometry.planar_curves.PlanarCurve`."""

    def implicit(self, X, beta) -> np.ndarray:
        """D(X; β), [n]."""
        t = self.terms(np.atleast_2d(np.asarray(X, dtype=np.float64)))
        return self.sign * (t.P @ np.asarray(beta, dtype=np.float64) - t.r)

    def rows(self, points, normals=None, curvatures=None) -> dict[str, tuple[np.ndarray,
                                                                               np.ndarray]]:
        """The rows (M, N) of eq. 33, keyed "point", "normal" and "curvature".

        From samples: points X_B [n, 2], normals N [n, 2] and curvatures κ_u [n] (each optional
        but the points).
        """
        X = np.atleast_2d(as_array("points", points, (2,)))
        t = self.terms(X)
        out = {"point": (t.P, t.r)}
        if normals is not None:
            N = np.atleast_2d(as_array("normals", normals, (2,)))
            N = N / np.linalg.norm(N, axis=-1, keepdims=True)
            T = rot90(N)
            out["normal"] = (np.einsum("npk,nk->np", t.dP, T), np.sum(T * t.dr, axis=-1))
            if curvatures is not None:
                k = np.asarray(curvatures, dtype=np.float64).reshape(-1)
                TPT = np.einsum("nk,npkl,nl->np", T, t.d2P, T)
                TrT = np.einsum("nk,nkl,nl->n", T, t.d2r, T)
                NP = np.einsum("npk,nk->np", t.dP, N)
                Nr = np.sum(N * t.dr, axis=-1)
                out["curvature"] = (TPT - k[:, None] * NP, TrT - k * Nr)
        return out


class ConicModel(LinearCurveModel):
    """x²β₀ + y²β₁ + xyβ₂ + xβ₃ + yβ₄ = 1 (an ellipse that does not pass through the origin).

    Args:
        outside: the free side is outside the ellipse (σ = +1 when the origin is inside it).
    """

    n_params = 5
    names = ("x²", "y²", "xy", "x", "y")

    def __init__(self, outside: bool = True):
        self.outside = bool(outside)
        self.sign = 1 if outside else -1

    def terms(self, X) -> CurveTerms:
        """Features of the conic."""
        X = np.atleast_2d(np.asarray(X, dtype=np.float64))
        x, y = X[:, 0], X[:, 1]
        n = X.shape[0]
        one, zero = np.ones(n), np.zeros(n)
        P = np.stack([x * x, y * y, x * y, x, y], -1)
        dP = np.stack([np.stack([2 * x, zero], -1), np.stack([zero, 2 * y], -1),
                       np.stack([y, x], -1), np.stack([one, zero], -1),
                       np.stack([zero, one], -1)], 1)  # fmt: skip
        d2P = np.zeros((n, 5, 2, 2))
        d2P[:, 0, 0, 0] = 2.0
        d2P[:, 1, 1, 1] = 2.0
        d2P[:, 2, 0, 1] = d2P[:, 2, 1, 0] = 1.0
        return CurveTerms(P, dP, d2P, one, np.zeros((n, 2)), np.zeros((n, 2, 2)))

    def ellipse_parameters(self, beta) -> tuple[np.ndarray, float, float, float]:
        """(centre [2], a, b, angle) of the conic β, a ≥ b, the angle that of the a-axis.

        Raises:
            NonConvexSurfaceError: the conic is not an ellipse.
        """
        b = np.asarray(beta, dtype=np.float64)
        A = np.array([[b[0], b[2] / 2], [b[2] / 2, b[1]]])
        lin = b[3:5]
        alpha, V = np.linalg.eigh(A)
        if not alpha[0] > 0:
            raise NonConvexSurfaceError(
                f"the fitted conic is not an ellipse (eigenvalues {alpha.round(4).tolist()} of "
                "its quadratic part): explore a longer stretch of the curve"
            )
        c = -0.5 * np.linalg.solve(A, lin)
        k = 1.0 + c @ A @ c
        axes = np.sqrt(k / alpha)  # the largest first (smallest eigenvalue)
        v = V[:, 0]
        angle = float(np.arctan2(v[1], v[0]))
        angle = (angle + np.pi / 2) % np.pi - np.pi / 2  # an axis has no sign
        return c, float(axes[0]), float(axes[1]), angle

    def curve(self, beta) -> Ellipse:
        """The fitted ellipse."""
        c, a, b, angle = self.ellipse_parameters(beta)
        return Ellipse(a, b, c, angle, outside=self.outside)


class GraphModel(LinearCurveModel):
    """y = Σᵢ βᵢ φᵢ(x), a graph with the free side above (σ = −1) or below.

    Args:
        basis: functions φᵢ(x) with their first and second derivatives, as triples
            (φ, φ′, φ″) of callables on arrays.
        names: the parameters' names.
        free_side: "above" or "below".
        x_range: closest-point search interval of the fitted curve (m).
    """

    def __init__(
        self,
        basis: Sequence[tuple[Callable, Callable, Callable]],
        names: Sequence[str],
        free_side: str = "above",
        x_range=(-1.0, 1.0),
    ):
        if len(basis) < 1 or len(basis) != len(names):
            raise InvalidInputError("GraphModel: one name per basis function, at least one")
        if free_side not in ("above", "below"):
            raise InvalidInputError(f"free_side must be 'above' or 'below', got {free_side!r}")
        self.basis = list(basis)
        self.names = tuple(names)
        self.n_params = len(self.basis)
        self.free_side = free_side
        self.sign = -1 if free_side == "above" else 1
        self.x_range = tuple(float(v) for v in x_range)

    @classmethod
    def polynomial(cls, degree: int, free_side: str = "above", x_range=(-1.0, 1.0)) -> GraphModel:
        """Y = Σ_{i ≤ degree} βᵢ xⁱ."""
        if int(degree) < 0:
            raise InvalidInputError(f"degree must be ≥ 0, got {degree}")
        basis = []
        for i in range(int(degree) + 1):
            basis.append((
                lambda x, i=i: x**i,
                lambda x, i=i: i * x ** (i - 1) if i >= 1 else np.zeros_like(x),
                lambda x, i=i: i * (i - 1) * x ** (i - 2) if i >= 2 else np.zeros_like(x),
            ))  # fmt: skip
        return cls(basis, [f"x^{i}" for i in range(int(degree) + 1)], free_side, x_range)

    @classmethod
    def sine(cls, wavenumber: float, free_side: str = "above", x_range=(-1.0, 1.0)) -> GraphModel:
        """Y = β₀ + β₁ sin(kx) + β₂ cos(kx) (a :class:`~rollrl.geometry.planar_curves.SineBump`)."""
        k = positive("wavenumber", wavenumber)
        basis = [
            (np.ones_like, np.zeros_like, np.zeros_like),
            (lambda x: np.sin(k * x), lambda x: k * np.cos(k * x),
             lambda x: -k * k * np.sin(k * x)),
            (lambda x: np.cos(k * x), lambda x: -k * np.sin(k * x),
             lambda x: -k * k * np.cos(k * x)),
        ]
        return cls(basis, ["1", "sin kx", "cos kx"], free_side, x_range)

    def terms(self, X) -> CurveTerms:
        """Features of the graph: P = φ(x), r = y."""
        X = np.atleast_2d(np.asarray(X, dtype=np.float64))
        x = X[:, 0]
        n = X.shape[0]
        P = np.stack([np.asarray(f(x), dtype=np.float64) * np.ones(n)
                      for f, _, _ in self.basis], -1)
        dP = np.zeros((n, self.n_params, 2))
        d2P = np.zeros((n, self.n_params, 2, 2))
        for i, (_, df, d2f) in enumerate(self.basis):
            dP[:, i, 0] = df(x)
            d2P[:, i, 0, 0] = d2f(x)
        dr = np.zeros((n, 2))
        dr[:, 1] = 1.0
        return CurveTerms(P, dP, d2P, X[:, 1].copy(), dr, np.zeros((n, 2, 2)))

    def curve(self, beta) -> GraphCurve:
        """The fitted graph."""
        b = np.asarray(beta, dtype=np.float64)

        def comb(j):
            return lambda x: sum(bi * fs[j](np.asarray(x, dtype=np.float64)) * np.ones_like(x)
                                 for bi, fs in zip(b, self.basis, strict=True))

        return GraphCurve(comb(0), comb(1), comb(2), self.x_range, self.free_side,
                          f"fitted graph {np.round(b, 5).tolist()}")


# -- sequential least squares (eqs. 32–34) ---------------------------------------------------------
class SequentialSurfaceEstimator:
    """Sequential least squares of a :class:`LinearCurveModel` from contact samples.

    The rows are weighted by 1/σ² of their measurement.  All three residuals are algebraic
    and scale alike with |∇D| (a point off U by ε gives |∇D| ε, a normal turned by ε gives
    about |∇D| ε, a curvature off by ε gives |∇D| ε), so the ratio of the weights is the ratio
    of the measurement variances, whatever the scale of β.  Weighting matters: a normal is
    an errors-in-variables row (its noise enters M), and over-weighted noisy normals bias the
    fit (measured: 0.01 rad normals with unit weights against 0.1 mm points bias an ellipse's
    semi-axes by 0.5 %; weighted by σ they do not).

    Args:
        model: the curve model.
        point_std: σ of the contact points along the normal (m), > 0.
        normal_std: σ of the normals' angle (rad); None: no normal rows.
        curvature_std: σ of the curvatures (1/m); None: no curvature rows.

    Attributes:
        n_samples: samples added so far.
    """

    def __init__(self, model: LinearCurveModel, point_std: float = 1e-3,
                 normal_std: float | None = None, curvature_std: float | None = None):
        self.model = model
        self.weights = {"point": positive("point_std", point_std) ** -2}
        for key, sd in (("normal", normal_std), ("curvature", curvature_std)):
            self.weights[key] = 0.0 if sd is None else positive(f"{key}_std", sd) ** -2
        self.rls = RecursiveLeastSquares(model.n_params, name="SequentialSurfaceEstimator")
        self.n_samples = 0

    def add(self, points, normals=None, curvatures=None) -> None:
        """Add samples: contact points [n, 2], their normals [n, 2] and curvatures [n].

        Samples whose curvature is NaN contribute their point and normal rows only.
        """
        pts = np.atleast_2d(as_array("points", points, (2,)))
        if pts.shape[0] == 0:
            return
        use_k = curvatures is not None and self.weights["curvature"] > 0
        if use_k:
            k = np.asarray(curvatures, dtype=np.float64).reshape(-1)
            good = np.isfinite(k)
            if not good.all():
                self.add(pts[~good], None if normals is None else np.asarray(normals)[~good])
                pts, normals, k = pts[good], np.asarray(normals)[good], k[good]
                if pts.shape[0] == 0:
                    return
        rows = self.model.rows(
            pts, normals if (normals is not None and self.weights["normal"] > 0) or use_k
            else None, k if use_k else None,
        )  # fmt: skip
        for key, (M, Nv) in rows.items():
            w = self.weights[key]
            if w > 0:
                self.rls.add(M, Nv, np.full(M.shape[0], w))
        self.n_samples += pts.shape[0]

    def add_differentials(self, d: SurfaceDifferentials, use_curvature: bool = True) -> None:
        """Add the output of :meth:`DifferentialSurfaceModel.evaluate`."""
        self.add(d.point, d.normal, d.curvature if use_curvature else None)

    def estimate(self) -> np.ndarray:
        """β, [p] (raises InvalidInputError while the rows do not determine it)."""
        return self.rls.solution()

    def covariance(self) -> np.ndarray:
        """(MᵀWM)⁻¹, [p, p]."""
        return self.rls.covariance()

    def curve(self) -> PlanarCurve:
        """The current estimate as a curve."""
        return self.model.curve(self.estimate())
