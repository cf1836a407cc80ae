"""Per-env counter-based random streams, batched (reproducible sub-env by sub-env).

Notation: every env b owns a 64-bit key k_b (from its seed) and an episode counter e_b.  A draw
is a pure function of (k_b, e_b, stream, j): SplitMix64 (Steele, Lea & Flood 2014) applied to a
mix of the four, so

- env b of a batched vector env seeded s draws exactly what a single env reset with seed s + b
  draws, episode after episode, whatever the other envs do;
- resetting any subset of envs draws for all of them in one array operation (no Python loop
  and no per-env ``numpy.random.Generator``).

Streams separate independent uses within an episode (reset distribution, sensor noise, ...).
"""

from __future__ import annotations

import numpy as np

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = (np.uint64(s) for s in (30, 27, 31, 11))

RESET_STREAM = 1
"""Stream of the reset distribution (orientations, goal, object choice)."""
NOISE_STREAM = 2
"""Stream of the sensor noise (one sub-stream per step)."""
SPIN_STREAM = 4
"""Stream of the spin episodes' draws (TaskConfig.spin_fraction); its own, so that the other
draws are the same with and without spin episodes.  (Noise streams are 2 + 16·reading.)"""


def _mix(z: np.ndarray) -> np.ndarray:
    """The SplitMix64 finalizer, element-wise on uint64 arrays (wrapping arithmetic)."""
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


def seed_key(seed) -> np.ndarray:
    """64-bit keys of integer seeds (any shape), uint64 [...]."""
    s = np.asarray(seed, dtype=np.int64).astype(np.uint64)
    with np.errstate(over="ignore"):
        return _mix(s * _GOLDEN + np.uint64(0x632BE59BD9B4E019))


def uniform(key: np.ndarray, counter: np.ndarray, stream, n: int) -> np.ndarray:
    """N uniforms in [0, 1) per env, float64 [k, n] (or [k, S, n] for S streams).

    Args:
        key: env keys, uint64 [k].
        counter: episode (or step) counters, uint64 [k].
        stream: which independent stream (e.g. :data:`RESET_STREAM`), or several, int [S]
            (each the same draws as that stream alone: the sensor's k readings of a step at once).
        n: draws per env.
    """
    key = np.asarray(key, dtype=np.uint64)
    counter = np.asarray(counter, dtype=np.uint64)
    streams = np.asarray(stream, dtype=np.uint64)
    with np.errstate(over="ignore"):
        if streams.ndim:
            key, counter = key[:, None], counter[:, None]
        base = _mix(key ^ _mix(counter * _GOLDEN + streams * _M1))
        j = np.arange(1, n + 1, dtype=np.uint64) * _GOLDEN
        z = _mix(base[..., None] + j)
    return (z >> _S11).astype(np.float64) * (1.0 / 9007199254740992.0)


def normal(key: np.ndarray, counter: np.ndarray, stream, n: int) -> np.ndarray:
    """N standard normals per env by the Box–Muller transform, float64 [k, n] ([k, S, n])."""
    m = (n + 1) // 2
    u = uniform(key, counter, stream, 2 * m)
    r = np.sqrt(-2.0 * np.log1p(-u[..., :m]))  # 1 − u ∈ (0, 1]: finite logarithm
    t = 2.0 * np.pi * u[..., m:]
    return np.concatenate([r * np.cos(t), r * np.sin(t)], axis=-1)[..., :n]


def haar_quaternions(normals4: np.ndarray) -> np.ndarray:
    """Uniform (Haar) random rotations as quaternions (w, x, y, z), w ≥ 0, from normals [k, 4]."""
    q = normals4 / np.linalg.norm(normals4, axis=-1, keepdims=True)
    return np.where(q[:, :1] < 0, -q, q)
