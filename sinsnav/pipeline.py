"""Processing one log: stream -> alignment -> forward filter -> RTS smoother -> solutions.

:func:`process_stream` is the library core (no files); :func:`process_file` reads a log,
processes it and writes the outputs (see :mod:`sinsnav.outputs`).
"""

from __future__ import annotations

import hashlib
import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from . import __version__, earth, events
from .config import SensorConfig, load_toml, resolve
from .errors import MissingDataError
from .nav import align as al
from .nav.filter import FilterHistory, ImuArrays, run_forward
from .nav.measurements import (POS_SD_FLOOR_M, VEL_SD_FLOOR_MPS, BaroHeight, GnssPosition,
                               GnssVelocity, ZeroVelocity, baro_offset)
from .nav.smoother import rts_backward
from .nav.states import ATT, BA, BG, POS, VEL
from .nav.strapdown import free_attitude_at
from .rotations import (euler_error_jacobian, mat_to_euler, quat_to_mat, rotvec_to_mat)
from .types import GnssData, ImuData, ImuKind, LogStream

GAP_SPLIT_S = 0.5  # IMU gaps longer than this split the flight into separately solved segments
MIN_SEGMENT_S = 10.0
MIN_SEGMENT_FIXES = 5
ZUPT_DT_S = 0.2
ZUPT_SD_MPS = 0.02
ZUPT_SD_IMU_ONLY_MPS = 0.1
BARO_DT_S = 1.0
ZUPT_GNSS_SPEED_MAX = 0.3  # m/s: a rest detection is trusted only where GNSS agrees


@dataclass
class Solution:
    """A navigation solution at output times (the IMU point).

    t : (K,) s.  lat_deg, lon_deg, alt_m (the log's GNSS datum).  vel : (K, 3) NED m/s.
    rpy_deg : (K, 3) roll, pitch, yaw (0-360).  sd_pos : (K, 3) m NED.  sd_vel : (K, 3).
    sd_rpy_deg : (K, 3).  accel_bias : (K, 3) m/s^2.  gyro_drift : (K, 3) rad/s (body).
    sd_accel_bias, sd_gyro_drift : (K, 3).  dphi : (K, 3) rad, attitude error (NED) of the
    free-running inertial solution against this solution.  sd_dphi : (K, 3).
    """

    t: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    alt_m: np.ndarray
    vel: np.ndarray
    rpy_deg: np.ndarray
    sd_pos: np.ndarray
    sd_vel: np.ndarray
    sd_rpy_deg: np.ndarray
    accel_bias: np.ndarray
    gyro_drift: np.ndarray
    sd_accel_bias: np.ndarray
    sd_gyro_drift: np.ndarray
    dphi: np.ndarray
    sd_dphi: np.ndarray

    @staticmethod
    def concat(parts: list["Solution"]) -> "Solution":
        return Solution(**{k: np.concatenate([getattr(p, k) for p in parts])
                           for k in Solution.__dataclass_fields__})


@dataclass
class ProcessResult:
    smoothed: Solution
    forward: Solution
    temp_c: np.ndarray  # (K,) IMU temperature at output times (NaN where not logged)
    gps_time: tuple[np.ndarray, np.ndarray] | None  # (week, tow_s) at output times
    innovations: list[tuple]
    summary: dict[str, Any]
    histories: list[FilterHistory] = field(default_factory=list)
    # issue 4 (MCAP output): the raw fixes of the receiver used, on the log clock
    gnss_fixes: GnssData | None = None
    # issue 5: the network's heading correction (sinsnav.nn.apply.NNApplication) with --nn
    nn: Any = None
    # issue 8: the camera at every trigger (sinsnav.events.CameraSolution), None without any
    camera: Any = None


def _imu_arrays(imu: ImuData) -> ImuArrays:
    return ImuArrays(t=imu.t, gyro=np.ascontiguousarray(imu.gyro),
                     accel=np.ascontiguousarray(imu.accel), average=imu.kind == ImuKind.AVERAGE)


def _segments(t: np.ndarray) -> list[tuple[int, int]]:
    if t.size < 2:
        return [(0, t.size - 1)]
    d = np.diff(t)
    thr = max(GAP_SPLIT_S, 5.0 * float(np.median(d)))
    cuts = np.flatnonzero(d > thr)
    starts = np.concatenate([[0], cuts + 1])
    ends = np.concatenate([cuts, [t.size - 1]])
    return list(zip(starts.tolist(), ends.tolist()))


def _undulation(gnss: GnssData) -> float:
    u = gnss.undulation_m[np.isfinite(gnss.undulation_m)]
    return float(np.median(u)) if u.size else 0.0


def _gnss_sigmas(gnss: GnssData, cfg: SensorConfig):
    n = len(gnss)
    pos = np.tile(np.asarray(cfg.gnss.pos_sd_m, float), (n, 1))
    h, v = gnss.h_acc_m, gnss.v_acc_m
    okh = np.isfinite(h) & (h > 0)
    okv = np.isfinite(v) & (v > 0)
    pos[okh, 0] = np.maximum(h[okh], POS_SD_FLOOR_M)
    pos[okh, 1] = np.maximum(h[okh], POS_SD_FLOOR_M)
    pos[okv, 2] = np.maximum(v[okv], POS_SD_FLOOR_M)
    vel = np.full((n, 3), cfg.gnss.vel_sd_m_s)
    s = gnss.s_acc_mps
    oks = np.isfinite(s) & (s > 0)
    vel[oks] = np.maximum(s[oks], VEL_SD_FLOOR_MPS)[:, None]
    src = "receiver accuracy fields" if okh.any() else "config"
    return pos, vel, src


