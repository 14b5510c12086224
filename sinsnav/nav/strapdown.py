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

import numpy as np
from numba.extending import register_jitable

from .. import earth
from ..jit import njit
from .error_model import _skew, continuous_f, discretize
from .linalg import copy1, copy2, mat_mul, mat_mul_bt, mat_vec

NAV_SIZE = 10


# The per-sample kernels are written on scalars (3-vectors as three floats) rather than with
# small-array expressions: each of those compiles to an allocation and a loop, and the kernels
# compiled several times faster on a cold cache this way; the arithmetic is the same, operation
# for operation, so the results are the same to the bit.


@njit
def quat_mult(p, q):
    out = np.empty(4)
    out[0] = p[0] * q[0] - p[1] * q[1] - p[2] * q[2] - p[3] * q[3]
    out[1] = p[0] * q[1] + p[1] * q[0] + p[2] * q[3] - p[3] * q[2]
    out[2] = p[0] * q[2] - p[1] * q[3] + p[2] * q[0] + p[3] * q[1]
    out[3] = p[0] * q[3] + p[1] * q[2] - p[2] * q[1] + p[3] * q[0]
    return out


@register_jitable
def _rv_quat(v0, v1, v2):
    th = np.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    if th < 1e-9:
        s = 0.5 - th * th / 48.0
        c = 1.0 - th * th / 8.0
    else:
        s = np.sin(0.5 * th) / th
        c = np.cos(0.5 * th)
    out = np.empty(4)
    out[0] = c
    out[1] = s * v0
    out[2] = s * v1
    out[3] = s * v2
    return out


@njit
def rotvec_quat(v):
    return _rv_quat(v[0], v[1], v[2])


@njit
def quat_mat(q):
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
def _cr(a0, a1, a2, b0, b1, b2):
    """The cross product a x b of two 3-vectors given by their components."""
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit
def _cross(a, b):
    c0, c1, c2 = _cr(a[0], a[1], a[2], b[0], b[1], b[2])
    out = np.empty(3)
    out[0] = c0
    out[1] = c1
    out[2] = c2
    return out


@register_jitable
def _vec3(x0, x1, x2):
    out = np.empty(3)
    out[0] = x0
    out[1] = x1
    out[2] = x2
    return out


@njit
def _rotation_increment(t, gyro, average, i, bg):
    """Body rotation vector for step i (the attitude part of :func:`_increments`)."""
    dt = t[i] - t[i - 1]
    if not average:
        a0 = (gyro[i - 1, 0] - bg[0]) * dt
        a1 = (gyro[i - 1, 1] - bg[1]) * dt
        a2 = (gyro[i - 1, 2] - bg[2]) * dt
        b0 = (gyro[i, 0] - bg[0]) * dt
        b1 = (gyro[i, 1] - bg[1]) * dt
        b2 = (gyro[i, 2] - bg[2]) * dt
        x0, x1, x2 = _cr(a0, a1, a2, b0, b1, b2)
        return dt, _vec3(0.5 * (a0 + b0) + x0 / 12.0, 0.5 * (a1 + b1) + x1 / 12.0,
                         0.5 * (a2 + b2) + x2 / 12.0)
    t0 = (gyro[i, 0] - bg[0]) * dt
    t1 = (gyro[i, 1] - bg[1]) * dt
    t2 = (gyro[i, 2] - bg[2]) * dt
    if i >= 2:
        dtp = t[i - 1] - t[i - 2]
        p0 = (gyro[i - 1, 0] - bg[0]) * dtp
        p1 = (gyro[i - 1, 1] - bg[1]) * dtp
        p2 = (gyro[i - 1, 2] - bg[2]) * dtp
    else:
        p0, p1, p2 = t0, t1, t2
    x0, x1, x2 = _cr(p0, p1, p2, t0, t1, t2)
    return dt, _vec3(t0 + x0 / 12.0, t1 + x1 / 12.0, t2 + x2 / 12.0)


