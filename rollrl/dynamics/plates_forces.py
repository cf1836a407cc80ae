"""Quasi-static contact forces of an object rolled between the plates, and the friction cone.

Notation (docs/design.md §3.2, :mod:`rollrl.kinematics.plates`; seed 002 §2.1.4–2.1.5):

- c_top, c_bot: the contacts with the upper and the lower plate, d = c_top − c_bot (d_z > 0).
- f_g: the grasp force, the normal force with which the upper plate presses down (N).
- F_top, F_bot: the forces of the plates *on the object*; W = −m g e_z its weight, acting at
  its centre of mass c_m = o + R r_m (r_m in the body frame; default the body origin).
- Quasi-static model (the plates move slowly: no inertia): F_top + F_bot + W = 0 and
  (c_m − c_bot) × W + d × F_top = 0, with F_top,z = −f_g.  Point contacts exert no moment
  about the contact axis d, so the moment of W about it must vanish: its residual
  m_d = ((c_m − c_bot) × W)·d̂ is reported (``axis_moment``); it is exactly 0 for a ball and for
  any centrally symmetric body with its centre of mass at the centre (d passes through the
  centre), and it is what spin friction would have to supply otherwise.  Solving,
  F_top = (m × d)/|d|² + s d with m = −(c_m − c_bot) × W and s fixed by F_top,z = −f_g;
  F_bot = −F_top − W.
- Without gravity the object is a two-force body: F_top = −f_g d/d_z = −F_bot, the force on
  the upper plate is f_g d/d_z (:func:`rollrl.sensing.ft_sensor.squeeze_force`), and at both
  contacts tangential/normal = |d_xy|/d_z.  With gravity and c_m = c_bot + t d on the axis
  (0 ≤ t ≤ 1): F_top = −(f_g + t m g) d/d_z + t m g e_z, so the two contacts differ:
  ratio_top = (f_g + t m g)|d_xy|/(d_z f_g), ratio_bot = (f_g + t m g)|d_xy|/(d_z (f_g + m g)).
- Inequality constraints (seed 002 eq. 2.52 and the cone after it): inward normal forces,
  n_top = −F_top,z = f_g > 0 and n_bot = F_bot,z = f_g + m g > 0, and Coulomb's cone
  |f_t| ≤ μ f_n at each contact.  The margin along a trajectory is μ − max(ratio_top,
  ratio_bot); the plan is feasible when its minimum is ≥ 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rollrl._validation import as_array, positive
from rollrl.errors import InvalidInputError

__all__ = [
    "FrictionReport",
    "GraspSpec",
    "contact_axis_ratio",
    "friction_report",
    "limit_lift_change",
    "plate_contact_forces",
    "plate_contacts",
]


@dataclass(frozen=True)
class GraspSpec:
    """A grasp: the force the upper plate presses with, the friction, the object's weight."""

    grasp_force: float = 5.0
    """f_g (N), > 0."""
    mu: float = 0.5
    """Coulomb friction coefficient of both plates, > 0."""
    mass: float = 0.0
    """Object mass m (kg; 0 neglects gravity, the two-force body of the F/T sensing)."""
    gravity: float = 9.81
    """g (m/s²)."""
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Centre of mass r_m in the body frame (m)."""
    enforce: bool = False
    """Planners: reject a plan whose friction margin is negative (default: only report it)."""

    def __post_init__(self):
        positive("grasp_force", self.grasp_force)
        mu = float(self.mu)
        if not (np.isfinite(mu) and mu > 0):
            raise InvalidInputError(
                f"friction coefficient μ must be > 0, got {self.mu}: without friction the plates "
                "cannot roll the object"
            )
        for name in ("mass", "gravity"):
            v = float(getattr(self, name))
            if not (np.isfinite(v) and v >= 0):
                raise InvalidInputError(f"GraspSpec.{name} must be a finite number ≥ 0, got {v}")
        as_array("com", self.com, (3,))


@dataclass(frozen=True)
class FrictionReport:
    """Contact forces along a trajectory of n states, and the friction cone check.

    Attributes:
        force_top: F_top, the upper plate's force on the object, [n, 3] (N).
        force_bot: F_bot, the lower plate's force on the object, [n, 3] (N).
        normal_top: n_top = −F_top,z (N).
        normal_bot: n_bot = F_bot,z (N).
        tangential_top: |F_top,xy| (N).
        tangential_bot: |F_bot,xy| (N).
        ratio_top: tangential/normal at the upper contact.
        ratio_bot: tangential/normal at the lower contact.
        margin: μ − max(ratio_top, ratio_bot), [n].
        axis_moment: the moment of the weight about the contact axis that point contacts
            cannot balance, [n] (N m; 0 without gravity or with c_m on the axis).
        mu: μ.
        min_margin: the smallest margin.
        worst_step: the index of the smallest margin.
        feasible: every normal force > 0 and every margin ≥ 0.
    """

    force_top: np.ndarray
    force_bot: np.ndarray
    normal_top: np.ndarray
    normal_bot: np.ndarray
    tangential_top: np.ndarray
    tangential_bot: np.ndarray
    ratio_top: np.ndarray
    ratio_bot: np.ndarray
    margin: np.ndarray
    axis_moment: np.ndarray
    mu: float
    min_margin: float
    worst_step: int
    feasible: bool

    @property
    def max_ratio(self) -> float:
        """The largest tangential/normal ratio along the trajectory."""
        return float(np.max(np.maximum(self.ratio_top, self.ratio_bot)))

    def summary(self) -> dict[str, float]:
        """Scalars for a plan's diagnostics: friction_margin, friction_ratio_max, ..."""
        return {
            "friction_margin": self.min_margin,
            "friction_ratio_max": self.max_ratio,
            "friction_worst_step": float(self.worst_step),
            "friction_feasible": float(self.feasible),
            "friction_axis_moment_max": float(np.max(np.abs(self.axis_moment))),
        }


