"""Strapdown mechanisation: local-level NED on WGS-84, compiled with numba.

The navigation state is packed in a (10,) float64 array ``nav``:
``[lat (rad), lon (rad), h (m, ellipsoidal), vn, ve, vd (m/s), qw, qx, qy, qz]`` where the
quaternion represents mat_nb (body FRD to NED).

Each IMU step integrates from sample i-1 to sample i:

* SAMPLE data (instantaneous values at the stamps): rates and specific force are taken as
  linear in time over the step; the rotation vector gets the coning term (a x b)/12 and the
  velocity increment the exact rotation/sculling terms for linear inputs (second order).
* AVERAGE data (the mean over the interval ending at stamp i): the increments are the sample
  times dt; coning and sculling use the previous interval's increments (the classic two-sample
  corrections).

Then: attitude by the body rotation vector and the nav-frame rotation (Earth rate plus
transport rate), velocity with Coriolis and normal gravity, position by the trapezoidal rule
through the radii of curvature. Earth rate, transport rate and gravity are all kept: dropping
Earth rate alone is ~15 deg/h of apparent drift.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from ..geo import earth
from .error_model import continuous_f, discretize

NAV_SIZE = 10


@njit(cache=True)
def quat_mult(p: Any, q: Any) -> Any:
    return np.array(
        [
            p[0] * q[0] - p[1] * q[1] - p[2] * q[2] - p[3] * q[3],
            p[0] * q[1] + p[1] * q[0] + p[2] * q[3] - p[3] * q[2],
            p[0] * q[2] - p[1] * q[3] + p[2] * q[0] + p[3] * q[1],
            p[0] * q[3] + p[1] * q[2] - p[2] * q[1] + p[3] * q[0],
        ]
    )


@njit(cache=True)
def rotvec_quat(v: Any) -> Any:
    th = np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if th < 1e-9:
        s = 0.5 - th * th / 48.0
        c = 1.0 - th * th / 8.0
    else:
        s = np.sin(0.5 * th) / th
        c = np.cos(0.5 * th)
    return np.array([c, s * v[0], s * v[1], s * v[2]])


@njit(cache=True)
def quat_mat(q: Any) -> Any:
    w, x, y, z = q[0], q[1], q[2], q[3]
    m = np.empty((3, 3))
    m[0, 0] = 1 - 2 * (y * y + z * z)
    m[0, 1] = 2 * (x * y - w * z)
    m[0, 2] = 2 * (x * z + w * y)
    m[1, 0] = 2 * (x * y + w * z)
    m[1, 1] = 1 - 2 * (x * x + z * z)
    m[1, 2] = 2 * (y * z - w * x)
    m[2, 0] = 2 * (x * z - w * y)
    m[2, 1] = 2 * (y * z + w * x)
    m[2, 2] = 1 - 2 * (x * x + y * y)
    return m


@njit(cache=True)
def _cross(a: Any, b: Any) -> Any:
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


@njit(cache=True)
def _rotation_increment(t: Any, gyro: Any, average: Any, i: Any, bg: Any) -> Any:
    """Body rotation vector for step i (the attitude part of :func:`_increments`)."""
    dt = t[i] - t[i - 1]
    if not average:
        a = (gyro[i - 1] - bg) * dt
        b = (gyro[i] - bg) * dt
        return dt, 0.5 * (a + b) + _cross(a, b) / 12.0
    th = (gyro[i] - bg) * dt
    thp = (gyro[i - 1] - bg) * (t[i - 1] - t[i - 2]) if i >= 2 else th
    return dt, th + _cross(thp, th) / 12.0


@njit(cache=True)
def _increments(t: Any, gyro: Any, accel: Any, average: Any, i: Any, bg: Any, ba: Any) -> Any:
    """Body rotation vector and velocity increment (body frame at sample i-1) for step i."""
    dt = t[i] - t[i - 1]
    if not average:
        a = (gyro[i - 1] - bg) * dt
        b = (gyro[i] - bg) * dt
        c = (accel[i - 1] - ba) * dt
        d = (accel[i] - ba) * dt
        th = 0.5 * (a + b)
        rot = th + _cross(a, b) / 12.0
        v0 = 0.5 * (c + d)
        dv = (
            v0
            + 0.5 * _cross(a, c)
            + _cross(a, d - c) / 3.0
            + _cross(b - a, c) / 6.0
            + _cross(b - a, d - c) / 8.0
            # second-order rotation of the specific force within the step, 1/2 [theta x]^2
            + _cross(th, _cross(th, v0)) / 6.0
        )
    else:
        th = (gyro[i] - bg) * dt
        v = (accel[i] - ba) * dt
        if i >= 2:
            dtp = t[i - 1] - t[i - 2]
            thp = (gyro[i - 1] - bg) * dtp
            vp = (accel[i - 1] - ba) * dtp
        else:
            thp = th
            vp = v
        rot = th + _cross(thp, th) / 12.0
        dv = v + 0.5 * _cross(th, v) + (_cross(thp, v) + _cross(vp, th)) / 12.0
    return dt, rot, dv


@njit(cache=True)
def step(nav: Any, t: Any, gyro: Any, accel: Any, average: Any, i: Any, bg: Any, ba: Any) -> Any:
    """Advance ``nav`` in place from sample i-1 to sample i. Returns (dt, dv_n) where dv_n is
    the specific-force velocity increment in NED (for the mean specific force of F)."""
    dt, rot, dv_b = _increments(t, gyro, accel, average, i, bg, ba)
    lat, h = nav[0], nav[2]
    v = nav[3:6].copy()
    q = nav[6:10].copy()
    w_ie, w_en = earth.nav_rates(lat, h, v[0], v[1])
    w_in = w_ie + w_en
    c_nb = quat_mat(q)
    dv_n = c_nb @ dv_b
    dv_n = dv_n - 0.5 * _cross(w_in * dt, dv_n)
    g = earth.gravity(lat, h)
    cor = _cross(2.0 * w_ie + w_en, v)
    v_new = v + dv_n + (np.array([0.0, 0.0, g]) - cor) * dt
    # position: trapezoidal through the radii (evaluated at the mid height)
    h_new = h - 0.5 * (v[2] + v_new[2]) * dt
    hm = 0.5 * (h + h_new)
    rm, rn = earth.radii(lat)
    lat_new = lat + 0.5 * (v[0] + v_new[0]) / (rm + hm) * dt
    latm = 0.5 * (lat + lat_new)
    rm, rn = earth.radii(latm)
    lon_new = nav[1] + 0.5 * (v[1] + v_new[1]) / ((rn + hm) * np.cos(latm)) * dt
    # attitude: body rotation, then the rotation of the navigation frame
    qb = rotvec_quat(rot)
    qn = rotvec_quat(-w_in * dt)
    q_new = quat_mult(qn, quat_mult(q, qb))
    q_new = q_new / np.sqrt(np.sum(q_new * q_new))
    nav[0] = lat_new
    nav[1] = lon_new
    nav[2] = h_new
    nav[3:6] = v_new
    nav[6:10] = q_new
    return dt, dv_n


@njit(cache=True)
def integrate(nav0: Any, t: Any, gyro: Any, accel: Any, average: Any, bg: Any, ba: Any) -> Any:
    """Free-inertial integration over all samples; returns (N, 10) navigation states."""
    n = t.size
    out = np.empty((n, 10))
    nav = nav0.copy()
    out[0] = nav
    for i in range(1, n):
        step(nav, t, gyro, accel, average, i, bg, ba)
        out[i] = nav
    return out


@njit(cache=True)
def _interp_nav(a: Any, b: Any, w: Any) -> Any:
    out = (1.0 - w) * a + w * b
    qn = np.sqrt(np.sum(out[6:10] * out[6:10]))
    out[6:10] = out[6:10] / qn
    return out


@njit(cache=True)
def propagate_epochs(
    t: Any,
    gyro: Any,
    accel: Any,
    average: Any,
    epoch_idx: Any,
    e0: Any,
    e1: Any,
    nav: Any,
    ba: Any,
    bg: Any,
    P: Any,
    qdiag: Any,
    tau_a: Any,
    tau_g: Any,
    hist_phi: Any,
    hist_pprior: Any,
    hist_ppost: Any,
    hist_nav: Any,
    out_t: Any,
    out_k: Any,
    out_nav: Any,
    out_epoch: Any,
    out_alpha: Any,
    q_sat: Any,
    hold: Any,
    c_hold: Any,
) -> Any:
    """Strapdown from epoch e0 to epoch e1 with covariance propagation per epoch.

    epoch_idx : (E,) IMU sample index of each filter epoch.  nav, ba, bg, P : modified in place
    (P becomes the prior covariance at e1). hist_phi[e] receives the transition e -> e+1,
    hist_pprior[e+1] and hist_ppost[e+1] the prior covariance at e+1 (the filter overwrites
    the posterior where it updates), hist_nav[e+1] the nominal state. Output rows (times
    out_t, from index out_k) falling in (t[epoch e], t[epoch e+1]] get the interpolated
    nominal state, the epoch e and the fraction alpha of the interval. q_sat : (E, 2) extra
    attitude (rad^2) and velocity ((m/s)^2) variance per axis of the interval e -> e+1
    (saturated samples, see :func:`sinsnav.nav.filter.saturation_noise`). Returns the next
    output index.

    hold : (E,) bool, the interval e -> e+1 is at rest on the ground: F is then linearised at
    the attitude the nominal had where the rest stretch began (kept in ``c_hold`` (3, 3),
    across calls), not at the nominal's wandering one. The vehicle does not turn, so a
    nominal heading that drifts must not rotate the body-fixed accelerometer bias in F and
    invent information separating tilt from accelerometer bias.
    """
    n_out = out_t.size
    for e in range(e0, e1):
        if hold[e] and (e == 0 or not hold[e - 1]):
            c_hold[:, :] = quat_mat(nav[6:10])
        i0 = epoch_idx[e]
        i1 = epoch_idx[e + 1]
        t0 = t[i0]
        span = t[i1] - t0
        fsum = np.zeros(3)
        for i in range(i0 + 1, i1 + 1):
            prev = nav.copy()
            dt, dv_n = step(nav, t, gyro, accel, average, i, bg, ba)
            fsum += dv_n
            while out_k < n_out and out_t[out_k] <= t[i]:
                if out_t[out_k] > t[i - 1]:
                    w = (out_t[out_k] - t[i - 1]) / dt
                    out_nav[out_k] = _interp_nav(prev, nav, w)
                    out_epoch[out_k] = e
                    out_alpha[out_k] = (out_t[out_k] - t0) / span
                out_k += 1
        f_n = fsum / span
        c_nb = c_hold if hold[e] else quat_mat(nav[6:10])
        F = continuous_f(nav[0], nav[2], nav[3:6], c_nb, f_n, tau_a, tau_g, True)
        phi, q = discretize(F, span, qdiag)
        Pn = phi @ P @ phi.T + q
        for k in range(3):
            Pn[6 + k, 6 + k] += q_sat[e, 0]
            Pn[3 + k, 3 + k] += q_sat[e, 1]
        Pn = 0.5 * (Pn + Pn.T)
        P[:, :] = Pn
        hist_phi[e] = phi
        hist_pprior[e + 1] = Pn
        hist_ppost[e + 1] = Pn
        hist_nav[e + 1] = nav
    return out_k


@njit(cache=True)
def free_attitude_at(
    t: Any, gyro: Any, average: Any, i0: Any, i1: Any, q0: Any, w_in: Any, out_t: Any
) -> Any:
    """Attitude of a free-running gyro integration (raw rates, no bias compensation, no
    corrections) from q0 at sample i0, with the navigation-frame rate w_in (N, 3) supplied
    per sample; returns the quaternions at the output times (K, 4)."""
    n_out = out_t.size
    out = np.empty((n_out, 4))
    q = q0.copy()
    zero = np.zeros(3)
    k = 0
    while k < n_out and out_t[k] <= t[i0]:
        out[k] = q
        k += 1
    for i in range(i0 + 1, i1 + 1):
        dt, rot = _rotation_increment(t, gyro, average, i, zero)
        qn = rotvec_quat(-0.5 * (w_in[i - 1] + w_in[i]) * dt)
        q_new = quat_mult(qn, quat_mult(q, rotvec_quat(rot)))
        q_new = q_new / np.sqrt(np.sum(q_new * q_new))
        while k < n_out and out_t[k] <= t[i]:
            w = (out_t[k] - t[i - 1]) / dt
            qi = (1.0 - w) * q + w * q_new
            out[k] = qi / np.sqrt(np.sum(qi * qi))
            k += 1
        q = q_new
    while k < n_out:
        out[k] = q
        k += 1
    return out
