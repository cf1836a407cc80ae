"""The endpoint map E(x₀, λ) = x(T) of a driftless system under a control basis, and its Jacobian.

Notation (docs/design.md §3.8): λ ∈ R^P coefficients of a :class:`~rollrl.planning.ControlBasis`;
the controls are executed piecewise-constant on ``n_steps`` intervals of length dt = T/n_steps;
E(x₀, λ) is the state after them; r(λ) = goal.residual(E(x₀, λ)) ∈ R^k; J = ∂r/∂λ ∈ R^{k×P}.

The Jacobian is taken by batched differences: the perturbed coefficient vectors and λ itself
are rolled out as one batch, so every row shares the batch's step counts (below).  Forward
differences (``jacobian="forward"``, the default) take P + 1 rows, J = (r(λ + h eⱼ) − r(λ))/h;
central ones (``"central"``) 2P + 1 rows, (r(λ + h eⱼ) − r(λ − h eⱼ))/2h.  Forward is the
default by measurement (issue 16, docs/performance.md): a plates model's rollout costs about its
row count (the compiled step is arithmetic-bound: 15 rows 0.54× the time of 29 on an
ellipsoid), so a plan costs ≈ 0.55× on an ellipsoid and 0.52× on a reconstructed body, with
the same Jacobian counts, successes and plate travels to 3 digits; its O(h) error,
(h/2) ∂²r/∂λⱼ² ≈ 5e-6 of J at h = 1e-6, only slows Newton's last digits, which the plans'
tolerance (|r| < 1e-6, checked on a fresh rollout) does not see.  A bias of that size can hide a
rank deficiency below ``ContinuationConfig.rank_tol`` = 1e-7 only where J's smallest singular
value is within that bias; at the abnormal λ = 0 of the plate–ball and an ellipsoid the
forward J keeps σ_min/σ_max ≈ 1e-11 (``tests/test_planning.py``).  Differences, not forward
sensitivities (a tangent-linear rollout): they work unchanged for every system, including
those whose fields come from an iterative support solve; by performance.md's estimate a
tangent row would cost about a difference row on an ellipsoid (closed-form support) and 2–4×
less on a star body, for a compiled tangent of the plates step not written.  Broyden updates of
J in the planner were measured and did not pay (performance.md).

Speed (issue 16).  With state-independent fields (``fields_are_invariant``, the plate–ball) the
rollout is batched over time as well: the n_steps·B increments in one call and
:meth:`~rollrl.kinematics.base.DriftlessSystem.retract_sequence` (the exponentials in one call,
multiplied pairwise).  A plates model of one body makes the whole step-controlled rollout in
one compiled call (:meth:`~rollrl.kinematics.plates.Plates.controlled_rollout`: the interval
loop of :meth:`_advance` with the same queries and counts; the loop below takes any rollout it
hands back), and :meth:`trajectory` steps each interval in the compiled plates step
(:meth:`~rollrl.kinematics.plates.Plates._kernel_surface`), one call per doubling trial.
Both agree with the stepwise numpy rollout to round-off (``tests/test_planning.py``,
``tests/test_compiled.py``).

Accuracy (issue 19).  With ``step_tolerance`` (default 1e-5 rad) the integrator steps of each
interval are chosen by the doubling control of :mod:`rollrl.kinematics.base`, but *one count
for the whole batch*: interval t is integrated with n and with 2n CF4 steps, and n doubles
until ε = θ(x_{2n}, x_n)/(2ᵖ − 1) ≤ step_tolerance for every row; x_{2n} is kept (at n = 1
one doubling trial, :meth:`~rollrl.kinematics.base.DriftlessSystem.doubling_step`).  One count
per batch keeps E smooth in λ within a call, so the differences of the Jacobian see no jump
between their rows.  The count of each interval is remembered for the next call and
halved when the estimate says half would pass with a fourfold margin (ε ≤ tol/64, as ε ∝ n⁻⁴),
so a wild iterate does not make every later rollout expensive; across calls E can change by
about the tolerance where a count changes.  ``step_tolerance=None`` gives ``substeps`` fixed
steps (the earlier behaviour).
"""

from __future__ import annotations

import numpy as np

