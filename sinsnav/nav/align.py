"""Initial alignment without being handed a state.

* Roll and pitch: from the accelerometers averaged over a stationary start (the tilt error is
  then perfectly correlated with the horizontal accelerometer bias, and the initial covariance
  says so); in flight, from the onboard estimate, else from the mean specific force.
* Heading, in this order of preference: the onboard estimator's attitude at the start, a
  magnetometer (tilt-compensated; declination unknown, so a wide sigma), or the motion itself:
  a bank of short filter runs over yaw hypotheses weighed by their innovations (done by the
  pipeline, which owns the filter; this module supplies the hypotheses' starting states).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..geo import earth
from ..geo.rotations import euler_to_mat, mat_to_quat
from ..types import AttitudeRef, GnssData, MagData
from .states import ATT, BA, BG, N_STATES, POS, VEL

# heading sigma assumed for each source (1 sigma, deg)
YAW_SD_ONBOARD_DEG = 5.0
YAW_SD_MAG_DEG = 15.0
YAW_SD_MOTION_DEG = 10.0
TILT_SD_FLIGHT_DEG = 3.0  # roll/pitch from an onboard estimate or specific force in flight


@dataclass
class Alignment:
    i_start: int
    nav0: np.ndarray  # (10,)
    p0: np.ndarray  # (15, 15)
    stationary: bool
    tilt_source: str
    heading_source: str
    yaw_sd_deg: float
    notes: list[str] = field(default_factory=list)


def stationary_mask(t: np.ndarray, gyro: np.ndarray, accel: np.ndarray,
                    window_s: float = 1.0, accel_std_max: float = 0.15,
                    gyro_max: float = 0.03) -> np.ndarray:
    """Per IMU sample: True where the IMU looks at rest over the surrounding window
    (standard deviation of |f| below accel_std_max m/s^2 and mean |omega| below gyro_max
    rad/s). Vectorised with cumulative sums."""
    n = t.size
    if n < 3:
        return np.zeros(n, bool)
    dt = float(np.median(np.diff(t)))
    w = max(3, int(round(window_s / dt)))
    fn = np.linalg.norm(accel, axis=1)
    wn = np.linalg.norm(gyro, axis=1)
    c1 = np.concatenate([[0.0], np.cumsum(fn)])
    c2 = np.concatenate([[0.0], np.cumsum(fn * fn)])
    cw = np.concatenate([[0.0], np.cumsum(wn)])
    lo = np.clip(np.arange(n) - w // 2, 0, n)
    hi = np.clip(lo + w, 0, n)
    lo = np.maximum(hi - w, 0)
    cnt = (hi - lo).astype(float)
    mean = (c1[hi] - c1[lo]) / cnt
    var = np.maximum((c2[hi] - c2[lo]) / cnt - mean**2, 0.0)
    wmean = (cw[hi] - cw[lo]) / cnt
    g = 9.80665
    return (np.sqrt(var) < accel_std_max) & (wmean < gyro_max) & (np.abs(mean - g) < 0.5)


def level(f_b: np.ndarray) -> tuple[float, float]:
    """Roll and pitch (rad) from a mean specific force at rest (FRD reads (0, 0, -g) level)."""
    roll = math.atan2(-f_b[1], -f_b[2])
    pitch = math.atan2(f_b[0], math.hypot(f_b[1], f_b[2]))
    return roll, pitch


def _interp_angle_deg(t: np.ndarray, a_deg: np.ndarray, t0: float) -> float:
    a = np.unwrap(np.radians(a_deg))
    return float(np.interp(t0, t, a))


def onboard_attitude_at(ref: AttitudeRef, t0: float) -> tuple[float, float, float] | None:
    """Onboard roll, pitch, yaw (rad) at t0, or None when the reference does not cover t0."""
    tr = ref.t
    if tr.size < 2 or t0 < tr[0] - 1.0 or t0 > tr[-1]:
        return None
    return (_interp_angle_deg(tr, ref.roll_deg, t0), _interp_angle_deg(tr, ref.pitch_deg, t0),
            _interp_angle_deg(tr, ref.yaw_deg, t0))


def mag_heading(mag: MagData, t0: float, roll: float, pitch: float) -> float | None:
    """Tilt-compensated magnetic heading (rad) around t0 (declination not applied)."""
    tm = mag.t
    sel = (tm >= t0 - 1.0) & (tm <= t0 + 1.0)
    if sel.sum() < 1:
        return None
    m = np.nanmean(mag.field_ut[sel], axis=0)
    if not np.isfinite(m).all() or np.linalg.norm(m) == 0:
        return None
    c_nb = euler_to_mat(roll, pitch, 0.0)  # levels the body vector, heading zero
    mh = c_nb @ m
    return math.atan2(-mh[1], mh[0])


def initial_covariance(imu_model, pos_sd: np.ndarray, vel_sd: float, tilt_sd: float,
                       yaw_sd: float, stationary: bool, mat_nb: np.ndarray) -> np.ndarray:
    P = np.zeros((N_STATES, N_STATES))
    P[POS, POS] = np.diag(np.asarray(pos_sd, float) ** 2)
    P[VEL, VEL] = np.eye(3) * vel_sd**2
    ba_var = imu_model.accel_turn_on_sd**2 + imu_model.accel_bias_sd**2
    bg_var = imu_model.gyro_turn_on_sd**2 + imu_model.gyro_bias_sd**2
    P[BA, BA] = np.eye(3) * ba_var
    P[BG, BG] = np.eye(3) * bg_var
    if stationary:
        # Levelling absorbs the horizontal accelerometer bias: psi = J b_a with
        # psi_N = -(C b)_E / g, psi_E = (C b)_N / g.
        g = 9.80665
        J = np.zeros((3, 3))
        J[0] = -mat_nb[1] / g
        J[1] = mat_nb[0] / g
        pb = P[BA, BA]
        P[ATT, ATT] = J @ pb @ J.T + np.diag([tilt_sd**2, tilt_sd**2, yaw_sd**2])
        P[ATT, BA] = J @ pb
        P[BA, ATT] = (J @ pb).T
    else:
        P[ATT, ATT] = np.diag([tilt_sd**2, tilt_sd**2, yaw_sd**2])
    return P


def make_nav(lat: float, lon: float, h: float, vel: np.ndarray, roll: float, pitch: float,
             yaw: float) -> np.ndarray:
    nav = np.empty(10)
    nav[0], nav[1], nav[2] = lat, lon, h
    nav[3:6] = vel
    nav[6:10] = mat_to_quat(euler_to_mat(roll, pitch, yaw))
    return nav


def gnss_state_at(gnss: GnssData, t0: float, height_offset: float):
    """GNSS position (rad, rad, m ellipsoidal) and velocity interpolated at t0."""
    ok = gnss.has_fix
    tg = gnss.t[ok]
    lat = math.radians(float(np.interp(t0, tg, gnss.lat_deg[ok])))
    lon = math.radians(float(np.interp(t0, tg, gnss.lon_deg[ok])))
    h = float(np.interp(t0, tg, gnss.height_m[ok])) + height_offset
    vv = ok & gnss.vel_valid
    if vv.sum() >= 1:
        vel = np.array([np.interp(t0, gnss.t[vv], gnss.vel_ned[vv, k]) for k in range(3)])
    else:
        vel = np.zeros(3)
    return lat, lon, h, vel


def gyro_bias_at_rest(gyro: np.ndarray, mat_nb: np.ndarray, lat: float, duration_s: float,
                      imu_model, p0: np.ndarray) -> np.ndarray:
    """Gyro biases from a stationary stretch: the mean rate minus the Earth rate seen in the
    body, combined with the prior as a Bayesian update per axis (the "zero angular rate"
    information a ZUPT alone does not give for the vertical gyro). Updates p0's gyro block
    in place; returns the bias estimate (rad/s)."""
    w_ie_n = earth.earth_rate_n(lat)
    m = gyro.mean(axis=0) - mat_nb.T @ w_ie_n
    # measurement variance of a mean over the window; doubled because the same samples also
    # drive the attitude, which the ZUPT then observes (some of it is counted twice)
    r = 2.0 * imu_model.gyro_psd / max(duration_s, 1e-3) + (1e-3 * np.abs(m)) ** 2
    prior = np.diag(p0[BG, BG]).copy()
    k = prior / (prior + r)
    post = (1.0 - k) * prior
    p0[BG, BG] = np.diag(post)
    return k * m


def carry_biases(carry, t0: float, imu_model, p0: np.ndarray):
    """Start biases (accelerometer, gyro) from the previous segment's smoothed ones: a
    Gauss-Markov process relaxes towards zero over the gap. Updates p0's bias blocks."""
    t_end, ba, bg, pb = carry
    gap = max(t0 - t_end, 0.0)
    fa = math.exp(-gap / imu_model.accel_bias_tau_eff_s)
    fg = math.exp(-gap / imu_model.gyro_bias_tau_eff_s)
    f = np.r_[np.full(3, fa), np.full(3, fg)]
    ss = np.r_[np.full(3, imu_model.accel_bias_sd**2 + imu_model.accel_turn_on_sd**2),
               np.full(3, imu_model.gyro_bias_sd**2 + imu_model.gyro_turn_on_sd**2)]
    pb = (f[:, None] * pb * f[None, :]) + np.diag(ss * (1.0 - f**2))
    p0[9:15, 9:15] = pb
    p0[9:15, :9] = 0.0
    p0[:9, 9:15] = 0.0
    return ba * fa, bg * fg


__all__ = [
    "Alignment", "stationary_mask", "level", "onboard_attitude_at", "mag_heading",
    "initial_covariance", "make_nav", "gnss_state_at", "earth", "gyro_bias_at_rest",
    "carry_biases",
]
