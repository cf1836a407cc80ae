"""Kiss's hand–object structures, driftless systems (docs/design.md §3.3; seed 002 §2.1.3, §2.1.6).

Notation (docs/design.md §2; Kiss, *Planification de trajectoires ...*, 2001, ch. 2): Kiss's R is
the ball's radius; here it is ``r`` and R is the ball's orientation.

- r: radius of the ball (or disk), m.
- R ∈ SO(3): orientation of the ball, body → world; the state stores it row-major (base.py).
- o: centre of the ball (world frame), m; ȯ its velocity.
- ω: world-frame angular velocity of the ball, Ṙ = [ω]× R, rad/s.
- n_i: unit normal of plane i, pointing from the plane into the ball; c_i = o − r n_i is the
  contact point on plane i.
- V_i: translational velocity of plane (plate, finger) i, m/s, the same at every point of it.
- No slip at contact i (Kiss (2.8)): the ball's material velocity at c_i is that of the plane,

      ȯ + ω × (c_i − o) = ȯ − r ω × n_i = V_i.

  Its normal component says the contact is kept; its tangential part is Kiss's pair of
  one-forms per finger.
- No spin (Kiss's non-pivoting constraint (2.13), (2.22)): ω · n = 0 at the contact.
- (φ, θ, ψ): Kiss's roll–pitch–yaw angles, R = D(φ, θ, ψ) = R_z(φ) R_y(θ) R_x(ψ) (his D(φ°),
  §2.1.3: D₃₁ = −sin θ, D₃₂ = cos θ sin ψ, D₃₃ = cos θ cos ψ), with world angular velocity
  (2.18)

      ω = (ψ̇ cos φ cos θ − θ̇ sin φ,  ψ̇ sin φ cos θ + θ̇ cos φ,  φ̇ − ψ̇ sin θ),

  so the non-spinning constraint on a horizontal plane is ω_z = φ̇ − ψ̇ sin θ = 0 (2.22). The
  chart is singular at θ = ±π/2 (cos θ = 0), where :class:`SingularConfigurationError` is raised.

All planes translate without rotating, so for a ball every vector field is constant in the
tangent coordinates (ω, Euclidean rates) and the models set ``fields_are_invariant``: one step
is the exact exponential. The roll–pitch–yaw models and the planar disk have state-dependent
fields and use the CF4 integrator of :class:`~rollrl.kinematics.base.DriftlessSystem`.

Example:
    >>> import numpy as np
    >>> ball = BallBetweenParallelPlanes(radius=0.05)
    >>> x0 = ball.initial_state(orientation=(1.0, 0.0, 0.0, 0.0), position_xy=(0.0, 0.0))
    >>> ball.velocity(x0, np.array([[0.1, 0.0]])).round(6)  # upper plate at 0.1 m/s: ω, ȯ
    array([[0.  , 1.  , 0.  , 0.05, 0.  ]])
"""

from __future__ import annotations

import numpy as np

from rollrl._validation import as_array, positive
from rollrl.errors import InvalidInputError, SingularConfigurationError
from rollrl.geometry.planar_curves import rot90
from rollrl.geometry.so3 import quat_to_matrix
from rollrl.kinematics.base import DriftlessSystem

#: Below this |cos θ| the roll–pitch–yaw chart is treated as singular.
RPY_COS_MIN = 1e-6

_EX = np.array([1.0, 0.0, 0.0])
_EY = np.array([0.0, 1.0, 0.0])
_EZ = np.array([0.0, 0.0, 1.0])


def _flag(name: str, value) -> bool:
    if not isinstance(value, bool | np.bool_):
        raise InvalidInputError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def _check_last(owner: str, x: np.ndarray, size: int, name: str = "x") -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim < 1 or x.shape[-1] != size:
        raise InvalidInputError(f"{owner}: {name} must be [B, {size}], got shape {x.shape}")
    return x


# -- roll–pitch–yaw chart -------------------------------------------------------------------------
def _check_cos(cos_theta: np.ndarray, theta: np.ndarray, where: str) -> None:
    bad = np.abs(cos_theta) < RPY_COS_MIN
    if np.any(bad):
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise SingularConfigurationError(
            f"{where}: pitch θ = {float(theta[idx]):.9g} rad at index {idx} is at ±π/2 "
            f"(|cos θ| = {abs(float(cos_theta[idx])):.3g} < {RPY_COS_MIN:g}); the roll–pitch–yaw "
            "chart is singular there — use the rotation-matrix model"
        )


def rpy_to_matrix(angles) -> np.ndarray:
    """Kiss's D(φ, θ, ψ) = R_z(φ) R_y(θ) R_x(ψ).  angles (φ, θ, ψ) rad, [..., 3] -> [..., 3, 3]."""
    a = as_array("angles", angles, (3,))
    cf, sf = np.cos(a[..., 0]), np.sin(a[..., 0])
    ct, st = np.cos(a[..., 1]), np.sin(a[..., 1])
    cp, sp = np.cos(a[..., 2]), np.sin(a[..., 2])
    out = np.empty((*a.shape[:-1], 3, 3))
    out[..., 0, 0] = cf * ct
    out[..., 0, 1] = cf * st * sp - sf * cp
    out[..., 0, 2] = cf * st * cp + sf * sp
    out[..., 1, 0] = sf * ct
    out[..., 1, 1] = sf * st * sp + cf * cp
    out[..., 1, 2] = sf * st * cp - cf * sp
    out[..., 2, 0] = -st
    out[..., 2, 1] = ct * sp
    out[..., 2, 2] = ct * cp
    return out