def plate_contacts(model, states) -> tuple[np.ndarray, np.ndarray]:
    """(c_top, c_bot), each [n, 3], of a plates model at states [n, 17].

    Uses ``model.contacts`` (:class:`~rollrl.kinematics.plates.Plates`), or the closed form
    o ± r e_z of a ball (:class:`~rollrl.kinematics.plates.PlateBall`, which has a ``radius``).

    Raises:
        InvalidInputError: a model with neither.
    """
    x = np.atleast_2d(as_array("states", states))
    if hasattr(model, "contacts"):
        return model.contacts(x)
    if hasattr(model, "radius"):
        o = x[..., 9:12]
        ez = np.array([0.0, 0.0, float(model.radius)])
        return o + ez, o - ez
    raise InvalidInputError(
        f"{type(model).__name__} has no contacts(x) and no radius: not a plates model"
    )


def contact_axis_ratio(c_top, c_bot, strict: bool = True) -> np.ndarray:
    """|d_xy|/d_z, the tangential/normal ratio of the two-force body, [..., 3] x2 -> [...].

    Args:
        c_top: upper contacts (m).
        c_bot: lower contacts (m).
        strict: raise when a contact pair is not one above the other; False gives inf there
            (for reporting, e.g. an env's ``info`` while the contacts are lost).

    Raises:
        InvalidInputError: (strict) the upper contact is not above the lower one.

    >>> float(contact_axis_ratio([0.03, 0.0, 0.04], [0.0, 0.0, 0.0]))
    0.75
    """
    d = np.asarray(c_top, dtype=np.float64) - np.asarray(c_bot, dtype=np.float64)
    ok = np.isfinite(d).all(axis=-1) & (d[..., 2] > 0)
    if strict and not np.all(ok):
        raise InvalidInputError("contact_axis_ratio: the upper contact must lie above the lower")
    dz = np.where(ok, d[..., 2], 1.0)
    return np.where(ok, np.hypot(d[..., 0], d[..., 1]) / dz, np.inf)


