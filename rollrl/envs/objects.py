"""Object sets for the rolling envs: the families of convex bodies and their fixed splits.

Notation (docs/design.md §3.2, §3.7; :mod:`rollrl.geometry.star`):

- ρ(u, v) = Σ_{l≤N} Σ_{|m|≤l} f_lm Y_lm(u, v): radius of a star-shaped body (m) about its body
  origin, f its spherical-harmonic coefficients, [p] with p = (N + 1)².
- κ₁ ≤ κ₂: principal curvatures (1/m); ρ_max the largest radius.  An object is admitted to a
  set only if it is *well* convex, κ₁·ρ_max ≥ ``MIN_CONVEXITY`` on the check grid (radius of
  curvature at most ρ_max/0.15): a barely convex body makes the contacts jump (s(n) moves by
  1/κ₁ per radian of rolling) and the support solve ill-conditioned.
- s(n): body-frame support point of direction n.

Families (semi-axes and radii in m):

| family | surface | parameters |
|---|---|---|
| ``sphere`` | ``Sphere`` | r = 0.03 (one object) |
| ``ellipsoids`` | ``Ellipsoid`` (exact) | semi-axes ~ U[0.015, 0.045] |
| ``superellipsoids`` | ``StarSurface.from_function`` | axes ~ U[0.018, 0.04]; ε ~ U[0.7, 1.25] |
| ``star`` | ``StarSurface``, N = 4 | f₀₀ = ρ̄√(4π), ρ̄ ~ U[0.02, 0.035]; f_lm ~ N(0, σ_l²) |
| ``mixed`` | the three families above, interleaved | |

with σ_l = 0.25 f₀₀ / (l(l + 1)√(2l + 1)) for the random star bodies (smooth: high degrees
decay) and the superellipsoids' projection keeping only the even degrees (the body is even).

The superellipsoid's inside–outside function (|x/a|^{2/ε₂} + |y/b|^{2/ε₂})^{ε₂/ε₁} + |z/c|^{2/ε₁}
evaluated on the unit direction d gives ρ(d) = F(d)^{−ε₁/2}; its projection onto degree 4 (the
degree of the cubic harmonics that carry the boxiness) is a smooth body (the exact shape has
flat or pointed spots, which are not strictly convex).

Splits: each family draws its ``train`` and ``test`` objects from two disjoint, fixed seed
sequences (``numpy.random.SeedSequence([family, split])``), rejecting bodies that are not well
convex, so the held-out objects are never seen in training and every process sees the same
objects.  Constructed sets are cached per process.

The rows of a vector env's physics hold these bodies through
:class:`~rollrl.geometry.support.ShapeBatch`, the batched support map.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from rollrl.errors import InvalidInputError
from rollrl.geometry import Ellipsoid, Sphere, StarSurface, ellipsoid_radius
from rollrl.geometry.harmonics import (
    degree_from_count,
    harmonic_indices,
    n_coefficients,
    pad_coefficients,
    real_sph_harm,
    sphere_quadrature,
)
from rollrl.geometry.surface import Surface

__all__ = [
    "DEFAULT_COUNTS",
    "FAMILIES",
    "MIN_CONVEXITY",
    "SPLITS",
    "ObjectSet",
    "RollingObject",
    "object_set",
]

MIN_CONVEXITY = 0.15
"""Admission rule of the sets: κ₁·ρ_max ≥ this on the convexity check grid."""

SPLITS = ("train", "test")
"""The fixed splits of every object set."""

DEFAULT_COUNTS = {"train": 32, "test": 8}
"""Bodies per family in each split unless a count is given."""
_FAMILY_IDS = {"sphere": 0, "ellipsoids": 1, "superellipsoids": 2, "star": 3,
               "ellipsoids-wide": 4, "superellipsoids-wide": 5, "eggs": 6}
WIDE_FAMILIES = ("ellipsoids-wide", "superellipsoids-wide", "eggs")
"""The families of aspect ratio up to 4 and semi-axes of 10 to 55 mm (issue 13)."""
FAMILIES = (*_FAMILY_IDS, "mixed", "wide", "hard")
"""Names accepted by :func:`object_set`."""

WIDE_LONG_AXIS = (0.02, 0.055)
"""Range of the longest semi-axis (m) of the wide families."""
WIDE_MIN_AXIS = 0.010
"""The shortest semi-axis (m) a wide-family body may have."""
WIDE_MAX_ASPECT = 4.0
"""The largest aspect ratio (longest / shortest semi-axis) of the wide families."""
HARD_ASPECT = 2.5
"""A body is *hard* (set ``"hard"``) with aspect ratio ρ_max/ρ_min ≥ this ..."""
HARD_SIZE = (0.0125, 0.05)
"""... or at the size extremes: ρ_min below the first or ρ_max above the second bound (m)."""


@dataclass(frozen=True)
class RollingObject:
    """One convex body of an object set.

    Attributes:
        name: unique within its set, e.g. ``"star/train/3"``.
        family: ``"sphere"``, ``"ellipsoids"``, ``"superellipsoids"`` or ``"star"``.
        surface: the true surface in its body frame (strictly convex).
        semi_axes: (a, b, c) in m for spheres and ellipsoids (closed-form support map), else
            None.
        coefficients: f of ρ (body frame, m), [(N + 1)²] at the body's own degree N: exact for
            harmonic bodies (N = 4), the L² projection onto degree 6
            for spheres and ellipsoids (for shape observations only; their kinematics is exact).
        max_radius: ρ_max, m.
        centrally_symmetric: whether s(−n) = −s(n).
    """

    name: str
    family: str
    surface: Surface
    semi_axes: tuple[float, float, float] | None
    coefficients: np.ndarray
    max_radius: float
    centrally_symmetric: bool


def _project(rho_fn, degree: int) -> np.ndarray:
    return StarSurface.from_function(rho_fn, degree).coefficients.copy()


def _ellipsoid_rho(a, b, c):
    def rho(u, v):
        d = np.stack([np.cos(v) * np.cos(u), np.cos(v) * np.sin(u), np.sin(v)], axis=-1)
        return ellipsoid_radius((a, b, c), d)

    return rho


def _superellipsoid_rho(a, b, c, e1, e2):
    def rho(u, v):
        d = np.stack([np.cos(v) * np.cos(u), np.cos(v) * np.sin(u), np.sin(v)])
        xy = np.abs(d[0] / a) ** (2 / e2) + np.abs(d[1] / b) ** (2 / e2)
        return (xy ** (e2 / e1) + np.abs(d[2] / c) ** (2 / e1)) ** (-e1 / 2)

    return rho


def _well_convex(s: StarSurface) -> bool:
    return bool(s.is_convex and s.convexity.min_curvature * s.max_radius >= MIN_CONVEXITY)


def _wide_axes(rng: np.random.Generator) -> tuple[float, float, float] | None:
    """Semi-axes (a, b, c) of a wide-family body, or None below :data:`WIDE_MIN_AXIS`.

    Longest L ~ U(:data:`WIDE_LONG_AXIS`), aspect ~ log-uniform on [1, 4], the middle axis
    log-uniform between; the axes in random order.
    """
    L = rng.uniform(*WIDE_LONG_AXIS)
    aspect = np.exp(rng.uniform(0.0, np.log(WIDE_MAX_ASPECT)))
    middle = aspect ** rng.uniform(0.0, 1.0)
    axes = np.array([L, L / middle, L / aspect])[rng.permutation(3)]
    if axes.min() < WIDE_MIN_AXIS:
        return None
    return tuple(float(a) for a in axes)


_MOMENT_Q = sphere_quadrature(16)
_ASPECT_GRID = sphere_quadrature(24)
_ASPECT_Y = real_sph_harm(6, _ASPECT_GRID.u, _ASPECT_GRID.v).value  # [G, 49]: degrees ≤ 6


def aspect_ratio(obj: RollingObject) -> float:
    """ρ_max/ρ_min of a body (exact for ellipsoids, on a fine grid otherwise)."""
    if obj.semi_axes is not None:
        return max(obj.semi_axes) / min(obj.semi_axes)
    rho = _grid_radius(obj)
    return float(rho.max() / rho.min())


def _grid_radius(obj: RollingObject) -> np.ndarray:
    f = obj.coefficients[: _ASPECT_Y.shape[1]]
    return _ASPECT_Y[:, : f.shape[0]] @ f


def min_radius(obj: RollingObject) -> float:
    """ρ_min of a body (m; exact for ellipsoids, on a fine grid otherwise)."""
    if obj.semi_axes is not None:
        return min(obj.semi_axes)
    return float(_grid_radius(obj).min())


def radial_moment(obj: RollingObject) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (ascending, m⁴) [3] and body-frame eigenvectors [3, 3] (columns) of M.

    M = ∮ ρ(d)² d dᵀ dΩ is the second moment of the radial function over directions.  For an
    ellipsoid the eigenvectors are its semi-axes, ordered as they are; quadrature of degree 16.
    """
    f = obj.coefficients
    Y = real_sph_harm(degree_from_count(f.shape[0]), _MOMENT_Q.u, _MOMENT_Q.v).value
    rho = Y @ f
    d = np.stack([np.cos(_MOMENT_Q.v) * np.cos(_MOMENT_Q.u),
                  np.cos(_MOMENT_Q.v) * np.sin(_MOMENT_Q.u), np.sin(_MOMENT_Q.v)], -1)
    M = np.einsum("g,gi,gj->ij", _MOMENT_Q.weight * rho**2, d, d)
    return np.linalg.eigh(M)