def matrix_to_rpy(R) -> np.ndarray:
    """Angles (φ, θ, ψ) with R = R_z(φ) R_y(θ) R_x(ψ), θ ∈ (−π/2, π/2).  [..., 3, 3] -> [..., 3].

    Raises:
        SingularConfigurationError: θ = ±π/2, where φ and ψ are not separately defined.
    """
    R = as_array("R", R, (3, 3))
    cos_theta = np.hypot(R[..., 2, 1], R[..., 2, 2])
    theta = np.arctan2(-R[..., 2, 0], cos_theta)
    _check_cos(np.atleast_1d(cos_theta), np.atleast_1d(theta), "matrix_to_rpy")
    phi = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    psi = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    return np.stack([phi, theta, psi], axis=-1)


def rpy_angular_velocity(angles, rates) -> np.ndarray:
    """World angular velocity ω of Kiss's (2.18) from angles (φ, θ, ψ) and their rates.

    Args:
        angles: (φ, θ, ψ), rad, [..., 3].
        rates: (φ̇, θ̇, ψ̇), rad/s, [..., 3].

    Returns:
        ω = (ψ̇ cφ cθ − θ̇ sφ, ψ̇ sφ cθ + θ̇ cφ, φ̇ − ψ̇ sθ), rad/s, [..., 3].
    """
    a = as_array("angles", angles, (3,))
    d = as_array("rates", rates, (3,))
    cf, sf = np.cos(a[..., 0]), np.sin(a[..., 0])
    ct, st = np.cos(a[..., 1]), np.sin(a[..., 1])
    return np.stack(
        [
            d[..., 2] * cf * ct - d[..., 1] * sf,
            d[..., 2] * sf * ct + d[..., 1] * cf,
            d[..., 0] - d[..., 2] * st,
        ],
        axis=-1,
    )


def _rpy_rates(angles: np.ndarray, omega: np.ndarray, where: str) -> np.ndarray:
    """Inverse of (2.18): (φ̇, θ̇, ψ̇) from ω.  angles [..., 3], omega [..., k, 3] -> [..., k, 3]."""
    phi, theta = angles[..., 0], angles[..., 1]
    ct = np.cos(theta)
    _check_cos(np.atleast_1d(ct), np.atleast_1d(theta), where)
    cf, sf, tt = np.cos(phi)[..., None], np.sin(phi)[..., None], np.tan(theta)[..., None]
    wx, wy, wz = omega[..., 0], omega[..., 1], omega[..., 2]
    psi_dot = (cf * wx + sf * wy) / ct[..., None]
    theta_dot = -sf * wx + cf * wy
    phi_dot = wz + (cf * wx + sf * wy) * tt
    return np.stack([phi_dot, theta_dot, psi_dot], axis=-1)


# -- balls between translating planes --------------------------------------------------------
class _BallBetweenPlanes(DriftlessSystem):
    """A ball of radius r touching k translating planes; constant fields (ω, Euclidean rates).

    Subclasses fill, per unit input, ``_omega`` [m, 3] (ball angular velocity), ``_rates``
    [m, vector_dim] (Euclidean rates), ``_plate`` [m, k, 3] (velocity of each plane), and
    ``normals`` [k, 3] (n_i, from plane i into the ball).
    """

    has_rotation = True
    fields_are_invariant = True
    normals: np.ndarray
    _omega: np.ndarray
    _rates: np.ndarray
    _plate: np.ndarray

    def __init__(self, radius: float):
        self.radius = positive("radius", radius)

    def _finish(self) -> None:
        self._G = np.concatenate([self._omega, self._rates], axis=1)
        self._G.setflags(write=False)

    def vector_fields(self, x: np.ndarray) -> np.ndarray:
        """Constant fields gᵢ = (ωᵢ, Euclidean ratesᵢ): [B, state_dim] -> [B, m, tangent_dim]."""
        x = _check_last(type(self).__name__, x, self.state_dim)
        return np.broadcast_to(self._G, (*x.shape[:-1], *self._G.shape)).copy()

    def centre(self, x: np.ndarray) -> np.ndarray:
        """Ball centre o (world, m): [B, state_dim] -> [B, 3]."""
        raise NotImplementedError

    def _initial_state(self, orientation, euclid, name: str, batch: int | None) -> np.ndarray:
        q = as_array("orientation", orientation, (4,))
        z = as_array(name, euclid, (self.vector_dim,))
        if np.any(np.linalg.norm(q, axis=-1) < 1e-12):
            raise InvalidInputError(
                f"orientation must be a nonzero quaternion (w, x, y, z), got {q}"
            )
        R = quat_to_matrix(np.atleast_2d(q))
        B = batch if batch is not None else max(R.shape[0], np.atleast_2d(z).shape[0])
        try:
            R = np.broadcast_to(R, (B, 3, 3))
            z = np.broadcast_to(z, (B, self.vector_dim))
        except ValueError as exc:
            raise InvalidInputError(
                f"orientation {q.shape}, {name} {z.shape} and batch={batch} do not broadcast"
            ) from exc
        return self.pack(R, z)

    def initial_state(
        self, orientation=(1.0, 0.0, 0.0, 0.0), position_xy=(0.0, 0.0), batch: int | None = None
    ) -> np.ndarray:
        """A state with orientation quaternion(s) (w, x, y, z) and centre (x, y).

        Args:
            orientation: unit quaternion(s) (w, x, y, z), [4] or [B, 4] (normalized here).
            position_xy: centre (x, y), m, [2] or [B, 2].
            batch: repeat a single state B times.

        Returns:
            States [B, 11].
        """
        return self._initial_state(orientation, position_xy, "position_xy", batch)

    def contact_points(self, x: np.ndarray) -> np.ndarray:
        """Contact points c_i = o − r n_i (world, m): [B, state_dim] -> [B, k, 3]."""
        return self.centre(x)[..., None, :] - self.radius * self.normals

    def plate_velocities(self, u: np.ndarray) -> np.ndarray:
        """Velocity V_i of each plane (world, m/s) under inputs u: [B, m] -> [B, k, 3]."""
        u = _check_last(type(self).__name__, u, self.n_inputs, "u")
        return np.einsum("...i,ikj->...kj", u, self._plate)

    def __repr__(self) -> str:
        extra = "".join(f", {k}={v!r}" for k, v in self._repr_extra().items())
        return f"{type(self).__name__}(radius={self.radius!r}{extra})"

    def _repr_extra(self) -> dict:
        return {}


