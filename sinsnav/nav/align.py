"""Initial alignment without being handed a state: :func:`align_segment` gives a segment's
starting state, covariance and biases.

* Roll and pitch: from the accelerometers averaged over a stationary start (the tilt error is
  then perfectly correlated with the horizontal accelerometer bias, and the initial covariance
  says so); in flight, from the onboard estimate, else from the mean specific force.
* Heading, in this order of preference: the onboard estimator's attitude at the start, a
  magnetometer (tilt-compensated; declination unknown, so a wide sigma), or the motion itself:
  the Gaussian-sum yaw bank of :mod:`sinsnav.nav.gsf`, and where it does not converge, a bank
  of short forward-filter runs over yaw hypotheses weighed by their innovations
  (:func:`heading_bank`).
* Biases: carried over from the previous segment across a recording gap, else the gyro bias
  from a stationary start, else zero.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..config import ImuModel
from ..geo import earth
from ..geo.rotations import euler_to_mat, mat_to_euler, mat_to_quat, quat_to_mat, row_norms
from ..types import AttitudeRef, BoolArray, GnssData, MagData
from . import gsf
from .aiding import Aiding
from .filter import ImuArrays, run_forward
from .initial import TILT_SD_FLIGHT_DEG, gyro_bias_at_rest, initial_covariance

# heading sigma assumed for each source (1 sigma, deg)
YAW_SD_ONBOARD_DEG = 5.0
YAW_SD_MAG_DEG = 15.0
YAW_SD_MOTION_DEG = 10.0
STATIONARY_START_S = 2.0  # at rest this long from the start: a stationary start
LEVEL_MAX_S = 30.0  # the longest rest stretch averaged for the levelling
HEADING_WINDOW_S = 60.0  # of motion, for the yaw hypothesis bank
HEADING_MARGIN_WEAK = 10.0  # bank score margin below which the heading from motion is weak
# A rest detection is trusted only where GNSS agrees (m/s).
ZUPT_GNSS_SPEED_MAX = 0.3
REST_GNSS_WINDOW_S = 1.0  # GNSS velocities averaged over this for the rest test
REST_GNSS_CHI2 = 21.11  # chi-square 3 dof at 1 - 1e-4
REST_EDGE_S = 1.0  # a rest stretch is trusted from this long after it starts to before it ends

# (end time s, accelerometer bias, gyro bias, their (6, 6) covariance) of the previous segment
BiasCarry = tuple[float, np.ndarray, np.ndarray, np.ndarray]
# an onboard attitude (roll, pitch, yaw rad) at the segment start, and the reference it is from
Onboard = tuple[tuple[float, float, float], AttitudeRef]


@dataclass
class Alignment:
    """A segment's start: nominal state ``nav0`` (10,), covariance ``p0`` (15, 15) and bias
    compensations ``ba0``, ``bg0`` (3,) at IMU sample ``i_start``; where tilt and heading came
    from, the heading's sd; notes for the summary."""

    i_start: int
    nav0: np.ndarray  # (10,)
    p0: np.ndarray  # (15, 15)
    stationary: bool
    tilt_source: str
    heading_source: str
    yaw_sd_deg: float
    notes: list[str] = field(default_factory=list)
    ba0: np.ndarray = field(default_factory=lambda: np.zeros(3))
    bg0: np.ndarray = field(default_factory=lambda: np.zeros(3))
    gsf: dict[str, Any] | None = None  # the Gaussian-sum yaw bank's summary, where it ran

    @property
    def heading_kind(self) -> str:
        """The heading source in one word: onboard, magnetometer, gsf or motion."""
        return self.heading_source.split(" ", 1)[0]


STATIONARY_BLOCK = 65536  # samples per block of stationary_mask: its temporaries stay a few MB