def _gps_time_offset(gnss: GnssData, delay_s: float) -> float | None:
    ok = (gnss.gps_week >= 0) & (gnss.gps_tow_ms >= 0) & gnss.has_fix
    if ok.sum() < 2:
        return None
    gps_s = gnss.gps_week[ok] * 604800.0 + gnss.gps_tow_ms[ok] * 1e-3
    return float(np.median(gps_s - (gnss.t[ok] - delay_s)))


class _Seg:
    """Everything solved for one continuous IMU segment."""

    def __init__(self, hist, xs, ps, alignment, sources, i0, i1, q_free):
        self.hist, self.xs, self.ps = hist, xs, ps
        self.alignment, self.sources, self.i0, self.i1 = alignment, sources, i0, i1
        self.q_free = q_free
        self.cam = None  # issue 8: the forward record at this segment's triggers (EventRows)


def _euler_sd(rpy_rad: np.ndarray, p_att: np.ndarray) -> np.ndarray:
    M = euler_error_jacobian(rpy_rad[:, 0], rpy_rad[:, 1], rpy_rad[:, 2])
    cov = M @ p_att @ np.transpose(M, (0, 2, 1))
    return np.degrees(np.sqrt(np.maximum(np.diagonal(cov, axis1=1, axis2=2), 0.0)))


def _solution(t_out, nav, x, pdiag, patt, ba, bg, undulation, q_free, mat_bv=None) -> Solution:
    """Correct nominal states ``nav`` (K,10) by error estimates ``x`` (K,15); ``pdiag``
    (K,15) is the diagonal of their covariance and ``patt`` (K,3,3) its attitude block;
    biases ``ba``/``bg`` are the compensations in force."""
    lat, lon, h = nav[:, 0], nav[:, 1], nav[:, 2]
    rm, rn = earth.radii(lat)
    lat_c = lat - x[:, 0] / (rm + h)
    lon_c = lon - x[:, 1] / ((rn + h) * np.cos(lat))
    h_c = h + x[:, 2]
    vel = nav[:, 3:6] - x[:, VEL]
    c_est = quat_to_mat(nav[:, 6:10])
    c = rotvec_to_mat(-x[:, ATT]) @ c_est
    sd = np.sqrt(np.maximum(pdiag, 0.0))
    # free-running attitude error against this solution: C_free = (I + [dphi x]) C
    d = quat_to_mat(q_free) @ np.transpose(c, (0, 2, 1))
    if mat_bv is not None:
        c = c @ mat_bv  # the vehicle's attitude: the IMU's turned by the board trim
    roll, pitch, yaw = mat_to_euler(c)
    rpy = np.stack([roll, pitch, yaw], 1)
    dphi = 0.5 * np.stack([d[:, 2, 1] - d[:, 1, 2], d[:, 0, 2] - d[:, 2, 0],
                           d[:, 1, 0] - d[:, 0, 1]], 1)
    return Solution(
        t=t_out, lat_deg=np.degrees(lat_c), lon_deg=np.degrees(lon_c), alt_m=h_c - undulation,
        vel=vel, rpy_deg=np.stack([np.degrees(roll), np.degrees(pitch),
                                   np.mod(np.degrees(yaw), 360.0)], 1),
        sd_pos=sd[:, POS], sd_vel=sd[:, VEL], sd_rpy_deg=_euler_sd(rpy, patt),
        accel_bias=ba + x[:, BA], gyro_drift=bg + x[:, BG], sd_accel_bias=sd[:, BA],
        sd_gyro_drift=sd[:, BG], dphi=dphi, sd_dphi=sd[:, ATT],
    )