def limit_lift_change(action, previous, d, max_speed: float, max_change: float) -> np.ndarray:
    """The actions closest to ``action`` whose plate descent is at most ``max_change`` faster.

    The upper plate is a carriage pressed down by the grasp force alone, so it can only
    *follow* the body down at f_g/m_carriage; the plates model makes it rise at
    ġ = −v·d_xy/d_z for the plate velocity v = a·max_speed (rolling without slip or spin,
    :mod:`rollrl.kinematics.plates`, docs/design.md §3.2).  An action that turns ġ down
    by Δ at once opens a gap of ≈ Δ²/(2 f_g/m) before the carriage catches up, and a tilted
    body falls away (docs/results.md, *In MuJoCo physics*).  This limits the change:
    ġ(a') ≥ ġ(a_prev) − max_change at the current axis d, i.e. a'·u ≤ a_prev·u +
    max_change/max_speed =: L with u = d_xy/d_z — the closest a' in [−1, 1]² to ``action``.
    Where ``action`` obeys it, it is returned; else the answer lies on the line a'·u = L, at
    the projection of ``action`` clamped to the line's segment inside the box (not empty:
    ``previous`` lies strictly inside the half-plane and ``action`` outside it).  Rows whose
    axis is not upright (d_z ≤ 0, a lost contact) are returned unchanged.

    Args:
        action: [B, 2] normalized actions in [−1, 1]².
        previous: [B, 2] the actions of the step before, in [−1, 1]² (zeros at a start).
        d: [B, 3] contact axes c_top − c_bot (m).
        max_speed: plate speed of a unit action (m/s), > 0.
        max_change: Δ (m/s), > 0.

    Returns:
        [B, 2] the limited actions.

    A unit action along d_xy turns ġ by 0.1·0.5 = 0.05 m/s; the nearest action within 0.01 is
    0.2 of it (to round-off):

    >>> limit_lift_change([[1.0, 0.0]], [[0.0, 0.0]], [[0.02, 0.0, 0.04]], 0.1, 0.01).round(12)
    array([[0.2, 0. ]])
    """
    a = as_array("action", action)
    prev = as_array("previous", previous, a.shape)
    d = as_array("d", d, (*a.shape[:-1], 3))
    if a.shape[-1] != 2:
        raise InvalidInputError(f"action must hold 2-vectors, got shape {a.shape}")
    s = positive("max_speed", max_speed)
    delta = positive("max_change", max_change)
    up = d[..., 2] > 0
    u = np.where(up[..., None], d[..., :2] / np.where(up, d[..., 2], 1.0)[..., None], 0.0)
    uu = np.einsum("...i,...i->...", u, u)
    limit = np.einsum("...i,...i->...", prev, u) + delta / s
    excess = np.einsum("...i,...i->...", a, u) - limit
    bad = (excess > 0) & (uu > 0)
    if not bad.any():
        return a.copy()
    out = a.copy()
    ab, ub, eb, ubb = a[bad], u[bad], excess[bad], uu[bad]
    p0 = ab - (eb / ubb)[:, None] * ub  # the projection onto the line a'·u = L
    w = np.stack([-ub[:, 1], ub[:, 0]], axis=1) / np.sqrt(ubb)[:, None]  # along the line
    lo = np.full(len(ab), -np.inf)
    hi = np.full(len(ab), np.inf)
    for i in range(2):  # the segment of the line inside the box: p0 + t w, t in [lo, hi]
        wi = w[:, i]
        moving = np.abs(wi) > 1e-15
        safe = np.where(moving, wi, 1.0)
        t1, t2 = (-1.0 - p0[:, i]) / safe, (1.0 - p0[:, i]) / safe
        lo = np.where(moving, np.maximum(lo, np.minimum(t1, t2)), lo)
        hi = np.where(moving, np.minimum(hi, np.maximum(t1, t2)), hi)
    t = np.clip(0.0, lo, hi)
    out[bad] = np.clip(p0 + t[:, None] * w, -1.0, 1.0)  # the clip only trims round-off
    return out


