"""ROS frame conventions (REP-103: ENU world, FLU body) against the package's (NED, FRD),
and ROS orientation quaternions (x, y, z, w; ENU <- FLU) against ``mat_nb`` (FRD -> NED).
"""

from __future__ import annotations

import numpy as np

from .rotations import mat_to_quat, quat_to_mat

T_ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # ENU <-> NED


D_FRD_FLU = np.diag([1.0, -1.0, -1.0])  # FRD <-> FLU


def flu_to_frd(v: np.ndarray) -> np.ndarray:
    """Body vectors FLU -> FRD (the same map back): (x, y, z) -> (x, -y, -z)."""
    v = np.asarray(v, np.float64)
    return v * np.array([1.0, -1.0, -1.0])


def enu_to_ned(v: np.ndarray) -> np.ndarray:
    """World vectors ENU -> NED (the same map back): (e, n, u) -> (n, e, -u)."""
    v = np.asarray(v, np.float64)
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], -1)


def ros_quat_to_mat_nb(q_xyzw: np.ndarray) -> np.ndarray:
    """mat_nb (FRD -> NED) from ROS orientation quaternions (x, y, z, w) that rotate FLU
    vectors into ENU: ``mat_nb = T @ R(q) @ D``."""
    q = np.asarray(q_xyzw, np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    r_ef = quat_to_mat(np.stack([q[..., 3], q[..., 0], q[..., 1], q[..., 2]], -1))
    return T_ENU_NED @ r_ef @ D_FRD_FLU


def mat_nb_to_ros_quat(mat_nb: np.ndarray) -> np.ndarray:
    """ROS orientation quaternions (x, y, z, w), ENU <- FLU, from mat_nb (inverse of
    :func:`ros_quat_to_mat_nb`)."""
    r_ef = T_ENU_NED @ np.asarray(mat_nb, np.float64) @ D_FRD_FLU
    q = mat_to_quat(r_ef)
    return np.stack([q[..., 1], q[..., 2], q[..., 3], q[..., 0]], -1)