def _interp_cov(p_a: np.ndarray, p_b: np.ndarray, ia: np.ndarray, ib: np.ndarray,
                a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal (K,15) and attitude block (K,3,3) of (1-a) p_a[ia] + a p_b[ib], without
    building (K,15,15) arrays (an hour at 50 Hz would need gigabytes)."""
    da = np.diagonal(p_a, axis1=1, axis2=2)
    db = np.diagonal(p_b, axis1=1, axis2=2)
    diag = (1 - a) * da[ia] + a * db[ib]
    a3 = a[:, :, None]
    att = (1 - a3) * p_a[:, ATT, ATT][ia] + a3 * p_b[:, ATT, ATT][ib]
    return diag, att


def _seg_solutions(seg: _Seg, undulation: float, mat_bv=None) -> tuple[Solution, Solution]:
    h = seg.hist
    e = h.out_epoch
    a = h.out_alpha[:, None]
    n_ep = h.epoch_t.size
    e1 = np.minimum(e + 1, n_ep - 1)
    # forward: the nominal itself; covariance between posterior at e and prior at e+1
    fd, fa = _interp_cov(h.p_post, h.p_prior, e, e1, a)
    zero = np.zeros((e.size, 15))
    fwd = _solution(h.out_t, h.out_nav, zero, fd, fa, h.ba[e], h.bg[e], undulation, seg.q_free,
                    mat_bv)
    xs = (1 - a) * seg.xs[e] + a * (seg.xs[e1] + h.dx[e1])
    sd_, sa = _interp_cov(seg.ps, seg.ps, e, e1, a)
    smo = _solution(h.out_t, h.out_nav, xs, sd_, sa, h.ba[e], h.bg[e], undulation, seg.q_free,
                    mat_bv)
    return fwd, smo


def _seg_events(seg: _Seg, undulation: float, mat_bv, imu_arr: ImuArrays) -> events.EventPart:
    """issue 8: the smoothed solution at a segment's camera triggers, composed exactly as
    :func:`_seg_solutions` composes the output rows (the smoothed error interpolated between
    the epochs around the instant, the same correction of the nominal), with what the
    camera's lever arm needs: the full (pos, vel, att) covariance and the body's rate."""
    c, h = seg.cam, seg.hist
    e = c.epoch
    a = c.alpha[:, None]
    e1 = np.minimum(e + 1, h.epoch_t.size - 1)
    xs = (1 - a) * seg.xs[e] + a * (seg.xs[e1] + h.dx[e1])
    a3 = a[:, :, None]
    p = (1 - a3) * seg.ps[e] + a3 * seg.ps[e1]
    sol = _solution(c.t, c.nav, xs, np.diagonal(p, axis1=1, axis2=2), p[:, ATT, ATT], h.ba[e],
                    h.bg[e], undulation, c.q_free, mat_bv)
    w = events.body_rate_n(imu_arr.t, imu_arr.gyro, c.t, quat_to_mat(c.nav[:, 6:10]),
                           sol.gyro_drift, c.nav[:, 0])
    return events.EventPart(c.index, sol, p[:, :9, :9].copy(), w)


def _heading_bank(imu_arr, i0, i_w, base_nav, p0, imu_model, sources, filter_dt, n_hyp=12):
    """Yaw by a bank of short forward runs over n_hyp hypotheses, scored by the negative
    log-likelihood of their velocity and position innovations (no gating)."""
    best = None
    scores = []
    roll, pitch, _ = mat_to_euler(quat_to_mat(base_nav[6:10]))
    for k in range(n_hyp):
        yaw = 2 * math.pi * k / n_hyp
        nav0 = base_nav.copy()
        nav0[6:10] = al.mat_to_quat(al.euler_to_mat(float(roll), float(pitch), yaw))
        srcs = []
        for s in sources:
            s2 = _copy_source(s)
            s2.gate = math.inf
            srcs.append(s2)
        h = run_forward(imu_arr, i0, i_w, nav0, p0, np.zeros(3), np.zeros(3), imu_model, srcs,
                        np.zeros(0), filter_dt)
        nz = np.array([r[5] for r in h.innovations])
        sd = np.array([r[4] for r in h.innovations])
        score = float(np.sum(nz**2 + 2 * np.log(sd))) if nz.size else 0.0
        scores.append(score)
        if best is None or score < best[0]:
            best = (score, yaw)
    scores_arr = np.sort(np.asarray(scores))
    margin = float(scores_arr[1] - scores_arr[0]) if scores_arr.size > 1 else 0.0
    return best[1], margin


def _copy_source(s):
    import copy

    return copy.copy(s)


def process_stream(stream: LogStream, cfg: SensorConfig, imu_instance: int | None = None,
                   rate_hz: float | None = None, filter_dt: float = 0.2,
                   progress: Callable[[str, float], None] | None = None,
                   nn_model: Any = None, nn_label: str | None = None) -> ProcessResult:
    """Smooth one log's stream. Raises MissingDataError when it has no IMU or no GNSS fix.

    ``nn_model`` (a :class:`sinsnav.nn.model.NNModel`): also correct the heading with the
    paper's network where it is unobservable (:mod:`sinsnav.nn.apply`): ``result.nn`` and
    ``summary["nn"]``; ``nn_label`` names the model there."""
    timing: dict[str, float] = {}
    t_start = time.perf_counter()
    imu = stream.imu(imu_instance)
    gnss = stream.primary_gnss()
    gnss_fixes = gnss  # issue 4: the raw fixes on the log clock, for the MCAP output
    # A log clock that runs off GPS time (old ArduPilot boards, 7.7 % on the erle PXF logs)
    # would scale every integrated angle and velocity: solve on GPS seconds, report on the
    # log clock.
    clock = float(stream.meta.get("clock_rate_vs_gps") or 1.0)
    if not math.isfinite(clock) or abs(clock - 1.0) < CLOCK_CORRECT_MIN:
        clock = 1.0
    t_ref_us = int(imu.time_us[0])
    stream_log_imu = imu
    if clock != 1.0:
        stream = _rescale_clock(stream, clock, t_ref_us)
        imu = stream.imu(imu_instance)
        gnss = stream.primary_gnss()
    if len(imu) < 10:
        raise MissingDataError(f"{imu.name} has only {len(imu)} samples", stream.source)
    imu_arr = _imu_arrays(imu)
    t = imu_arr.t
    rate = rate_hz if rate_hz else min(50.0, stream_log_imu.rate_hz)
    mat_bv = _vehicle_rotation(stream)
    if not (rate > 0 and math.isfinite(rate)):
        raise MissingDataError("cannot determine an output rate", stream.source)
    und = _undulation(gnss)
    delay = cfg.gnss.delay_s
    lever = np.asarray(cfg.gnss.lever_arm_m, float)
    pos_sd, vel_sd, noise_src = _gnss_sigmas(gnss, cfg)
    fix = gnss.has_fix
    tg = gnss.t - delay
    h_ell = gnss.height_m + und
    src_pos_all = GnssPosition(tg[fix], np.radians(gnss.lat_deg[fix]),
                               np.radians(gnss.lon_deg[fix]), h_ell[fix], pos_sd[fix], lever)
    vv = fix & gnss.vel_valid
    src_vel_all = GnssVelocity(tg[vv], gnss.vel_ned[vv], vel_sd[vv], lever)
    # barometer, tied to the GNSS datum, at 1 Hz (its errors are time-correlated)
    src_baro = None
    if stream.baros and len(stream.baros[0]) >= 5:
        b = stream.baros[0]
        fin = np.isfinite(b.alt_m)
        off = baro_offset(tg[fix], h_ell[fix], gnss.v_acc_m[fix], b.t[fin], b.alt_m[fin])
        if off is not None:
            tb = np.arange(b.t[fin][0], b.t[fin][-1], BARO_DT_S)
            src_baro = BaroHeight(tb, np.interp(tb, b.t[fin], b.alt_m[fin]) + off)
    # rest detection, confirmed by GNSS speed where available
    rest = al.stationary_mask(t, imu_arr.gyro, imu_arr.accel)
    if vv.any():
        spd = np.linalg.norm(gnss.vel_ned[vv], axis=1)
        spd_i = np.interp(t, tg[vv], spd)
        rest &= spd_i < ZUPT_GNSS_SPEED_MAX
    timing["prepare"] = time.perf_counter() - t_start

    # issue 8 (camera events): the trigger instants, on the clock the solution is solved on
    cam_t = (_from_log_clock(stream.camera.t, clock, t_ref_us)
             if stream.camera is not None and len(stream.camera) else np.zeros(0))
    segs: list[_Seg] = []
    notes: list[str] = []
    skipped: list[dict] = []
    t_fwd = t_smo = 0.0
    carry = None  # (end time, smoothed biases and their covariance) of the previous segment
    for s0, s1 in _segments(t):
        ts0, ts1 = t[s0], t[s1]
        in_seg = (src_pos_all.times >= ts0) & (src_pos_all.times <= ts1)
        if ts1 - ts0 < MIN_SEGMENT_S or in_seg.sum() < MIN_SEGMENT_FIXES:
            skipped.append({"start_s": float(ts0), "end_s": float(ts1),
                            "reason": "too short" if ts1 - ts0 < MIN_SEGMENT_S
                            else "too few GNSS fixes"})
            continue
        first_fix = float(src_pos_all.times[in_seg][0])
        last_fix = float(src_pos_all.times[in_seg][-1])
        i0 = int(np.searchsorted(t, first_fix))
        i1 = min(s1, int(np.searchsorted(t, last_fix + 1.0)))
        if t[i1] - t[i0] < MIN_SEGMENT_S:
            skipped.append({"start_s": float(ts0), "end_s": float(ts1),
                            "reason": "GNSS covers too little of it"})
            continue
        seg_rest = rest[i0:i1 + 1]
        # stationary start: level on the accelerometers over the first quiet stretch
        stationary = bool(seg_rest[: max(1, int(round(2.0 * imu.rate_hz)))].all())
        lat0, lon0, h0, v0 = al.gnss_state_at(gnss, t[i0] + delay, und)
        att_ref = None
        for ref in stream.attitude_ref:
            att_ref = al.onboard_attitude_at(ref, float(t[i0]))
            if att_ref is not None:
                # The onboard estimator's later heading resets say how wrong its heading was
                # here: apply them (PX4 logs them; see the reader's meta["attitude_resets"]).
                resets = [d for tr_us, d in stream.meta.get("attitude_resets") or ()
                          if float(tr_us) * 1e-6 > float(t[i0])]
                if resets:
                    att_ref = (att_ref[0], att_ref[1], att_ref[2] + math.radians(sum(resets)))
                    notes.append(f"onboard heading at the start corrected by its later reset(s) "
                                 f"of {sum(resets):+.1f} deg")
            if att_ref is not None:
                ref_name = ref.name
                ref_heading_valid = ref.heading_valid
                break
        imu_model = cfg.imu
        if stationary:
            nq = int(np.argmin(seg_rest)) if not seg_rest.all() else seg_rest.size
            nq = max(1, min(nq, int(round(30.0 * imu.rate_hz))))
            roll, pitch = al.level(imu_arr.accel[i0:i0 + nq].mean(axis=0))
            tilt_src = f"accelerometers at rest ({nq / imu.rate_hz:.1f} s)"
            tilt_sd = math.radians(0.05)
            v0 = np.zeros(3)
        elif att_ref is not None:
            roll, pitch = att_ref[0], att_ref[1]
            tilt_src = f"onboard estimate ({ref_name})"
            tilt_sd = math.radians(al.TILT_SD_FLIGHT_DEG)
        else:
            nq = max(1, int(round(1.0 * imu.rate_hz)))
            roll, pitch = al.level(imu_arr.accel[i0:i0 + nq].mean(axis=0))
            tilt_src = "mean specific force (in flight, no onboard estimate)"
            tilt_sd = math.radians(al.TILT_SD_FLIGHT_DEG)
        yaw = None
        # A reference whose heading the reader does not trust (an IMU's own magnetic AHRS,
        # ROS Imu.orientation: the Husky bag's is ~120 deg off what its motion shows) gives
        # tilt only; the magnetometer or the motion decide the heading.
        heading_ref = att_ref is not None and ref_heading_valid
        if heading_ref:
            yaw, yaw_sd_deg, head_src = att_ref[2], al.YAW_SD_ONBOARD_DEG, f"onboard ({ref_name})"
        elif stream.mags:
            mh = al.mag_heading(stream.mags[0], float(t[i0]), roll, pitch)
            if mh is not None:
                yaw, yaw_sd_deg, head_src = mh, al.YAW_SD_MAG_DEG, "magnetometer"
        c0 = al.euler_to_mat(roll, pitch, 0.0 if yaw is None else yaw)
        vel0_sd = 0.05 if stationary else float(np.median(vel_sd[vv])) if vv.any() else 1.0
        seg_sources = [src_pos_all, src_vel_all] + ([src_baro] if src_baro else [])
        # Zero-velocity updates only on the ground: the rest stretches that touch the start
        # or the end of the segment (before take-off, after landing). A quiet IMU in the air
        # (a steady climb or descent in a vibration-free simulation) is not at rest.
        zt = np.arange(t[i0], t[i1], ZUPT_DT_S)
        zi = np.clip(np.searchsorted(t, zt), 0, t.size - 1)
        zr = rest[zi]
        on_ground = np.zeros(zr.size, bool)
        if zr.size:
            k = int(np.argmin(zr)) if not zr.all() else zr.size
            on_ground[:k] = True
            k = int(np.argmin(zr[::-1])) if not zr.all() else zr.size
            on_ground[zr.size - k:] = True
        zt = zt[zr & on_ground]
        if zt.size:
            # Without GNSS velocity the rest detection rests on the IMU alone (a slowly
            # creeping ground robot looks quiet too): a wider sigma.
            seg_sources.append(ZeroVelocity(zt, ZUPT_SD_MPS if vv.any() else ZUPT_SD_IMU_ONLY_MPS))
        if yaw is None:
            p0 = al.initial_covariance(imu_model, pos_sd[fix][0], vel0_sd, tilt_sd,
                                       math.radians(al.YAW_SD_MOTION_DEG), stationary, c0)
            base = al.make_nav(lat0, lon0, h0, v0, roll, pitch, 0.0)
            moving = np.flatnonzero(~rest[i0:i1 + 1])
            t_mov = t[i0 + moving[0]] if moving.size else t[i0]
            i_w = min(i1, int(np.searchsorted(t, t_mov + 60.0)))
            yaw, margin = _heading_bank(imu_arr, i0, i_w, base, p0, imu_model,
                                        [src_pos_all, src_vel_all], filter_dt)
            yaw_sd_deg, head_src = al.YAW_SD_MOTION_DEG, "motion (yaw hypothesis bank)"
            if margin < 10.0:
                notes.append(f"heading from motion is weak (score margin {margin:.1f}): little "
                             "horizontal acceleration in the first minute of motion")
        c0 = al.euler_to_mat(roll, pitch, yaw)
        p0 = al.initial_covariance(imu_model, pos_sd[fix][0], vel0_sd, tilt_sd,
                                   math.radians(yaw_sd_deg), stationary, c0)
        nav0 = al.make_nav(lat0, lon0, h0, v0, roll, pitch, yaw)
        ba0, bg0 = np.zeros(3), np.zeros(3)
        if carry is not None:
            # A recording gap does not reset the sensors: start from the previous segment's
            # smoothed biases, relaxed towards zero over the gap as the Gauss-Markov model says.
            ba0, bg0 = al.carry_biases(carry, float(t[i0]), imu_model, p0)
        elif stationary:
            bg0 = al.gyro_bias_at_rest(imu_arr.gyro[i0:i0 + nq], c0, lat0,
                                       nq / imu.rate_hz, imu_model, p0)
        # output rows at k / rate on the log clock
        tl0, tl1 = _to_log_clock(np.array([t[i0], t[i1]]), clock, t_ref_us)
        k0 = math.ceil(tl0 * rate - 1e-9)
        k1 = math.floor(tl1 * rate + 1e-9)
        out_t = _from_log_clock(np.arange(k0, k1 + 1) / rate, clock, t_ref_us)
        out_t = out_t[(out_t >= t[i0]) & (out_t <= t[i1])]
        # issue 8: the segment's triggers ride along as extra output times, so that the
        # strapdown kernel records the nominal at each exact trigger instant (full IMU rate);
        # out_t stays increasing. cam_src >= 0 marks them; split_outputs removes them again.
        out_t, cam_src = events.merge_output_times(out_t, cam_t, t[i0], t[i1])
        tf = time.perf_counter()

        def prog(f, _s0=s0):
            if progress:
                progress("forward", (_s0 + f * (i1 - i0)) / max(t.size, 1))

        hist = run_forward(imu_arr, i0, i1, nav0, p0, ba0, bg0, imu_model,
                           seg_sources, out_t, filter_dt, stream.source, prog)
        t_fwd += time.perf_counter() - tf
        ts = time.perf_counter()
        xs, ps = rts_backward(hist.phi, hist.p_prior, hist.p_post, hist.dx)
        # free-running attitude (no corrections, raw gyro) for the attitude-error signals
        w_in = _nav_rate_at_samples(t, i0, i1, hist)
        q_free = free_attitude_at(t, imu_arr.gyro, imu_arr.average, i0, i1, nav0[6:10].copy(),
                                  w_in, out_t)
        t_smo += time.perf_counter() - ts
        if progress:
            progress("smooth", (s1 + 1) / max(t.size, 1))
        hist, q_free, cam_rows = events.split_outputs(hist, q_free, cam_src)  # issue 8
        alignment = al.Alignment(i0, nav0, p0, stationary, tilt_src, head_src, yaw_sd_deg)
        segs.append(_Seg(hist, xs, ps, alignment, seg_sources, i0, i1, q_free))
        segs[-1].cam = cam_rows
        carry = (float(hist.epoch_t[-1]), hist.ba[-1] + xs[-1, BA], hist.bg[-1] + xs[-1, BG],
                 ps[-1][9:15, 9:15].copy())
    if not segs:
        reasons = "; ".join(f"{s['start_s']:.1f}-{s['end_s']:.1f} s: {s['reason']}"
                            for s in skipped) or "no data"
        raise MissingDataError(f"nothing to process ({reasons})", stream.source)
    timing["forward"] = t_fwd
    timing["smooth"] = t_smo
    if progress:
        progress("compose", 0.0)
    tc = time.perf_counter()
    fw_parts, sm_parts = [], []
    for sg in segs:
        f, s = _seg_solutions(sg, und, mat_bv)
        fw_parts.append(f)
        sm_parts.append(s)
    fwd = Solution.concat(fw_parts)
    smo = Solution.concat(sm_parts)
    if clock != 1.0:
        for sol in (fwd, smo):
            sol.t = _to_log_clock(sol.t, clock, t_ref_us)
        t = _to_log_clock(t, clock, t_ref_us)
        imu = stream_log_imu
        notes.append(f"solved on GPS time: the log clock runs {abs(clock - 1) * 100:.2f} % "
                     f"{'slow' if clock > 1 else 'fast'}; outputs are on the log clock")
    temp = np.interp(smo.t, t, imu.temperature_c) if np.isfinite(imu.temperature_c).any() \
        else np.full(smo.t.size, np.nan)
    off = _gps_time_offset(gnss, delay)
    gps_time = None
    if off is not None:
        gabs = _from_log_clock(smo.t, clock, t_ref_us) + off
        week = np.floor(gabs / 604800.0)
        gps_time = (week.astype(np.int64), gabs - week * 604800.0)
    camera = None  # issue 8: the smoothed state at the triggers, moved to the camera
    if cam_t.size:
        camera = events.camera_solution(
            stream.camera, [_seg_events(sg, und, mat_bv, imu_arr) for sg in segs if sg.cam],
            cfg.camera, und, None if off is None else cam_t + off)
    innovations = [r for sg in segs for r in sg.hist.innovations]
    if clock != 1.0:
        tl = _to_log_clock(np.array([r[0] for r in innovations]), clock, t_ref_us)
        innovations = [(float(x),) + r[1:] for x, r in zip(tl, innovations)]
    timing["compose"] = time.perf_counter() - tc
    summary = _summary(stream, cfg, imu, gnss, segs, skipped, notes, innovations, fwd, smo,
                       und, noise_src, rate, timing)
    res = ProcessResult(smo, fwd, temp, gps_time, innovations, summary,
                        [sg.hist for sg in segs], gnss_fixes=gnss_fixes)
    if camera is not None:  # issue 8
        res.camera = camera
        summary["camera"] = events.summary(camera)
    if nn_model is not None:  # issue 5, numpy only
        from .nn.apply import apply_to_result

        res.nn = apply_to_result(nn_model, res, nn_label)
        summary["nn"] = res.nn.summary
    return res


def _vehicle_rotation(stream: LogStream) -> np.ndarray | None:
    """mat_bv from the IMU frame to the vehicle frame, where the reader gives one."""
    rpy = stream.imu_to_vehicle_rpy_deg
    if rpy is None:
        return None
    from .rotations import euler_to_mat

    return euler_to_mat(*np.radians(rpy))


CLOCK_CORRECT_MIN = 0.002  # relative clock-rate error above which the clock is corrected


def _from_log_clock(t_log: np.ndarray, clock: float, t_ref_us: int) -> np.ndarray:
    r = t_ref_us * 1e-6
    return r + (t_log - r) * clock


def _to_log_clock(t_gps: np.ndarray, clock: float, t_ref_us: int) -> np.ndarray:
    r = t_ref_us * 1e-6
    return r + (t_gps - r) / clock


def _rescale_clock(stream: LogStream, clock: float, t_ref_us: int) -> LogStream:
    """A copy of the stream with every series' stamps on GPS seconds (same origin)."""
    import dataclasses

    def fix(series):
        tu = series.time_us.astype(np.float64)
        new = np.round(t_ref_us + (tu - t_ref_us) * clock).astype(np.int64)
        return dataclasses.replace(series, time_us=new)

    return dataclasses.replace(
        stream,
        imus=tuple(fix(x) for x in stream.imus), gnss=tuple(fix(x) for x in stream.gnss),
        mags=tuple(fix(x) for x in stream.mags),
        attitude_ref=tuple(fix(x) for x in stream.attitude_ref),
    )


def _nav_rate_at_samples(t, i0, i1, hist: FilterHistory) -> np.ndarray:
    ts = t[i0:i1 + 1]
    et = hist.epoch_t
    lat = np.interp(ts, et, hist.nav[:, 0])
    h = np.interp(ts, et, hist.nav[:, 2])
    vn = np.interp(ts, et, hist.nav[:, 3])
    ve = np.interp(ts, et, hist.nav[:, 4])
    rm, rn = earth.radii(lat)
    w = np.zeros((t.size, 3))
    w[i0:i1 + 1, 0] = earth.OMEGA_IE * np.cos(lat) + ve / (rn + h)
    w[i0:i1 + 1, 1] = -vn / (rm + h)
    w[i0:i1 + 1, 2] = -earth.OMEGA_IE * np.sin(lat) - ve * np.tan(lat) / (rn + h)
    return w


def _rms(a: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(a**2))) if a.size else None


