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
from numba.extending import register_jitable

from ..geo import earth
from .error_model import PHI_COLS, PHI_ROWS, continuous_f, discretize
from .linalg import copy2, pack_sym

NAV_SIZE = 10


# The per-sample code is written on scalars (a 3-vector as three floats) rather than with
# small-array expressions: each of those compiles to an allocation and a loop of its own, and
# a cold cache compiles the kernels in less time this way. The arithmetic is the same,
# operation for operation and in the same order (signed zeros included: ``0.0 + x`` is kept
# where the array form added a zero component), so the results are the same to the bit.


@register_jitable
def _qmul(p0: Any, p1: Any, p2: Any, p3: Any, q0: Any, q1: Any, q2: Any, q3: Any) -> Any:
    """The quaternion product p q, on components."""
    return (
        p0 * q0 - p1 * q1 - p2 * q2 - p3 * q3,
        p0 * q1 + p1 * q0 + p2 * q3 - p3 * q2,
        p0 * q2 - p1 * q3 + p2 * q0 + p3 * q1,
        p0 * q3 + p1 * q2 - p2 * q1 + p3 * q0,
    )


@register_jitable
def _rv_quat(v0: Any, v1: Any, v2: Any) -> Any:
    """The quaternion of the rotation vector (v0, v1, v2), on components."""
    th = np.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    if th < 1e-9:
        s = 0.5 - th * th / 48.0
        c = 1.0 - th * th / 8.0
    else:
        s = np.sin(0.5 * th) / th
        c = np.cos(0.5 * th)
    return c, s * v0, s * v1, s * v2


@register_jitable
def _cr(a0: Any, a1: Any, a2: Any, b0: Any, b1: Any, b2: Any) -> Any:
    """The cross product a x b of two 3-vectors given by their components."""
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@register_jitable
def _vec3(x0: Any, x1: Any, x2: Any) -> Any:
    out = np.empty(3)
    out[0] = x0
    out[1] = x1
    out[2] = x2
    return out


@njit(cache=True)
def quat_mult(p: Any, q: Any) -> Any:
    out = np.empty(4)
    out[0], out[1], out[2], out[3] = _qmul(p[0], p[1], p[2], p[3], q[0], q[1], q[2], q[3])
    return out


@njit(cache=True)
def rotvec_quat(v: Any) -> Any:
    out = np.empty(4)
    out[0], out[1], out[2], out[3] = _rv_quat(v[0], v[1], v[2])
    return out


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


@register_jitable
def _inc(x: Any, i: Any, off: Any, dt: Any) -> Any:
    """(x[i] - off) * dt on components: the increment of sample i of an (N, 3) series."""
    return (x[i, 0] - off[0]) * dt, (x[i, 1] - off[1]) * dt, (x[i, 2] - off[2]) * dt


@register_jitable
def _rotation_increment(t: Any, gyro: Any, average: Any, i: Any, bg: Any) -> Any:
    """Body rotation vector (three floats) for step i (the attitude part of
    :func:`_increments`), with dt."""
    dt = t[i] - t[i - 1]
    if not average:
        a0, a1, a2 = _inc(gyro, i - 1, bg, dt)
        b0, b1, b2 = _inc(gyro, i, bg, dt)
        x0, x1, x2 = _cr(a0, a1, a2, b0, b1, b2)
        return (
            dt,
            0.5 * (a0 + b0) + x0 / 12.0,
            0.5 * (a1 + b1) + x1 / 12.0,
            0.5 * (a2 + b2) + x2 / 12.0,
        )
    t0, t1, t2 = _inc(gyro, i, bg, dt)
    if i >= 2:
        dtp = t[i - 1] - t[i - 2]
        p0, p1, p2 = _inc(gyro, i - 1, bg, dtp)
    else:
        p0, p1, p2 = t0, t1, t2
    x0, x1, x2 = _cr(p0, p1, p2, t0, t1, t2)
    return dt, t0 + x0 / 12.0, t1 + x1 / 12.0, t2 + x2 / 12.0


