"""Rotations: unit quaternions, rotation matrices and roll/pitch/yaw angles.

Conventions (docs/model.md, section 1):

- Quaternions are scalar first, ``q = (w, x, y, z)``.
- ``q_wb`` maps body vectors to world vectors: ``v_w = rotate(q_wb, v_b) = R(q_wb) @ v_b``.
- Euler angles are the aerospace z-y-x sequence: ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``,
  radians, world NED / body FRD.

Every function takes its quaternions and vectors components first: one quaternion is
``(4,)``, and ``(4, *L)`` is one per lane (the kernel layout, :mod:`.layout`), so the same
function serves one aircraft and a batch; or batch the ``(4,)`` forms with ``jax.vmap``.
They are branch-free except :func:`matrix_to_quat` (one ``(3, 3)`` matrix), which
selects among four numerically safe forms with ``jnp.where`` on safe operands.
"""

from __future__ import annotations

import jax.numpy as jnp

from .layout import where
from .linalg import matvec

__all__ = [
    "quat_multiply",
    "quat_conjugate",
    "quat_normalize",
    "quat_to_matrix",
    "matrix_to_quat",
    "quat_from_euler",
    "quat_to_euler",
    "quat_rotate",
    "quat_derivative",
    "axis_angle_matrix",
]


def quat_multiply(p, q):
    """Hamilton product ``p ⊗ q``; shapes ``(4, *L)``, ``(4, *L)`` -> ``(4, *L)``.
    (docs/model.md, section 1)"""
    pw, px, py, pz = p[0], p[1], p[2], p[3]
    qw, qx, qy, qz = q[0], q[1], q[2], q[3]
    return jnp.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ]
    )


def quat_conjugate(q):
    """Conjugate (the inverse of a unit quaternion); ``(4, *L)`` -> ``(4, *L)``.
    (docs/model.md, section 1)"""
    return jnp.stack([q[0], -q[1], -q[2], -q[3]])


def quat_normalize(q):
    """``q / |q|``; ``(4, *L)`` -> ``(4, *L)``. ``q`` must be nonzero (states always
    are). (docs/model.md, equation 6.2)"""
    return q / jnp.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])


def quat_to_matrix(q):
    """Rotation matrix ``R(q)`` with ``R @ v_b = v_w`` for ``q = q_wb``;
    ``(4, *L)`` -> ``(3, 3, *L)`` (``R[i, j]``: row ``i``, column ``j``).
    (docs/model.md, equation 1.1)

    ``q`` is assumed to be of unit norm.
    """
    w, x, y, z = q[0], q[1], q[2], q[3]
    return jnp.stack(
        [
            jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)]),
            jnp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)]),
            jnp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]),
        ]
    )


def matrix_to_quat(R):
    """Unit quaternion (with ``w >= 0``) of a rotation matrix; ``(3, 3)`` -> ``(4,)``.
    (docs/model.md, equation 1.1)

    Shepperd's method: of the four algebraically equal forms, the one with the largest
    divisor is used, so the result and its gradient are well conditioned for every rotation.
    """
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    d = jnp.stack([tr, R[0, 0], R[1, 1], R[2, 2]])
    k = jnp.argmax(d)
    # Each candidate's square root is taken of a quantity >= 1 when that candidate is chosen;
    # the max(., 1) keeps unselected candidates finite (double-where pattern).
    s0 = 2 * jnp.sqrt(jnp.maximum(1 + tr, 1.0))
    s1 = 2 * jnp.sqrt(jnp.maximum(1 + 2 * R[0, 0] - tr, 1.0))
    s2 = 2 * jnp.sqrt(jnp.maximum(1 + 2 * R[1, 1] - tr, 1.0))
    s3 = 2 * jnp.sqrt(jnp.maximum(1 + 2 * R[2, 2] - tr, 1.0))
    q0 = jnp.stack([s0 / 4, (R[2, 1] - R[1, 2]) / s0, (R[0, 2] - R[2, 0]) / s0,
                    (R[1, 0] - R[0, 1]) / s0])
    q1 = jnp.stack([(R[2, 1] - R[1, 2]) / s1, s1 / 4, (R[0, 1] + R[1, 0]) / s1,
                    (R[0, 2] + R[2, 0]) / s1])
    q2 = jnp.stack([(R[0, 2] - R[2, 0]) / s2, (R[0, 1] + R[1, 0]) / s2, s2 / 4,
                    (R[1, 2] + R[2, 1]) / s2])
    q3 = jnp.stack([(R[1, 0] - R[0, 1]) / s3, (R[0, 2] + R[2, 0]) / s3,
                    (R[1, 2] + R[2, 1]) / s3, s3 / 4])
    q = jnp.select([k == 0, k == 1, k == 2], [q0, q1, q2], q3)
    q = where(q[0] < 0, -q, q)
    return quat_normalize(q)