def _summary(stream, cfg, imu, gnss, segs, skipped, notes, innovations, fwd, smo, und,
             noise_src, rate, timing) -> dict[str, Any]:
    counts: dict[str, dict[str, int]] = {}
    for sg in segs:
        for name, c in sg.hist.counts.items():
            d = counts.setdefault(name, {"used": 0, "rejected": 0, "resets": 0})
            for k in d:
                d[k] += c[k]
    nis: dict[str, float | None] = {}
    if innovations:
        comp = np.array([r[2] for r in innovations])
        nz = np.array([r[5] for r in innovations])
        acc = np.array([r[6] for r in innovations])
        for c in dict.fromkeys(comp.tolist()):
            sel = (comp == c) & acc
            nis[c] = _rms(nz[sel])

    def stats(sol: Solution) -> dict[str, Any]:
        return {
            "median_sd_pos_m": np.median(sol.sd_pos, axis=0).round(4).tolist(),
            "median_sd_vel_mps": np.median(sol.sd_vel, axis=0).round(5).tolist(),
            "median_sd_rpy_deg": np.median(sol.sd_rpy_deg, axis=0).round(4).tolist(),
            "max_sd_yaw_deg": float(np.max(sol.sd_rpy_deg[:, 2]).round(4)),
        }

    gp = counts.get("gnss_pos", {"used": 0, "rejected": 0, "resets": 0})
    n_ep = gp["used"] + gp["rejected"]
    return {
        "sinsnav_version": __version__,
        "input": {"path": str(Path(stream.source).resolve()) if stream.source else "",
                  "format": stream.format, "firmware": stream.firmware,
                  "decoder": stream.meta.get("decoder", "sinsnav")},
        "config": cfg.to_dict(),
        "config_sources": cfg.sources,
        "config_sha256": cfg.hash(),
        "imu": {"instance": imu.instance, "name": imu.name, "rate_hz": round(imu.rate_hz, 3),
                "kind": imu.kind.value},
        "gnss": {"name": gnss.name, "instance": gnss.instance,
                 "noise_from": noise_src, "velocity_updates": bool(gnss.vel_valid.any())},
        "height_datum": (f"{gnss.height_datum.value}" + (
            f" (geoid undulation {und:.2f} m added for the navigation, removed in outputs)"
            if und else "")),
        "output_rate_hz": rate,
        "epochs": {"gnss_position": n_ep, "used": gp["used"], "rejected": gp["rejected"],
                   "resets": gp["resets"],
                   "rejected_fraction": (gp["rejected"] / n_ep) if n_ep else 0.0},
        "updates": counts,
        "nis_rms": nis,
        "segments": [
            {"start_s": float(sg.hist.epoch_t[0]), "end_s": float(sg.hist.epoch_t[-1]),
             "stationary_start": sg.alignment.stationary, "tilt_from": sg.alignment.tilt_source,
             "heading_from": sg.alignment.heading_source,
             "heading_sd_deg": sg.alignment.yaw_sd_deg}
            for sg in segs
        ],
        "skipped_segments": skipped,
        "gaps": [{"series": g.series, "start_s": g.start_us * 1e-6, "end_s": g.end_us * 1e-6}
                 for g in stream.gaps],
        "notes": notes + list(stream.warnings),
        "forward": stats(fwd),
        "smoothed": stats(smo),
        "timing_s": {k: round(v, 4) for k, v in timing.items()},
    }