def plate_contact_forces(c_top, c_bot, grasp_force: float, weight: float = 0.0,
                         c_mass=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quasi-static plate forces on the object (module doc), batched.

    Args:
        c_top: upper contacts [n, 3] (m).
        c_bot: lower contacts [n, 3] (m).
        grasp_force: f_g (N), > 0.
        weight: m g (N), ≥ 0.
        c_mass: world centres of mass [n, 3] (needed when weight > 0).

    Returns:
        (F_top [n, 3], F_bot [n, 3], axis_moment [n]).

    Raises:
        InvalidInputError: f_g ≤ 0 (no grasp: the contacts are lost), or d_z ≤ 0.
    """
    fg = float(grasp_force)
    if not (np.isfinite(fg) and fg > 0):
        raise InvalidInputError(
            f"grasp force f_g = {grasp_force} N: the plates must press (f_g > 0) or the contacts "
            "are lost"
        )
    ct = np.atleast_2d(np.asarray(c_top, dtype=np.float64))
    cb = np.atleast_2d(np.asarray(c_bot, dtype=np.float64))
    d = ct - cb
    if np.any(d[:, 2] <= 0):
        i = int(np.argmin(d[:, 2]))
        raise InvalidInputError(f"the upper contact must lie above the lower one, d = {d[i]}")
    W = np.zeros_like(d)
    W[:, 2] = -float(weight)
    if weight > 0:
        if c_mass is None:
            raise InvalidInputError("plate_contact_forces: c_mass is needed with a weight")
        e = np.atleast_2d(np.asarray(c_mass, dtype=np.float64)) - cb
        m = -np.cross(e, W)  # d × F_top must equal m
    else:
        m = np.zeros_like(d)
    dd = np.sum(d * d, axis=-1)
    axis_moment = -np.sum(m * d, axis=-1) / np.sqrt(dd)  # (e × W)·d̂, unbalanced
    m_perp = m - (np.sum(m * d, axis=-1) / dd)[:, None] * d
    Fp = np.cross(m_perp, d) / dd[:, None]  # d × Fp = m_perp
    s = (-fg - Fp[:, 2]) / d[:, 2]
    F_top = Fp + s[:, None] * d
    F_bot = -F_top - W
    return F_top, F_bot, axis_moment


def friction_report(model, states, grasp: GraspSpec) -> FrictionReport:
    """Quasi-static forces and the friction-cone margin along states [n, 17] of a plates model.

    Args:
        model: :class:`~rollrl.kinematics.plates.Plates` or
            :class:`~rollrl.kinematics.plates.PlateBall`.
        states: a trajectory (e.g. ``Plan.trajectory`` or a rollout), [n, 17].
        grasp: the :class:`GraspSpec`.
    """
    x = np.atleast_2d(as_array("states", states))
    c_top, c_bot = plate_contacts(model, x)
    weight = grasp.mass * grasp.gravity
    c_mass = None
    if weight > 0:
        R = x[:, :9].reshape(-1, 3, 3)
        c_mass = x[:, 9:12] + R @ np.asarray(grasp.com, dtype=np.float64)
    F_top, F_bot, axis_moment = plate_contact_forces(c_top, c_bot, grasp.grasp_force, weight,
                                                     c_mass)
    n_top, n_bot = -F_top[:, 2], F_bot[:, 2]
    t_top = np.hypot(F_top[:, 0], F_top[:, 1])
    t_bot = np.hypot(F_bot[:, 0], F_bot[:, 1])
    r_top, r_bot = t_top / n_top, t_bot / n_bot
    margin = grasp.mu - np.maximum(r_top, r_bot)
    worst = int(np.argmin(margin))
    feasible = bool(np.all(n_top > 0) and np.all(n_bot > 0) and margin[worst] >= 0)
    return FrictionReport(
        F_top, F_bot, n_top, n_bot, t_top, t_bot, r_top, r_bot, margin, axis_moment,
        float(grasp.mu), float(margin[worst]), worst, feasible,
    )  # fmt: skip