@register_jitable
def _increments(t: Any, gyro: Any, accel: Any, average: Any, i: Any, bg: Any, ba: Any) -> Any:
    """Body rotation vector and velocity increment (body frame at sample i-1) for step i:
    (dt, rot (3,), dv (3,))."""
    dt, rot0, rot1, rot2 = _rotation_increment(t, gyro, average, i, bg)
    rot = _vec3(rot0, rot1, rot2)
    if not average:
        # rates and specific force linear over the step: a, b and c, d are the increments
        # at its two ends
        a0, a1, a2 = _inc(gyro, i - 1, bg, dt)
        b0, b1, b2 = _inc(gyro, i, bg, dt)
        c0, c1, c2 = _inc(accel, i - 1, ba, dt)
        d0, d1, d2 = _inc(accel, i, ba, dt)
        th0, th1, th2 = 0.5 * (a0 + b0), 0.5 * (a1 + b1), 0.5 * (a2 + b2)
        v0, v1, v2 = 0.5 * (c0 + d0), 0.5 * (c1 + d1), 0.5 * (c2 + d2)
        p0, p1, p2 = _cr(a0, a1, a2, c0, c1, c2)
        q0, q1, q2 = _cr(a0, a1, a2, d0 - c0, d1 - c1, d2 - c2)
        r0, r1, r2 = _cr(b0 - a0, b1 - a1, b2 - a2, c0, c1, c2)
        s0, s1, s2 = _cr(b0 - a0, b1 - a1, b2 - a2, d0 - c0, d1 - c1, d2 - c2)
        # second-order rotation of the specific force within the step, 1/2 [theta x]^2
        u0, u1, u2 = _cr(th0, th1, th2, v0, v1, v2)
        w0, w1, w2 = _cr(th0, th1, th2, u0, u1, u2)
        dv = _vec3(
            v0 + 0.5 * p0 + q0 / 3.0 + r0 / 6.0 + s0 / 8.0 + w0 / 6.0,
            v1 + 0.5 * p1 + q1 / 3.0 + r1 / 6.0 + s1 / 8.0 + w1 / 6.0,
            v2 + 0.5 * p2 + q2 / 3.0 + r2 / 6.0 + s2 / 8.0 + w2 / 6.0,
        )
        return dt, rot, dv
    # interval averages: the previous interval's increments for coning and sculling
    t0, t1, t2 = _inc(gyro, i, bg, dt)
    v0, v1, v2 = _inc(accel, i, ba, dt)
    if i >= 2:
        dtp = t[i - 1] - t[i - 2]
        p0, p1, p2 = _inc(gyro, i - 1, bg, dtp)
        e0, e1, e2 = _inc(accel, i - 1, ba, dtp)
    else:
        p0, p1, p2 = t0, t1, t2
        e0, e1, e2 = v0, v1, v2
    a0, a1, a2 = _cr(t0, t1, t2, v0, v1, v2)
    b0, b1, b2 = _cr(p0, p1, p2, v0, v1, v2)
    f0, f1, f2 = _cr(e0, e1, e2, t0, t1, t2)
    dv = _vec3(
        v0 + 0.5 * a0 + (b0 + f0) / 12.0,
        v1 + 0.5 * a1 + (b1 + f1) / 12.0,
        v2 + 0.5 * a2 + (b2 + f2) / 12.0,
    )
    return dt, rot, dv