def file_sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    p = Path(path)
    if p.is_dir():
        for f in sorted(p.rglob("*")):
            if f.is_file():
                h.update(f.relative_to(p).as_posix().encode())
                h.update(f.read_bytes())
        return h.hexdigest()
    with p.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def resolve_config(stream: LogStream, config_file: str | Path | None, preset: str | None,
                   overrides: dict | None = None) -> SensorConfig:
    from .readers import REGISTRY

    file_cfg = load_toml(config_file) if config_file else None
    log_cfg: dict = {}
    for spec in REGISTRY:
        if spec.name == stream.format:  # the format's own reader (the first listed)
            mod = spec.load()
            if hasattr(mod, "log_config"):
                log_cfg = mod.log_config(stream)
            break
    return resolve(file_cfg, log_cfg, preset, overrides)


def run_options(config_file: str | Path | None = None, preset: str | None = None,
                imu_instance: int | None = None, rate_hz: float | None = None,
                formats: tuple[str, ...] = ("csv",), imu_topic: str | None = None,
                gnss_topic: str | None = None, nn_model: str | Path | None = None,
                images: str | Path | None = None, match: str = "order",
                reader: str = "sinsnav") -> dict[str, Any]:
    """The processing options as :func:`process_file` records them (``summary["options"]``).

    With the log's hash, the config's hash and the version, they decide whether a log's
    outputs are up to date (batch resumption).
    """
    out = {"config_file": str(config_file) if config_file else None, "preset": preset,
           "imu": imu_instance, "rate_hz": rate_hz, "formats": list(formats)}
    # ROS topic choices (issue 4), recorded only when given
    out.update({k: v for k, v in (("imu_topic", imu_topic), ("gnss_topic", gnss_topic)) if v})
    if nn_model is not None:  # issue 5: the model (and its content) decides the nn outputs
        p = Path(nn_model)
        out["nn"] = {"model": str(nn_model),
                     "sha256": file_sha256(p) if p.is_file() else None}
    if images is not None:  # issue 8: photos named in the geotags, recorded only when given
        out["images"] = {"folder": str(images), "match": match}
    if reader != "sinsnav":  # the decoder, recorded only when not the default
        out["reader"] = reader
    return out