class BallOnPlane(_BallBetweenPlanes):
    """Kiss's Example 1: a ball of radius r rolling without slip on the fixed plane z = 0.

    **State** (R, x, y): orientation R (body → world) and centre (x, y) in m; the centre is at
    height r. State dim 11, ``config_dim`` 5.

    **Inputs** (the variant implemented): the centre's velocity over the plane, in m/s, world
    frame — Kiss's u₁ = ẋ_c, u₂ = ẏ_c, the rates of the contact point's coordinates on the plane
    (finger) frame, which equal the centre's velocity relative to the plane:

    | input | meaning | unit |
    |---|---|---|
    | ``vx`` | ẋ, centre velocity along x | m/s |
    | ``vy`` | ẏ, centre velocity along y | m/s |
    | ``wz`` | ω_z, spin about the vertical (only when ``spinning``) | rad/s |

    **Constraints.** No slip at c = o − r e_z: ȯ − r ω × e_z = 0, i.e. Kiss's (2.20)–(2.21)

        ẋ = r ω_y = r (θ̇ cos φ + ψ̇ sin φ cos θ),
        ẏ = −r ω_x = r (θ̇ sin φ − ψ̇ cos φ cos θ),

    and, when not ``spinning``, no spin ω_z = φ̇ − ψ̇ sin θ = 0 (2.22). Solving for ω:

        ω = (−ẏ, ẋ, 0)/r  (+ ω_z e_z),

    so g₁ = (ω = e_y/r, ẋ = 1), g₂ = (ω = −e_x/r, ẏ = 1), g₃ = (ω = e_z, 0): Kiss's (2.23)
    written in world angular velocity. A straight roll of length L along a horizontal unit
    direction d turns the ball by L/r about e_z × d. The non-spinning codistribution is fully
    nonholonomic (Kiss Lemma 1): the Lie algebra of g₁, g₂ has rank 5.

    Args:
        radius: r, m, > 0.
        spinning: allow spin about the vertical as a third input (Kiss's spinning case).

    Raises:
        InvalidInputError: radius not a positive finite number, spinning not a bool.
    """

    vector_dim = 2
    config_dim = 5
    state_names = ("x", "y")

    def __init__(self, radius: float, spinning: bool = False):
        super().__init__(radius)
        self.spinning = _flag("spinning", spinning)
        r = self.radius
        self.normals = np.array([_EZ])
        omega = [_EY / r, -_EX / r]
        rates = [[1.0, 0.0], [0.0, 1.0]]
        if self.spinning:
            omega.append(_EZ)
            rates.append([0.0, 0.0])
        self.n_inputs = len(omega)
        self.input_names = ("vx", "vy", "wz")[: self.n_inputs]
        self._omega, self._rates = np.array(omega), np.array(rates)
        self._plate = np.zeros((self.n_inputs, 1, 3))
        self._finish()

    def centre(self, x: np.ndarray) -> np.ndarray:
        """Ball centre o = (x, y, r), m: [B, 11] -> [B, 3]."""
        z = self.vector_part(_check_last(type(self).__name__, x, self.state_dim))
        return np.concatenate([z, np.full((*z.shape[:-1], 1), self.radius)], axis=-1)

    def _repr_extra(self) -> dict:
        return {"spinning": self.spinning}