@njit
def _increments(t, gyro, accel, average, i, bg, ba):
    """Body rotation vector and velocity increment (body frame at sample i-1) for step i."""
    dt = t[i] - t[i - 1]
    if not average:
        # rates and specific force linear over the step: a, b and c, d are the increments
        # at its two ends
        a0 = (gyro[i - 1, 0] - bg[0]) * dt
        a1 = (gyro[i - 1, 1] - bg[1]) * dt
        a2 = (gyro[i - 1, 2] - bg[2]) * dt
        b0 = (gyro[i, 0] - bg[0]) * dt
        b1 = (gyro[i, 1] - bg[1]) * dt
        b2 = (gyro[i, 2] - bg[2]) * dt
        c0 = (accel[i - 1, 0] - ba[0]) * dt
        c1 = (accel[i - 1, 1] - ba[1]) * dt
        c2 = (accel[i - 1, 2] - ba[2]) * dt
        d0 = (accel[i, 0] - ba[0]) * dt
        d1 = (accel[i, 1] - ba[1]) * dt
        d2 = (accel[i, 2] - ba[2]) * dt
        th0, th1, th2 = 0.5 * (a0 + b0), 0.5 * (a1 + b1), 0.5 * (a2 + b2)
        x0, x1, x2 = _cr(a0, a1, a2, b0, b1, b2)
        rot = _vec3(th0 + x0 / 12.0, th1 + x1 / 12.0, th2 + x2 / 12.0)
        v0, v1, v2 = 0.5 * (c0 + d0), 0.5 * (c1 + d1), 0.5 * (c2 + d2)
        p0, p1, p2 = _cr(a0, a1, a2, c0, c1, c2)
        q0, q1, q2 = _cr(a0, a1, a2, d0 - c0, d1 - c1, d2 - c2)
        r0, r1, r2 = _cr(b0 - a0, b1 - a1, b2 - a2, c0, c1, c2)
        s0, s1, s2 = _cr(b0 - a0, b1 - a1, b2 - a2, d0 - c0, d1 - c1, d2 - c2)
        # second-order rotation of the specific force within the step, 1/2 [theta x]^2
        u0, u1, u2 = _cr(th0, th1, th2, v0, v1, v2)
        w0, w1, w2 = _cr(th0, th1, th2, u0, u1, u2)
        dv = _vec3(v0 + 0.5 * p0 + q0 / 3.0 + r0 / 6.0 + s0 / 8.0 + w0 / 6.0,
                   v1 + 0.5 * p1 + q1 / 3.0 + r1 / 6.0 + s1 / 8.0 + w1 / 6.0,
                   v2 + 0.5 * p2 + q2 / 3.0 + r2 / 6.0 + s2 / 8.0 + w2 / 6.0)
        return dt, rot, dv
    # interval averages: the previous interval's increments for coning and sculling
    t0 = (gyro[i, 0] - bg[0]) * dt
    t1 = (gyro[i, 1] - bg[1]) * dt
    t2 = (gyro[i, 2] - bg[2]) * dt
    v0 = (accel[i, 0] - ba[0]) * dt
    v1 = (accel[i, 1] - ba[1]) * dt
    v2 = (accel[i, 2] - ba[2]) * dt
    if i >= 2:
        dtp = t[i - 1] - t[i - 2]
        p0 = (gyro[i - 1, 0] - bg[0]) * dtp
        p1 = (gyro[i - 1, 1] - bg[1]) * dtp
        p2 = (gyro[i - 1, 2] - bg[2]) * dtp
        e0 = (accel[i - 1, 0] - ba[0]) * dtp
        e1 = (accel[i - 1, 1] - ba[1]) * dtp
        e2 = (accel[i - 1, 2] - ba[2]) * dtp
    else:
        p0, p1, p2 = t0, t1, t2
        e0, e1, e2 = v0, v1, v2
    x0, x1, x2 = _cr(p0, p1, p2, t0, t1, t2)
    rot = _vec3(t0 + x0 / 12.0, t1 + x1 / 12.0, t2 + x2 / 12.0)
    a0, a1, a2 = _cr(t0, t1, t2, v0, v1, v2)
    b0, b1, b2 = _cr(p0, p1, p2, v0, v1, v2)
    f0, f1, f2 = _cr(e0, e1, e2, t0, t1, t2)
    dv = _vec3(v0 + 0.5 * a0 + (b0 + f0) / 12.0, v1 + 0.5 * a1 + (b1 + f1) / 12.0,
               v2 + 0.5 * a2 + (b2 + f2) / 12.0)
    return dt, rot, dv


@njit
def step(nav, t, gyro, accel, average, i, bg, ba):
    """Advance ``nav`` in place from sample i-1 to sample i. Returns (dt, dv_n) where dv_n is
    the specific-force velocity increment in NED (for the mean specific force of F)."""
    dt, rot, dv_b = _increments(t, gyro, accel, average, i, bg, ba)
    lat, h = nav[0], nav[2]
    vn, ve, vd = nav[3], nav[4], nav[5]
    # Earth rate and transport rate in NED (error_model.nav_rates, on scalars)
    rm, rn = earth.radii(lat)
    ie0 = earth.OMEGA_IE * np.cos(lat)
    ie2 = -earth.OMEGA_IE * np.sin(lat)
    en0 = ve / (rn + h)
    en1 = -vn / (rm + h)
    en2 = -ve * np.tan(lat) / (rn + h)
    in0, in1, in2 = ie0 + en0, 0.0 + en1, ie2 + en2
    c_nb = quat_mat(nav[6:10])
    f = mat_vec(c_nb, dv_b)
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
    qb = _rv_quat(rot[0], rot[1], rot[2])
    qn = _rv_quat(-in0 * dt, -in1 * dt, -in2 * dt)
    q_new = quat_mult(qn, quat_mult(nav[6:10], qb))
    qs = 0.0
    for j in range(4):
        qs += q_new[j] * q_new[j]
    qs = np.sqrt(qs)
    nav[0] = lat_new
    nav[1] = lon_new
    nav[2] = h_new
    nav[3] = vn_new
    nav[4] = ve_new
    nav[5] = vd_new
    for j in range(4):
        nav[6 + j] = q_new[j] / qs
    return dt, _vec3(dn0, dn1, dn2)


