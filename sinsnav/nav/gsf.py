"""Start heading from the motion: a Gaussian-sum bank of small yaw filters (EKF-GSF).

Without a trusted onboard attitude or a magnetometer, heading is seen only through
horizontal acceleration: the accelerometers measure it in the body, GNSS velocity in the
navigation frame, and the rotation between them is the heading. A single linearised filter
started at an arbitrary yaw cannot find it (its error model holds for small angles only), so
this module runs a bank of small filters, one per yaw hypothesis spread over the full circle,
each linearised about its own heading and with its own covariance, and weighs them by the
full Gaussian likelihood of their GNSS velocity innovations. The idea is the one that
ArduPilot's EKF3 and PX4's EKF2 use for in-flight yaw recovery; this is an offline version of
it, written for this package.

Each model's error state (conventions of :mod:`sinsnav.nav.states`: estimate minus truth,
``mat_nb_est = (I + [psi x]) @ mat_nb_true``; biases: what is left in the measurement)::

    x = [dv_N dv_E | psi_N psi_E psi_D | ba_x ba_y ba_z | bg_x bg_y bg_z | dp_N dp_E]   (13,)

GNSS horizontal velocity corrects it; a log whose receiver gives no velocity (the Husky bag's
``NavSatFix``) gives horizontal position instead (the position states are there for it).

Tilt is a state of every model, corrected by GNSS velocity (a tilt error is a horizontal
acceleration error), so no separate levelling filter is needed in flight; it starts from the
main alignment's roll and pitch (accelerometers at rest, the onboard tilt or the mean specific
force). The IMU is integrated once per sample into increments common to all models (rotation,
velocity increment and the integral of the rotation, in the body frame at the start of the
interval); each model then applies them with its own attitude and biases at the interval rate
(:data:`DT_COV_S`, broken at every GNSS epoch).

Offline, the bank runs over the whole segment first; the heading at the start is then the
heading at the first epoch after horizontal acceleration where the bank is confident, carried
back to the start through each model's own record of the corrections it received (its yaw
at the start plus every yaw correction, plus the heading change its gyro-bias estimate
explains), with a variance that includes the gyro-bias and white-noise terms of that carry.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from ..geo import earth
from ..geo.rotations import euler_to_mat
from . import initial as al
from .linalg import skew3
from .states import ATT, BA, BG, POS, VEL

if TYPE_CHECKING:
    from ..config import ImuModel
    from .filter import ImuArrays
    from .measurements import GnssPosition, GnssVelocity

N_MODELS = 16
DT_COV_S = 0.05  # covariance step (s); the increments are summed per IMU sample
SD_CONVERGED_DEG = 1.0  # the start heading is taken once its sd falls below this
SD_USABLE_DEG = 10.0  # never below SD_CONVERGED_DEG: the best epoch, if its sd is below this
ACCEL_MIN_MPS2 = 0.5  # horizontal acceleration (GNSS, 1 s differences) that starts the search
VEL_PSD_MIN = 2.5e-4  # m^2/s^3: velocity process noise floor (terms the small model leaves out)
LOGW_FLOOR = -50.0  # log-weight floor below the best model: a model can still come back

N_X = 13
_IV = 0  # dv_N, dv_E
_IP = 2  # psi_N, psi_E, psi_D
_IBA = 5
_IBG = 8
_IPOS = 11  # dp_N, dp_E
MEAS_VEL, MEAS_POS = 0, 1
MIN_VEL_EPOCHS = 10  # fewer GNSS velocities than this in a segment: use positions
# rows/cols of the main 15-state model that map to this one
_MAIN_IDX = np.r_[
    np.arange(15)[VEL][:2],
    np.arange(15)[ATT],
    np.arange(15)[BA],
    np.arange(15)[BG],
    np.arange(15)[POS][:2],
]


@njit(cache=True)
def _rotvec_mat(v: np.ndarray) -> np.ndarray:
    th = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    k = skew3(v)
    if th < 1e-8:
        m: np.ndarray = np.eye(3) + k + 0.5 * (k @ k)
    else:
        m = np.eye(3) + (math.sin(th) / th) * k + ((1.0 - math.cos(th)) / (th * th)) * (k @ k)
    return m


@njit(cache=True)
def _orthonormalise(c: np.ndarray) -> np.ndarray:
    # one symmetric correction step: enough for the small drift of a few thousand products
    out: np.ndarray = 1.5 * c - 0.5 * (c @ c.T @ c)
    return out


@njit(cache=True)
def _gsf_kernel(
    t: np.ndarray,
    gyro: np.ndarray,
    accel: np.ndarray,
    average: bool,
    i0: int,
    i1: int,
    lat: float,
    c0: np.ndarray,
    v0: np.ndarray,
    pos0: np.ndarray,
    ba0: np.ndarray,
    bg0: np.ndarray,
    p0: np.ndarray,
    tm: np.ndarray,
    kind: np.ndarray,
    vm: np.ndarray,
    sdm: np.ndarray,
    lever: np.ndarray,
    q_v: float,
    q_att: float,
    q_ba: float,
    q_bg: float,
    dt_cov: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Run the bank from sample i0 to i1. Models: c0 (N,3,3) attitudes, v0 (2,) horizontal
    velocity, pos0 (2,) horizontal position (m from a reference point), ba0/bg0 (N,3) bias
    compensations, p0 (N,13,13). Measurements: tm (M,) s, kind (M,) MEAS_VEL or MEAS_POS,
    vm (M,2) NE velocity (m/s) or position (m), sdm (M,2) sd. Returns, per epoch m and model k:
    log-weight (normalised), yaw (rad), yaw variance, start-yaw estimate, its variance; and per
    epoch whether it was used."""
    n_mod = c0.shape[0]
    n_m = tm.size
    logw_out = np.full((n_m, n_mod), np.nan)
    yaw_out = np.full((n_m, n_mod), np.nan)
    vyaw_out = np.full((n_m, n_mod), np.nan)
    y0_out = np.full((n_m, n_mod), np.nan)
    vy0_out = np.full((n_m, n_mod), np.nan)
    used = np.zeros(n_m, np.bool_)

    c = c0.copy()
    v = np.empty((n_mod, 2))
    pos = np.empty((n_mod, 2))
    for k in range(n_mod):
        v[k, 0] = v0[0]
        v[k, 1] = v0[1]
        pos[k, 0] = pos0[0]
        pos[k, 1] = pos0[1]
    ba = ba0.copy()
    bg = bg0.copy()
    p = p0.copy()
    yaw0 = np.empty(n_mod)
    for k in range(n_mod):
        yaw0[k] = math.atan2(c0[k, 1, 0], c0[k, 0, 0])
    dyaw = np.zeros(n_mod)  # sum of the yaw corrections each model received
    a_int = np.zeros((n_mod, 3))  # integral of the nav-down row of mat_nb (s)
    b_int = np.zeros(n_mod)  # the same, dotted with the gyro-bias compensation in force (rad)
    logw = np.zeros(n_mod)

    w_ie = np.array([earth.OMEGA_IE * math.cos(lat), 0.0, -earth.OMEGA_IE * math.sin(lat)])
    two_w_sin = 2.0 * earth.OMEGA_IE * math.sin(lat)

    # increments since the start of the interval (body frame at its start)
    d_rot = np.eye(3)
    d_vel = np.zeros(3)
    m_int = np.zeros((3, 3))
    t_a = t[i0]
    m = 0
    while m < n_m and tm[m] < t[i0]:
        m += 1
    n_step = 0
    for i in range(i0 + 1, i1 + 1):
        dt = t[i] - t[i - 1]
        if average:
            w = gyro[i]
            f = accel[i]
        else:
            w = 0.5 * (gyro[i - 1] + gyro[i])
            f = 0.5 * (accel[i - 1] + accel[i])
        half = d_rot @ _rotvec_mat(0.5 * dt * w)
        d_vel += half @ (f * dt)
        m_int += half * dt
        d_rot = d_rot @ _rotvec_mat(dt * w)
        due = m < n_m and tm[m] <= t[i]
        if not due and t[i] - t_a < dt_cov and i < i1:
            continue
        tt = t[i] - t_a
        e_nav = _rotvec_mat(-w_ie * tt)
        n_step += 1
        for k in range(n_mod):
            ck = c[k]
            cm = ck @ m_int  # integral of mat_nb over the interval
            dvn = ck @ (d_vel - m_int @ ba[k])
            # Coriolis of the Earth's rotation on the horizontal velocity
            vn, ve = v[k, 0], v[k, 1]
            v[k, 0] = vn + dvn[0] - two_w_sin * ve * tt
            v[k, 1] = ve + dvn[1] + two_w_sin * vn * tt
            pos[k, 0] += 0.5 * (vn + v[k, 0]) * tt
            pos[k, 1] += 0.5 * (ve + v[k, 1]) * tt
            a_int[k] += cm[2]
            b_int[k] += cm[2] @ bg[k]
            cn = e_nav @ _rotvec_mat(-(cm @ bg[k])) @ ck @ d_rot
            if n_step % 64 == 0:
                cn = _orthonormalise(cn)
            c[k] = cn
            phi = np.eye(N_X)
            sk = skew3(dvn)
            for r in range(2):
                phi[_IPOS + r, _IV + r] = tt
                for q in range(3):
                    phi[_IV + r, _IP + q] = -sk[r, q]
                    phi[_IV + r, _IBA + q] = cm[r, q]
                    phi[_IPOS + r, _IP + q] = -0.5 * tt * sk[r, q]
                    phi[_IPOS + r, _IBA + q] = 0.5 * tt * cm[r, q]
            for r in range(3):
                for q in range(3):
                    phi[_IP + r, _IBG + q] = cm[r, q]
            pk = phi @ p[k] @ phi.T
            for r in range(2):
                pk[_IV + r, _IV + r] += q_v * tt
            for r in range(3):
                pk[_IP + r, _IP + r] += q_att * tt
                pk[_IBA + r, _IBA + r] += q_ba * tt
                pk[_IBG + r, _IBG + r] += q_bg * tt
            p[k] = 0.5 * (pk + pk.T)
        d_rot = np.eye(3)
        d_vel[:] = 0.0
        m_int[:, :] = 0.0
        t_a = t[i]
        while m < n_m and tm[m] <= t[i]:
            z = vm[m]
            r0 = sdm[m, 0] ** 2
            r1 = sdm[m, 1] ** 2
            if not (np.isfinite(z[0]) and np.isfinite(z[1]) and r0 > 0 and r1 > 0):
                m += 1
                continue
            best = -1e300
            o = _IV if kind[m] == MEAS_VEL else _IPOS
            for k in range(n_mod):
                ck = c[k]
                if o == _IV:
                    wb = gyro[i] - bg[k]
                    wl = np.array(
                        [
                            wb[1] * lever[2] - wb[2] * lever[1],
                            wb[2] * lever[0] - wb[0] * lever[2],
                            wb[0] * lever[1] - wb[1] * lever[0],
                        ]
                    )
                    va = ck @ wl
                    y0 = v[k, 0] + va[0] - z[0]
                    y1 = v[k, 1] + va[1] - z[1]
                else:
                    la = ck @ lever
                    y0 = pos[k, 0] + la[0] - z[0]
                    y1 = pos[k, 1] + la[1] - z[1]
                pk = p[k]
                s00 = pk[o, o] + r0
                s01 = pk[o, o + 1]
                s11 = pk[o + 1, o + 1] + r1
                det = s00 * s11 - s01 * s01
                if not det > 0:
                    continue
                i00 = s11 / det
                i01 = -s01 / det
                i11 = s00 / det
                nis = y0 * (i00 * y0 + i01 * y1) + y1 * (i01 * y0 + i11 * y1)
                logw[k] += -0.5 * (math.log(det) + nis)
                # K = P H' S^-1, H selects the two measured states
                kg = np.empty((N_X, 2))
                for r in range(N_X):
                    kg[r, 0] = pk[r, o] * i00 + pk[r, o + 1] * i01
                    kg[r, 1] = pk[r, o] * i01 + pk[r, o + 1] * i11
                dx = kg[:, 0] * y0 + kg[:, 1] * y1
                # P - K H P
                ph = pk[o : o + 2, :].copy()
                pk = pk - kg @ ph
                p[k] = 0.5 * (pk + pk.T)
                v[k, 0] -= dx[0]
                v[k, 1] -= dx[1]
                pos[k, 0] -= dx[_IPOS]
                pos[k, 1] -= dx[_IPOS + 1]
                c[k] = _rotvec_mat(-dx[_IP : _IP + 3]) @ ck
                ba[k] += dx[_IBA : _IBA + 3]
                bg[k] += dx[_IBG : _IBG + 3]
                dyaw[k] -= dx[_IP + 2]
                best = max(best, logw[k])
            # normalise in the log domain, keeping every model alive
            tot = 0.0
            for k in range(n_mod):
                logw[k] = max(logw[k] - best, LOGW_FLOOR)
                tot += math.exp(logw[k])
            lt = math.log(tot)
            el = t[i] - t[i0]
            for k in range(n_mod):
                logw[k] -= lt
                logw_out[m, k] = logw[k]
                yaw_out[m, k] = math.atan2(c[k, 1, 0], c[k, 0, 0])
                vyaw_out[m, k] = p[k, _IP + 2, _IP + 2]
                y0_out[m, k] = yaw0[k] + dyaw[k] + a_int[k] @ bg[k] - b_int[k]
                # start-yaw error = psi_D - a . dbg (estimate minus truth)
                u = np.zeros(N_X)
                u[_IP + 2] = 1.0
                for q in range(3):
                    u[_IBG + q] = -a_int[k, q]
                vy0_out[m, k] = u @ p[k] @ u + q_att * el
            used[m] = True
            m += 1
    return logw_out, yaw_out, vyaw_out, y0_out, vy0_out, used


