"""Rotations: unit quaternions (scalar first), rotation matrices and roll/pitch/yaw angles.

Components first: one quaternion is ``(4,)`` and ``(4, *L)`` holds one per lane.
"""

from ._physics.rotations import axis_angle_matrix as axis_angle_matrix
from ._physics.rotations import matrix_to_quat as matrix_to_quat
from ._physics.rotations import quat_conjugate as quat_conjugate
from ._physics.rotations import quat_derivative as quat_derivative
from ._physics.rotations import quat_from_euler as quat_from_euler
from ._physics.rotations import quat_multiply as quat_multiply
from ._physics.rotations import quat_normalize as quat_normalize
from ._physics.rotations import quat_rotate as quat_rotate
from ._physics.rotations import quat_to_euler as quat_to_euler
from ._physics.rotations import quat_to_matrix as quat_to_matrix

__all__ = ["axis_angle_matrix", "matrix_to_quat", "quat_conjugate", "quat_derivative",
           "quat_from_euler", "quat_multiply", "quat_normalize", "quat_rotate",
           "quat_to_euler", "quat_to_matrix"]