@njit
def integrate(nav0, t, gyro, accel, average, bg, ba):
    """Free-inertial integration over all samples; returns (N, 10) navigation states."""
    n = t.size
    out = np.empty((n, 10))
    nav = nav0.copy()
    copy1(out[0], nav)
    for i in range(1, n):
        step(nav, t, gyro, accel, average, i, bg, ba)
        copy1(out[i], nav)
    return out


@njit
def _interp_nav(a, b, w):
    out = (1.0 - w) * a + w * b
    qn = np.sqrt(np.sum(out[6:10] * out[6:10]))
    for j in range(6, 10):
        out[j] /= qn
    return out


@njit
def propagate_epochs(t, gyro, accel, average, epoch_idx, e0, e1, nav, ba, bg, P, qdiag,
                     tau_a, tau_g, hist_phi, hist_pprior, hist_ppost, hist_nav, out_t, out_k,
                     out_nav, out_epoch, out_alpha):
    """Strapdown from epoch e0 to epoch e1 with covariance propagation per epoch.

    epoch_idx : (E,) IMU sample index of each filter epoch.  nav, ba, bg, P : modified in place
    (P becomes the prior covariance at e1). hist_phi[e] receives the transition e -> e+1,
    hist_pprior[e+1] and hist_ppost[e+1] the prior covariance at e+1 (the filter overwrites
    the posterior where it updates), hist_nav[e+1] the nominal state. Output rows (times out_t, from index out_k)
    falling in (t[epoch e], t[epoch e+1]] get the interpolated nominal state, the epoch e and
    the fraction alpha of the interval. Returns the next output index.
    """
    n_out = out_t.size
    for e in range(e0, e1):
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
                    copy1(out_nav[out_k], _interp_nav(prev, nav, w))
                    out_epoch[out_k] = e
                    out_alpha[out_k] = (out_t[out_k] - t0) / span
                out_k += 1
        f_n = fsum / span
        c_nb = quat_mat(nav[6:10])
        F = continuous_f(nav[0], nav[2], nav[3:6], c_nb, f_n, tau_a, tau_g, True)
        phi, q = discretize(F, span, qdiag)
        Pn = mat_mul_bt(mat_mul(phi, P), phi) + q
        Pn = 0.5 * (Pn + Pn.T)
        copy2(P, Pn)
        copy2(hist_phi[e], phi)
        copy2(hist_pprior[e + 1], Pn)
        copy2(hist_ppost[e + 1], Pn)
        copy1(hist_nav[e + 1], nav)
    return out_k


@njit
def skew(v):
    return _skew(v)


@njit
def free_attitude_at(t, gyro, average, i0, i1, q0, w_in, out_t):
    """Attitude of a free-running gyro integration (raw rates, no bias compensation, no
    corrections) from q0 at sample i0, with the navigation-frame rate w_in (N, 3) supplied
    per sample; returns the quaternions at the output times (K, 4)."""
    n_out = out_t.size
    out = np.empty((n_out, 4))
    q = q0.copy()
    zero = np.zeros(3)
    k = 0
    while k < n_out and out_t[k] <= t[i0]:
        copy1(out[k], q)
        k += 1
    for i in range(i0 + 1, i1 + 1):
        dt, rot = _rotation_increment(t, gyro, average, i, zero)
        qn = rotvec_quat(-0.5 * (w_in[i - 1] + w_in[i]) * dt)
        q_new = quat_mult(qn, quat_mult(q, rotvec_quat(rot)))
        q_new = q_new / np.sqrt(np.sum(q_new * q_new))
        while k < n_out and out_t[k] <= t[i]:
            w = (out_t[k] - t[i - 1]) / dt
            qi = (1.0 - w) * q + w * q_new
            copy1(out[k], qi / np.sqrt(np.sum(qi * qi)))
            k += 1
        q = q_new
    while k < n_out:
        copy1(out[k], q)
        k += 1
    return out