def long_axis(obj: RollingObject) -> np.ndarray:
    """The body-frame unit long axis [3]: the top eigenvector of :func:`radial_moment`'s M.

    Its sign is arbitrary.

    Example:
        >>> body = object_set("ellipsoids").objects[0]
        >>> int(np.argmax(np.abs(long_axis(body)))) == int(np.argmax(body.semi_axes))
        True
    """
    return radial_moment(obj)[1][:, -1]


def elongation(obj: RollingObject) -> str:
    """A body's form: "prolate" (cigar-like) or "oblate" (disc-like).

    Its principal radii r₁ ≤ r₂ ≤ r₃ (an ellipsoid's semi-axes, else the square roots of
    :func:`radial_moment`'s eigenvalues, monotone in them) are prolate when r₃/r₂ > r₂/r₁.

    Example:
        >>> elongation(object_set("ellipsoids").objects[0]) in ("prolate", "oblate")
        True
    """
    r = (np.sort(obj.semi_axes) if obj.semi_axes is not None
         else np.sqrt(radial_moment(obj)[0]))
    return "prolate" if r[2] / r[1] > r[1] / r[0] else "oblate"


def is_hard(obj: RollingObject) -> bool:
    """Aspect ratio ≥ :data:`HARD_ASPECT`, or ρ_min or ρ_max outside :data:`HARD_SIZE`."""
    return (aspect_ratio(obj) >= HARD_ASPECT or min_radius(obj) < HARD_SIZE[0]
            or obj.max_radius > HARD_SIZE[1])