from rollrl._validation import as_array, positive
from rollrl.errors import InvalidInputError, RollrlError
from rollrl.kinematics.base import MAX_SUBSTEPS, DriftlessSystem, check_tolerance
from rollrl.planning.bases import ControlBasis

JACOBIANS = ("forward", "central")
"""Values of ``EndpointMap(jacobian=...)`` (module doc)."""


class EndpointMap:
    """E(x₀, λ) for a system and a basis, executed on a grid of ``n_steps`` intervals.

    Args:
        system: the driftless system.
        basis: control basis with ``basis.n_inputs == system.n_inputs``.
        n_steps: control intervals on [0, T].
        substeps: integrator steps per interval (ignored for exact invariant fields); the
            fewest, with a ``step_tolerance``.
        fd_step: difference step on λ for the Jacobian (relative to max(1, max |λ|)).
        step_tolerance: orientation error (rad) allowed per interval and row (module doc);
            None: fixed ``substeps``.
        jacobian: "forward" differences (P + 1 rows per Jacobian, the default) or "central"
            (2P + 1 rows; the earlier default); module doc.

    Attributes:
        interval_substeps: the count n each interval starts from in the next call, int
            [n_steps].
    """

    def __init__(
        self,
        system: DriftlessSystem,
        basis: ControlBasis,
        n_steps: int = 40,
        substeps: int = 1,
        fd_step: float = 1e-6,
        step_tolerance: float | None = 1e-5,
        jacobian: str = "forward",
    ):
        if basis.n_inputs != system.n_inputs:
            raise InvalidInputError(
                f"basis has {basis.n_inputs} inputs but {type(system).__name__} has "
                f"{system.n_inputs}"
            )
        if int(n_steps) < 1 or int(substeps) < 1:
            raise InvalidInputError(f"n_steps and substeps must be ≥ 1, got {n_steps}, {substeps}")
        self.system = system
        self.basis = basis
        self.n_steps = int(n_steps)
        self.substeps = int(substeps)
        self.fd_step = positive("fd_step", fd_step)
        self.step_tolerance = check_tolerance("step_tolerance", step_tolerance)
        if jacobian not in JACOBIANS:
            raise InvalidInputError(f"jacobian must be one of {JACOBIANS}, got {jacobian!r}")
        self.jacobian = jacobian
        self.interval_substeps = np.full(self.n_steps, self.substeps, dtype=np.int64)
        self._executed = np.full(self.n_steps, 2 * self.substeps, dtype=np.int64)
        self.dt = basis.horizon / self.n_steps
        self._phi = basis.functions(basis.grid_times(self.n_steps))  # [n_steps, p]

    def with_steps(self, n_steps: int) -> EndpointMap:
        """The same map with the same dt over ``n_steps`` intervals (horizon n_steps·dt)."""
        basis = self.basis.with_horizon(int(n_steps) * self.dt)
        return EndpointMap(self.system, basis, int(n_steps), self.substeps, self.fd_step,
                           self.step_tolerance, self.jacobian)

    def executed_substeps(self) -> np.ndarray:
        """CF4 steps per interval of the last rollout, int [n_steps] (2n with step control)."""
        if self.step_tolerance is None or self.system.fields_are_invariant:
            return np.full(self.n_steps, self.substeps, dtype=np.int64)
        return self._executed.copy()

    def _advance(self, x: np.ndarray, u: np.ndarray, t: int) -> np.ndarray:
        """States x [B, S] after interval t under u [B, m] (the module doc's step count)."""
        system = self.system
        if self.step_tolerance is None or system.fields_are_invariant:
            return system.step(x, u, self.dt, self.substeps, validate=False)
        n = int(self.interval_substeps[t])
        while True:
            if n == 1:  # one doubling trial (one compiled call on the plates model)
                fine, err = system.doubling_step(x, u, self.dt)
            else:
                coarse = system.step(x, u, self.dt, n, validate=False)
                fine = system.step(x, u, self.dt, 2 * n, validate=False)
                err = system.doubling_error(fine, coarse)
            if not np.all(err <= self.step_tolerance) and 2 * n <= MAX_SUBSTEPS \
                    and np.all(np.isfinite(err)):
                n *= 2
                continue
            # ε ∝ n^-p: when n/2 would pass with a 4× margin, the next call starts there.
            self._executed[t] = 2 * n
            shrink = n > self.substeps and np.all(err <= self.step_tolerance / 64.0)
            self.interval_substeps[t] = max(self.substeps, n // 2) if shrink else n
            return fine

    def _increments(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """ξ_t = dt Σᵢ gᵢ u_{t,i} of invariant fields for controls u [T, B, m] -> [T, B, n].

        The fields do not depend on the state, so every (t, b) is evaluated in one call (at the
        first row's state).
        """
        T, B, m = u.shape
        xs = np.broadcast_to(x[:1], (T * B, x.shape[-1]))
        return self.dt * self.system.velocity(xs, u.reshape(T * B, m)).reshape(T, B, -1)

    def grid_controls(self, lam: np.ndarray) -> np.ndarray:
        """Controls on the grid, λ [B, P] -> [n_steps, B, m]."""
        Lam = lam.reshape(lam.shape[0], self.basis.n_inputs, self.basis.size)
        return np.einsum("tj,bij->tbi", self._phi, Lam)

    def trajectory(self, x0: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """States on the grid, [n_steps + 1, B, S], for x₀ [S] or [B, S] and λ [B, P]."""
        x0 = self.system.check_state(x0, "x0")
        lam = as_array("lam", lam, (self.basis.n_coefficients,))
        lam = np.atleast_2d(lam)
        x = np.broadcast_to(x0, (lam.shape[0], x0.shape[-1])).copy()
        u = self.grid_controls(lam)
        out = np.empty((self.n_steps + 1, *x.shape))
        out[0] = x
        for t in range(self.n_steps):
            x = self._advance(x, u[t], t)
            out[t + 1] = x
        return out

    def endpoint(self, x0: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """E(x₀, λ), [B, S] for λ [B, P] (x₀ a single state [S] or [1, S], already valid)."""
        x = np.broadcast_to(x0, (lam.shape[0], x0.shape[-1])).copy()
        u = self.grid_controls(lam)
        if self.system.fields_are_invariant:
            x = self.system.retract_sequence(x, self._increments(x, u))
        else:
            end = None
            if self.step_tolerance is not None:  # the whole loop compiled, where it applies
                end = self.system.controlled_rollout(
                    x, u, self.dt, self.interval_substeps, self._executed, self.step_tolerance,
                    self.substeps, MAX_SUBSTEPS)
            if end is None:
                for t in range(self.n_steps):
                    x = self._advance(x, u[t], t)
            else:
                x = end
        if not np.all(np.isfinite(x)):
            raise RollrlError("the endpoint map produced a non-finite state")
        return x

    def residual_and_jacobian(
        self, x0: np.ndarray, lam: np.ndarray, goal
    ) -> tuple[np.ndarray, np.ndarray]:
        """r(λ) [k] and J = ∂r/∂λ [k, P] by batched differences (one rollout, module doc)."""
        P = lam.shape[-1]
        h = self.fd_step * max(1.0, float(np.abs(lam).max()))
        central = self.jacobian == "central"
        batch = np.empty((2 * P + 1 if central else P + 1, P))
        batch[0] = lam
        batch[1 : P + 1] = lam + h * np.eye(P)
        if central:
            batch[P + 1 :] = lam - h * np.eye(P)
        r = goal.residual(self.system, self.endpoint(x0, batch))
        if central:
            J = (r[1 : P + 1] - r[P + 1 :]).T / (2 * h)
        else:
            J = (r[1 : P + 1] - r[0]).T / h
        return r[0], J

    def residual(self, x0: np.ndarray, lam: np.ndarray, goal) -> np.ndarray:
        """r(λ) for λ [B, P] -> [B, k]."""
        return goal.residual(self.system, self.endpoint(x0, np.atleast_2d(lam)))

    def plate_travel(self, lam: np.ndarray) -> float:
        """Path length of the upper plate, Σ |v| dt over the grid (m), for one λ [P]."""
        u = self.grid_controls(np.atleast_2d(lam))[:, 0, :2]
        return float(np.sum(np.linalg.norm(u, axis=-1)) * self.dt)
