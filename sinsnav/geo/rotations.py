"""Rotations: Z-Y-X Euler angles, direction-cosine matrices, quaternions, rotation vectors.

``mat_nb`` rotates body (FRD) vectors into NED. Euler angles (roll, pitch, yaw) are the
aerospace Z-Y-X sequence: mat_nb = Rz(yaw) @ Ry(pitch) @ Rx(roll). Quaternions are scalar
first, [w, x, y, z], representing the same rotation as mat_nb. All functions accept stacks
(leading dimensions) and work in radians. Plain numpy: importing it does not start numba (the
kernels' one-vector cross-product matrix is :func:`sinsnav.nav.linalg.skew3`).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numpy.typing import ArrayLike

FloatArray = npt.NDArray[np.float64]


def euler_to_mat(roll: ArrayLike, pitch: ArrayLike, yaw: ArrayLike) -> FloatArray:
    """mat_nb from Z-Y-X Euler angles, shape (..., 3, 3)."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    m = np.empty((*np.shape(roll), 3, 3))
    m[..., 0, 0] = cp * cy
    m[..., 0, 1] = sr * sp * cy - cr * sy
    m[..., 0, 2] = cr * sp * cy + sr * sy
    m[..., 1, 0] = cp * sy
    m[..., 1, 1] = sr * sp * sy + cr * cy
    m[..., 1, 2] = cr * sp * sy - sr * cy
    m[..., 2, 0] = -sp
    m[..., 2, 1] = sr * cp
    m[..., 2, 2] = cr * cp
    return m