class BallBetweenParallelPlanes(_BallBetweenPlanes):
    """Kiss's Example 2: a ball of radius r between the fixed plane z = 0 and a parallel plate.

    The upper plate, the plane z = 2r, translates horizontally with velocity v and the ball
    rolls without slip on both (the "plate-ball" of docs/design.md §3.2). Kiss drives the lower
    finger instead; only the relative velocity matters (with both plates moving, use their
    relative velocity and add the lower plate's velocity to ȯ).

    **State** (R, x, y): orientation and centre (x, y), m (centre height r). State dim 11,
    ``config_dim`` 5.

    **Inputs** (world frame):

    | input | meaning | unit |
    |---|---|---|
    | ``vx``, ``vy`` | velocity v of the upper plate | m/s |
    | ``wz`` | spin ω_z of the ball about the vertical (only when ``spinning``) | rad/s |

    **Constraints.** No slip at c_bot = o − r e_z and c_top = o + r e_z:

        ȯ − r ω × e_z = 0,   ȯ + r ω × e_z = v     (Kiss (2.27)–(2.31)),

    whose difference and sum give ω_x = −v_y/(2r), ω_y = v_x/(2r) and ȯ = v/2: the centre moves
    at half the plate speed, and the contact coordinates on the two plates obey Kiss's
    integrated constraint (2.32), o − p/2 = const for the plate displacement p. Spin about the
    vertical moves neither contact point (a pivoting motion about both contacts, Kiss Prop. 2),
    so it is free: Kiss's spinning case keeps it as the input u₃ = ω_z, the non-spinning case
    sets ω_z = φ̇ − ψ̇ sin θ = 0 (2.22). Hence

        ω = (−v_y, v_x, 0)/(2r)  (+ ω_z e_z),   ȯ = v/2,

    the fields of Example 1 with u = v/2 (Kiss (2.33)–(2.35)).

    Args:
        radius: r, m, > 0.
        spinning: allow spin about the vertical as a third input.

    Raises:
        InvalidInputError: radius not a positive finite number, spinning not a bool.
    """

    vector_dim = 2
    config_dim = 5
    state_names = ("x", "y")

    def __init__(self, radius: float, spinning: bool = False):
        super().__init__(radius)
        self.spinning = _flag("spinning", spinning)
        r = self.radius
        self.normals = np.array([_EZ, -_EZ])
        omega = [_EY / (2 * r), -_EX / (2 * r)]
        rates = [[0.5, 0.0], [0.0, 0.5]]
        plate = [[np.zeros(3), _EX], [np.zeros(3), _EY]]
        if self.spinning:
            omega.append(_EZ)
            rates.append([0.0, 0.0])
            plate.append([np.zeros(3), np.zeros(3)])
        self.n_inputs = len(omega)
        self.input_names = ("vx", "vy", "wz")[: self.n_inputs]
        self._omega, self._rates, self._plate = np.array(omega), np.array(rates), np.array(plate)
        self._finish()

    def centre(self, x: np.ndarray) -> np.ndarray:
        """Ball centre o = (x, y, r), m: [B, 11] -> [B, 3]."""
        z = self.vector_part(_check_last(type(self).__name__, x, self.state_dim))
        return np.concatenate([z, np.full((*z.shape[:-1], 1), self.radius)], axis=-1)

    def _repr_extra(self) -> dict:
        return {"spinning": self.spinning}


class BallBetweenObliquePlanes(_BallBetweenPlanes):
    """Kiss's Example 3: a ball of radius r in a wedge of two planes at a constant angle β.

    The lower plane z = 0 is fixed (n₁ = e_z). The upper plane makes the dihedral angle
    β ∈ (0, π) with it along an edge parallel to e_x: it is spanned by e_x and
    t₂ = (0, cos β, sin β), with inward normal n₂ = (0, sin β, −cos β) (β → 0 gives the parallel
    planes of Example 2, β = π/2 a vertical wall). The upper plane translates without rotating
    and the ball rolls without slip on both.

    **State** (R, x, y): orientation and centre (x, y), m; the centre is at height r, and the
    upper plane is the one at distance r from it, n₂ · (X − o) = −r.
    State dim 11, ``config_dim`` 5.

    **Inputs**:

    | input | meaning | unit |
    |---|---|---|
    | ``v_edge`` | upper plate's sliding velocity along the edge, e_x | m/s |
    | ``v_across`` | its sliding velocity along t₂ (away from the edge) | m/s |
    | ``w_axis`` | roll ω·d̂ about the contact axis d̂ (only when ``spinning``) | rad/s |

    The plate's velocity along its normal is not free: it follows from keeping both contacts,
    V = u₁ e_x + u₂ (t₂ + tan(β/2) n₂) (as the gap rate ġ follows in docs/design.md §3.2).

    **Constraints.** No slip at c₁ = o − r n₁ and c₂ = o − r n₂ (Kiss (2.37)–(2.40)):

        ȯ − r ω × n₁ = 0,   ȯ − r ω × n₂ = V.

    Their difference r ω × d = V, d = n₁ − n₂ (parallel to c₂ − c₁), is solvable iff V · d = 0,
    which fixes the normal velocity above; then

        ω = d × V / (r |d|²) + λ d̂,   ȯ = r ω × n₁,   |d| = 2 cos(β/2).

    λ, a roll about the contact axis, moves the ball along the groove with the plates at rest
    (Kiss's autonomous motion; since the normals are not collinear with c₂ − c₁, no motion
    pivots about both contacts, Kiss Prop. 2, and both contacts then spin by λ d̂ · n_i).
    With ``spinning`` it is the input u₃; otherwise λ = 0, i.e. ω · d = 0, the rule of
    docs/design.md §3.2. Even then ω · n_i ≠ 0 in general: the contacts spin (no non-pivoting
    constraint applies to two non-parallel planes).

    Args:
        radius: r, m, > 0.
        angle: β, rad, in (0, π).
        spinning: add λ as a third input.

    Raises:
        InvalidInputError: radius not positive, angle outside (0, π), spinning not a bool.
    """

    vector_dim = 2
    config_dim = 5
    state_names = ("x", "y")

    def __init__(self, radius: float, angle: float, spinning: bool = False):
        super().__init__(radius)
        try:
            beta = float(angle)
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(f"angle must be a number in (0, π) rad, got {angle!r}") from exc
        if not (np.isfinite(beta) and 0.0 < beta < np.pi):
            raise InvalidInputError(
                f"angle must lie in the open interval (0, π) rad, got {angle!r} "
                "(0 is Example 2, BallBetweenParallelPlanes; π makes the planes coincide)"
            )
        self.angle = beta
        self.spinning = _flag("spinning", spinning)
        r = self.radius
        n1 = _EZ
        n2 = np.array([0.0, np.sin(beta), -np.cos(beta)])
        t2 = np.array([0.0, np.cos(beta), np.sin(beta)])
        self.normals = np.array([n1, n2])
        self.tangents = np.array([_EX, t2])
        d = n1 - n2
        V = [_EX, t2 + np.tan(beta / 2) * n2]
        omega = [np.cross(d, v) / (r * (d @ d)) for v in V]
        plate = [[np.zeros(3), v] for v in V]
        if self.spinning:
            omega.append(d / np.linalg.norm(d))
            plate.append([np.zeros(3), np.zeros(3)])
        self.n_inputs = len(omega)
        self.input_names = ("v_edge", "v_across", "w_axis")[: self.n_inputs]
        self._omega = np.array(omega)
        self._rates = np.array([r * np.cross(w, n1)[:2] for w in self._omega])
        self._plate = np.array(plate)
        self.contact_axis = d / np.linalg.norm(d)
        self._finish()

    def centre(self, x: np.ndarray) -> np.ndarray:
        """Ball centre o = (x, y, r), m: [B, 11] -> [B, 3]."""
        z = self.vector_part(_check_last(type(self).__name__, x, self.state_dim))
        return np.concatenate([z, np.full((*z.shape[:-1], 1), self.radius)], axis=-1)

    def _repr_extra(self) -> dict:
        return {"angle": self.angle, "spinning": self.spinning}


