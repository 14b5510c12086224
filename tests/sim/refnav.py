"""A reference free-inertial integration for the simulator's tests (not a product strapdown).

Fourth-order Runge-Kutta of the full WGS-84 NED mechanisation (quaternion attitude, Earth
rate, transport rate, Coriolis, Somigliana gravity from sinsnav.geo.earth) over steps of two IMU
intervals, so that the stages fall on samples: k1 at sample k, k2 and k3 at sample k+1, k4 at
sample k+2. The samples are instantaneous values, so this is a true fourth-order integration
of the data. Written with scalars so that numba compiles it quickly (no cache: the test
package may be imported under different names).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sinsnav.geo import earth

_A, _E2, _W = earth.A, earth.E2, earth.OMEGA_IE
_GE, _K, _F, _M = earth.GAMMA_E, earth.K_SOM, earth.F, earth.M_GRAV


@njit
def _deriv(s, g, a, out):
    """d/dt of s = [q(4), v(3), lat, lon, h] with gyro g and accel a (body)."""
    qw, qx, qy, qz = s[0], s[1], s[2], s[3]
    vn, ve, vd = s[4], s[5], s[6]
    lat, h = s[7], s[9]
    sl = math.sin(lat)
    cl = math.cos(lat)
    d = 1.0 - _E2 * sl * sl
    rm = _A * (1.0 - _E2) / d**1.5
    rn = _A / math.sqrt(d)
    s2 = sl * sl
    grav = _GE * (1.0 + _K * s2) / math.sqrt(1.0 - _E2 * s2)
    grav *= 1.0 - 2.0 / _A * (1.0 + _F + _M - 2.0 * _F * s2) * h + 3.0 / _A**2 * h * h
    # w_in = w_ie + w_en (NED)
    wx = _W * cl + ve / (rn + h)
    wy = -vn / (rm + h)
    wz = -_W * sl - ve * math.tan(lat) / (rn + h)
    # q' = 0.5 q (0, g) - 0.5 (0, w_in) q
    out[0] = 0.5 * (-qx * g[0] - qy * g[1] - qz * g[2]) - 0.5 * (-wx * qx - wy * qy - wz * qz)
    out[1] = 0.5 * (qw * g[0] + qy * g[2] - qz * g[1]) - 0.5 * (wx * qw + wy * qz - wz * qy)
    out[2] = 0.5 * (qw * g[1] - qx * g[2] + qz * g[0]) - 0.5 * (-wx * qz + wy * qw + wz * qx)
    out[3] = 0.5 * (qw * g[2] + qx * g[1] - qy * g[0]) - 0.5 * (wx * qy - wy * qx + wz * qw)
    fn = (
        (1 - 2 * (qy * qy + qz * qz)) * a[0]
        + 2 * (qx * qy - qw * qz) * a[1]
        + 2 * (qx * qz + qw * qy) * a[2]
    )
    fe = (
        2 * (qx * qy + qw * qz) * a[0]
        + (1 - 2 * (qx * qx + qz * qz)) * a[1]
        + 2 * (qy * qz - qw * qx) * a[2]
    )
    fd = (
        2 * (qx * qz - qw * qy) * a[0]
        + 2 * (qy * qz + qw * qx) * a[1]
        + (1 - 2 * (qx * qx + qy * qy)) * a[2]
    )
    # Coriolis and transport: (2 w_ie + w_en) x v
    cx = 2.0 * _W * cl + ve / (rn + h)
    cy = wy
    cz = -2.0 * _W * sl - ve * math.tan(lat) / (rn + h)
    out[4] = fn - (cy * vd - cz * ve)
    out[5] = fe - (cz * vn - cx * vd)
    out[6] = fd - (cx * ve - cy * vn) + grav
    out[7] = vn / (rm + h)
    out[8] = ve / ((rn + h) * cl)
    out[9] = -vd


@njit
def integrate(q0, v0, lat0, lon0, h0, gyro, accel, dt):
    """Integrate from sample 0; returns the states at the even samples, (m, 10):
    quaternion [w, x, y, z] of mat_nb, v_ned, lat, lon (rad), h (m, ellipsoidal)."""
    n = gyro.shape[0]
    m = (n - 1) // 2 + 1
    out = np.empty((m, 10))
    s = np.empty(10)
    s[0:4] = q0
    s[4:7] = v0
    s[7] = lat0
    s[8] = lon0
    s[9] = h0
    out[0] = s
    hs = 2.0 * dt
    k1 = np.empty(10)
    k2 = np.empty(10)
    k3 = np.empty(10)
    k4 = np.empty(10)
    tmp = np.empty(10)
    for j in range(1, m):
        k = 2 * (j - 1)
        _deriv(s, gyro[k], accel[k], k1)
        for i in range(10):
            tmp[i] = s[i] + 0.5 * hs * k1[i]
        _deriv(tmp, gyro[k + 1], accel[k + 1], k2)
        for i in range(10):
            tmp[i] = s[i] + 0.5 * hs * k2[i]
        _deriv(tmp, gyro[k + 1], accel[k + 1], k3)
        for i in range(10):
            tmp[i] = s[i] + hs * k3[i]
        _deriv(tmp, gyro[k + 2], accel[k + 2], k4)
        for i in range(10):
            s[i] += hs / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        nq = math.sqrt(s[0] ** 2 + s[1] ** 2 + s[2] ** 2 + s[3] ** 2)
        for i in range(4):
            s[i] /= nq
        out[j] = s
    return out


def integrate_truth(truth, n: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Integrate a :class:`sinsnav.sim.Truth`'s error-free IMU from its first sample.

    Returns (index of the even samples, states (m, 10))."""
    from sinsnav.geo.rotations import euler_to_mat, mat_to_quat

    n = truth.time_us.size if n is None else n
    dt = float(truth.time_us[1] - truth.time_us[0]) * 1e-6
    q0 = mat_to_quat(
        euler_to_mat(
            np.radians(truth.roll_deg[0]),
            np.radians(truth.pitch_deg[0]),
            np.radians(truth.yaw_deg[0]),
        )
    )
    states = integrate(
        q0,
        truth.vel_ned[0].copy(),
        np.radians(truth.lat_deg[0]),
        np.radians(truth.lon_deg[0]),
        float(truth.height_m[0]),
        np.ascontiguousarray(truth.gyro_true[:n]),
        np.ascontiguousarray(truth.accel_true[:n]),
        dt,
    )
    return np.arange(0, n, 2)[: states.shape[0]], states