def mat_to_euler(m: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(roll, pitch, yaw) from mat_nb; yaw in (-pi, pi]."""
    roll = np.arctan2(m[..., 2, 1], m[..., 2, 2])
    pitch = -np.arcsin(np.clip(m[..., 2, 0], -1.0, 1.0))
    yaw = np.arctan2(m[..., 1, 0], m[..., 0, 0])
    return roll, pitch, yaw


def quat_to_mat(q: ArrayLike) -> FloatArray:
    """mat_nb from quaternions [w, x, y, z], shape (..., 3, 3)."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    m = np.empty((*q.shape[:-1], 3, 3))
    m[..., 0, 0] = 1 - 2 * (y * y + z * z)
    m[..., 0, 1] = 2 * (x * y - w * z)
    m[..., 0, 2] = 2 * (x * z + w * y)
    m[..., 1, 0] = 2 * (x * y + w * z)
    m[..., 1, 1] = 1 - 2 * (x * x + z * z)
    m[..., 1, 2] = 2 * (y * z - w * x)
    m[..., 2, 0] = 2 * (x * z - w * y)
    m[..., 2, 1] = 2 * (y * z + w * x)
    m[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return m


def mat_to_quat(m: ArrayLike) -> FloatArray:
    """Quaternions [w, x, y, z] (w >= 0) from rotation matrices (Shepperd's method)."""
    m = np.asarray(m, dtype=float)
    tr = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    cand = np.stack([tr, m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]], -1)
    k = np.argmax(cand, axis=-1)
    q = np.empty((*m.shape[:-2], 4))
    r = np.sqrt(np.maximum(1.0 + 2.0 * np.take_along_axis(cand, k[..., None], -1)[..., 0] - tr, 0))
    # case 0: w largest
    w0 = 0.5 * r
    s = np.where(r > 0, 0.5 / np.where(r > 0, r, 1.0), 0.0)
    q0 = np.stack(
        [
            w0,
            (m[..., 2, 1] - m[..., 1, 2]) * s,
            (m[..., 0, 2] - m[..., 2, 0]) * s,
            (m[..., 1, 0] - m[..., 0, 1]) * s,
        ],
        -1,
    )
    q1 = np.stack(
        [
            (m[..., 2, 1] - m[..., 1, 2]) * s,
            0.5 * r,
            (m[..., 0, 1] + m[..., 1, 0]) * s,
            (m[..., 0, 2] + m[..., 2, 0]) * s,
        ],
        -1,
    )
    q2 = np.stack(
        [
            (m[..., 0, 2] - m[..., 2, 0]) * s,
            (m[..., 0, 1] + m[..., 1, 0]) * s,
            0.5 * r,
            (m[..., 1, 2] + m[..., 2, 1]) * s,
        ],
        -1,
    )
    q3 = np.stack(
        [
            (m[..., 1, 0] - m[..., 0, 1]) * s,
            (m[..., 0, 2] + m[..., 2, 0]) * s,
            (m[..., 1, 2] + m[..., 2, 1]) * s,
            0.5 * r,
        ],
        -1,
    )
    q = np.choose(k[..., None], [q0, q1, q2, q3])
    return q * np.where(q[..., :1] < 0, -1.0, 1.0)


# [v x]: the entries (row, column) that hold +-v[k], for :func:`skew` (zeros elsewhere)
_SKEW_ROW = [0, 0, 1, 1, 2, 2]
_SKEW_COL = [1, 2, 0, 2, 0, 1]
_SKEW_K = [2, 1, 2, 0, 1, 0]
_SKEW_SIGN = np.array([-1.0, 1.0, 1.0, -1.0, -1.0, 1.0])


def row_norms(v: FloatArray) -> FloatArray:
    """The Euclidean norm of each row of (N, 3) ``v``: ``np.linalg.norm(v, axis=1)`` to the
    bit (the same squares added in the same order), in a third of its time (numpy reduces a
    row of 3 with a loop set-up per row)."""
    x, y, z = v[:, 0], v[:, 1], v[:, 2]
    return np.sqrt(x * x + y * y + z * z)


def skew(v: ArrayLike) -> FloatArray:
    """Cross-product matrix [v x], shape (..., 3, 3) (numpy; the kernels' one-vector form is
    :func:`sinsnav.nav.linalg.skew3`, the same entries)."""
    v = np.asarray(v, dtype=float)
    out = np.zeros((*v.shape[:-1], 3, 3))
    out[..., _SKEW_ROW, _SKEW_COL] = v[..., _SKEW_K] * _SKEW_SIGN
    return out


def rotvec_to_mat(rv: ArrayLike) -> FloatArray:
    """Rotation matrix exp([rv x]) (Rodrigues), shape (..., 3, 3)."""
    rv = np.asarray(rv, dtype=float)
    th = np.linalg.norm(rv, axis=-1)[..., None, None]
    k = skew(rv)
    small = th < 1e-8
    ths = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th**2 / 6.0, np.sin(ths) / ths)
    b = np.where(small, 0.5 - th**2 / 24.0, (1.0 - np.cos(ths)) / ths**2)
    return np.eye(3) + a * k + b * (k @ k)


def wrap_deg360(a: ArrayLike) -> FloatArray:
    """Angles in degrees wrapped to [0, 360)."""
    return np.mod(a, 360.0)


def wrap_pi(a: ArrayLike) -> FloatArray:
    """Angles in radians wrapped to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def euler_error_jacobian(roll: ArrayLike, pitch: ArrayLike, yaw: ArrayLike) -> FloatArray:
    """M with d(roll, pitch, yaw) = M @ psi for a small NED rotation psi of the attitude
    (mat_nb_est = (I + [psi x]) mat_nb). Shape (..., 3, 3). Used to turn attitude-error
    covariances into Euler-angle sigmas."""
    cy, sy = np.cos(yaw), np.sin(yaw)
    cp = np.cos(pitch)
    tp = np.tan(pitch)
    m = np.zeros((*np.shape(yaw), 3, 3))
    m[..., 0, 0] = cy / cp
    m[..., 0, 1] = sy / cp
    m[..., 1, 0] = -sy
    m[..., 1, 1] = cy
    m[..., 2, 0] = cy * tp
    m[..., 2, 1] = sy * tp
    m[..., 2, 2] = 1.0
    return m
