"""Shared fixtures: a tiny PlateBall training config (seconds to train); a star body at random
poses with a drifted pose prior (the pose-correction tests); the harmonic map of a placed
ellipsoid (the pose-correction and joint-estimate tests)."""

import pathlib
from dataclasses import dataclass

import numpy as np
import pytest

CONFIGS = pathlib.Path(__file__).resolve().parents[1] / "configs"

TINY = """
inherit: {base}
name: tiny
policy: {{net_arch: [16, 16]}}
ppo: {{n_steps: 16, batch_size: 128, n_epochs: 2}}
train: {{total_timesteps: 2048, n_envs: 16, eval_every: 1024, eval_episodes: 8,
        checkpoint_every: 1024}}
eval: {{episodes: 3, compare: [random]}}
"""


@pytest.fixture
def tiny_path(tmp_path):
    """A tiny PlateBall config file (16 envs, 2048 steps, evaluations and checkpoints at 1024)."""
    path = tmp_path / "tiny.yaml"
    path.write_text(TINY.format(base=CONFIGS / "plateball.yaml"))
    return path


@dataclass(frozen=True)
class DriftedStar:
    """A star body between the plates at n random true poses, and a drifted pose prior.

    Attributes:
        obj: the body (the first of the star family's test split; degree 4, so its
            coefficients are an exact map).
        R, o: the true poses, [n, 3, 3] and [n, 3] (m).
        c1, c2: the true upper and lower contacts, [n, 3] (m).
        f: the map, the body's coefficients per row, [n, p] (m).
        Rp, op: the prior, R and o perturbed by N(0, drift_sd²) per component, [n, 3, 3], [n, 3].
        P: the prior's covariance, diag(prior_sd[0]², ×3, prior_sd[1]², ×3), [n, 6, 6].
        rng: the generator after these draws (a test's later draws continue it).
    """

    obj: object
    R: np.ndarray
    o: np.ndarray
    c1: np.ndarray
    c2: np.ndarray
    f: np.ndarray
    Rp: np.ndarray
    op: np.ndarray
    P: np.ndarray
    rng: np.random.Generator


def drifted_star(n: int, seed: int, drift_sd: tuple[float, float],
                 prior_sd: tuple[float, float]) -> DriftedStar:
    """The :class:`DriftedStar` of seed ``seed`` (drift_sd, prior_sd: rotation in rad, offset
    in m)."""
    from rollrl.envs.objects import object_set
    from rollrl.geometry.so3 import exp_so3, matrix_to_quat, random_rotations
    from rollrl.kinematics.plates import Plates

    obj = object_set("star", "test")[0]
    plates = Plates(obj.surface)
    rng = np.random.default_rng(seed)
    x = plates.initial_state(matrix_to_quat(random_rotations(n, rng)))
    R, o = plates.rotation(x), x[:, 9:12]
    c1, c2 = plates.contacts(x)
    Rp = exp_so3(rng.normal(0, drift_sd[0], (n, 3))) @ R
    op = o + rng.normal(0, drift_sd[1], (n, 3))
    P = np.zeros((n, 6, 6))
    P[:, :3, :3] = np.eye(3) * prior_sd[0] ** 2
    P[:, 3:, 3:] = np.eye(3) * prior_sd[1] ** 2
    return DriftedStar(obj, R, o, c1, c2, np.tile(obj.coefficients, (n, 1)), Rp, op, P, rng)


@pytest.fixture
def star_prior():
    """:func:`drifted_star`: a star body at random poses with a drifted pose prior."""
    return drifted_star


def placed_ellipsoid_coefficients(axes, R0: np.ndarray, shift: np.ndarray,
                                  degree: int) -> np.ndarray:
    """Degree-N L² projection of ρ of the ellipsoid ``axes`` (m) placed by x ↦ R0 x + shift,
    about the origin, [p] (:func:`rollrl.geometry.ellipsoid_radius`: the map of a body in an
    estimate's frame)."""
    from rollrl.geometry import StarSurface, ellipsoid_radius

    def rho(u, v):
        d = np.stack([np.cos(v) * np.cos(u), np.cos(v) * np.sin(u), np.sin(v)], axis=-1)
        return ellipsoid_radius(axes, d, R0, shift)

    return StarSurface.from_function(rho, degree).coefficients


@pytest.fixture
def placed_ellipsoid():
    """:func:`placed_ellipsoid_coefficients`: a placed ellipsoid's harmonic map."""
    return placed_ellipsoid_coefficients
