import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rollrl.errors import InvalidInputError
from rollrl.geometry import so3


@pytest.fixture
def rng():
    return np.random.default_rng(7)


def test_exp_matches_scipy_including_small_and_near_pi(rng):
    w = rng.standard_normal((200, 3))
    w[:20] *= 1e-7
    w[20:40] *= np.pi / np.linalg.norm(w[20:40], axis=1, keepdims=True) * (1 - 1e-9)
    np.testing.assert_allclose(so3.exp_so3(w), Rotation.from_rotvec(w).as_matrix(), atol=1e-14)


def test_log_inverts_exp_on_principal_branch(rng):
    w = rng.standard_normal((200, 3))
    w *= (rng.uniform(0, np.pi * 0.999, 200) / np.linalg.norm(w, axis=1))[:, None]
    np.testing.assert_allclose(so3.log_so3(so3.exp_so3(w)), w, atol=1e-10)


def test_quaternion_order_is_wxyz(rng):
    q = rng.standard_normal((50, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    R_scipy = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()
    np.testing.assert_allclose(so3.quat_to_matrix(q), R_scipy, atol=1e-14)
    back = so3.matrix_to_quat(R_scipy)
    np.testing.assert_allclose(np.abs(np.sum(back * q, axis=1)), 1.0, atol=1e-12)
    assert np.all(back[:, 0] >= 0)


def test_quat_multiply_matches_matrix_product(rng):
    q1, q2 = rng.standard_normal((2, 30, 4))
    q1 /= np.linalg.norm(q1, axis=1, keepdims=True)
    q2 /= np.linalg.norm(q2, axis=1, keepdims=True)
    np.testing.assert_allclose(
        so3.quat_to_matrix(so3.quat_multiply(q1, q2)),
        so3.quat_to_matrix(q1) @ so3.quat_to_matrix(q2),
        atol=1e-13,
    )


def test_geodesic_angle_is_rotation_angle(rng):
    w = rng.standard_normal((100, 3))
    w *= (rng.uniform(0, np.pi, 100) / np.linalg.norm(w, axis=1))[:, None]
    q0 = so3.matrix_to_quat(so3.random_rotations(100, rng))
    q1 = so3.quat_multiply(so3.matrix_to_quat(so3.exp_so3(w)), q0)
    np.testing.assert_allclose(so3.geodesic_angle(q1, q0), np.linalg.norm(w, axis=1), atol=1e-7)


def test_hat_vee(rng):
    a, b = rng.standard_normal((2, 10, 3))
    np.testing.assert_allclose(np.einsum("bij,bj->bi", so3.hat(a), b), np.cross(a, b), atol=1e-15)
    np.testing.assert_allclose(so3.vee(so3.hat(a)), a)


def test_geodesic_angle_rejects_nan():
    with pytest.raises(InvalidInputError, match="q1"):
        so3.geodesic_angle([np.nan, 0, 0, 1], [1, 0, 0, 0])
