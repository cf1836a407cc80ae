"""Batched rotations: hat map, exponential and logarithm on SO(3), quaternions.

Notation: R ∈ SO(3) as [..., 3, 3] matrices; ω ∈ R³ as [..., 3]; quaternions q = (w, x, y, z)
as [..., 4] (rollrl's public order, MuJoCo's); scipy uses (x, y, z, w) and is converted at its
boundary only. These are written out in numpy (rather than calling scipy's Rotation) because they
sit on the hot path of every batched integrator step, where scipy's per-call overhead dominates;
the tests check them against scipy.
"""

from __future__ import annotations

import numpy as np

from rollrl._validation import as_array


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product a × b over the last axis, [..., 3] x [..., 3] -> [..., 3].

    Component-wise, because ``np.cross`` spends most of its time in axis bookkeeping on the
    small batches of the kinematics' hot path.
    """
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def hat(w: np.ndarray) -> np.ndarray:
    """Skew matrix [w]× with [w]× v = w × v.  w: [..., 3] -> [..., 3, 3]."""
    w = np.asarray(w, dtype=np.float64)
    out = np.zeros((*w.shape[:-1], 3, 3))
    out[..., 0, 1] = -w[..., 2]
    out[..., 0, 2] = w[..., 1]
    out[..., 1, 0] = w[..., 2]
    out[..., 1, 2] = -w[..., 0]
    out[..., 2, 0] = -w[..., 1]
    out[..., 2, 1] = w[..., 0]
    return out


def vee(W: np.ndarray) -> np.ndarray:
    """Inverse of :func:`hat` on the skew part.  W: [..., 3, 3] -> [..., 3]."""
    W = np.asarray(W, dtype=np.float64)
    return 0.5 * np.stack(
        [W[..., 2, 1] - W[..., 1, 2], W[..., 0, 2] - W[..., 2, 0], W[..., 1, 0] - W[..., 0, 1]],
        axis=-1,
    )


def exp_so3(w: np.ndarray) -> np.ndarray:
    """Rodrigues' formula exp([w]×).  w: [..., 3] rotation vector -> [..., 3, 3].

    Uses the Taylor series of sin θ/θ and (1 − cos θ)/θ² for θ < 1e-4, so it is exact to
    machine precision at θ = 0 and smooth there.
    """
    w = np.asarray(w, dtype=np.float64)
    th2 = np.einsum("...i,...i->...", w, w)
    th = np.sqrt(th2)
    small = th < 1e-4
    safe = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(safe)) / (safe * safe))
    W = hat(w)
    WW = W @ W
    eye = np.broadcast_to(np.eye(3), W.shape)
    return eye + a[..., None, None] * W + b[..., None, None] * WW


def log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation vector of R (principal branch, angle in [0, π]).  R: [..., 3, 3] -> [..., 3].

    Goes through the quaternion, which is well conditioned at every angle including π.
    """
    return quat_to_rotvec(matrix_to_quat(R))


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a quaternion (w, x, y, z), normalized first.  [..., 4] -> [..., 3, 3]."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    out = np.empty((*q.shape[:-1], 3, 3))
    out[..., 0, 0] = 1 - 2 * (y * y + z * z)
    out[..., 0, 1] = 2 * (x * y - w * z)
    out[..., 0, 2] = 2 * (x * z + w * y)
    out[..., 1, 0] = 2 * (x * y + w * z)
    out[..., 1, 1] = 1 - 2 * (x * x + z * z)
    out[..., 1, 2] = 2 * (y * z - w * x)
    out[..., 2, 0] = 2 * (x * z - w * y)
    out[..., 2, 1] = 2 * (y * z + w * x)
    out[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return out


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Quaternion (w, x, y, z) with w ≥ 0 of a rotation matrix.  [..., 3, 3] -> [..., 4].

    Shepperd's method, batched: of the four algebraically equal expressions the one with the
    largest pivot (1 + tr R, or 1 + 2R_ii − tr R) is used, so it is accurate at every angle.
    """
    R = np.asarray(R, dtype=np.float64)
    r00, r11, r22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    tr = r00 + r11 + r22
    pivots = np.stack([tr, r00, r11, r22], axis=-1)
    k = np.argmax(pivots, axis=-1)
    d21, d02, d10 = (
        R[..., 2, 1] - R[..., 1, 2],
        R[..., 0, 2] - R[..., 2, 0],
        R[..., 1, 0] - R[..., 0, 1],
    )
    s21, s02, s10 = (
        R[..., 2, 1] + R[..., 1, 2],
        R[..., 0, 2] + R[..., 2, 0],
        R[..., 1, 0] + R[..., 0, 1],
    )
    cand = np.stack(
        [
            np.stack([1 + tr, d21, d02, d10], axis=-1),
            np.stack([d21, 1 + 2 * r00 - tr, s10, s02], axis=-1),
            np.stack([d02, s10, 1 + 2 * r11 - tr, s21], axis=-1),
            np.stack([d10, s02, s21, 1 + 2 * r22 - tr], axis=-1),
        ],
        axis=-2,
    )  # [..., 4 cases, 4]
    q = np.take_along_axis(cand, k[..., None, None], axis=-2)[..., 0, :]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def quat_to_rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vector of a quaternion (w, x, y, z), angle in [0, π].  [..., 4] -> [..., 3]."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    q = np.where(q[..., :1] < 0, -q, q)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1)
    angle = 2.0 * np.arctan2(s, q[..., 0])
    small = s < 1e-8
    scale = np.where(small, 2.0 / np.maximum(q[..., 0], 1e-300), angle / np.where(small, 1.0, s))
    return v * scale[..., None]


def quat_multiply(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Hamilton product q1 ⊗ q2 of (w, x, y, z) quaternions.  [..., 4] x [..., 4] -> [..., 4]."""
    q1 = np.asarray(q1, dtype=np.float64)
    q2 = np.asarray(q2, dtype=np.float64)
    w1, x1, y1, z1 = np.moveaxis(q1, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(q2, -1, 0)
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def geodesic_angle(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Geodesic distance θ = 2·arccos|⟨q1, q2⟩| ∈ [0, π] of unit quaternions.  -> [...]."""
    q1 = as_array("q1", q1, (4,))
    q2 = as_array("q2", q2, (4,))
    q1 = q1 / np.linalg.norm(q1, axis=-1, keepdims=True)
    q2 = q2 / np.linalg.norm(q2, axis=-1, keepdims=True)
    dot = np.abs(np.sum(q1 * q2, axis=-1))
    return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))


def rotation_angle_between(R1: np.ndarray, R2: np.ndarray) -> np.ndarray:
    """Geodesic angle between rotation matrices, |log(R1 R2ᵀ)|.  [..., 3, 3] -> [...]."""
    return np.linalg.norm(log_so3(np.asarray(R1) @ np.swapaxes(np.asarray(R2), -1, -2)), axis=-1)


def random_rotations(n: int, rng: np.random.Generator) -> np.ndarray:
    """Draw n rotation matrices uniformly (Haar measure) from SO(3).  -> [n, 3, 3]."""
    q = rng.standard_normal((n, 4))
    return quat_to_matrix(q)