class BallBetweenThreePlanes(_BallBetweenPlanes):
    """Kiss's Example 4: a ball of radius r in the corner of three mutually perpendicular plates.

    The plates lie in the planes x = 0, y = 0, z = 0 (normals n = e_x, e_y, e_z into the
    ball), the centre is at o = (r, r, r) and the contacts at o − r e_x, o − r e_y, o − r e_z.
    Each plate translates within its plane; pushing a plate along its normal would translate
    the ball by the same amount without changing the rotation kinematics (Kiss: translation
    decouples from orientation), so the centre is held fixed here.

    **State** (R, s₁, s₂, s₃): orientation and the plate displacements driven by the inputs, m.
    State dim 12, ``config_dim`` 6.

    **Inputs** (plate velocities, world frame): input k turns the ball about e_k.

    | input | meaning | unit |
    |---|---|---|
    | ``vz_y`` | u₁: velocity of the plate z = 0 along e_y | m/s |
    | ``vx_z`` | u₂: velocity of the plate x = 0 along e_z | m/s |
    | ``vy_x`` | u₃: velocity of the plate y = 0 along e_x | m/s |

    **Constraints.** No slip at each contact with ȯ = 0: V_k = −r ω × n_k (Kiss (2.43)).
    Its components give

        r ω_x = V_{z,y} = −V_{y,z},   r ω_y = V_{x,z} = −V_{z,x},   r ω_z = V_{y,x} = −V_{x,y},

    so ω = u/r, ṡ = u, and the other sliding velocity of each plate is fixed: Kiss's integrated
    constraints (2.44) (e.g. the y = 0 plate's displacement along z is −s₁ + const). In roll–
    pitch–yaw angles these are Kiss's one-forms (2.46) with the contact coordinates on the
    fingers (which move opposite to the plates) — we derive the signs from the no-slip
    condition, consistently with Example 1's (2.21). The fields g_k = (e_k/r, e_k) and their
    brackets span all 6 directions (Kiss Lemma 2: fully nonholonomic).

    Args:
        radius: r, m, > 0.

    Raises:
        InvalidInputError: radius not a positive finite number.
    """

    vector_dim = 3
    config_dim = 6
    n_inputs = 3
    state_names = ("s_zy", "s_xz", "s_yx")
    input_names = ("vz_y", "vx_z", "vy_x")

    def __init__(self, radius: float):
        super().__init__(radius)
        r = self.radius
        self.normals = np.eye(3)
        self._omega = np.eye(3) / r
        self._rates = np.eye(3)
        # V_k = −r ω × n_k for the plates x = 0, y = 0, z = 0, per unit input.
        self._plate = np.array([[-r * np.cross(w, n) for n in self.normals] for w in self._omega])
        self._finish()

    def initial_state(
        self, orientation=(1.0, 0.0, 0.0, 0.0), displacements=(0.0, 0.0, 0.0), batch=None
    ) -> np.ndarray:
        """A state with orientation quaternion(s) (w, x, y, z) and plate displacements s.

        Args:
            orientation: unit quaternion(s) (w, x, y, z), [4] or [B, 4].
            displacements: (s₁, s₂, s₃), m, [3] or [B, 3].
            batch: repeat a single state B times.

        Returns:
            States [B, 12].
        """
        return self._initial_state(orientation, displacements, "displacements", batch)

    def centre(self, x: np.ndarray) -> np.ndarray:
        """Ball centre o = (r, r, r), m (fixed): [B, 12] -> [B, 3]."""
        x = _check_last(type(self).__name__, x, self.state_dim)
        return np.full((*x.shape[:-1], 3), self.radius)