def file_config(path: str | Path, config_file: str | Path | None = None,
                preset: str | None = None, imu_topic: str | None = None,
                gnss_topic: str | None = None, reader: str = "sinsnav") -> SensorConfig:
    """The configuration :func:`process_file` would use for the log at ``path``, without
    processing it: reads the log (with the same reader options) for its parameters; its
    warnings are dropped here, processing reports them. ``file_config(...).hash()`` is the
    summary's ``config_sha256``."""
    from .readers import read_log

    topics = {k: v for k, v in (("imu_topic", imu_topic), ("gnss_topic", gnss_topic)) if v}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        stream = read_log(path, reader=reader, **topics)
    return resolve_config(stream, config_file, preset)


def process_file(path: str | Path, out_dir: str | Path, config_file: str | Path | None = None,
                 preset: str | None = None, imu_instance: int | None = None,
                 rate_hz: float | None = None, formats: tuple[str, ...] = ("csv",),
                 progress: Callable[[str, float], None] | None = None,
                 name: str | None = None, imu_topic: str | None = None,
                 gnss_topic: str | None = None,
                 nn_model: str | Path | None = None, images: str | Path | None = None,
                 match: str = "order", reader: str = "sinsnav") -> dict[str, Any]:
    """Read, process and write one log; returns its summary. ``imu_topic`` / ``gnss_topic``
    choose the topics of a ROS bag (other readers ignore them); ``reader`` the decoder of a
    DataFlash log (:func:`sinsnav.readers.read_log`). ``progress(stage, fraction)`` is
    called as the stages go: read, forward, smooth, compose, write. ``nn_model``: a model file
    of ``train-nn`` or a built-in name (``paper-table1``) to apply the network with.
    ``images`` (issue 8): a folder of the flight's photos, named in the camera-event exports,
    matched to the triggers by ``match`` (``order`` or ``exif``; :mod:`sinsnav.events`)."""
    from . import outputs
    from .readers import read_log

    t0 = time.perf_counter()
    topics = {k: v for k, v in (("imu_topic", imu_topic), ("gnss_topic", gnss_topic)) if v}
    model = None
    if nn_model is not None:  # issue 5: a bad model file fails before any work
        from .nn.model import load_model

        model = load_model(nn_model)
    if progress:
        progress("read", 0.0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        stream = read_log(path, reader=reader, **topics)
    for w in caught:
        warnings.warn(str(w.message), stacklevel=2)
    t_read = time.perf_counter() - t0
    if progress:
        progress("read", 1.0)
    cfg = resolve_config(stream, config_file, preset)
    res = process_stream(stream, cfg, imu_instance, rate_hz, progress=progress,
                         nn_model=model, nn_label=None if nn_model is None else str(nn_model))
    if images is not None:  # issue 8: name the triggers' photos
        if res.camera is None:
            warnings.warn(f"{path}: the log has no camera triggers: the photos in {images} "
                          "are not used", stacklevel=2)
        else:
            res.camera = events.match_images(res.camera, images, match)
            res.summary["camera"] = events.summary(res.camera)
    res.summary["input"]["sha256"] = file_sha256(path)
    res.summary["options"] = run_options(config_file, preset, imu_instance, rate_hz, formats,
                                         **topics, nn_model=nn_model, images=images,
                                         match=match, reader=reader)
    res.summary["timing_s"] = {"read": round(t_read, 4), **res.summary["timing_s"]}
    stem = name or (Path(path).stem if Path(path).is_file() else Path(path).name)
    if progress:
        progress("write", 0.0)
    tw = time.perf_counter()
    written = outputs.write_all(res, Path(out_dir), stem, formats)
    # the summary is written last: its presence, with this list, marks a complete output set
    res.summary["outputs"] = [p.name for p in written] + [f"{stem}.summary.json"]
    res.summary["timing_s"]["write"] = round(time.perf_counter() - tw, 4)
    res.summary["timing_s"]["total"] = round(time.perf_counter() - t0, 4)
    outputs.write_summary(res.summary, Path(out_dir), stem)
    if progress:
        progress("write", 1.0)
    return res.summary