def _draw(family: str, rng: np.random.Generator, name: str) -> RollingObject | None:
    """One candidate body of ``family`` (None if rejected as not well convex)."""
    if family == "ellipsoids-wide":
        axes = _wide_axes(rng)
        if axes is None:
            return None
        coef = _project(_ellipsoid_rho(*axes), 6)
        return RollingObject(
            name, family, Ellipsoid(axes), axes, coef, max(axes), centrally_symmetric=True
        )
    if family in ("superellipsoids-wide", "eggs"):
        axes = _wide_axes(rng)
        if axes is None:
            return None
        if family == "superellipsoids-wide":  # capsule-, disc- and box-like
            e1, e2 = rng.uniform(0.7, 1.25, 2)
            f = _project(_superellipsoid_rho(*axes, e1, e2), 6)
            l, _ = harmonic_indices(6)
            f[l % 2 == 1] = 0.0  # even body
        else:  # an ellipsoid thickened towards one end of its longest axis
            k = int(np.argmax(axes))
            taper = rng.uniform(0.1, 0.3)
            base = _ellipsoid_rho(*(a / (1.0 + taper) for a in axes))  # ρ_max ≤ L

            def egg(u, v):
                d = np.stack([np.cos(v) * np.cos(u), np.cos(v) * np.sin(u), np.sin(v)])
                return base(u, v) * (1.0 + taper * d[k])

            f = _project(egg, 6)
        s = StarSurface(f, 6, name=name)
        if not _well_convex(s):
            return None
        return RollingObject(name, family, s, None, f, s.max_radius, family != "eggs")
    if family == "ellipsoids":
        axes = tuple(float(a) for a in rng.uniform(0.015, 0.045, 3))
        coef = _project(_ellipsoid_rho(*axes), 6)
        return RollingObject(
            name, family, Ellipsoid(axes), axes, coef, max(axes), centrally_symmetric=True
        )
    if family == "superellipsoids":
        a, b, c = rng.uniform(0.018, 0.04, 3)
        e1, e2 = rng.uniform(0.7, 1.25, 2)
        f = _project(_superellipsoid_rho(a, b, c, e1, e2), 4)
        l, _ = harmonic_indices(4)
        f[l % 2 == 1] = 0.0  # the body is even: drop the projection's rounding in odd degrees
        s = StarSurface(f, 4, name=name)
        if not _well_convex(s):
            return None
        return RollingObject(name, family, s, None, f, s.max_radius, True)
    if family == "star":
        N = 4
        l, _ = harmonic_indices(N)
        f = np.zeros(n_coefficients(N))
        f[0] = rng.uniform(0.02, 0.035) * np.sqrt(4 * np.pi)
        ll = l[1:]
        sigma = 0.25 * f[0] / (ll * (ll + 1) * np.sqrt(2 * ll + 1))
        f[1:] = rng.standard_normal(f.shape[0] - 1) * sigma
        s = StarSurface(f, N, name=name)
        if not _well_convex(s):
            return None
        return RollingObject(name, family, s, None, f, s.max_radius, False)
    raise InvalidInputError(f"unknown object family {family!r}; choose one of {FAMILIES}")


