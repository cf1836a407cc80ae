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
``friction_ratio_max``, ``friction_feasible``, ...).  With ``grasp.enforce`` a converged path whose
margin is negative is first *repaired*: Gauss–Newton steps on the excess ratios
e = max(0, ρ/μ − ``friction_target``) at the trajectory's samples (and, with ``max_speed``, the
excess grid speeds |u|/max_speed − ``friction_target``, linear in λ), taken in the null space of
the goal's Jacobian (δ = J⁺(−r) + N w, w = −(BᵀB + τ²I)⁻¹Bᵀ(e + A J⁺(−r)), B = A N, A = ∂ρ/∂λ by
the same forward differences as J, all in the energy metric), so the goal stays reached while the
path moves inside the cone; a step is kept only where ½|e|² drops (τ grows otherwise).  A plan
the repair does not bring inside is restarted from a new guess; when no attempt gets inside, the
converged plan least outside (smallest ½|e|²) is returned with ``success = False``.  The repair
is written here because no optimization library offers a null-space Gauss–Newton on a rollout
whose Jacobian is shared with the goal's; scipy's SLSQP would take each constraint gradient by
its own differences.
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
    friction_iters: int = 12
    """With ``grasp.enforce``: Gauss–Newton steps that push a converged plan leaving the
    friction cone back inside it, keeping r = 0 (module doc), before a restart.  0: no repair,
    restart at once, and when every attempt fails return the last one's plan (the planner
    before the repair)."""
    friction_target: float = 0.95
    """The repair aims at ratios ≤ friction_target·μ (a margin for the ratio between the
    trajectory's samples) and speeds ≤ friction_target·max_speed; it accepts ≤ μ, ≤ max_speed."""
    max_speed: float | None = None
    """The plates' speed bound (m/s per input) that the friction repair keeps the grid controls
    within (the envs clip their actions there; None: no bound)."""

    def __post_init__(self):
        for name in ("tol", "ds_initial", "ds_min", "rank_tol", "damping_cond", "control_scale"):
            if not getattr(self, name) > 0:
                raise InvalidInputError(
                    f"ContinuationConfig.{name} must be > 0, got {getattr(self, name)}"
                )
        if int(self.restarts) < 0:
            raise InvalidInputError(f"ContinuationConfig.restarts must be ≥ 0, got {self.restarts}")
        if int(self.friction_iters) < 0:
            raise InvalidInputError(
                f"ContinuationConfig.friction_iters must be ≥ 0, got {self.friction_iters}")
        if self.max_speed is not None and not self.max_speed > 0:
            raise InvalidInputError(
                f"ContinuationConfig.max_speed must be None or > 0, got {self.max_speed}")
        if not 0 < self.friction_target <= 1:
            raise InvalidInputError(
                f"ContinuationConfig.friction_target must be in (0, 1], got "
                f"{self.friction_target}")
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
            "friction_steps": 0,
        }

        last = {"lam": None}  # the last Jacobian's λ and its (r, J, ratio)

        def jac(lam_):
            # The refinement starts where the path ended, whose Jacobian the corrector has.
            if last["lam"] is not None and np.array_equal(lam_, last["lam"]):
                return last["value"]
            self._spend(stats, attempt_start[0])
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
        least = [np.inf, None, ""]  # the converged plan least outside the cone, and its reason
        while True:
            attempt_start[0] = stats["jacobian_evals"]
            try:
                lam = lift(lam)
                if self.grasp is not None and self.grasp.enforce:
                    fr = friction_report(emap.system, emap.trajectory(x0, lam[None])[:, 0],
                                         self.grasp)
                    if not fr.feasible and cfg.friction_iters == 0:  # restart at once
                        raise _Failure(_friction_reason(fr, emap.dt))
                    if not fr.feasible:
                        lam = self._repair(x0, goal, lam, fr, stats, attempt_start[0])
                reason = "converged"
                break
            except _Budget as exc:
                reason = str(exc)
                if least[1] is not None:
                    lam = least[1]
                break
            except _Failure as exc:
                reason = str(exc)
                if exc.lam is not None and exc.ratio < least[0]:
                    least[:] = [exc.ratio, exc.lam, str(exc)]
                if stats["restarts"] >= cfg.restarts:
                    if least[1] is not None:  # every attempt left the cone: the least outside
                        lam = least[1]
                        reason = (f"{least[2]} (the least outside of {stats['restarts'] + 1} "
                                  f"attempts)")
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


    def _repair(self, x0, goal, lam, fr, stats, attempt_start: int) -> np.ndarray:
        """Move a converged λ inside the friction cone, keeping r = 0 (module doc).

        With ``max_speed`` the grid controls' excess speeds |u| > target·max_speed are rows of
        the same least squares (u is linear in λ), so a repaired plan is one the plates can
        run.  Each step costs one batched trajectory of P + 1 rows (counted as a Jacobian),
        and each trial its Newton corrections and one trajectory row.  Returns a λ inside the
        cone (and the speed bound) with |r| < tol/10; raises _Failure with the least-outside
        λ seen when ``friction_iters`` steps do not get there.
        """
        cfg, emap, system, grasp = self.config, self.emap, self.emap.system, self.grasp
        target, vmax = cfg.friction_target, cfg.max_speed
        P = lam.shape[0]
        D = np.kron(np.eye(emap.basis.n_inputs), emap._phi)  # grid controls u = D λ (input-major)

        def ratios(states):  # [n + 1, B, S] -> [B, 2 (n + 1)] (top and bottom per sample)
            _, B, S = states.shape
            rep = friction_report(system, states.transpose(1, 0, 2).reshape(-1, S), grasp)
            rho = np.stack([rep.ratio_top, rep.ratio_bot], axis=-1).reshape(B, -1)
            normal = np.stack([rep.normal_top, rep.normal_bot], axis=-1).reshape(B, -1)
            return np.where(normal > 0, rho, np.inf)

        def outside(rho, lam_):  # the merit ½|e|²: excess ratios over target·μ, in units of
            out = np.maximum(rho / grasp.mu - target, 0.0)  # μ, and excess speeds over
            if vmax is not None:  # target·max_speed, in units of max_speed
                out = np.concatenate([out, np.maximum(np.abs(D @ lam_) / vmax - target, 0.0)])
            return 0.5 * float(out @ out)

        def inside(rho, lam_):
            return rho.max() <= grasp.mu and (vmax is None or np.abs(D @ lam_).max() <= vmax)

        best, worst = np.inf, fr.mu - fr.min_margin
        for _ in range(cfg.friction_iters):
            try:
                self._spend(stats, attempt_start)
            except _Failure:  # the attempt's budget: fail with the least-outside λ below
                break
            stats["friction_steps"] += 1
            h = emap.fd_step * max(1.0, float(np.abs(lam).max()))
            states = emap.trajectory(x0, np.vstack([lam, lam + h * np.eye(P)]))
            rho = ratios(states)
            if not np.all(np.isfinite(rho)):
                break  # a normal force lost within the differences: no linear model here
            if inside(rho[0], lam):
                return lam  # _correct keeps |r| < tol/10
            res = goal.residual(system, states[-1])
            r, J = res[0], (res[1:] - res[0]).T / h
            active = rho[0] / grasp.mu > target  # rows of the least squares, in units of μ
            A = (rho[1:, active] - rho[0, active]).T / (h * grasp.mu)
            e = rho[0, active] / grasp.mu - target
            if vmax is not None:
                u = D @ lam
                fast = np.abs(u) / vmax > target
                A = np.vstack([A, np.sign(u[fast])[:, None] * D[fast] / vmax])
                e = np.concatenate([e, np.abs(u[fast]) / vmax - target])
            Jt, At = J @ self._Linv_T, A @ self._Linv_T
            U, s, Vt = np.linalg.svd(Jt)
            k = int(np.sum(s > s[0] * cfg.rank_tol)) if s.size and s[0] > 0 else 0
            dz_r = Vt[:k].T @ ((U.T @ -r)[:k] / s[:k])
            N = Vt[k:].T  # the goal's null space, orthonormal in z
            Bm = At @ N
            rhs = e + At @ dz_r
            tau = max(1e-3 * (np.linalg.norm(Bm, 2) if Bm.size else 1.0), 1e-12)
            now, accepted = outside(rho[0], lam), False
            best = min(best, now)
            for _trial in range(6):
                w = -np.linalg.solve(Bm.T @ Bm + tau * tau * np.eye(N.shape[1]), Bm.T @ rhs)
                delta = self._Linv_T @ (dz_r + N @ w)
                size = np.sqrt(delta @ self._gram @ delta)
                radius = 2.0 * np.sqrt(lam @ self._gram @ lam) + self._unit_energy
                if size > radius:
                    delta = delta * (radius / size)
                trial = self._correct(x0, goal, lam + delta, stats)
                if trial is not None:
                    rho_t = ratios(emap.trajectory(x0, trial[None]))[0]
                    if outside(rho_t, trial) < now:
                        lam, best, worst, accepted = trial, outside(rho_t, trial), rho_t.max(), True
                        break
                tau *= 4.0
            if not accepted:
                break
        speed = "" if vmax is None else (f", |u| ≤ {float(np.abs(D @ lam).max()):.3g} m/s "
                                         f"(bound {vmax:g})")
        raise _Failure(
            f"friction cone violated: tangential/normal = {worst:.3g} > μ = {grasp.mu:g}{speed} "
            f"after {stats['friction_steps']} repair steps", lam=lam, ratio=best)

    def _spend(self, stats, attempt_start: int) -> None:
        """Count one Jacobian-sized rollout against the plan's and the attempt's budgets.

        Raises:
            _Budget: the plan's ``max_jacobians`` are spent.
            _Failure: this attempt's ``attempt_jacobians`` are.
        """
        cfg = self.config
        if stats["jacobian_evals"] >= cfg.max_jacobians:
            raise _Budget(f"budget of {cfg.max_jacobians} Jacobian evaluations exhausted")
        if stats["jacobian_evals"] - attempt_start >= cfg.attempt_jacobians:
            raise _Failure(f"path attempt exceeded {cfg.attempt_jacobians} Jacobian evaluations")
        stats["jacobian_evals"] += 1

    def _correct(self, x0, goal, lam, stats, iters: int = 3) -> np.ndarray | None:
        """Newton steps back to |r| < tol/10 from λ (None if ``iters`` do not get there)."""
        for _ in range(iters + 1):
            if stats["jacobian_evals"] >= self.config.max_jacobians:
                return None
            stats["jacobian_evals"] += 1
            r, J = self.emap.residual_and_jacobian(x0, lam, goal)
            if np.linalg.norm(r) < 0.1 * self.config.tol:
                return lam
            lam = lam + self._step(J, -r, lam, stats)
        return None


class _Failure(RollrlError):
    """Internal: a diagnosed planner failure (becomes Plan.reason).

    A friction failure carries its converged λ and how far outside the cone (and the speed
    bound) it is (``lam``, ``ratio``: the repair's merit): when every attempt fails, the plan
    returned is the one least outside.
    """

    def __init__(self, message: str, lam: np.ndarray | None = None, ratio: float = np.inf):
        super().__init__(message)
        self.lam, self.ratio = lam, ratio


def _friction_reason(fr, dt: float) -> str:
    k = fr.worst_step
    return (
        f"friction cone violated: tangential/normal = {fr.mu - fr.min_margin:.3g} > μ = "
        f"{fr.mu:g} at t = {k * dt:.3g} s (step {k})"
    )
