"""The continuation (path-lifting) planner of Sussmann & Chitour (docs/design.md §3.8, seed 000 §5).

Notation: λ ∈ R^P control coefficients; r(λ) ∈ R^k the goal residual of the endpoint
(:mod:`rollrl.planning.goals`); J = ∂r/∂λ; G the Gram matrix of the basis on the execution grid,
λᵀGλ = ∫|u|² dt (the control energy).  From a guess λ₀ with residual r₀ the path
γ(s) = (1 − s) r₀, s ∈ [0, 1], is lifted by the path-lifting equation

    dλ/ds = −J⁺ r₀,      J⁺ = G⁻¹Jᵀ(JG⁻¹Jᵀ)⁻¹ (the energy-minimal right inverse, J dE* (dE dE*)⁻¹),

integrated by an Euler predictor and Newton correctors on r(λ) = (1 − s) r₀ with step-size
control (halve Δs when the corrector fails, grow it when it converges quickly).  Where J loses
rank (abnormal extremals; e.g. λ = 0 for the plate–ball, whose first-order reachable
rotations are only horizontal) λ receives a random perturbation, the seed's remedy; where J is
ill-conditioned the steps are damped (Levenberg–Marquardt, Jᵀ(JJᵀ + μ²I)⁻¹).  A final Newton
refinement drives |r| below the tolerance, then null-space steps −(I − J⁺J)λ lower the energy
(shorter plate paths) while Newton keeps r = 0.  Success is decided by a fresh rollout.

Force feasibility (optional, ``grasp``): the quasi-static plate forces along the predicted
trajectory are checked against the friction cone (:mod:`rollrl.planning.feasibility`) and
reported in ``plan.diagnostics`` (``friction_margin`` = min over the plan of μ − tangential/normal,
``friction_ratio_max``, ``friction_feasible``, ...); with ``grasp.enforce`` a converged path whose
margin is negative is rejected and the path restarted from a new guess, and a plan that stays
infeasible is returned with ``success = False``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from rollrl._validation import as_array
from rollrl.dynamics.plates_forces import GraspSpec, friction_report
from rollrl.errors import InvalidInputError, RollrlError
from rollrl.planning.endpoint import EndpointMap
from rollrl.planning.plan import Plan


@dataclass(frozen=True)
class ContinuationConfig:
    """Settings of :class:`ContinuationPlanner`."""

    tol: float = 1e-6
    """Success when |r| < tol at the endpoint (rad for orientation goals)."""
    ds_initial: float = 0.5
    """First continuation step in s ∈ [0, 1]."""
    ds_min: float = 1e-3
    """Give up ("step size underflow") below this step."""
    corrector_iters: int = 4
    """Newton corrections per continuation step before the step is refused."""
    newton_iters: int = 20
    """Final Newton iterations."""
    rank_tol: float = 1e-7
    """J is rank-deficient when σ_min/σ_max < rank_tol: perturb λ randomly."""
    damping_cond: float = 1e5
    """Damp the steps (Levenberg–Marquardt) when σ_max/σ_min exceeds this."""
    control_scale: float = 0.05
    """Typical control magnitude (plate speed, m/s) for the initial guess and perturbations."""
    init_scale: float = 1.0
    """Initial guess λ₀ ~ N(0, (init_scale·control_scale)²) unless one is given."""
    max_perturbations: int = 10
    """Random perturbations allowed before failing as rank-deficient."""
    energy_iters: int = 6
    """Null-space energy-reduction steps after convergence (0 to skip)."""
    max_jacobians: int = 600
    """Budget of Jacobian evaluations in all."""
    attempt_jacobians: int = 150
    """Budget of one path attempt: a path that has not converged by then is restarted."""
    perturb: bool = True
    """Apply the randomized remedy at rank-deficient Jacobians."""
    restarts: int = 3
    """Restart the path from a new random guess this many times when it fails."""

    def __post_init__(self):
        for name in ("tol", "ds_initial", "ds_min", "rank_tol", "damping_cond", "control_scale"):
            if not getattr(self, name) > 0:
                raise InvalidInputError(
                    f"ContinuationConfig.{name} must be > 0, got {getattr(self, name)}"
                )
        if int(self.restarts) < 0:
            raise InvalidInputError(f"ContinuationConfig.restarts must be ≥ 0, got {self.restarts}")
        for name in ("corrector_iters", "newton_iters", "max_jacobians", "attempt_jacobians"):
            if int(getattr(self, name)) < 1:
                raise InvalidInputError(
                    f"ContinuationConfig.{name} must be ≥ 1, got {getattr(self, name)}"
                )


class _Budget(RollrlError):
    """Internal: the Jacobian budget ran out."""


class ContinuationPlanner:
    """Plans controls that bring a driftless system from x₀ to a goal by path lifting.

    Args:
        endpoint_map: the system, basis and execution grid.
        config: tolerances and step control.
        seed: seed of the random initial guess and perturbations (plans are reproducible).
        grasp: optional grasp force, friction and weight: report (and, with
            ``grasp.enforce``, enforce) the friction cone along the plan (module doc).
    """

    name = "continuation"

    def __init__(
        self,
        endpoint_map: EndpointMap,
        config: ContinuationConfig | None = None,
        seed: int = 0,
        grasp: GraspSpec | None = None,
    ):
        self.emap = endpoint_map
        self.config = config or ContinuationConfig()
        self.seed = seed
        if grasp is not None and not (
            hasattr(endpoint_map.system, "contacts") or hasattr(endpoint_map.system, "radius")
        ):
            raise InvalidInputError(
                f"grasp: the friction check needs a plates model, got "
                f"{type(endpoint_map.system).__name__}"
            )
        self.grasp = grasp
        phi = endpoint_map._phi
        m = endpoint_map.basis.n_inputs
        gram = endpoint_map.dt * (phi.T @ phi)  # ∫ φ_i φ_j dt on the grid
        self._gram = np.kron(np.eye(m), gram)  # input-major layout
        self._L = np.linalg.cholesky(self._gram + 1e-12 * np.eye(self._gram.shape[0]))
        self._Linv_T = np.linalg.inv(self._L).T  # λ = L⁻ᵀ z maps unit z to unit energy
        # Energy norm of a control of typical size held over the horizon: trust-region scale.
        self._unit_energy = self.config.control_scale * np.sqrt(endpoint_map.basis.horizon)

    def with_endpoint_map(self, endpoint_map: EndpointMap) -> ContinuationPlanner:
        """The same planner (config, seed) on another endpoint map (e.g. a shorter horizon)."""
        return type(self)(endpoint_map, self.config, self.seed, self.grasp)

    # -- linear algebra --------------------------------------------------------------------
    def _solve(self, J: np.ndarray, e: np.ndarray) -> tuple[np.ndarray, float]:
        """Energy-minimal δ with J δ = e (damped when ill-conditioned); also cond(J L⁻ᵀ)."""
        Jt = J @ self._Linv_T
        U, s, Vt = np.linalg.svd(Jt, full_matrices=False)
        cond = s[0] / s[-1] if s[-1] > 0 else np.inf
        if cond > self.config.damping_cond:
            mu = s[0] / np.sqrt(self.config.damping_cond)
            inv = s / (s * s + mu * mu)
        else:
            inv = 1.0 / s
        z = Vt.T @ (inv * (U.T @ e))
        return self._Linv_T @ z, cond

    # -- the planner --------------------------------------------------------------------------
    def plan(self, x0, goal, lam0: np.ndarray | None = None) -> Plan:
        """Plan from state x₀ ([S] or [1, S]) to ``goal``.

        Args:
            x0: initial state.
            goal: an :class:`~rollrl.planning.goals.OrientationGoal` or
                :class:`~rollrl.planning.goals.OrientationContactGoal`.
            lam0: initial guess [P]; default a small random one (seeded).

        Returns:
            A :class:`Plan`; ``success`` is False with a ``reason`` when the planner fails
            (rank-deficient, step size underflow, Newton did not converge, budget exhausted).
        """
        t_start = time.perf_counter()
        cfg = self.config
        emap = self.emap
        x0 = emap.system.check_state(x0, "x0")
        if x0.shape[0] != 1:
            raise InvalidInputError(f"x0 must be a single state, got a batch of {x0.shape[0]}")
        rng = np.random.default_rng(self.seed)
        P = emap.basis.n_coefficients
        if lam0 is None:
            lam = rng.standard_normal(P) * cfg.init_scale * cfg.control_scale
        else:
            lam = as_array("lam0", lam0, (P,)).copy()
        stats = {
            "iterations": 0,
            "jacobian_evals": 0,
            "cond_max": 1.0,
            "perturbations": 0,
            "path_steps": 0,
        }

        last = {"lam": None}  # the last Jacobian's λ and its (r, J, ratio)

        def jac(lam_):
            # The refinement starts where the path ended, whose Jacobian the corrector has.
            if last["lam"] is not None and np.array_equal(lam_, last["lam"]):
                return last["value"]
            if stats["jacobian_evals"] >= cfg.max_jacobians:
                raise _Budget(f"budget of {cfg.max_jacobians} Jacobian evaluations exhausted")
            if stats["jacobian_evals"] - attempt_start[0] >= cfg.attempt_jacobians:
                raise _Failure(
                    f"path attempt exceeded {cfg.attempt_jacobians} Jacobian evaluations"
                )
            stats["jacobian_evals"] += 1
            r_, J_ = emap.residual_and_jacobian(x0, lam_, goal)
            s_ = np.linalg.svd(J_ @ self._Linv_T, compute_uv=False)
            last.update(lam=np.array(lam_, copy=True),
                        value=(r_, J_, s_[-1] / s_[0] if s_[0] > 0 else 0.0))
            return last["value"]

        def regularize(lam_):
            """Perturb λ until J has full rank (the randomized remedy)."""
            r_, J_, ratio = jac(lam_)
            while ratio < cfg.rank_tol:
                if not cfg.perturb or stats["perturbations"] >= cfg.max_perturbations:
                    raise _Failure(
                        f"rank-deficient Jacobian (σ_min/σ_max = {ratio:.2e} < {cfg.rank_tol:g})"
                        + ("" if cfg.perturb else "; the randomized remedy is off")
                    )
                stats["perturbations"] += 1
                lam_ = lam_ + rng.standard_normal(P) * cfg.init_scale * cfg.control_scale
                r_, J_, ratio = jac(lam_)
            return lam_, r_, J_

        def lift(lam):
            """Path lifting from λ to r = 0, then refinement; raises _Failure on failure."""
            lam, r0, J = regularize(lam)
            s, ds = 0.0, cfg.ds_initial
            while s < 1.0:
                s_new = min(1.0, s + ds)
                tangent, cond = self._solve(J, -r0)
                stats["cond_max"] = max(stats["cond_max"], cond)
                # Predictor inside the trust region: shrink Δs rather than leap.
                radius = 2.0 * np.sqrt(lam @ self._gram @ lam) + self._unit_energy
                reach = np.sqrt(tangent @ self._gram @ tangent) * (s_new - s)
                if reach > radius:
                    s_new = s + (s_new - s) * radius / reach
                trial = lam + (s_new - s) * tangent
                target = (1.0 - s_new) * r0
                tol_c = max(cfg.tol, 1e-2 * np.linalg.norm(r0) * (s_new - s))
                ok = False
                for _ in range(cfg.corrector_iters):
                    r_t, J_t, ratio = jac(trial)
                    e = r_t - target
                    if np.linalg.norm(e) < tol_c and ratio >= cfg.rank_tol:
                        ok = True
                        break
                    trial = trial + self._step(J_t, -e, trial, stats)
                if ok:
                    lam, J = trial, J_t
                    s = s_new
                    stats["path_steps"] += 1
                    ds = min(1.0, ds * 2.0)
                else:
                    ds *= 0.5
                    if ds < cfg.ds_min:
                        raise _Failure(f"step size underflow at s = {s:.4f} (Δs < {cfg.ds_min:g})")
                    if ratio < cfg.rank_tol:
                        lam, r0_new, J = regularize(lam)
                        # Re-anchor the path at the perturbed point.
                        r0 = r0_new / max(1.0 - s, 1e-12)
            # Final Newton refinement, with null-space steps that lower the energy.
            return self._refine(goal, lam, jac, stats)

        reason = "converged"
        stats["restarts"] = 0
        attempt_start = [0]
        while True:
            attempt_start[0] = stats["jacobian_evals"]
            try:
                lam = lift(lam)
                if self.grasp is not None and self.grasp.enforce:
                    fr = friction_report(emap.system, emap.trajectory(x0, lam[None])[:, 0],
                                         self.grasp)
                    if not fr.feasible:
                        raise _Failure(_friction_reason(fr, emap.dt))
                reason = "converged"
                break
            except _Budget as exc:
                reason = str(exc)
                break
            except _Failure as exc:
                reason = str(exc)
                if stats["restarts"] >= cfg.restarts:
                    break
                # Restart the path from a fresh random guess (another seeded draw).
                stats["restarts"] += 1
                lam = rng.standard_normal(P) * cfg.init_scale * cfg.control_scale
        # Decide success on a fresh rollout of what will be executed.
        traj = emap.trajectory(x0, lam[None])[:, 0]
        errors = {k: float(v[0]) for k, v in goal.errors(emap.system, traj[-1:]).items()}
        res = float(np.linalg.norm(goal.residual(emap.system, traj[-1:])[0]))
        success = reason == "converged" and res < cfg.tol
        if reason == "converged" and not success:
            reason = f"final residual {res:.3g} ≥ tol {cfg.tol:g}"
        controls = emap.grid_controls(lam[None])[:, 0]
        if self.grasp is not None:
            fr = friction_report(emap.system, traj, self.grasp)
            stats.update(fr.summary())
            if self.grasp.enforce and success and not fr.feasible:
                success, reason = False, _friction_reason(fr, emap.dt)
        stats.update(
            wall_time=time.perf_counter() - t_start,
            plate_travel=float(np.sum(np.linalg.norm(controls[:, :2], axis=-1)) * emap.dt),
            residual=res,
        )
        return Plan(success, reason, lam, controls, emap.dt, traj, errors, stats,
                    emap.executed_substeps())

    def _step(self, J: np.ndarray, e: np.ndarray, lam: np.ndarray, stats) -> np.ndarray:
        """Energy-minimal Newton step for J δ = e inside a trust region ‖δ‖_G ≤ Δ."""
        delta, cond = self._solve(J, e)
        stats["cond_max"] = max(stats["cond_max"], cond)
        stats["iterations"] += 1
        radius = 2.0 * np.sqrt(lam @ self._gram @ lam) + self._unit_energy
        size = np.sqrt(delta @ self._gram @ delta)
        return delta if size <= radius else delta * (radius / size)

    def _refine(self, goal, lam, jac, stats) -> np.ndarray:
        """Newton to |r| < tol/10, then energy-lowering null-space steps.

        The steps −½(I − J⁺J)λ lower λᵀGλ while Newton keeps r → 0.  Returns the lowest-energy
        converged λ seen, so the energy steps never cost success.
        """
        cfg = self.config
        energy_left = cfg.energy_iters
        best, best_energy = None, np.inf
        r = None
        for _ in range(cfg.newton_iters + cfg.energy_iters):
            r, J, _ = jac(lam)
            energy = lam @ self._gram @ lam
            if np.linalg.norm(r) < 0.1 * cfg.tol:
                if energy >= 0.99 * best_energy:
                    energy_left = 0  # no more progress in energy
                if energy < best_energy:
                    best, best_energy = lam, energy
                if energy_left == 0:
                    return best
            delta = self._step(J, -r, lam, stats)
            if best is not None and energy_left > 0:
                Jt = J @ self._Linv_T
                z = self._L.T @ lam
                z_null = z - np.linalg.pinv(Jt) @ (Jt @ z)
                delta = delta - 0.5 * (self._Linv_T @ z_null)
                energy_left -= 1
            lam = lam + delta
        if best is not None:
            return best
        raise _Failure(
            f"Newton did not converge (|r| = {np.linalg.norm(r):.3g} after "
            f"{cfg.newton_iters} iterations)"
        )


class _Failure(RollrlError):
    """Internal: a diagnosed planner failure (becomes Plan.reason)."""


def _friction_reason(fr, dt: float) -> str:
    k = fr.worst_step
    return (
        f"friction cone violated: tangential/normal = {fr.mu - fr.min_margin:.3g} > μ = "
        f"{fr.mu:g} at t = {k * dt:.3g} s (step {k})"
    )
