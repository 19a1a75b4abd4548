import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

from flightjax import rotations as rot


def random_quats(n, seed=0):
    q = np.random.default_rng(seed).normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_matrix_is_rotation_and_matches_hamilton_product():
    for q in random_quats(50):
        R = np.asarray(rot.quat_to_matrix(jnp.asarray(q)))
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-13)
        v = np.random.default_rng(1).normal(size=3)
        qv = rot.quat_multiply(rot.quat_multiply(q, jnp.concatenate([jnp.zeros(1), v])),
                               rot.quat_conjugate(jnp.asarray(q)))
        np.testing.assert_allclose(qv[1:], R @ v, atol=1e-13)


def test_matrix_to_quat_round_trip_all_branches():
    qs = list(random_quats(200, seed=3))
    # Rotations by ~180 deg about each axis exercise every branch of Shepperd's method.
    qs += [np.array([0.0, 1, 0, 0]), np.array([0.0, 0, 1, 0]), np.array([0.0, 0, 0, 1]),
           np.array([1.0, 0, 0, 0])]
    for q in qs:
        q = q * np.sign(q[0]) if q[0] != 0 else q
        back = np.asarray(rot.matrix_to_quat(rot.quat_to_matrix(jnp.asarray(q))))
        # q and -q are the same rotation
        err = min(np.abs(back - q).max(), np.abs(back + q).max())
        assert err < 1e-12


def test_euler_round_trip_and_meaning():
    rng = np.random.default_rng(4)
    for _ in range(100):
        roll, yaw = rng.uniform(-np.pi, np.pi, 2)
        pitch = rng.uniform(-np.pi / 2 + 1e-3, np.pi / 2 - 1e-3)
        q = rot.quat_from_euler(roll, pitch, yaw)
        np.testing.assert_allclose(rot.quat_to_euler(q), [roll, pitch, yaw], atol=1e-10)
    # Pitch up by 10 deg: the body x axis points up (negative world z in NED).
    R = rot.quat_to_matrix(rot.quat_from_euler(0.0, np.deg2rad(10), 0.0))
    assert R[2, 0] == pytest.approx(-np.sin(np.deg2rad(10)))
    # Yaw 90 deg: nose points east (world +y).
    R = rot.quat_to_matrix(rot.quat_from_euler(0.0, 0.0, np.pi / 2))
    np.testing.assert_allclose(R[:, 0], [0, 1, 0], atol=4e-15)
    # Roll right 90 deg: the right wing (body +y) points down (world +z).
    R = rot.quat_to_matrix(rot.quat_from_euler(np.pi / 2, 0.0, 0.0))
    np.testing.assert_allclose(R[:, 1], [0, 0, 1], atol=4e-15)


def test_quat_derivative_matches_rotation_rate():
    # d/dt R = R [omega]_x for q' = q (0, omega)/2
    q = jnp.asarray(random_quats(1, seed=5)[0])
    w = jnp.array([0.3, -1.2, 0.7])
    dq = rot.quat_derivative(q, w)
    dR = jax.jacfwd(rot.quat_to_matrix)(q) @ dq
    R = rot.quat_to_matrix(q)
    W = jnp.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    np.testing.assert_allclose(dR, R @ W, atol=1e-13)


def test_axis_angle_matches_quaternion():
    axis = jnp.array([1.0, 2.0, -0.5])
    axis = axis / jnp.linalg.norm(axis)
    a = 0.8
    q = jnp.concatenate([jnp.cos(a / 2)[None], jnp.sin(a / 2) * axis])
    np.testing.assert_allclose(rot.axis_angle_matrix(axis, a), rot.quat_to_matrix(q),
                               atol=1e-14)


def test_grads():
    q = jnp.asarray(random_quats(1, seed=6)[0])
    check_grads(rot.quat_to_matrix, (q,), order=2, modes=("fwd", "rev"))
    check_grads(lambda r, p, y: rot.quat_from_euler(r, p, y), (0.1, 0.2, 0.3), order=2,
                modes=("fwd", "rev"))
    check_grads(rot.quat_to_euler, (q,), order=1, modes=("fwd", "rev"))
    check_grads(lambda q: rot.matrix_to_quat(rot.quat_to_matrix(q)), (q,), order=1,
                modes=("fwd", "rev"))