# -- roll–pitch–yaw charts of the non-spinning (and spinning) ball ---------------------------------
class _BallRPY(DriftlessSystem):
    """Ball rolling on a horizontal plane in Kiss's angles; Euclidean state (x, y, φ, θ, ψ)."""

    has_rotation = False
    vector_dim = 5
    config_dim = 5
    state_names = ("x", "y", "phi", "theta", "psi")
    _gain: float  # centre velocity per unit input
    _matrix_model: type[_BallBetweenPlanes]

    def __init__(self, radius: float, spinning: bool = False):
        self.radius = positive("radius", radius)
        self.spinning = _flag("spinning", spinning)
        self.n_inputs = 3 if self.spinning else 2
        self.input_names = ("vx", "vy", "wz")[: self.n_inputs]
        k = self._gain / self.radius
        omega = [k * _EY, -k * _EX] + ([_EZ] if self.spinning else [])
        self._omega = np.array(omega)
        self._rates = np.zeros((self.n_inputs, 2))
        self._rates[0, 0] = self._rates[1, 1] = self._gain

    def vector_fields(self, x: np.ndarray) -> np.ndarray:
        """gᵢ(x) = (ẋ, ẏ, φ̇, θ̇, ψ̇) per unit input: [B, 5] -> [B, m, 5].

        Raises:
            SingularConfigurationError: θ = ±π/2 (|cos θ| < ``RPY_COS_MIN``).
        """
        name = type(self).__name__
        x = _check_last(name, x, 5)
        batch = x.shape[:-1]
        omega = np.broadcast_to(self._omega, (*batch, *self._omega.shape))
        angle_rates = _rpy_rates(x[..., 2:], omega, name)
        rates = np.broadcast_to(self._rates, (*batch, *self._rates.shape))
        return np.concatenate([rates, angle_rates], axis=-1)

    def validate_state(self, x: np.ndarray) -> None:
        """Raise SingularConfigurationError at the chart's singularity θ = ±π/2."""
        _check_cos(np.cos(x[..., 3]), x[..., 3], f"{type(self).__name__} state")

    def step(self, x, u, dt: float, substeps: int = 1, *, validate: bool = True) -> np.ndarray:
        """:meth:`DriftlessSystem.step`, refusing a step that jumps across θ = ±π/2.

        The stages of one step may straddle the singularity without landing near it; the sign
        of cos θ then flips, and the result is not a solution.

        Raises:
            SingularConfigurationError: the chart is singular at or across the step.
        """
        out = super().step(x, u, dt, substeps, validate=validate)
        before = np.cos(np.asarray(x, dtype=np.float64)[..., 3])
        after = np.cos(out[..., 3])
        crossed = np.sign(np.broadcast_to(before, after.shape)) != np.sign(after)
        if np.any(crossed):
            idx = tuple(int(i) for i in np.argwhere(crossed)[0])
            raise SingularConfigurationError(
                f"{type(self).__name__}: the step at index {idx} crossed θ = ±π/2 "
                f"(cos θ went from {float(np.broadcast_to(before, after.shape)[idx]):.3g} to "
                f"{float(after[idx]):.3g}); the roll–pitch–yaw chart is singular there"
            )
        return out

    def initial_state(
        self, angles=(0.0, 0.0, 0.0), position_xy=(0.0, 0.0), batch: int | None = None
    ) -> np.ndarray:
        """A state (x, y, φ, θ, ψ) from angles (φ, θ, ψ) rad and centre (x, y) m.

        Args:
            angles: (φ, θ, ψ), [3] or [B, 3].
            position_xy: (x, y), [2] or [B, 2].
            batch: repeat a single state B times.

        Returns:
            States [B, 5].
        """
        a = as_array("angles", angles, (3,))
        xy = as_array("position_xy", position_xy, (2,))
        B = (
            batch
            if batch is not None
            else max(np.atleast_2d(a).shape[0], np.atleast_2d(xy).shape[0])
        )
        x = np.concatenate([np.broadcast_to(xy, (B, 2)), np.broadcast_to(a, (B, 3))], axis=-1)
        self.validate_state(x)
        return x

    def to_rotation_state(self, x) -> np.ndarray:
        """The rotation-matrix model's state (R(φ, θ, ψ), x, y): [B, 5] -> [B, 11]."""
        x = _check_last(type(self).__name__, x, 5)
        R = rpy_to_matrix(x[..., 2:])
        return np.concatenate([R.reshape(*R.shape[:-2], 9), x[..., :2]], axis=-1)

    def from_rotation_state(self, x) -> np.ndarray:
        """(x, y, φ, θ, ψ) from a rotation-matrix state, θ ∈ (−π/2, π/2): [B, 11] -> [B, 5].

        Raises:
            SingularConfigurationError: θ = ±π/2.
        """
        x = _check_last(type(self).__name__, x, 11)
        angles = matrix_to_rpy(x[..., :9].reshape(*x.shape[:-1], 3, 3))
        return np.concatenate([x[..., 9:], angles], axis=-1)

    def matrix_model(self) -> _BallBetweenPlanes:
        """The same system with a rotation-matrix state."""
        return self._matrix_model(self.radius, spinning=self.spinning)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(radius={self.radius!r}, spinning={self.spinning!r})"


