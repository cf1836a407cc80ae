"""The driftless-system abstraction every kinematic model implements (docs/design.md §1).

A driftless system ẋ = Σᵢ gᵢ(x) uᵢ lives on a state manifold X = SO(3)ᵏ × Rᵐ with k ∈ {0, 1}:

- a *state* x is a flat array [B, state_dim]: the rotation matrix R (row-major, 9 entries) first
  when the system has one, then the Euclidean part (``vector_dim`` entries);
- a *tangent vector* ξ is [B, tangent_dim]: the world-frame angular velocity ω (3 entries,
  Ṙ = [ω]× R) when there is a rotation, then the Euclidean rates;
- the group SO(3)ᵏ × Rᵐ acts on states by (ω, w)·(R, z) = (exp([ω]×) R, z + w); the
  integrator and the manifold difference are written once against this action.

Subclasses implement :meth:`DriftlessSystem.vector_fields` (the gᵢ in tangent coordinates,
batched) and may override :meth:`DriftlessSystem.validate_state`.

Step-size control (Richardson on the Lie group).  CF4 has order p = 4: one step of h leaves a
local error e_h ≈ C h⁵, two steps of h/2 leave e_{h/2} ≈ 2C(h/2)⁵ = e_h/16.  The two results x_h
and x_{h/2} therefore differ by ≈ (15/16) e_h, and

    ε = θ(R_{h/2}, R_h) / (2ᵖ − 1)

(θ the geodesic angle between the two orientations) estimates the orientation error of x_{h/2},
the result that is kept (no local extrapolation, so ε stays an estimate of what is returned).
A step is accepted when ε ≤ tol·h/dt (error per unit step: the errors of the accepted steps of
one call of dt add up to at most about tol), and the next step is h·min(4, max(0.2,
0.9 (tol·h/dt / ε)^{1/p})) (:func:`propose_step`).  Every row of a batch has its own h, so a
row that needs small steps does not make the others take them.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable

import numpy as np

from rollrl._validation import as_array, positive
from rollrl.errors import InvalidInputError, SingularConfigurationError
from rollrl.geometry.so3 import exp_so3, log_so3

CF4_ORDER = 4
"""Order p of the CF4 integrator (global error ∝ hᵖ, local error ∝ hᵖ⁺¹)."""

MAX_SUBSTEPS = 4096
"""Default cap on the controlled substeps of one call: a row whose error estimate still
exceeds its tolerance at h = dt/MAX_SUBSTEPS takes that step anyway (counted in the result)."""


def check_tolerance(name: str, value) -> float | None:
    """``value`` as a float tolerance (rad) in (0, 0.1], or None (step control off)."""
    if value is None:
        return None
    v = positive(name, value)
    if v > 0.1:
        raise InvalidInputError(f"{name} must be None or in (0, 0.1] rad, got {value!r}")
    return v


def propose_step(h: np.ndarray, err: np.ndarray, allowed: np.ndarray) -> np.ndarray:
    """Next step size after a doubling trial, h·min(4, max(0.2, 0.9 (allowed/err)^{1/p})).

    Args:
        h: the trial's step [B] (s).
        err: its error estimate ε [B] (rad).
        allowed: the tolerance of that step, tol·h/dt [B] (rad); ε ∝ hᵖ⁺¹ against a tolerance
            ∝ h makes the ratio ∝ hᵖ, hence the exponent 1/p.
    """
    with np.errstate(divide="ignore"):
        ratio = np.where(err > 0, allowed / np.maximum(err, 1e-300), np.inf)
    return h * np.clip(0.9 * ratio ** (1.0 / CF4_ORDER), 0.2, 4.0)


class DriftlessSystem(ABC):
    """ẋ = Σᵢ gᵢ(x) uᵢ with batched vector fields, a Lie-group integrator and a difference.

    Attributes:
        n_inputs: number of inputs m (columns of u).
        has_rotation: whether the state starts with a rotation matrix.
        vector_dim: size of the Euclidean part of the state.
        config_dim: dimension of the configuration manifold that the Lie algebra rank
            condition is checked against (the state minus holonomic constraints).
        fields_are_invariant: True when gᵢ(x), in tangent coordinates, does not depend on x;
            one exact step then integrates a constant input (a single exponential).
        state_names: names of the Euclidean coordinates, for plots and error messages.
        input_names: names of the inputs.
    """

    n_inputs: int
    has_rotation: bool
    vector_dim: int
    config_dim: int
    fields_are_invariant: bool = False
    state_names: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ()

    # -- layout --
    @property
    def state_dim(self) -> int:
        """Size of a flat state: 9 (if rotation) + vector_dim."""
        return 9 * self.has_rotation + self.vector_dim

    @property
    def tangent_dim(self) -> int:
        """Size of a tangent vector: 3 (if rotation) + vector_dim."""
        return 3 * self.has_rotation + self.vector_dim

    def rotation(self, x: np.ndarray) -> np.ndarray:
        """The rotation part R of states x, [B, 3, 3]."""
        return x[..., :9].reshape(*x.shape[:-1], 3, 3)

    def vector_part(self, x: np.ndarray) -> np.ndarray:
        """The Euclidean part of states x, [B, vector_dim]."""
        return x[..., 9 * self.has_rotation :]

    def pack(self, R: np.ndarray | None, z: np.ndarray) -> np.ndarray:
        """Flat state from a rotation [B, 3, 3] (or None) and a Euclidean part [B, vector_dim]."""
        z = np.asarray(z, dtype=np.float64)
        if not self.has_rotation:
            return z.copy()
        R = np.asarray(R, dtype=np.float64)
        return np.concatenate([R.reshape(*R.shape[:-2], 9), z], axis=-1)

    # -- the model --
    @abstractmethod
    def vector_fields(self, x: np.ndarray) -> np.ndarray:
        """Input vector fields gᵢ(x) in tangent coordinates.

        Args:
            x: states [B, state_dim].

        Returns:
            [B, m, tangent_dim]: row i is gᵢ(x).
        """

    def velocity(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Tangent velocity Σᵢ gᵢ(x) uᵢ; x [B, state_dim], u [B, m] -> [B, tangent_dim]."""
        return np.einsum("bi,bij->bj", u, self.vector_fields(x))

    def ambient_vector_fields(self, x: np.ndarray) -> np.ndarray:
        """The gᵢ as vector fields of the ambient space of flat states, [B, m, state_dim].

        The rotation block is Ṙ = [ω]× R, flattened; used by the Lie-bracket rank check.
        """
        g = self.vector_fields(x)
        if not self.has_rotation:
            return g
        R = self.rotation(x)
        w = g[..., :3]
        # [ω]× R row by row: row i of [ω]× R is Σ_k [ω]×_{ik} R_k.
        Rb = np.broadcast_to(R[:, None], (*w.shape[:-1], 3, 3))
        WR = np.cross(w[..., None, :], np.swapaxes(Rb, -1, -2)).swapaxes(-1, -2)
        return np.concatenate([WR.reshape(*w.shape[:-1], 9), g[..., 3:]], axis=-1)

    # -- manifold operations --
    def retract(self, x: np.ndarray, xi: np.ndarray) -> np.ndarray:
        """Group action ξ·x: R ← exp([ω]×) R, z ← z + w (x [B, state_dim], ξ [B, tangent_dim])."""
        if not self.has_rotation:
            return x + xi
        R = exp_so3(xi[..., :3]) @ self.rotation(x)
        return np.concatenate(
            [R.reshape(*R.shape[:-2], 9), self.vector_part(x) + xi[..., 3:]], axis=-1
        )

    def retract_sequence(self, x: np.ndarray, xi: np.ndarray) -> np.ndarray:
        """ξ_{T−1}·(… ξ₁·(ξ₀·x)): T group actions in turn, batched over time.

        The same result as T calls of :meth:`retract` (to round-off, the products and sums
        being associated differently): the T exponentials are taken in one call and multiplied
        pairwise (⌈log₂ T⌉ batched products), R ← exp([ω_{T−1}]×) ⋯ exp([ω₀]×) R, and the
        Euclidean part is z + Σ_t w_t.  Integrates a piecewise-constant input exactly when
        ``fields_are_invariant`` (ξ_t = dt Σᵢ gᵢ u_{t,i} does not depend on x).

        Args:
            x: states [B, state_dim].
            xi: tangent vectors [T, B, tangent_dim], ξ₀ applied first.

        Returns:
            [B, state_dim].
        """
        xi = np.asarray(xi, dtype=np.float64)
        if xi.shape[0] == 0:
            return np.array(x, dtype=np.float64)
        if not self.has_rotation:
            return x + xi.sum(axis=0)
        E = exp_so3(xi[..., :3])  # [T, B, 3, 3]
        while E.shape[0] > 1:  # E[k] is the product of a run of consecutive exponentials
            T = E.shape[0]
            pairs = E[1 : T - T % 2 : 2] @ E[0 : T - T % 2 : 2]  # later @ earlier
            E = np.concatenate([pairs, E[T - 1 :]]) if T % 2 else pairs
        R = E[0] @ self.rotation(x)
        return np.concatenate(
            [R.reshape(*R.shape[:-2], 9), self.vector_part(x) + xi[..., 3:].sum(axis=0)], axis=-1
        )

    def difference(self, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
        """Manifold difference x1 ⊖ x2 = (log(R1 R2ᵀ), z1 − z2), [B, tangent_dim].

        The rotation part is the world-frame rotation vector taking R2 to R1 (angle ≤ π).
        """
        x1 = np.asarray(x1, dtype=np.float64)
        x2 = np.asarray(x2, dtype=np.float64)
        dz = self.vector_part(x1) - self.vector_part(x2)
        if not self.has_rotation:
            return dz
        w = log_so3(self.rotation(x1) @ np.swapaxes(self.rotation(x2), -1, -2))
        return np.concatenate([w, dz], axis=-1)

    # -- validation --
    def check_state(self, x, name: str = "x") -> np.ndarray:
        """Return x as a finite [B, state_dim] array (a single state gains a batch axis)."""
        x = as_array(name, x, (self.state_dim,))
        if x.ndim == 1:
            x = x[None]
        if x.ndim != 2:
            raise InvalidInputError(f"{name} must be [B, {self.state_dim}], got {x.shape}")
        if self.has_rotation:
            R = self.rotation(x)
            err = np.abs(R @ np.swapaxes(R, -1, -2) - np.eye(3)).max()
            if err > 1e-6:
                raise InvalidInputError(
                    f"{name}: rotation block is not orthonormal (max |RRᵀ − I| = {err:.3g})"
                )
        self.validate_state(x)
        return x

    def check_input(self, u, batch: int, name: str = "u") -> np.ndarray:
        """Return u as a finite [B, m] array, broadcasting a single input over the batch."""
        u = as_array(name, u, (self.n_inputs,))
        u = np.broadcast_to(u, (batch, self.n_inputs)) if u.ndim == 1 else u
        if u.shape != (batch, self.n_inputs):
            raise InvalidInputError(f"{name} must be [{batch}, {self.n_inputs}], got {u.shape}")
        return u

    def validate_state(self, x: np.ndarray) -> None:  # noqa: B027 - optional hook
        """Model-specific state checks (override); raise a named error on a bad state."""

    # -- integration --
    def step(self, x, u, dt: float, substeps: int = 1, *, validate: bool = True,
             tolerance: float | None = None) -> np.ndarray:
        """Advance x under the input u held constant for dt seconds.

        Uses the exact exponential when ``fields_are_invariant``, otherwise steps of the
        fourth-order commutator-free Lie-group Runge–Kutta method of Celledoni, Marthinsen &
        Owren (2003), which keeps R on SO(3) to machine precision: ``substeps`` equal steps, or,
        with a ``tolerance``, steps chosen per row by the doubling control of the module doc
        (:meth:`step_controlled`; ``substeps`` is then the fewest steps per dt).

        Args:
            x: states [B, state_dim] (or [state_dim]).
            u: inputs [B, m] (or [m], broadcast over the batch).
            dt: duration (s), > 0.
            substeps: integrator steps within dt (the minimum, with a tolerance).
            validate: check shapes and finiteness (turn off only on a hot path whose inputs are
                already checked).
            tolerance: orientation error (rad) allowed over dt, per row; None: fixed steps.

        Raises:
            InvalidInputError: bad shapes or values.
            SingularConfigurationError: the model is singular along the way (e.g. d_z → 0).
        """
        if validate:
            if int(substeps) < 1:
                raise InvalidInputError(f"substeps must be ≥ 1, got {substeps}")
            dt = positive("dt", dt)
            tolerance = check_tolerance("tolerance", tolerance)
            x = self.check_state(x)
            u = self.check_input(u, x.shape[0])
        if self.fields_are_invariant:
            return self.retract(x, dt * self.velocity(x, u))
        if tolerance is not None:
            x = self.step_controlled(x, u, dt, tolerance, int(substeps))[0]
        else:
            x = self._fixed_steps(x, u, dt / substeps, substeps)
        if validate and not np.all(np.isfinite(x)):
            raise SingularConfigurationError(f"{type(self).__name__}: state became non-finite")
        return x

    def _fixed_steps(self, x: np.ndarray, u: np.ndarray, h, substeps: int) -> np.ndarray:
        """``substeps`` CF4 steps of h (a float or per row [B]) under u; x [B, state_dim]."""
        for _ in range(substeps):
            x = self._cf4(x, lambda y: self.velocity(y, u), h)
        return x

    def doubling_step(self, x: np.ndarray, u: np.ndarray, h) -> tuple[np.ndarray, np.ndarray]:
        """Two CF4 steps of h/2 and the Richardson estimate of their orientation error.

        Args:
            x: states [B, state_dim].
            u: inputs [B, m].
            h: step (s), a float or per row [B].

        Returns:
            (x_{h/2} [B, state_dim], ε [B] rad): the state after two half steps and
            θ(R_{h/2}, R_h)/(2ᵖ − 1) (module doc).  Without a rotation ε is the Euclidean
            distance of the two results over 2ᵖ − 1.
        """
        fine, coarse = self._doubling_pair(x, u, h)
        return fine, self.doubling_error(fine, coarse)

    def _doubling_pair(self, x: np.ndarray, u: np.ndarray, h) -> tuple[np.ndarray, np.ndarray]:
        """The two results of a doubling trial: (two steps of h/2, one step of h), [B, S] each."""
        f = lambda y: self.velocity(y, u)  # noqa: E731
        half = 0.5 * np.asarray(h, dtype=np.float64)
        f0 = f(x)  # the first stage of both
        # The half steps first: iterative support solves warm-start from the nearest stage.
        fine = self._cf4(self._cf4(x, f, half, f0), f, half)
        coarse = self._cf4(x, f, h, f0)
        return fine, coarse

    def controlled_rollout(self, x, u, dt: float, counts, executed, tolerance: float,
                           min_substeps: int, max_substeps: int):
        """A planner's whole step-controlled rollout compiled, or None (the default: none).

        The interval loop of :meth:`~rollrl.planning.endpoint.EndpointMap.endpoint` for
        controls u [T, B, m] on intervals of dt, ``counts``/``executed`` its step counts
        (updated in place); :class:`~rollrl.kinematics.plates.Plates` has one.
        """
        return None

    def doubling_error(self, fine: np.ndarray, coarse: np.ndarray) -> np.ndarray:
        """ε = θ(fine, coarse)/(2ᵖ − 1) [B]: the error estimate of ``fine`` (module doc)."""
        dx = self.difference(fine, coarse)
        part = dx[..., :3] if self.has_rotation else dx
        return np.linalg.norm(part, axis=-1) / (2.0**CF4_ORDER - 1.0)

    def step_controlled(
        self, x: np.ndarray, u: np.ndarray, dt: float, tolerance: float, min_substeps: int = 1,
        max_substeps: int = MAX_SUBSTEPS, h0: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Integrate dt with per-row doubling step control (module doc); x [B, S], u [B, m].

        Each row advances by its own accepted steps; the loop runs over trial rounds, each one
        batched over the rows not yet at dt.

        Args:
            x: states [B, state_dim] (valid).
            u: inputs [B, m].
            dt: duration (s).
            tolerance: orientation error (rad) allowed over dt.
            min_substeps: the steps are at most dt/min_substeps.
            max_substeps: the steps are at least dt/max_substeps (accepted there whatever ε).
            h0: first trial step per row [B] (e.g. the last call's proposal); default dt.

        Returns:
            (states [B, state_dim], accepted steps [B] int, proposed next step [B] s).
        """
        B = x.shape[0]
        x = x.copy()
        h_max, h_min = dt / min_substeps, dt / max_substeps
        h = np.full(B, h_max) if h0 is None else np.clip(h0, h_min, h_max)
        t = np.zeros(B)
        steps = np.zeros(B, dtype=np.int64)
        active = np.arange(B)
        while active.size:
            rest = dt - t[active]
            ha = np.minimum(h[active], rest)
            ha = np.where(rest - ha < 1e-3 * ha, rest, ha)  # no sliver at the end
            fine, err = self.doubling_step(x[active], u[active], ha)
            allowed = tolerance * ha / dt
            ok = (err <= allowed) | (ha <= h_min * (1 + 1e-9))
            prop = propose_step(ha, err, allowed)
            acc = active[ok]
            x[acc] = fine[ok]
            t[acc] += ha[ok]
            steps[acc] += 1
            # A step cut short by the end of dt keeps the earlier proposal.
            full = ha >= h[active] * (1 - 1e-12)
            keep = ok & ~full
            h[active] = np.where(keep, h[active], np.maximum(prop, h_min))
            t[acc] = np.where(dt - t[acc] <= 1e-12 * dt, dt, t[acc])
            active = active[t[active] < dt]
        return x, steps, h

    def _cf4(self, x: np.ndarray, f: Callable[[np.ndarray], np.ndarray], h,
             f0: np.ndarray | None = None) -> np.ndarray:
        """One step of the commutator-free Lie-group RK4 (CF4) for ẋ = f(x)·x.

        ``h`` is a float or a per-row step [B]; ``f0`` is f(x) when already known.
        """
        h = np.asarray(h, dtype=np.float64)
        if h.ndim:
            h = h[:, None]
        F1 = h * (f(x) if f0 is None else f0)
        Y2 = self.retract(x, 0.5 * F1)
        F2 = h * f(Y2)
        Y3 = self.retract(x, 0.5 * F2)
        F3 = h * f(Y3)
        Y4 = self.retract(Y2, F3 - 0.5 * F1)
        F4 = h * f(Y4)
        first = (3.0 * F1 + 2.0 * F2 + 2.0 * F3 - F4) / 12.0
        second = (-F1 + 2.0 * F2 + 2.0 * F3 + 3.0 * F4) / 12.0
        return self.retract(self.retract(x, first), second)

    def rollout(self, x0, controls, dt: float, substeps: int = 1) -> np.ndarray:
        """Integrate a piecewise-constant control sequence.

        Args:
            x0: initial states [B, state_dim].
            controls: [T, B, m] (or [T, m], broadcast over the batch); held dt seconds each.
            dt: step length (s).
            substeps: integrator steps per control step.

        Returns:
            The trajectory [T + 1, B, state_dim], x0 first.
        """
        x = self.check_state(x0, "x0")
        controls = as_array("controls", controls, (self.n_inputs,))
        if controls.ndim == 2:
            shape = (controls.shape[0], x.shape[0], self.n_inputs)
            controls = np.broadcast_to(controls[:, None], shape)
        out = np.empty((controls.shape[0] + 1, *x.shape))
        out[0] = x
        for t in range(controls.shape[0]):
            x = self.step(x, controls[t], dt, substeps)
            out[t + 1] = x
        return out
