"""Flatness planning for the non-spinning ball between parallel plates (seed 002, Prop. 7).

Notation (Kiss; :mod:`rollrl.kinematics.kiss`): the ball's orientation in roll–pitch–yaw
angles R = R_z(φ) R_y(θ) R_x(ψ), world angular velocity (2.18)
ω = (ψ̇ cφ cθ − θ̇ sφ, ψ̇ sφ cθ + θ̇ cφ, φ̇ − ψ̇ sθ); between plates the centre moves at v/2 and
ω = (−v_y, v_x, 0)/(2r) (v: upper-plate velocity).  Non-spinning (ω_z = 0) gives

    ψ̇ = φ̇ / sin θ,    v_x = a sin φ + b cos φ,   v_y = −a cos φ + b sin φ,
    with a = 2r φ̇ / tan θ and b = 2r θ̇,     ẋ = v_x / 2,   ẏ = v_y / 2.

So Y = (φ, θ) is a partially flat output: any smooth (φ(t), θ(t)) determines the controls, and
ψ, x, y are integrals of it (Liouvillian).  The planner writes
φ(s) = φ₀ + Δφ s + Σ_k a_k sin kπs, θ(s) = θ₀ + Δθ s + Σ_k b_k sin kπs (s = t/T), which meets
the boundary conditions on φ and θ by construction, and solves for the few coefficients (a, b)
that make the integrals hit ψ(T) (and x(T), y(T) for contact goals): a minimum-norm Newton
iteration on 1 or 3 equations, with the integrals by Simpson quadrature.

The chart is singular where sin θ = 0 (ψ̇ undefined) and cos θ = 0; the planner re-expresses the
orientation in a rotated body frame R' = R Q (which leaves the kinematics unchanged: ω is a world
quantity) chosen so that θ' stays inside (0, π/2) or (−π/2, 0) at both ends, and fails with a
reason if the planned path leaves the safe band.  The plan is executed piecewise-constant on the
endpoint map's grid, so its error is the discretization of the continuous flat trajectory.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.integrate import cumulative_simpson

from rollrl.errors import InvalidInputError
from rollrl.geometry.planar_curves import wrap_angle
from rollrl.geometry.so3 import random_rotations
from rollrl.kinematics.kiss import matrix_to_rpy
from rollrl.kinematics.plates import PlateBall
from rollrl.planning.endpoint import EndpointMap
from rollrl.planning.goals import OrientationContactGoal
from rollrl.planning.plan import Plan


class FlatnessPlanner:
    """Plans the plate–ball by its partially flat output (φ, θ) (Kiss, Prop. 7).

    Args:
        endpoint_map: a map over :class:`~rollrl.kinematics.plates.PlateBall` (fixed lower
            plate); its grid is where the plan is executed.
        harmonics: K sine terms per flat output (2K unknowns).
        margin: the path must keep |sin θ'| and |cos θ'| above this.
        tol: success when |r| < tol at the executed endpoint.
        n_quad: quadrature points of the integrals.
        seed: seed of the candidate body-frame rotations Q.
    """

    name = "flatness"

    def __init__(
        self,
        endpoint_map: EndpointMap,
        harmonics: int = 2,
        margin: float = 0.05,
        tol: float = 1e-6,
        n_quad: int = 2001,
        seed: int = 0,
    ):
        sys = endpoint_map.system
        if not isinstance(sys, PlateBall) or sys.moving_lower:
            raise InvalidInputError(
                "FlatnessPlanner needs a PlateBall with a fixed lower plate, got "
                f"{type(sys).__name__}"
            )
        self.emap = endpoint_map
        self.radius = sys.radius
        self.K = int(harmonics)
        self.margin = float(margin)
        self.tol = float(tol)
        self.n_quad = int(n_quad) | 1
        self.seed = seed
        self._frames = np.concatenate(
            [np.eye(3)[None], random_rotations(63, np.random.default_rng(seed))]
        )

    def with_endpoint_map(self, endpoint_map: EndpointMap) -> FlatnessPlanner:
        """The same planner on another endpoint map."""
        return type(self)(endpoint_map, self.K, self.margin, self.tol, self.n_quad, self.seed)

    # -- the flat trajectory ---------------------------------------------------------------
    def _flat(self, s, ends, coef):
        """φ, θ and their s-derivatives at s [n] for coefficient batches coef [B, 2K]."""
        k = np.arange(1, self.K + 1)
        S, C = np.sin(np.pi * np.outer(s, k)), np.cos(np.pi * np.outer(s, k)) * (np.pi * k)
        (phi0, phiT), (th0, thT) = ends
        a, b = coef[:, : self.K], coef[:, self.K :]
        phi = phi0 + (phiT - phi0) * s + a @ S.T
        th = th0 + (thT - th0) * s + b @ S.T
        dphi = (phiT - phi0) + a @ C.T
        dth = (thT - th0) + b @ C.T
        return phi, th, dphi, dth

    def _controls(self, s, ends, coef, T):
        """Plate velocity (v_x, v_y) [B, n, 2] and ψ̇·T [B, n] along the flat path."""
        phi, th, dphi, dth = self._flat(s, ends, coef)
        a = 2 * self.radius * (dphi / T) / np.tan(th)
        b = 2 * self.radius * (dth / T)
        v = np.stack([a * np.sin(phi) + b * np.cos(phi), -a * np.cos(phi) + b * np.sin(phi)], -1)
        return v, dphi / np.sin(th), th

    def _integrals(self, ends, coef, T):
        """(ψ(T) − ψ₀, Δx, Δy) [B, 3] by Simpson quadrature, and min margin along the path [B]."""
        s = np.linspace(0.0, 1.0, self.n_quad)
        v, psi_rate, th = self._controls(s, ends, coef, T)
        dpsi = cumulative_simpson(psi_rate, x=s, axis=-1)[:, -1]
        dxy = cumulative_simpson(v * T / 2, x=s, axis=1)[:, -1, :]
        margin = np.minimum(np.abs(np.sin(th)), np.abs(np.cos(th))).min(axis=1)
        return np.column_stack([dpsi, dxy]), margin

    def _solve_frame(self, a0, aT, goal, x0, T, contact, stats):
        """Solve the integral conditions in one body frame; (|r|, ends, coef, margin) or None."""
        (phi0, th0, psi0), (phiT, thT, psiT) = a0, aT
        best = None
        for branch in (0.0, 2 * np.pi, -2 * np.pi):
            ends = ((phi0, phi0 + wrap_angle(phiT - phi0) + branch), (th0, thT))

            def residual(coef, ends=ends):
                d, margin = self._integrals(ends, coef, T)
                r = wrap_angle(psi0 + d[:, 0] - psiT)[:, None]
                if contact:
                    target = (goal.contact_xy - x0[0, 9:11])[None]
                    r = np.column_stack([r, (d[:, 1:] - target) / goal.length_scale])
                return r, margin

            coef = np.zeros(2 * self.K)
            for _ in range(30):
                P = coef.size
                h = 1e-6
                batch = np.vstack([coef, coef + h * np.eye(P)])
                r, margin = residual(batch)
                stats["iterations"] += 1
                if np.linalg.norm(r[0]) < 1e-11:
                    break
                J = (r[1:] - r[0]).T / h
                step = np.linalg.lstsq(J, -r[0], rcond=None)[0]
                n = np.linalg.norm(step)
                coef = coef + (step if n < 1.0 else step / n)
            r, margin = residual(coef[None])
            cand = (float(np.linalg.norm(r[0])), ends, coef, float(margin[0]))
            if cand[3] > self.margin and (best is None or cand[0] < best[0]):
                best = cand
            if best is not None and best[0] < 1e-10:
                break
        return best

    # -- the planner ----------------------------------------------------------------------------
    def plan(self, x0, goal, lam0=None) -> Plan:
        """Plan from x₀ to ``goal`` (orientation, or orientation and contact position)."""
        t_start = time.perf_counter()
        emap = self.emap
        sysm = emap.system
        x0 = sysm.check_state(x0, "x0")
        T = emap.basis.horizon
        R0 = sysm.rotation(x0)[0]
        contact = isinstance(goal, OrientationContactGoal)
        # A body frame in which both ends sit well inside one half of the chart.
        a0 = matrix_to_rpy(R0 @ self._frames)
        aT = matrix_to_rpy(goal.orientation @ self._frames)
        same_side = np.sign(a0[:, 1]) == np.sign(aT[:, 1])
        score = (
            np.minimum.reduce(
                [
                    np.abs(np.sin(a0[:, 1])),
                    np.abs(np.cos(a0[:, 1])),
                    np.abs(np.sin(aT[:, 1])),
                    np.abs(np.cos(aT[:, 1])),
                ]
            )
            * same_side
        )
        stats = {"iterations": 0}
        best = None
        for q in np.argsort(-score)[:4]:
            if score[q] <= self.margin:
                break
            cand = self._solve_frame(a0[q], aT[q], goal, x0, T, contact, stats)
            if cand is not None and (best is None or cand[0] < best[0]):
                best = cand
                stats["frame_margin"] = float(score[q])
            if best is not None and best[0] < 1e-10:
                break
        if best is None:
            reason = (
                "the flat path leaves the safe band of the chart "
                f"(|sin θ'|, |cos θ'| ≤ {self.margin})"
            )
            controls = np.zeros((emap.n_steps, 2))
        else:
            _, ends, coef, margin = best
            s_mid = emap.basis.grid_times(emap.n_steps) / T
            v, _, _ = self._controls(s_mid, ends, coef[None], T)
            controls = v[0]
            reason = (
                "converged"
                if best[0] < 1e-9
                else f"integral conditions unmet (|r| = {best[0]:.3g})"
            )
            stats["path_margin"] = margin
        traj = emap.system.rollout(x0, controls, emap.dt)[:, 0]
        res = float(np.linalg.norm(goal.residual(sysm, traj[-1:])[0]))
        errors = {k: float(v[0]) for k, v in goal.errors(sysm, traj[-1:]).items()}
        success = reason == "converged" and res < self.tol
        if reason == "converged" and not success:
            reason = f"executed on the grid, |r| = {res:.3g} ≥ tol {self.tol:g} (discretization)"
        stats.update(
            wall_time=time.perf_counter() - t_start,
            plate_travel=float(np.sum(np.linalg.norm(controls, axis=-1)) * emap.dt),
            residual=res,
            jacobian_evals=stats["iterations"],
        )
        return Plan(success, reason, None, controls, emap.dt, traj, errors, stats,
                    emap.executed_substeps())