class BallOnPlaneRPY(_BallRPY):
    """:class:`BallOnPlane` in Kiss's roll–pitch–yaw angles: his Proposition 7 system (2.91).

    **State** (x, y, φ, θ, ψ): centre (m) and angles (rad), R = R_z(φ) R_y(θ) R_x(ψ).
    ``config_dim`` 5. **Inputs** (ẋ, ẏ) m/s (+ ω_z rad/s if ``spinning``), as in
    :class:`BallOnPlane`.

    With the no-slip constraints (2.20)–(2.21) and ω_z = φ̇ − ψ̇ sin θ = 0 (2.22), inverting
    (2.18) gives Kiss's (2.23)/(2.91):

        φ̇ = (u₁ sin φ − u₂ cos φ) tan θ / r,   θ̇ = (u₁ cos φ + u₂ sin φ) / r,
        ψ̇ = (u₁ sin φ − u₂ cos φ) / (r cos θ),   ẋ = u₁,   ẏ = u₂,

    and in the spinning case g₃ = ∂/∂φ (u₃ = ω_z). Not flat, but Liouvillian with the partially
    flat output (φ, θ) (Kiss Props. 6–7). Singular at θ = ±π/2.

    Args:
        radius: r, m, > 0.
        spinning: add ω_z as a third input.

    Raises:
        InvalidInputError: radius not positive, spinning not a bool.
    """

    _gain = 1.0
    _matrix_model = BallOnPlane


class BallBetweenParallelPlanesRPY(_BallRPY):
    """:class:`BallBetweenParallelPlanes` in Kiss's roll–pitch–yaw angles (his Example 2).

    **State** (x, y, φ, θ, ψ): centre (m) and angles (rad), R = R_z(φ) R_y(θ) R_x(ψ).
    ``config_dim`` 5. **Inputs** (v_x, v_y): the upper plate's velocity, m/s (+ ω_z rad/s if
    ``spinning``).

    The centre moves at v/2, so the fields are those of :class:`BallOnPlaneRPY` with u = v/2
    (Kiss (2.33)–(2.35), (2.91)); the non-spinning constraint is ω_z = φ̇ − ψ̇ sin θ = 0
    (2.22):

        φ̇ = (v_x sin φ − v_y cos φ) tan θ / (2r),   θ̇ = (v_x cos φ + v_y sin φ) / (2r),
        ψ̇ = (v_x sin φ − v_y cos φ) / (2r cos θ),   ẋ = v_x/2,   ẏ = v_y/2.

    Singular at θ = ±π/2 (:class:`SingularConfigurationError`).

    Args:
        radius: r, m, > 0.
        spinning: add ω_z as a third input (g₃ = ∂/∂φ).

    Raises:
        InvalidInputError: radius not positive, spinning not a bool.
    """

    _gain = 0.5
    _matrix_model = BallBetweenParallelPlanes