def _merge(logw: np.ndarray, ang: np.ndarray, var: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weighted circular mean (M,) of angles (M,N) and the mixture's variance (rad^2)."""
    w = np.exp(logw)
    w = w / w.sum(axis=1, keepdims=True)
    mean = np.arctan2((w * np.sin(ang)).sum(1), (w * np.cos(ang)).sum(1))
    d = (ang - mean[:, None] + np.pi) % (2 * np.pi) - np.pi
    return mean, (w * (var + d**2)).sum(1)


@dataclass
class GsfResult:
    """The bank's run over a segment, per GNSS velocity epoch it used.

    t : (M,) s.  yaw_rad, yaw_sd_rad : (M,) merged heading at t and its sd.
    start_yaw_rad, start_yaw_sd_rad : (M,) merged heading at the segment's start as the bank
    knew it at t.  weights : (M, N).  t_accel : first time of horizontal acceleration (s),
    or None.  pick : index of the chosen epoch, or None when the bank never converged.
    weak : True where the pick is the best epoch, not one below the threshold.
    """

    t: np.ndarray
    yaw_rad: np.ndarray
    yaw_sd_rad: np.ndarray
    start_yaw_rad: np.ndarray
    start_yaw_sd_rad: np.ndarray
    weights: np.ndarray
    t_accel: float | None
    pick: int | None
    weak: bool = False  # picked as the best epoch, its sd never below the threshold

    @property
    def converged(self) -> bool:
        return self.pick is not None

    def summary(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "models": int(self.weights.shape[1]),
            "converged": self.converged,
            "weak": self.weak,
            "t_accel_s": self.t_accel,
        }
        if self.pick is not None:
            k = self.pick
            d.update(
                {
                    "t_converged_s": float(self.t[k]),
                    "yaw_deg": float(np.degrees(self.start_yaw_rad[k]) % 360.0),
                    "sd_deg": float(np.degrees(self.start_yaw_sd_rad[k])),
                }
            )
        elif self.t.size:
            d["min_sd_deg"] = float(np.degrees(np.nanmin(self.start_yaw_sd_rad)))
        return d


def _first_time(
    t: np.ndarray, spans_s: tuple[float, ...], moved: Callable[[np.ndarray, np.ndarray], np.ndarray]
) -> float | None:
    """The earliest start t[i] of a window of one of spans_s over which ``moved(i, j)`` (the
    window's first and last fix) is true, or None."""
    found = []
    for span in spans_s:
        j = np.searchsorted(t, t + span)
        i = np.flatnonzero(j < t.size)
        if not i.size:
            continue
        hit = np.flatnonzero(moved(i, j[i]))
        if hit.size:
            found.append(float(t[i[hit[0]]]))
    return min(found) if found else None


def first_accel_time(
    t: np.ndarray,
    vel_ne: np.ndarray,
    sd_ne: np.ndarray | None = None,
    thr: float = ACCEL_MIN_MPS2,
    spans_s: tuple[float, ...] = (2.0, 5.0),
) -> float | None:
    """First time the GNSS horizontal velocity changes faster than thr m/s^2 over one of
    spans_s (the start of that window), each span's threshold raised to 5 sd of the
    difference of two fixes' noise (a noisy receiver at rest must not look like
    acceleration; the longer span sees a gentle push through a noisy one)."""

    def accelerated(i: np.ndarray, j: np.ndarray) -> np.ndarray:
        dt = t[j] - t[i]
        acc = np.linalg.norm(vel_ne[j] - vel_ne[i], axis=1) / dt
        lim = np.full(i.size, thr)
        if sd_ne is not None:
            noise = np.sqrt(np.sum(sd_ne[i] ** 2 + sd_ne[j] ** 2, axis=1))
            lim = np.maximum(lim, 5.0 * noise / dt)
        out: np.ndarray = acc > lim
        return out

    return _first_time(t, spans_s, accelerated)


def first_motion_time(
    t: np.ndarray,
    pos_ne: np.ndarray,
    sd_ne: np.ndarray,
    spans_s: tuple[float, ...] = (5.0, 15.0, 30.0),
) -> float | None:
    """First time the horizontal position moves by more than 5 sd of two fixes' noise
    within one of spans_s (the start of that window)."""

    def moved(i: np.ndarray, j: np.ndarray) -> np.ndarray:
        d = np.linalg.norm(pos_ne[j] - pos_ne[i], axis=1)
        noise = np.sqrt(np.sum(sd_ne[i] ** 2 + sd_ne[j] ** 2, axis=1))
        out: np.ndarray = d > 5.0 * noise
        return out

    return _first_time(t, spans_s, moved)


def _initial_models(
    n: int,
    imu_t: np.ndarray,
    gyro: np.ndarray,
    i0: int,
    lat: float,
    roll: float,
    pitch: float,
    imu_model: ImuModel,
    stationary: bool,
    rest_n: int,
    tilt: float,
    vel0_sd: float,
    pos_sd: ArrayLike,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The n models' start: attitudes (n, 3, 3) at yaw_k = (k + 1/2) 2 pi / n, covariances
    (n, 13, 13) and gyro-bias compensations (n, 3) (see :func:`run_gsf`)."""
    spacing = 2 * math.pi / n
    yaw_sd = spacing / 2.0
    c0 = np.empty((n, 3, 3))
    p0 = np.empty((n, N_X, N_X))
    bg0 = np.zeros((n, 3))
    for k in range(n):
        yk = (k + 0.5) * spacing
        ck = euler_to_mat(roll, pitch, yk)
        c0[k] = ck
        pk = al.initial_covariance(
            imu_model, np.asarray(pos_sd, float), vel0_sd, tilt, yaw_sd, stationary, ck
        )
        if stationary and rest_n > 1:
            dur = rest_n * float(np.median(np.diff(imu_t[i0 : i0 + rest_n])))
            bg0[k] = al.gyro_bias_at_rest(gyro[i0 : i0 + rest_n], ck, lat, dur, imu_model, pk)
        p0[k] = pk[np.ix_(_MAIN_IDX, _MAIN_IDX)]
    return c0, p0, bg0


def _pick_epoch(
    tm: np.ndarray, v_y0: np.ndarray, t_acc: float | None, sd_converged_deg: float
) -> tuple[int | None, bool]:
    """(epoch, weak): the first epoch after t_acc whose start-heading sd is below
    sd_converged_deg, else the best one after t_acc if below :data:`SD_USABLE_DEG` (weak),
    else None."""
    if t_acc is None:
        return None, False
    after = tm >= t_acc
    sd0 = np.sqrt(v_y0)
    ok = np.flatnonzero(after & (sd0 < math.radians(sd_converged_deg)))
    if ok.size:
        return int(ok[0]), False
    j = np.flatnonzero(after)
    best = int(j[np.argmin(sd0[j])])
    if sd0[best] < math.radians(SD_USABLE_DEG):
        return best, True
    return None, False


def run_gsf(
    imu: ImuArrays,
    i0: int,
    i1: int,
    lat: float,
    roll: float,
    pitch: float,
    vel0_ne: np.ndarray,
    imu_model: ImuModel,
    t_vel: np.ndarray,
    vel_ne: np.ndarray,
    sd_ne: np.ndarray,
    lever_arm: np.ndarray,
    stationary: bool,
    rest_n: int = 0,
    tilt_sd: float | None = None,
    vel0_sd: float = 0.1,
    pos_sd: ArrayLike = (1.0, 1.0, 1.0),
    n_models: int = N_MODELS,
    sd_converged_deg: float = SD_CONVERGED_DEG,
    positions: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> GsfResult:
    """Run the bank over the samples i0..i1 of ``imu`` (an
    :class:`~sinsnav.nav.filter.ImuArrays`) with GNSS horizontal velocity (t_vel (M,) s on
    the IMU clock, vel_ne (M,2) m/s, sd_ne (M,2) m/s). Where fewer than
    :data:`MIN_VEL_EPOCHS` velocities fall in the segment, ``positions`` = (t (P,) s,
    NE (P,2) m from the position at sample i0, sd (P,2) m) correct it instead, and the first
    motion (speed from 5 s position differences above 5 sd of their noise) stands in for the
    first acceleration.

    Every model starts at (roll, pitch, yaw_k), yaw_k = (k + 1/2) 2 pi / n, with the main
    alignment's covariance built for its own yaw (:func:`sinsnav.nav.align.initial_covariance`:
    at a stationary start the tilt / accelerometer-bias correlation depends on the heading)
    and, at a stationary start over ``rest_n`` samples, its own gyro bias at rest (the Earth
    rate seen in the body depends on the heading too)."""
    n = n_models
    imu_t, gyro = imu.t, imu.gyro
    tilt = (
        math.radians(0.05 if stationary else al.TILT_SD_FLIGHT_DEG) if tilt_sd is None else tilt_sd
    )
    c0, p0, bg0 = _initial_models(
        n, imu_t, gyro, i0, lat, roll, pitch, imu_model, stationary, rest_n, tilt, vel0_sd, pos_sd
    )
    sel = (t_vel >= imu_t[i0]) & (t_vel <= imu_t[i1])
    use_pos = sel.sum() < MIN_VEL_EPOCHS and positions is not None
    if use_pos and positions is not None:  # (use_pos says positions is not None)
        t_vel, vel_ne, sd_ne = positions
        sel = (t_vel >= imu_t[i0]) & (t_vel <= imu_t[i1])
    tm = np.ascontiguousarray(t_vel[sel], float)
    vm = np.ascontiguousarray(vel_ne[sel], float)
    sdm = np.ascontiguousarray(sd_ne[sel], float)
    kind = np.full(tm.size, MEAS_POS if use_pos else MEAS_VEL, np.int64)
    q_v = max(imu_model.accel_psd, VEL_PSD_MIN)
    q_ba = 2.0 * imu_model.accel_bias_sd**2 / imu_model.accel_bias_tau_s
    q_bg = 2.0 * imu_model.gyro_bias_sd**2 / imu_model.gyro_bias_tau_s
    logw, yaw, vyaw, y0, vy0, used = _gsf_kernel(
        np.ascontiguousarray(imu_t, float),
        np.ascontiguousarray(gyro, float),
        np.ascontiguousarray(imu.accel, float),
        bool(imu.average),
        int(i0),
        int(i1),
        float(lat),
        c0,
        np.asarray(vel0_ne, float)[:2].copy(),
        np.zeros(2),
        np.zeros((n, 3)),
        bg0,
        p0,
        tm,
        kind,
        vm,
        sdm,
        np.asarray(lever_arm, float),
        q_v,
        imu_model.gyro_psd,
        q_ba,
        q_bg,
        DT_COV_S,
    )
    tm, vm, sdm = tm[used], vm[used], sdm[used]
    logw, yaw, vyaw, y0, vy0 = logw[used], yaw[used], vyaw[used], y0[used], vy0[used]
    w = np.exp(logw)
    w = w / w.sum(axis=1, keepdims=True) if w.size else w
    m_yaw, v_yaw = _merge(logw, yaw, vyaw) if tm.size else (np.zeros(0), np.zeros(0))
    m_y0, v_y0 = _merge(logw, y0, vy0) if tm.size else (np.zeros(0), np.zeros(0))
    t_acc = first_motion_time(tm, vm, sdm) if use_pos else first_accel_time(tm, vm, sdm)
    pick, weak = _pick_epoch(tm, v_y0, t_acc, sd_converged_deg)
    return GsfResult(tm, m_yaw, np.sqrt(v_yaw), m_y0, np.sqrt(v_y0), w, t_acc, pick, weak)


def segment_start_heading(
    imu_arr: ImuArrays,
    i0: int,
    i1: int,
    lat: float,
    lon: float,
    roll: float,
    pitch: float,
    vel0: np.ndarray,
    imu_model: ImuModel,
    vel_src: GnssVelocity,
    pos_src: GnssPosition,
    stationary: bool,
    rest_n: int,
    tilt_sd: float,
    vel0_sd: float,
    pos_sd: ArrayLike,
) -> GsfResult:
    """:func:`run_gsf` over one segment of the pipeline: ``imu_arr`` an
    :class:`~sinsnav.nav.filter.ImuArrays`, ``vel_src`` / ``pos_src`` the
    :class:`~sinsnav.nav.measurements.GnssVelocity` / ``GnssPosition`` sources (their times,
    values, sds and lever arm); (lat, lon) rad: the position at sample i0."""
    rm, rn = earth.radii(lat)
    ne = np.stack([(pos_src.lat - lat) * rm, (pos_src.lon - lon) * rn * math.cos(lat)], 1)
    return run_gsf(
        imu_arr,
        i0,
        i1,
        lat,
        roll,
        pitch,
        np.asarray(vel0, float)[:2],
        imu_model,
        vel_src.times,
        vel_src.vel[:, :2],
        vel_src.sd[:, :2],
        vel_src.lever,
        stationary,
        rest_n=rest_n if stationary else 0,
        tilt_sd=tilt_sd,
        vel0_sd=vel0_sd,
        pos_sd=pos_sd,
        positions=(pos_src.times, ne, pos_src.sd[:, :2]),
    )


__all__ = [
    "N_MODELS",
    "SD_CONVERGED_DEG",
    "GsfResult",
    "first_accel_time",
    "first_motion_time",
    "run_gsf",
    "segment_start_heading",
]