def axis_angle_matrix(axis, angle):
    """Rotation matrix (3, 3) of a right-handed rotation by ``angle`` (rad, ()) about unit
    ``axis`` (3,). (docs/model.md, section 3.7)

    Rodrigues' formula: ``R = 1 + sin(a) K + (1 - cos(a)) K^2`` with ``K = [axis]_x``.
    """
    ax, ay, az = axis[0], axis[1], axis[2]
    zero = jnp.zeros_like(ax)
    K = jnp.stack([jnp.stack([zero, -az, ay]), jnp.stack([az, zero, -ax]),
                   jnp.stack([-ay, ax, zero])])
    return jnp.eye(3, dtype=K.dtype) + jnp.sin(angle) * K + (1 - jnp.cos(angle)) * (K @ K)


def quat_from_euler(roll, pitch, yaw):
    """``q_wb`` from aerospace roll, pitch, yaw (rad, z-y-x sequence); ``L``-shaped angles
    -> ``(4, *L)``. (docs/model.md, section 1)"""
    cr, sr = jnp.cos(roll / 2), jnp.sin(roll / 2)
    cp, sp = jnp.cos(pitch / 2), jnp.sin(pitch / 2)
    cy, sy = jnp.cos(yaw / 2), jnp.sin(yaw / 2)
    return jnp.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ]
    )


def quat_to_euler(q):
    """Roll, pitch, yaw (rad) of ``q_wb``; ``(4, *L)`` -> ``(3, *L)``.
    (docs/model.md, section 1)

    Pitch is in ``[-pi/2, pi/2]``; at exactly +-90 deg pitch (gimbal lock) roll and yaw are
    not separately defined and this returns one valid pair. Conversion only: the state is
    always the quaternion.
    """
    w, x, y, z = q[0], q[1], q[2], q[3]
    roll = jnp.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = jnp.arcsin(jnp.clip(2 * (w * y - x * z), -1.0, 1.0))
    yaw = jnp.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return jnp.stack([roll, pitch, yaw])


def quat_rotate(q, v):
    """Rotate vector ``v`` ``(3, *L)`` by unit quaternion ``q`` ``(4, *L)``: ``R(q) @ v``.
    (docs/model.md, equation 1.1)"""
    return jnp.stack(matvec(quat_to_matrix(q), v))


def quat_derivative(q_wb, omega_b):
    """Quaternion kinematics ``dq/dt = q ⊗ (0, omega_b) / 2`` (body rates, rad/s);
    ``(4, *L)``, ``(3, *L)`` -> ``(4, *L)`` (docs/model.md, equation 1.2)."""
    q, w = q_wb, omega_b
    return 0.5 * jnp.stack([-q[1] * w[0] - q[2] * w[1] - q[3] * w[2],
                            q[0] * w[0] + q[2] * w[2] - q[3] * w[1],
                            q[0] * w[1] - q[1] * w[2] + q[3] * w[0],
                            q[0] * w[2] + q[1] * w[1] - q[2] * w[0]])