def stationary_mask(
    t: np.ndarray,
    gyro: np.ndarray,
    accel: np.ndarray,
    window_s: float = 1.0,
    accel_std_max: float = 0.15,
    gyro_max: float = 0.03,
) -> np.ndarray:
    """Per IMU sample: True where the IMU looks at rest over the surrounding window
    (standard deviation of |f| below accel_std_max m/s^2 and mean |omega| below gyro_max
    rad/s). Vectorised with cumulative sums, in blocks of :data:`STATIONARY_BLOCK` samples."""
    n = t.size
    if n < 3:
        return np.zeros(n, bool)
    dt = float(np.median(np.diff(t)))
    w = max(3, round(window_s / dt))
    c1, c2, cw = _cumulative_norms(gyro, accel)
    g = 9.80665
    rest = np.empty(n, bool)
    for a in range(0, n, STATIONARY_BLOCK):
        i = np.arange(a, min(n, a + STATIONARY_BLOCK))
        lo = np.clip(i - w // 2, 0, n)
        hi = np.clip(lo + w, 0, n)
        lo = np.maximum(hi - w, 0)
        cnt = (hi - lo).astype(float)
        mean = (c1[hi] - c1[lo]) / cnt
        var = np.maximum((c2[hi] - c2[lo]) / cnt - mean**2, 0.0)
        wmean = (cw[hi] - cw[lo]) / cnt
        r = (np.sqrt(var) < accel_std_max) & (wmean < gyro_max)
        r &= np.abs(mean - g) < 0.5
        rest[a : a + i.size] = r
    return rest


def _cumulative_norms(gyro: np.ndarray, accel: np.ndarray) -> np.ndarray:
    """(3, N + 1): the running sums (from 0) of |f|, |f|^2 and |omega|, summed in sample
    order block by block (each block's sums go on from the last one's: the same additions,
    in the same order, as one cumsum over the whole log)."""
    n = accel.shape[0]
    c = np.empty((3, n + 1))
    c[:, 0] = 0.0
    seg = np.empty(STATIONARY_BLOCK + 1)
    for a in range(0, n, STATIONARY_BLOCK):
        b = min(n, a + STATIONARY_BLOCK)
        fn = row_norms(accel[a:b])
        for row, x in zip(c, (fn, fn * fn, row_norms(gyro[a:b])), strict=True):
            part = seg[: b - a + 1]
            part[0], part[1:] = row[a], x
            np.cumsum(part, out=row[a : b + 1])
    return c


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
    return (
        _interp_angle_deg(tr, ref.roll_deg, t0),
        _interp_angle_deg(tr, ref.pitch_deg, t0),
        _interp_angle_deg(tr, ref.yaw_deg, t0),
    )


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


def make_nav(
    lat: float, lon: float, h: float, vel: np.ndarray, roll: float, pitch: float, yaw: float
) -> np.ndarray:
    nav = np.empty(10)
    nav[0], nav[1], nav[2] = lat, lon, h
    nav[3:6] = vel
    nav[6:10] = mat_to_quat(euler_to_mat(roll, pitch, yaw))
    return nav


def gnss_state_at(
    gnss: GnssData, t0: float, height_offset: float
) -> tuple[float, float, float, np.ndarray]:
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


def carry_biases(
    carry: BiasCarry, t0: float, imu_model: ImuModel, p0: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Start biases (accelerometer, gyro) from the previous segment's smoothed ones: a
    Gauss-Markov process relaxes towards zero over the gap. Updates p0's bias blocks."""
    t_end, ba, bg, pb = carry
    gap = max(t0 - t_end, 0.0)
    fa = math.exp(-gap / imu_model.accel_bias_tau_eff_s)
    fg = math.exp(-gap / imu_model.gyro_bias_tau_eff_s)
    f = np.r_[np.full(3, fa), np.full(3, fg)]
    ss = np.r_[
        np.full(3, imu_model.accel_bias_sd**2 + imu_model.accel_turn_on_sd**2),
        np.full(3, imu_model.gyro_bias_sd**2 + imu_model.gyro_turn_on_sd**2),
    ]
    pb = (f[:, None] * pb * f[None, :]) + np.diag(ss * (1.0 - f**2))
    p0[9:15, 9:15] = pb
    p0[9:15, :9] = 0.0
    p0[:9, 9:15] = 0.0
    return ba * fa, bg * fg


def gnss_at_rest(t: np.ndarray, vel: np.ndarray, sd: np.ndarray) -> np.ndarray:
    """Per fix: the GNSS velocity is consistent with standing still. The fixes within
    :data:`REST_GNSS_WINDOW_S` around each are averaged (several consecutive epochs, so one
    noisy fix does not end a rest stretch) and their mean tested against the receiver's own
    speed accuracy (chi-square, 3 dof at 1e-4), and never above :data:`ZUPT_GNSS_SPEED_MAX`."""
    n = t.size
    if n == 0:
        return np.zeros(0, bool)
    c = np.vstack([np.zeros((1, 3)), np.cumsum(vel, 0)])
    c2 = np.concatenate([[0.0], np.cumsum(np.mean(sd**2, 1))])
    lo = np.searchsorted(t, t - 0.5 * REST_GNSS_WINDOW_S, "left")
    hi = np.searchsorted(t, t + 0.5 * REST_GNSS_WINDOW_S, "right")
    cnt = (hi - lo).astype(float)
    mean = (c[hi] - c[lo]) / cnt[:, None]
    var = (c2[hi] - c2[lo]) / cnt**2  # of the mean, per axis
    nis = np.sum(mean**2, 1) / var
    rest: np.ndarray = (nis < REST_GNSS_CHI2) & (np.linalg.norm(mean, axis=1) < ZUPT_GNSS_SPEED_MAX)
    return rest


def rest_mask(imu: ImuArrays, aiding: Aiding) -> BoolArray:
    """Per IMU sample: at rest by the IMU (:func:`stationary_mask`), confirmed by the GNSS
    velocity (:func:`gnss_at_rest`) where the receiver logs velocity: each sample takes the
    nearest fix's verdict."""
    rest = stationary_mask(imu.t, imu.gyro, imu.accel)
    if aiding.has_velocity:
        g, vv = aiding.gnss, aiding.vel_ok
        tg = g.t[vv] - aiding.delay_s
        ok = gnss_at_rest(tg, g.vel_ned[vv], aiding.vel_sd[vv])
        k = np.clip(np.searchsorted(tg, imu.t), 1, max(tg.size - 1, 1))
        if tg.size > 1:
            k = np.where(np.abs(tg[k - 1] - imu.t) <= np.abs(tg[k] - imu.t), k - 1, k)
        else:
            k = np.zeros(imu.t.size, np.int64)
        rest &= ok[k]
    return _erode(imu.t, rest, REST_EDGE_S)


def _erode(t: np.ndarray, mask: np.ndarray, margin_s: float) -> np.ndarray:
    """mask where it holds for ``margin_s`` on both sides: the averaging windows of the
    tests blur where motion starts (a gentle lift-off looks quiet for a second)."""
    if t.size < 2:
        return mask
    bad = np.concatenate([[0], np.cumsum(~mask)])
    lo = np.searchsorted(t, t - margin_s, "left")
    hi = np.searchsorted(t, t + margin_s, "right")
    held: np.ndarray = mask & (bad[hi] - bad[lo] == 0)
    return held


def heading_bank(
    imu: ImuArrays,
    i0: int,
    i_w: int,
    base_nav: np.ndarray,
    p0: np.ndarray,
    imu_model: ImuModel,
    sources: list[Any],
    filter_dt: float,
    n_hyp: int = 12,
) -> tuple[float, float]:
    """Yaw (rad) by a bank of short forward runs (samples i0..i_w) over n_hyp hypotheses,
    scored by the negative log-likelihood of their innovations (no gating); with the score
    margin between the best and the second best."""
    best = None
    scores = []
    roll, pitch, _ = mat_to_euler(quat_to_mat(base_nav[6:10]))
    for k in range(n_hyp):
        yaw = 2 * math.pi * k / n_hyp
        nav0 = base_nav.copy()
        nav0[6:10] = mat_to_quat(euler_to_mat(float(roll), float(pitch), yaw))
        srcs = []
        for s in sources:
            s2 = copy.copy(s)
            s2.gate = math.inf
            srcs.append(s2)
        h = run_forward(
            imu,
            i0,
            i_w,
            nav0,
            p0,
            np.zeros(3),
            np.zeros(3),
            imu_model,
            srcs,
            np.zeros(0),
            filter_dt,
        )
        nz = np.array([r[5] for r in h.innovations])
        sd = np.array([r[4] for r in h.innovations])
        score = float(np.sum(nz**2 + 2 * np.log(sd))) if nz.size else 0.0
        scores.append(score)
        if best is None or score < best[0]:
            best = (score, yaw)
    assert best is not None
    scores_arr = np.sort(np.asarray(scores))
    margin = float(scores_arr[1] - scores_arr[0]) if scores_arr.size > 1 else 0.0
    return best[1], margin


def _onboard(
    refs: tuple[AttitudeRef, ...], t0: float, resets: list[tuple[float, float]], notes: list[str]
) -> Onboard | None:
    """The first onboard attitude that covers t0, with the heading corrected by the
    estimator's later heading resets (they say how wrong its heading was at t0)."""
    for ref in refs:
        att = onboard_attitude_at(ref, t0)
        if att is None:
            continue
        later = [d for tr, d in resets if tr > t0]
        if later:
            att = (att[0], att[1], att[2] + math.radians(sum(later)))
            notes.append(
                f"onboard heading at the start corrected by its later reset(s) "
                f"of {sum(later):+.1f} deg"
            )
        return att, ref
    return None


def _tilt(
    imu: ImuArrays,
    rate_hz: float,
    i0: int,
    seg_rest: BoolArray,
    stationary: bool,
    onboard: Onboard | None,
) -> tuple[float, float, float, str, int]:
    """(roll, pitch, tilt sd rad, source, samples levelled)."""
    if stationary:
        nq = int(np.argmin(seg_rest)) if not seg_rest.all() else seg_rest.size
        nq = max(1, min(nq, int(round(LEVEL_MAX_S * rate_hz))))  # noqa: RUF046 (numpy 1.x: round(np.float64) stays a float)
        roll, pitch = level(imu.accel[i0 : i0 + nq].mean(axis=0))
        return roll, pitch, math.radians(0.05), f"accelerometers at rest ({nq / rate_hz:.1f} s)", nq
    if onboard is not None:
        (roll, pitch, _), ref = onboard
        return (roll, pitch, math.radians(TILT_SD_FLIGHT_DEG), f"onboard estimate ({ref.name})", 0)
    nq = max(1, int(round(1.0 * rate_hz)))  # noqa: RUF046 (numpy 1.x: round(np.float64) stays a float)
    roll, pitch = level(imu.accel[i0 : i0 + nq].mean(axis=0))
    return (
        roll,
        pitch,
        math.radians(TILT_SD_FLIGHT_DEG),
        "mean specific force (in flight, no onboard estimate)",
        nq,
    )


def _heading(
    onboard: Onboard | None, mags: tuple[MagData, ...], t0: float, roll: float, pitch: float
) -> tuple[float, float, str] | None:
    """(yaw rad, sd deg, source) from the onboard estimate or the magnetometer, or None.

    A reference whose heading the reader does not trust (an IMU's own magnetic AHRS, ROS
    Imu.orientation: the Husky bag's is ~120 deg off what its motion shows) gives tilt only;
    the magnetometer or the motion decide the heading."""
    if onboard is not None and onboard[1].heading_valid:
        return onboard[0][2], YAW_SD_ONBOARD_DEG, f"onboard ({onboard[1].name})"
    if mags:
        mh = mag_heading(mags[0], t0, roll, pitch)
        if mh is not None:
            return mh, YAW_SD_MAG_DEG, "magnetometer"
    return None


@dataclass
class _Start:
    """What the alignment knows at the segment's start before the heading: position (rad,
    rad, m), velocity (3,) m/s, roll and pitch (rad), their sd (rad), the start's velocity sd
    (m/s) and position sd (m), and whether the vehicle is at rest."""

    lat: float
    lon: float
    h: float
    v: np.ndarray
    roll: float
    pitch: float
    tilt_sd: float
    vel_sd: float
    pos_sd: Any
    stationary: bool


def _gsf_heading(
    imu: ImuArrays,
    i0: int,
    i1: int,
    start: _Start,
    rest_n: int,
    imu_model: ImuModel,
    aiding: Aiding,
    notes: list[str],
) -> tuple[tuple[float, float, str] | None, dict[str, Any]]:
    """(yaw rad, sd deg, source) from the Gaussian-sum yaw bank, or None where it did not
    converge; with the bank's summary."""
    s = start
    gr = gsf.segment_start_heading(
        imu,
        i0,
        i1,
        s.lat,
        s.lon,
        s.roll,
        s.pitch,
        s.v,
        imu_model,
        aiding.velocity,
        aiding.position,
        s.stationary,
        rest_n if s.stationary else 0,
        s.tilt_sd,
        s.vel_sd,
        s.pos_sd,
    )
    gsf_info = gr.summary()
    if not gr.converged:
        return None, gsf_info
    if gr.weak:
        notes.append(f"GSF heading is weak (sd {gsf_info['sd_deg']:.1f} deg)")
    head = (
        float(gr.start_yaw_rad[gr.pick]),
        gsf_info["sd_deg"],
        f"gsf (Gaussian-sum yaw bank, {gsf_info['models']} models)",
    )
    return head, gsf_info


def _motion_heading(
    imu: ImuArrays,
    i0: int,
    i1: int,
    seg_rest: BoolArray,
    start: _Start,
    imu_model: ImuModel,
    aiding: Aiding,
    filter_dt: float,
    notes: list[str],
) -> tuple[float, float, str]:
    """(yaw rad, sd deg, source) from the bank of short forward runs (:func:`heading_bank`)
    over the first :data:`HEADING_WINDOW_S` of motion."""
    t = imu.t
    s = start
    c0 = euler_to_mat(s.roll, s.pitch, 0.0)
    p0 = initial_covariance(
        imu_model,
        s.pos_sd,
        s.vel_sd,
        s.tilt_sd,
        math.radians(YAW_SD_MOTION_DEG),
        s.stationary,
        c0,
    )
    base = make_nav(s.lat, s.lon, s.h, s.v, s.roll, s.pitch, 0.0)
    moving = np.flatnonzero(~seg_rest)
    t_mov = t[i0 + moving[0]] if moving.size else t[i0]
    i_w = min(i1, int(np.searchsorted(t, t_mov + HEADING_WINDOW_S)))
    yaw, margin = heading_bank(
        imu, i0, i_w, base, p0, imu_model, aiding.motion_sources(), filter_dt
    )
    if margin < HEADING_MARGIN_WEAK:
        notes.append(
            f"heading from motion is weak (score margin {margin:.1f}): little "
            "horizontal acceleration in the first minute of motion"
        )
    return yaw, YAW_SD_MOTION_DEG, "motion (yaw hypothesis bank)"


def align_segment(
    imu: ImuArrays,
    rate_hz: float,
    i0: int,
    i1: int,
    rest: BoolArray,
    aiding: Aiding,
    attitude_refs: tuple[AttitudeRef, ...],
    heading_resets: list[tuple[float, float]],
    mags: tuple[MagData, ...],
    imu_model: ImuModel,
    filter_dt: float,
    carry: BiasCarry | None = None,
) -> Alignment:
    """The start of the segment of IMU samples i0..i1 (module docstring).

    rate_hz : the IMU's rate.  rest : (N,) per sample, :func:`rest_mask`.
    heading_resets : (time s, deg) of the onboard estimator's heading resets.
    carry : the previous segment's smoothed biases, where a recording gap split the flight.
    """
    t = imu.t
    t0 = float(t[i0])
    notes: list[str] = []
    seg_rest = rest[i0 : i1 + 1]
    n_start = int(round(STATIONARY_START_S * rate_hz))  # noqa: RUF046 (numpy 1.x: round(np.float64) stays a float)
    stationary = bool(seg_rest[: max(1, n_start)].all())
    lat0, lon0, h0, v0 = gnss_state_at(aiding.gnss, t0 + aiding.delay_s, aiding.undulation_m)
    onboard = _onboard(attitude_refs, t0, heading_resets, notes)
    roll, pitch, tilt_sd, tilt_src, nq = _tilt(imu, rate_hz, i0, seg_rest, stationary, onboard)
    if stationary:
        v0 = np.zeros(3)
    pos_sd0 = aiding.pos_sd[aiding.fix][0]
    vel0_sd = (
        0.05
        if stationary
        else float(np.median(aiding.vel_sd[aiding.vel_ok]))
        if aiding.has_velocity
        else 1.0
    )
    head = _heading(onboard, mags, t0, roll, pitch)
    start = _Start(lat0, lon0, h0, v0, roll, pitch, tilt_sd, vel0_sd, pos_sd0, stationary)
    gsf_info = None
    if head is None:  # no trusted onboard heading, no magnetometer: the Gaussian-sum yaw bank
        head, gsf_info = _gsf_heading(imu, i0, i1, start, nq, imu_model, aiding, notes)
    if head is None:
        head = _motion_heading(imu, i0, i1, seg_rest, start, imu_model, aiding, filter_dt, notes)
    yaw, yaw_sd_deg, head_src = head
    c0 = euler_to_mat(roll, pitch, yaw)
    p0 = initial_covariance(
        imu_model, pos_sd0, vel0_sd, tilt_sd, math.radians(yaw_sd_deg), stationary, c0
    )
    nav0 = make_nav(lat0, lon0, h0, v0, roll, pitch, yaw)
    ba0, bg0 = np.zeros(3), np.zeros(3)
    if carry is not None:
        # A recording gap does not reset the sensors: start from the previous segment's
        # smoothed biases, relaxed towards zero over the gap as the Gauss-Markov model says.
        ba0, bg0 = carry_biases(carry, t0, imu_model, p0)
    elif stationary:
        bg0 = gyro_bias_at_rest(imu.gyro[i0 : i0 + nq], c0, lat0, nq / rate_hz, imu_model, p0)
    return Alignment(
        i0, nav0, p0, stationary, tilt_src, head_src, yaw_sd_deg, notes, ba0, bg0, gsf_info
    )


__all__ = [
    "Alignment",
    "align_segment",
    "carry_biases",
    "earth",
    "gnss_at_rest",
    "gnss_state_at",
    "gyro_bias_at_rest",
    "heading_bank",
    "initial_covariance",
    "level",
    "mag_heading",
    "make_nav",
    "onboard_attitude_at",
    "rest_mask",
    "stationary_mask",
]