# -- planar hand–object structure ---------------------------------------------------------------
class DiskBetweenFingers(DriftlessSystem):
    """Kiss's Example 5 (§2.1.6): a disk of radius r held by two fingers with round fingertips.

    Planar, in the plane of motion with coordinates (x, y). Each finger i = 1, 2 has two
    prismatic joints, so its fingertip — a disk of radius r_i — translates without rotating,
    its centre at p_i = (q_i1, q_i2). The object disk (centre o, orientation φ) rolls without
    slip on both fingertips.

    **State** (x, y, φ, q₁₁, q₁₂, q₂₁, q₂₂): object centre (m), orientation (rad), fingertip
    centres (m). State dim 7, ``config_dim`` 3.

    **Inputs**: the object's velocity (the derivative of the flat output, object pose), world
    frame; the joint rates follow from the contact constraints:

    | input | meaning | unit |
    |---|---|---|
    | ``vx``, ``vy`` | ȯ, velocity of the disk's centre | m/s |
    | ``wphi`` | φ̇, angular velocity of the disk | rad/s |

    **Constraints.** With n_i = (o − p_i)/|o − p_i| (from fingertip i towards the object) and
    J the rotation by +π/2, the contact point is c_i = o − r n_i = p_i + r_i n_i; Kiss's
    geometric constraints (2.63)–(2.66) say |o − p_i| = r + r_i, and rolling without slip
    (2.58), (2.67) makes the disk's material velocity at c_i equal the fingertip's:

        ȯ + φ̇ J (c_i − o) = ṗ_i,   hence   ṗ_i = ȯ − r φ̇ J n_i.

    Its n_i component keeps the contact; the J n_i component is Kiss's rolling constraint.
    Along the motion the contact normal's angle α_i obeys (r + r_i) α̇_i = r φ̇, so
    (r + r_i) α_i − r φ is constant: the constraints are holonomic (Kiss Prop. 3), the reachable
    set from a state is a 3-dimensional leaf, and the structure is flat (Kiss Prop. 4).

    Args:
        radius: r, the object disk's radius, m, > 0.
        fingertip_radii: (r₁, r₂), m, each > 0 (a single number is used for both).

    Raises:
        InvalidInputError: a radius not a positive finite number.
    """

    has_rotation = False
    vector_dim = 7
    config_dim = 3
    n_inputs = 3
    state_names = ("x", "y", "phi", "q11", "q12", "q21", "q22")
    input_names = ("vx", "vy", "wphi")
    #: Relative tolerance on |o − p_i| = r + r_i accepted by :meth:`validate_state`.
    contact_tolerance = 1e-6

    def __init__(self, radius: float, fingertip_radii):
        self.radius = positive("radius", radius)
        radii = as_array("fingertip_radii", fingertip_radii)
        if radii.ndim == 0:
            radii = np.full(2, radii)
        if radii.shape != (2,):
            raise InvalidInputError(
                f"fingertip_radii must be a number or a pair (r₁, r₂), got {fingertip_radii!r}"
            )
        for i, ri in enumerate(radii):
            positive(f"fingertip_radii[{i}]", ri)
        self.fingertip_radii = radii.astype(np.float64).copy()

    def fingertips(self, x: np.ndarray) -> np.ndarray:
        """Fingertip centres p_i, m: [B, 7] -> [B, 2, 2]."""
        x = _check_last(type(self).__name__, x, 7)
        return x[..., 3:].reshape(*x.shape[:-1], 2, 2)

    def contact_normals(self, x: np.ndarray) -> np.ndarray:
        """n_i = (o − p_i)/|o − p_i|: [B, 7] -> [B, 2, 2].

        Raises:
            SingularConfigurationError: a fingertip centre coincides with the disk's centre.
        """
        diff = np.asarray(x)[..., None, :2] - self.fingertips(x)
        dist = np.linalg.norm(diff, axis=-1, keepdims=True)
        if np.any(dist < 1e-12 * self.radius):
            raise SingularConfigurationError(
                f"{type(self).__name__}: a fingertip centre coincides with the disk's centre"
            )
        return diff / dist

    def contact_points(self, x: np.ndarray) -> np.ndarray:
        """Contact points c_i = o − r n_i, m: [B, 7] -> [B, 2, 2]."""
        return np.asarray(x)[..., None, :2] - self.radius * self.contact_normals(x)

    def contact_angles(self, x: np.ndarray) -> np.ndarray:
        """Angles α_i ∈ (−π, π] of the contact normals n_i, rad: [B, 7] -> [B, 2]."""
        n = self.contact_normals(x)
        return np.arctan2(n[..., 1], n[..., 0])

    def initial_state(self, centre, angle, contact_angles) -> np.ndarray:
        """A state with both fingertips touching the disk.

        Args:
            centre: disk centre o, m, [B, 2] (or [2]).
            angle: disk orientation φ, rad, [B] (or scalar).
            contact_angles: α_i, rad, [B, 2] (or [2]); fingertip i sits at
                p_i = o − (r + r_i)(cos α_i, sin α_i).

        Returns:
            The state [B, 7].
        """
        o = as_array("centre", centre, (2,))
        a = as_array("contact_angles", contact_angles, (2,))
        phi = as_array("angle", angle)
        batch = np.broadcast_shapes(o.shape[:-1], a.shape[:-1], phi.shape)
        o = np.broadcast_to(o, (*batch, 2))
        a = np.broadcast_to(a, (*batch, 2))
        phi = np.broadcast_to(phi, batch)
        n = np.stack([np.cos(a), np.sin(a)], axis=-1)
        p = o[..., None, :] - (self.radius + self.fingertip_radii)[:, None] * n
        return np.atleast_2d(np.concatenate([o, phi[..., None], p.reshape(*batch, 4)], axis=-1))

    def vector_fields(self, x: np.ndarray) -> np.ndarray:
        """g₁, g₂ (translations), g₃ (rotation), fingertips following: [B, 7] -> [B, 3, 7]."""
        x = _check_last(type(self).__name__, x, 7)
        batch = x.shape[:-1]
        Jn = rot90(self.contact_normals(x))  # [B, 2, 2]
        g = np.zeros((*batch, 3, 7))
        eye = np.eye(2)
        g[..., 0:2, 0:2] = eye
        g[..., 0:2, 3:5] = eye
        g[..., 0:2, 5:7] = eye
        g[..., 2, 2] = 1.0
        g[..., 2, 3:7] = (-self.radius * Jn).reshape(*batch, 4)
        return g

    def validate_state(self, x: np.ndarray) -> None:
        """Raise InvalidInputError unless both fingertips touch the disk, |o − p_i| = r + r_i."""
        dist = np.linalg.norm(x[..., None, :2] - self.fingertips(x), axis=-1)
        want = self.radius + self.fingertip_radii
        err = np.abs(dist - want) / want
        if np.any(err > self.contact_tolerance):
            b, i = (int(k) for k in np.argwhere(err > self.contact_tolerance)[0])
            raise InvalidInputError(
                f"{type(self).__name__}: fingertip {i + 1} of state {b} is not in contact: "
                f"|o − p_{i + 1}| = {dist[b, i]:.9g} m, expected r + r_{i + 1} = {want[i]:.9g} m "
                "(build states with initial_state)"
            )

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(radius={self.radius!r}, "
            f"fingertip_radii={tuple(float(r) for r in self.fingertip_radii)!r})"
        )


__all__ = [
    "RPY_COS_MIN",
    "BallBetweenObliquePlanes",
    "BallBetweenParallelPlanes",
    "BallBetweenParallelPlanesRPY",
    "BallBetweenThreePlanes",
    "BallOnPlane",
    "BallOnPlaneRPY",
    "DiskBetweenFingers",
    "matrix_to_rpy",
    "rpy_angular_velocity",
    "rpy_to_matrix",
]