@njit(cache=True)
def step(nav: Any, t: Any, gyro: Any, accel: Any, average: Any, i: Any, bg: Any, ba: Any) -> Any:
    """Advance ``nav`` in place from sample i-1 to sample i. Returns (dt, dv_n) where dv_n is
    the specific-force velocity increment in NED (for the mean specific force of F)."""
    dt, rot, dv_b = _increments(t, gyro, accel, average, i, bg, ba)
    lat, h = nav[0], nav[2]
    vn, ve, vd = nav[3], nav[4], nav[5]
    # Earth rate (ie) and transport rate (en) in NED, as earth.nav_rates gives them
    ie0, ie2 = earth.earth_rate_nd(lat)
    en0, en1, en2 = earth.transport_rate_ned(lat, h, vn, ve)
    in0, in1, in2 = ie0 + en0, 0.0 + en1, ie2 + en2
    c_nb = quat_mat(nav[6:10])
    f = c_nb @ dv_b
    x0, x1, x2 = _cr(in0 * dt, in1 * dt, in2 * dt, f[0], f[1], f[2])
    dn0, dn1, dn2 = f[0] - 0.5 * x0, f[1] - 0.5 * x1, f[2] - 0.5 * x2
    g = earth.gravity(lat, h)
    k0, k1, k2 = _cr(2.0 * ie0 + en0, 2.0 * 0.0 + en1, 2.0 * ie2 + en2, vn, ve, vd)
    vn_new = vn + dn0 + (0.0 - k0) * dt
    ve_new = ve + dn1 + (0.0 - k1) * dt
    vd_new = vd + dn2 + (g - k2) * dt
    # position: trapezoidal through the radii (evaluated at the mid height)
    h_new = h - 0.5 * (vd + vd_new) * dt
    hm = 0.5 * (h + h_new)
    rm, rn = earth.radii(lat)
    lat_new = lat + 0.5 * (vn + vn_new) / (rm + hm) * dt
    latm = 0.5 * (lat + lat_new)
    rm, rn = earth.radii(latm)
    lon_new = nav[1] + 0.5 * (ve + ve_new) / ((rn + hm) * np.cos(latm)) * dt
    # attitude: body rotation, then the rotation of the navigation frame
    b0, b1, b2, b3 = _rv_quat(rot[0], rot[1], rot[2])
    n0, n1, n2, n3 = _rv_quat(-in0 * dt, -in1 * dt, -in2 * dt)
    m0, m1, m2, m3 = _qmul(nav[6], nav[7], nav[8], nav[9], b0, b1, b2, b3)
    q0, q1, q2, q3 = _qmul(n0, n1, n2, n3, m0, m1, m2, m3)
    qs = np.sqrt(0.0 + q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    nav[0] = lat_new
    nav[1] = lon_new
    nav[2] = h_new
    nav[3] = vn_new
    nav[4] = ve_new
    nav[5] = vd_new
    nav[6] = q0 / qs
    nav[7] = q1 / qs
    nav[8] = q2 / qs
    nav[9] = q3 / qs
    return dt, _vec3(dn0, dn1, dn2)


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


@register_jitable
def _interp_nav(out: Any, k: Any, a: Any, b: Any, w: Any) -> None:
    """out[k] = the nominal state a fraction w from a to b (quaternion renormalised)."""
    for j in range(NAV_SIZE):
        out[k, j] = (1.0 - w) * a[j] + w * b[j]
    q0, q1, q2, q3 = out[k, 6], out[k, 7], out[k, 8], out[k, 9]
    qn = np.sqrt(0.0 + q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    for j in range(6, 10):
        out[k, j] = out[k, j] / qn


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
    (P becomes the prior covariance at e1). hist_phi[e] receives the transition e -> e+1
    (its entries at PHI_ROWS, PHI_COLS: (E, 105), the others are zero),
    hist_pprior[e+1] and hist_ppost[e+1] the prior covariance at e+1, packed (E, 120) rows of
    :func:`~sinsnav.nav.linalg.pack_sym` (the filter overwrites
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
    prev = np.empty(NAV_SIZE)
    for e in range(e0, e1):
        if hold[e] and (e == 0 or not hold[e - 1]):
            copy2(c_hold, quat_mat(nav[6:10]))
        i0 = epoch_idx[e]
        i1 = epoch_idx[e + 1]
        t0 = t[i0]
        span = t[i1] - t0
        f0 = f1 = f2 = 0.0
        for i in range(i0 + 1, i1 + 1):
            for j in range(NAV_SIZE):
                prev[j] = nav[j]
            dt, dv_n = step(nav, t, gyro, accel, average, i, bg, ba)
            f0 += dv_n[0]
            f1 += dv_n[1]
            f2 += dv_n[2]
            while out_k < n_out and out_t[out_k] <= t[i]:
                if out_t[out_k] > t[i - 1]:
                    w = (out_t[out_k] - t[i - 1]) / dt
                    _interp_nav(out_nav, out_k, prev, nav, w)
                    out_epoch[out_k] = e
                    out_alpha[out_k] = (out_t[out_k] - t0) / span
                out_k += 1
        f_n = _vec3(f0 / span, f1 / span, f2 / span)
        c_nb = c_hold if hold[e] else quat_mat(nav[6:10])
        F = continuous_f(nav[0], nav[2], nav[3:6], c_nb, f_n, tau_a, tau_g, True)
        phi, q = discretize(F, span, qdiag)
        Pn = phi @ P @ phi.T + q
        for k in range(3):
            Pn[6 + k, 6 + k] += q_sat[e, 0]
            Pn[3 + k, 3 + k] += q_sat[e, 1]
        n_s = Pn.shape[0]
        for r in range(n_s):
            for c in range(n_s):
                P[r, c] = 0.5 * (Pn[r, c] + Pn[c, r])
        for k in range(PHI_ROWS.size):  # the entries that can be nonzero (PHI_NONZERO)
            hist_phi[e, k] = phi[PHI_ROWS[k], PHI_COLS[k]]
        pack_sym(hist_pprior[e + 1], P)
        pack_sym(hist_ppost[e + 1], P)
        for j in range(NAV_SIZE):
            hist_nav[e + 1, j] = nav[j]
    return out_k


@njit(cache=True)
def free_attitude_at(
    t: Any,
    gyro: Any,
    average: Any,
    s0: Any,
    s1: Any,
    q: Any,
    w_in: Any,
    out_t: Any,
    out: Any,
    k: Any,
) -> Any:
    """Attitude of a free-running gyro integration (raw rates, no bias compensation, no
    corrections) over samples s0..s1, from ``q`` (4,) at sample s0, with the
    navigation-frame rate ``w_in`` (s1 - s0 + 1, 3) supplied per sample from s0 on. Writes
    the quaternions at the output times ``out_t[k:]`` up to t[s1] into ``out`` (K, 4), leaves
    the attitude at s1 in ``q`` and returns the next output row: a long span goes in
    consecutive calls (each from the last one's s1, q and row), so that the rates are
    needed only a block of samples at a time. The rows after the last span's end are the
    caller's to fill (the attitude at its end)."""
    n_out = out_t.size
    u0, u1, u2, u3 = q[0], q[1], q[2], q[3]
    zero = np.zeros(3)
    while k < n_out and out_t[k] <= t[s0]:
        out[k, 0], out[k, 1], out[k, 2], out[k, 3] = u0, u1, u2, u3
        k += 1
    for i in range(s0 + 1, s1 + 1):
        j = i - s0
        dt, r0, r1, r2 = _rotation_increment(t, gyro, average, i, zero)
        n0, n1, n2, n3 = _rv_quat(
            -0.5 * (w_in[j - 1, 0] + w_in[j, 0]) * dt,
            -0.5 * (w_in[j - 1, 1] + w_in[j, 1]) * dt,
            -0.5 * (w_in[j - 1, 2] + w_in[j, 2]) * dt,
        )
        b0, b1, b2, b3 = _rv_quat(r0, r1, r2)
        m0, m1, m2, m3 = _qmul(u0, u1, u2, u3, b0, b1, b2, b3)
        p0, p1, p2, p3 = _qmul(n0, n1, n2, n3, m0, m1, m2, m3)
        ps = np.sqrt(0.0 + p0 * p0 + p1 * p1 + p2 * p2 + p3 * p3)
        p0, p1, p2, p3 = p0 / ps, p1 / ps, p2 / ps, p3 / ps
        while k < n_out and out_t[k] <= t[i]:
            w = (out_t[k] - t[i - 1]) / dt
            a0 = (1.0 - w) * u0 + w * p0
            a1 = (1.0 - w) * u1 + w * p1
            a2 = (1.0 - w) * u2 + w * p2
            a3 = (1.0 - w) * u3 + w * p3
            qs = np.sqrt(0.0 + a0 * a0 + a1 * a1 + a2 * a2 + a3 * a3)
            out[k, 0], out[k, 1], out[k, 2], out[k, 3] = a0 / qs, a1 / qs, a2 / qs, a3 / qs
            k += 1
        u0, u1, u2, u3 = p0, p1, p2, p3
    q[0], q[1], q[2], q[3] = u0, u1, u2, u3
    return k