@dataclass(frozen=True)
class ObjectSet:
    """A fixed, named list of convex bodies (one split of one family).

    Attributes:
        name: the family, e.g. ``"star"``.
        split: ``"train"`` or ``"test"``.
        objects: the bodies, in a fixed order (indices are the ``object`` reset option).
    """

    name: str
    split: str
    objects: tuple[RollingObject, ...]

    def __len__(self) -> int:
        return len(self.objects)

    def __getitem__(self, i: int) -> RollingObject:
        return self.objects[i]

    def coefficients(self, degree: int) -> np.ndarray:
        """All objects' f truncated or zero-padded to degree N, [n_objects, (N + 1)²] (m).

        Truncating an L² projection is the L² projection onto the lower degree (the harmonics
        are orthonormal), so row i is the best degree-N approximation of body i's ρ.
        """
        p = n_coefficients(degree)
        out = np.zeros((len(self.objects), p))
        for i, o in enumerate(self.objects):
            k = min(p, o.coefficients.shape[0])
            out[i, :k] = o.coefficients[:k]
        return out


@functools.cache
def _family(family: str, split: str, count: int) -> ObjectSet:
    if family == "sphere":
        s = Sphere(0.03)
        coef = pad_coefficients(StarSurface.sphere(0.03).coefficients.copy(), 6)
        obj = RollingObject(f"sphere/{split}/0", "sphere", s, (0.03,) * 3, coef, 0.03, True)
        return ObjectSet(family, split, (obj,))
    seq = np.random.SeedSequence([_FAMILY_IDS[family], SPLITS.index(split)])
    rng = np.random.default_rng(seq)
    objects: list[RollingObject] = []
    # One stream per family and split, drawn in order: a larger ``count`` extends the default
    # set (its first bodies are the default ones) and never reaches the other split's stream.
    for _ in range(50 * count):
        if len(objects) == count:
            break
        obj = _draw(family, rng, f"{family}/{split}/{len(objects)}")
        if obj is not None:
            objects.append(obj)
    else:  # pragma: no cover - the acceptance rates are ~50 %
        raise RuntimeError(f"object set {family}/{split}: too many rejected draws")
    return ObjectSet(family, split, tuple(objects))


def object_set(name: str = "mixed", split: str = "train", count: int | None = None) -> ObjectSet:
    """The object set ``name`` (one of :data:`FAMILIES`), split ``"train"`` or ``"test"``.

    ``count`` is the number of bodies per family (default :data:`DEFAULT_COUNTS` of the split:
    32 train, 8 test; the sphere set has one body whatever the count).  A larger count extends the
    default set: its first bodies are the default ones, and the splits never share a body.

    Cached: the first call of a family builds and convexity-checks its bodies (about a second
    per 100), later calls return the same objects.

    Raises:
        InvalidInputError: an unknown set name or split, or a count that is not an integer in
            [1, 10000].
    """
    if name not in FAMILIES:
        raise InvalidInputError(f"object_set: unknown set {name!r}; choose one of {FAMILIES}")
    if split not in SPLITS:
        raise InvalidInputError(f"object_set: unknown split {split!r}; choose one of {SPLITS}")
    if count is None:
        count = DEFAULT_COUNTS[split]
    if isinstance(count, bool) or not isinstance(count, int | np.integer) \
            or not 1 <= count <= 10000:
        raise InvalidInputError(
            f"object_set: count (bodies per family) must be an integer in [1, 10000], got "
            f"{count!r}"
        )
    count = int(count)
    if name not in ("mixed", "wide", "hard"):
        return _family(name, split, count)
    families = ("ellipsoids", "superellipsoids", "star")
    if name != "mixed":
        families += WIDE_FAMILIES
    parts = [_family(f, split, count).objects for f in families]
    bodies = tuple(o for group in zip(*parts, strict=True) for o in group)
    if name == "hard":
        bodies = tuple(o for o in bodies if is_hard(o))
    return ObjectSet(name, split, bodies)
