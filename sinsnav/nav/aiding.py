"""The aiding sources of one log, built from its stream: GNSS position and velocity with the
noise they are trusted with, the barometer tied to the GNSS height datum, zero-velocity
updates where the vehicle stands on the ground.

:mod:`.measurements` holds the models (what a source predicts, its H and R); this module
decides what feeds them. Every time here is on the clock the solution is solved on.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..config import SensorConfig
from ..geo.rotations import row_norms
from ..types import BaroData, BoolArray, FloatArray, GnssData, MagData
from .gates import GATE_3DOF
from .measurements import (
    POS_SD_FLOOR_M,
    VEL_SD_FLOOR_MPS,
    BaroHeight,
    GnssPosition,
    GnssVelocity,
    MagHeading,
    ZeroRate,
    ZeroVelocity,
    baro_offset,
)

BARO_DT_S = 1.0  # the barometer at 1 Hz: its errors are time-correlated
ZUPT_DT_S = 0.2
ZUPT_SD_MPS = 0.02
# Without GNSS velocity the rest detection rests on the IMU alone (a slowly creeping ground
# robot looks quiet too): a wider sigma.
ZUPT_SD_IMU_ONLY_MPS = 0.1
# Fixes consistent with each other (:func:`consistent_fixes`): the step from the previous fix
# agrees with the trapezoid of the two fixes' velocities within STEP_TOL_M plus 3 sigma of the
# velocity noise over the interval, that noise capped at STEP_VEL_SD_MAX (receiver position
# noise is strongly correlated from fix to fix: on the real logs here healthy steps agree to
# 0.3 m (p99) while hAcc says metres, so hAcc is no measure; a glitching receiver claims
# 5-20 m/s sAcc, and its steps miss its velocities by 3-8 m, p50-p90);
# without velocities, with the step predicted from the previous one within twice that plus
# STEP_ACCEL_MAX over the intervals (a smooth track). Farther apart than STEP_GAP_S, no test.
STEP_TOL_M = 1.0
STEP_VEL_SD_MAX = 0.5
STEP_ACCEL_MAX = 5.0
STEP_GAP_S = 2.0
# The attitude-free bound on a velocity fix's change (:func:`velocity_screen`): whatever the
# attitude, v(t_k) - v(t_j) = int C f dt + int g dt, so |dv| <= int |f| dt + G_MAX (t_k - t_j)
# (the IMU's specific force in any direction plus gravity), widened by the antenna's
# rotation |l| (|w_j| + |w_k|), VEL_SCREEN_TOL_MPS (Coriolis and transport rate, under
# 0.01 m/s over a fix interval; rounding) and the integral over VEL_SCREEN_PAD_S more on
# each side (stamp jitter). A pair of consecutive velocity fixes fails when its change exceeds
# that by more than sqrt(GATE_3DOF) times the sd of the two fixes' difference (their stated
# accuracies): for honest receivers a false alarm of 1e-4, like the filter's gate. A fix both
# of whose pairs fail is refused (a spike: either it or both its neighbours are wrong). Not
# tested: pairs farther apart than STEP_GAP_S, or whose interval the IMU does not cover
# (an IMU gap over VEL_SCREEN_IMU_GAP_S, a saturated sample: its |f| is unknown).
G_MAX = 9.84  # m/s^2, gravity's largest magnitude near the Earth's surface
VEL_SCREEN_PAD_S = 0.05
VEL_SCREEN_TOL_MPS = 0.1
VEL_SCREEN_IMU_GAP_S = 0.1
# A fix that jumped (:func:`jumps`: its step fails that test) is rejected by the filter, but
# only from a receiver whose steps are smooth: the quarter of its tested steps that fit best
# agree with its velocities within JUMP_SMOOTH_M (0.01-0.12 m on the real logs, the glitch
# log included; 0.8-8 m on the simulated receivers, whose position noise is white, so that
# the 1-m test would refuse true fixes there), over at least JUMP_MIN_STEPS steps.
JUMP_SMOOTH_M = 0.25
JUMP_MIN_STEPS = 20
# Heading hold at rest: the gyro averaged over windows of this length, its sd floored
ZERO_RATE_WINDOW_S = 1.0
ZERO_RATE_SD_FLOOR_RAD_S = np.radians(0.5) / 3600.0


@dataclass
class Aiding:
    """The GNSS and barometer sources of a log.

    gnss : the receiver used.  undulation_m : its geoid undulation (median; 0 where not
    logged), added to its heights for the navigation (ellipsoidal) and removed in outputs.
    delay_s : the receiver's latency; its fixes are valid ``delay_s`` before their stamps.
    pos_sd, vel_sd : (N, 3) m, m/s, the sd each record is trusted with; noise_from says where
    they come from.  fix, vel_ok : (N,) records with a fix, and with a valid velocity too.
    position, velocity, baro : the measurement sources (baro None where the log has none or it
    cannot be tied to the GNSS heights).  extra : the magnetometer and ground-vehicle sources.
    vehicle : what the log is (air or ground, and why), its mount, the magnetometer's model.
    vel_screen : the velocity fixes :func:`screen_velocity` refused and tested (counts), once
    it has run.
    """

    gnss: GnssData
    undulation_m: float
    delay_s: float
    pos_sd: FloatArray
    vel_sd: FloatArray
    noise_from: str
    fix: BoolArray
    vel_ok: BoolArray
    position: GnssPosition
    velocity: GnssVelocity
    baro: BaroHeight | None
    extra: list[Any] = field(default_factory=list)
    vehicle: dict[str, Any] = field(default_factory=dict)
    vel_screen: dict[str, int] = field(default_factory=dict)

    @property
    def has_velocity(self) -> bool:
        return bool(self.vel_ok.any())

    def motion_sources(self) -> list[Any]:
        """What tells the heading from the motion: the GNSS velocity and position, and a
        ground vehicle's constraints (its heading from the first metres of driving)."""
        ground = [x for x in self.extra if x.name in ("nhc", "odometry")]
        return [self.position, self.velocity, *ground]

    def sources(self) -> list[Any]:
        """The sources every segment uses: GNSS position and velocity, the barometer, the
        magnetometer and a ground vehicle's constraints."""
        return [self.position, self.velocity] + ([self.baro] if self.baro else []) + self.extra


def undulation(gnss: GnssData) -> float:
    u = gnss.undulation_m[np.isfinite(gnss.undulation_m)]
    return float(np.median(u)) if u.size else 0.0


def gnss_sigmas(gnss: GnssData, cfg: SensorConfig) -> tuple[FloatArray, FloatArray, str]:
    """Per record (pos_sd (N, 3), vel_sd (N, 3), source): the receiver's accuracy fields where
    it logs them (floored), else the config's."""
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


def consistent_fixes(*fixes: np.ndarray) -> BoolArray:
    """(M,) per fix: its step from the previous fix is consistent (see :data:`STEP_TOL_M`);
    the arguments of :func:`step_checks`. The first fix and the first after a gap are not
    (nothing to test them against). A fix that jumps fails, and so does the one after it (the
    step back)."""
    return step_checks(*fixes)[0]


def jumps(*fixes: np.ndarray) -> BoolArray:
    """(M,) per fix: it jumped, its step from the previous fix tested and failed
    (:func:`step_checks`, the same arguments), unless it is the step back from a jump: the
    previous fix jumped and the step from the one before that into this one passes. No fix
    where the receiver's steps are not smooth enough for the test (:data:`JUMP_SMOOTH_M`)."""
    ok, tested, resid = _step_fit(*fixes)
    r = resid[tested & np.isfinite(resid)]
    if r.size < JUMP_MIN_STEPS or np.percentile(r, 25.0) > JUMP_SMOOTH_M:
        return np.zeros(ok.size, bool)
    failed = tested & ~ok
    back = np.zeros_like(failed)
    for par in (0, 1):  # the steps k-2 -> k, over every other fix
        ok2, _ = step_checks(*(np.asarray(x)[par::2] for x in fixes))
        back[par::2] = ok2
    back[1:] &= failed[:-1]
    back[0] = False
    out: BoolArray = failed & ~back
    return out


def _step_fit(
    t: FloatArray,
    lat_rad: FloatArray,
    lon_rad: FloatArray,
    h_m: FloatArray,
    vel: FloatArray,
    vel_ok: BoolArray,
    vel_sd: FloatArray,
) -> tuple[BoolArray, BoolArray, FloatArray]:
    """:func:`step_checks`, and (M,) the step's largest residual against the velocities' (m,
    NaN without them and for the first fix)."""
    m = t.size
    out = np.zeros(m, bool)
    tested = np.zeros(m, bool)
    resid = np.full(m, np.nan)
    if m < 2:
        return out, tested, resid
    ned = np.column_stack(
        [
            (lat_rad - lat_rad[0]) * 6.371e6,
            (lon_rad - lon_rad[0]) * 6.371e6 * np.cos(lat_rad[0]),
            -(h_m - h_m[0]),
        ]
    )
    dt = np.diff(t)
    step = np.diff(ned, axis=0)
    # with velocities: the trapezoid of the two fixes' velocities
    both = vel_ok[1:] & vel_ok[:-1]
    vsd_c = np.minimum(vel_sd, STEP_VEL_SD_MAX)
    vsd = np.sqrt(vsd_c[1:] ** 2 + vsd_c[:-1] ** 2) * 0.5 * dt[:, None]
    r = np.abs(step - 0.5 * (vel[1:] + vel[:-1]) * dt[:, None])
    ok_v = both & np.all(r <= STEP_TOL_M + 3.0 * vsd, axis=1)
    # without: the step predicted from the previous step
    ok_p = np.zeros(m - 1, bool)
    if m > 2:
        ratio = dt[1:] / np.maximum(dt[:-1], 1e-9)
        rp = np.abs(step[1:] - step[:-1] * ratio[:, None])
        tol = 2.0 * STEP_TOL_M + STEP_ACCEL_MAX * 0.5 * dt[1:] * (dt[1:] + dt[:-1])
        ok_p[1:] = np.all(rp <= tol[:, None], axis=1)
    near = (dt <= STEP_GAP_S) & (dt > 0)
    tested[1:] = near & (both | np.concatenate([[False], near[:-1]]))
    out[1:] = np.where(both, ok_v, ok_p) & tested[1:]
    resid[1:] = np.where(both, r.max(axis=1), np.nan)
    return out, tested, resid


def step_checks(*fixes: np.ndarray) -> tuple[BoolArray, BoolArray]:
    """(consistent, tested), (M,) each: the step into each fix passed, and it was tested
    (not the first fix, nor the first after a gap, nor the second without velocities).
    fixes: t, lat_rad, lon_rad, h_m, vel (M, 3), vel_ok, vel_sd (M, 3)."""
    ok, tested, _ = _step_fit(*fixes)
    return ok, tested


def velocity_screen(
    t: FloatArray,
    vel: FloatArray,
    vel_sd: FloatArray,
    imu_t: FloatArray,
    accel: FloatArray,
    gyro: FloatArray,
    lever_m: FloatArray,
    sat_range: FloatArray | None = None,
) -> tuple[BoolArray, BoolArray]:
    """(refused, tested), (M,) each, over the M velocity fixes at ``t`` (s, on the IMU's clock;
    ``vel`` (M, 3) m/s NED, ``vel_sd`` (M, 3) their stated sds): the fixes whose change from
    both neighbours exceeds what any attitude allows (:data:`VEL_SCREEN_PAD_S`), and the
    fixes with at least one pair tested. A vectorised pass over the fixes: one cumulative
    integral of |f| over the IMU samples, read at the fixes' instants."""
    m = t.size
    refused, tested = np.zeros(m, bool), np.zeros(m, bool)
    if m < 3 or imu_t.size < 2:
        return refused, tested
    a, b = t[:-1] - VEL_SCREEN_PAD_S, t[1:] + VEL_SCREEN_PAD_S
    cum_a, cum_b, w, bad = _imu_pass(imu_t, accel, gyro, sat_range, a, b)
    ia = np.searchsorted(imu_t, a, side="right") - 1
    ib = np.searchsorted(imu_t, b)
    covered = (ia >= 0) & (ib < imu_t.size)
    ia, ib = np.clip(ia, 0, imu_t.size - 1), np.clip(ib, 0, imu_t.size - 1)
    # no IMU gap or saturated sample in the intervals (ia, ib]
    covered &= np.searchsorted(bad, ib) == np.searchsorted(bad, ia)
    w = _rate_near(imu_t, w, t)
    bound = (
        cum_b
        - cum_a
        + G_MAX * (b - a)
        + float(np.linalg.norm(lever_m)) * (w[:-1] + w[1:])
        + VEL_SCREEN_TOL_MPS
    )
    dt = np.diff(t)
    pair = covered & (dt > 0) & (dt <= STEP_GAP_S)
    sd = np.max(vel_sd, axis=1)
    allow = np.sqrt(GATE_3DOF) * np.sqrt(sd[1:] ** 2 + sd[:-1] ** 2)
    fail = pair & (np.linalg.norm(np.diff(vel, axis=0), axis=1) - bound > allow)
    refused[1:-1] = fail[:-1] & fail[1:]
    tested[1:] |= pair
    tested[:-1] |= pair
    return refused, tested


def screen_velocity(
    aiding: Aiding,
    imu_t: FloatArray,
    accel: FloatArray,
    gyro: FloatArray,
    sat_range: FloatArray | None = None,
) -> None:
    """Drop from ``aiding`` the velocity fixes :func:`velocity_screen` refuses (the source and
    ``vel_ok``), counting them in ``aiding.vel_screen``. The IMU on the solve clock."""
    v = aiding.velocity
    refused, tested = velocity_screen(v.times, v.vel, v.sd, imu_t, accel, gyro, v.lever, sat_range)
    aiding.vel_screen = {"refused": int(refused.sum()), "tested": int(tested.sum())}
    if not refused.any():
        return
    keep = ~refused
    aiding.velocity = GnssVelocity(v.times[keep], v.vel[keep], v.sd[keep], v.lever)
    ok = np.flatnonzero(aiding.vel_ok)
    aiding.vel_ok = aiding.vel_ok.copy()
    aiding.vel_ok[ok[refused]] = False


SCREEN_BLOCK = 65536  # IMU samples per block of the screen's pass over the IMU


def _imu_pass(
    imu_t: FloatArray,
    accel: FloatArray,
    gyro: FloatArray,
    sat_range: FloatArray | None,
    a: FloatArray,
    b: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, np.ndarray]:
    """One pass over the IMU in blocks of :data:`SCREEN_BLOCK` samples (an hour at 400 Hz
    held whole as per-sample temporaries was hundreds of MB): the integral of |f| dt
    (trapezoid, from the first sample; linear between samples, held at the ends) at the sorted
    instants ``a`` and ``b``; |gyro| per sample (N,); and the sorted indices j of the intervals
    j -> j+1 that cannot be judged (an IMU gap over :data:`VEL_SCREEN_IMU_GAP_S`, sample j+1
    saturated). The integral is summed in the same order as one cumulative sum over the whole
    log."""
    n = imu_t.size
    cum_a, cum_b = np.empty(a.size), np.empty(b.size)
    w = np.empty(n)
    bad: list[np.ndarray] = []
    carry = 0.0
    for s in range(0, n - 1, SCREEN_BLOCK):
        e = min(s + SCREEN_BLOCK, n - 1)  # samples s..e: the next block starts at e
        tt = imu_t[s : e + 1]
        fn = row_norms(accel[s : e + 1])
        w[s : e + 1] = row_norms(gyro[s : e + 1])
        dti = np.diff(tt)
        cum = np.cumsum(np.concatenate([[carry], 0.5 * (fn[1:] + fn[:-1]) * dti]))
        for q, out in ((a, cum_a), (b, cum_b)):
            lo = int(np.searchsorted(q, tt[0])) if s > 0 else 0
            hi = int(np.searchsorted(q, tt[-1], side="right")) if e < n - 1 else q.size
            out[lo:hi] = np.interp(q[lo:hi], tt, cum)
        gap = dti > VEL_SCREEN_IMU_GAP_S
        if sat_range is not None:
            gap |= np.any(np.asarray(sat_range[s + 1 : e + 1]) > 0, axis=1)
        bad.append(np.flatnonzero(gap) + s)
        carry = float(cum[-1])
    return cum_a, cum_b, w, np.concatenate(bad)


def _rate_near(imu_t: FloatArray, w_abs: FloatArray, t: FloatArray) -> FloatArray:
    """(M,) the largest |gyro| (``w_abs``, rad/s per sample) of the IMU samples within
    VEL_SCREEN_PAD_S of each instant ``t`` (the nearest sample where none is)."""
    w = np.append(w_abs, 0.0)
    s = np.clip(np.searchsorted(imu_t, t - VEL_SCREEN_PAD_S), 0, imu_t.size - 1)
    e = np.maximum(np.searchsorted(imu_t, t + VEL_SCREEN_PAD_S, side="right"), s + 1)
    out: FloatArray = np.maximum.reduceat(w, np.column_stack([s, e]).ravel())[::2]
    return out


def baro_source(
    baros: tuple[BaroData, ...], t_fix: FloatArray, h_fix: FloatArray, v_acc_fix: FloatArray
) -> BaroHeight | None:
    """The first barometer at :data:`BARO_DT_S`, offset to the GNSS heights of the fixes
    (instants ``t_fix``, ellipsoidal heights ``h_fix``); None without one or without an
    offset."""
    if not baros or len(baros[0]) < 5:
        return None
    b = baros[0]
    fin = np.isfinite(b.alt_m)
    off = baro_offset(t_fix, h_fix, v_acc_fix, b.t[fin], b.alt_m[fin])
    if off is None:
        return None
    tb = np.arange(b.t[fin][0], b.t[fin][-1], BARO_DT_S)
    return BaroHeight(tb, np.interp(tb, b.t[fin], b.alt_m[fin]) + off)


def build(gnss: GnssData, baros: tuple[BaroData, ...], cfg: SensorConfig) -> Aiding:
    """The aiding of a log from its receiver and barometers (on the solve clock)."""
    und = undulation(gnss)
    delay = cfg.gnss.delay_s
    lever = np.asarray(cfg.gnss.lever_arm_m, float)
    pos_sd, vel_sd, noise_src = gnss_sigmas(gnss, cfg)
    fix = gnss.has_fix
    tg = gnss.t - delay
    h_ell = gnss.height_m + und
    vv = fix & gnss.vel_valid
    lat, lon = np.radians(gnss.lat_deg[fix]), np.radians(gnss.lon_deg[fix])
    args = (tg[fix], lat, lon, h_ell[fix], gnss.vel_ned[fix], vv[fix], vel_sd[fix])
    agree = consistent_fixes(*args)
    # a fix whose step disagrees with the receiver's own velocities is not used at all
    pos = GnssPosition(tg[fix], lat, lon, h_ell[fix], pos_sd[fix], lever, agree, jumps(*args))
    vel = GnssVelocity(tg[vv], gnss.vel_ned[vv], vel_sd[vv], lever)
    baro = baro_source(baros, tg[fix], h_ell[fix], gnss.v_acc_m[fix])
    return Aiding(gnss, und, delay, pos_sd, vel_sd, noise_src, fix, vv, pos, vel, baro)


def ground_zupt(
    t: FloatArray, rest: BoolArray, i0: int, i1: int, has_velocity: bool
) -> ZeroVelocity | None:
    """Zero-velocity updates only on the ground: the rest stretches that touch the start or
    the end of the span i0..i1 (before take-off, after landing). A quiet IMU in the air (a
    steady climb or descent in a vibration-free simulation) is not at rest."""
    zt = np.arange(t[i0], t[i1], ZUPT_DT_S)
    zi = np.clip(np.searchsorted(t, zt), 0, t.size - 1)
    zr = rest[zi]
    on_ground = np.zeros(zr.size, bool)
    if zr.size:
        k = int(np.argmin(zr)) if not zr.all() else zr.size
        on_ground[:k] = True
        k = int(np.argmin(zr[::-1])) if not zr.all() else zr.size
        on_ground[zr.size - k :] = True
    zt = zt[zr & on_ground]
    if not zt.size:
        return None
    return ZeroVelocity(zt, ZUPT_SD_MPS if has_velocity else ZUPT_SD_IMU_ONLY_MPS)


def _ground_runs(rest: BoolArray, i0: int, i1: int) -> list[tuple[int, int]]:
    """The rest runs of samples i0..i1 that touch its start or its end (on the ground:
    before take-off, after landing), as (first, last) sample indices."""
    r = rest[i0 : i1 + 1]
    if not r.size or not r.any():
        return []
    if r.all():
        return [(i0, i1)]
    runs = []
    if r[0]:
        runs.append((i0, i0 + int(np.argmin(r)) - 1))
    if r[-1]:
        runs.append((i1 - int(np.argmin(r[::-1])) + 1, i1))
    return runs


def ground_rest(t: FloatArray, rest: BoolArray, i0: int, i1: int) -> BoolArray:
    """(N,) the samples of i0..i1 on the ground at rest (see :func:`_ground_runs`)."""
    out = np.zeros(t.size, bool)
    for a, b in _ground_runs(rest, i0, i1):
        out[a : b + 1] = True
    return out


def ground_zero_rate(
    t: FloatArray, gyro: FloatArray, rest: BoolArray, i0: int, i1: int, gyro_psd: float
) -> ZeroRate | None:
    """Heading hold on the ground: one event per :data:`ZERO_RATE_WINDOW_S` of the rest
    stretches before take-off and after landing (non-overlapping windows, so the events'
    noises are independent), each at the window's last sample."""
    ends, dg, sd = [], [], []
    for a, b in _ground_runs(rest, i0, i1):
        if b - a < 2:
            continue
        dt = float(np.median(np.diff(t[a : b + 1])))
        n = max(2, round(ZERO_RATE_WINDOW_S / dt))
        for k in range(a + n - 1, b + 1, n):
            w = gyro[k - n + 1 : k + 1]
            ends.append(k)
            dg.append(w.mean(axis=0) - gyro[k])
            sd.append(max(np.sqrt(gyro_psd / (t[k] - t[k - n + 1] + dt)), ZERO_RATE_SD_FLOOR_RAD_S))
    if not ends:
        return None
    return ZeroRate(t[np.asarray(ends)], np.asarray(dg), np.asarray(sd))


MAG_DT_S = 1.0  # the magnetometer at 1 Hz: its errors are time-correlated
# its heading errors (declination model, soft iron, currents) stay for about this long: each
# 1 Hz update is trusted sqrt(MAG_CORR_S / MAG_DT_S) times less than heading_sd_deg, so that
# the updates of one correlation time together say heading_sd_deg, not far less
MAG_CORR_S = 30.0
MAG_NORM_TOL = 0.25  # a field norm further than this fraction from the model's: interference
MAG_INCL_TOL_DEG = 8.0
# a residual hard-iron offset is fitted where the field's directions spread this far (the
# sd of each axis of the unit vectors) and the offset found is under this fraction of the field
HARD_IRON_SPREAD = 0.3
HARD_IRON_MAX = 0.5
UNIX_2000_S, UNIX_2100_S = 946_684_800.0, 4_102_444_800.0
UNDATED_YEAR = 2025.0  # a log with no date: the newest model's epoch
_WMM = {2010: "WMM_2010.COF", 2015: "WMM_2015v2.COF", 2020: "WMM_2020.COF", 2025: "WMM_2025.COF"}


def field_model(
    lat_deg: float, lon_deg: float, h_m: float, year: float
) -> tuple[float, float, float, str]:
    """(declination deg, inclination deg, total field uT, model name) of the World Magnetic
    Model shipped with pygeomag (the 2010-2025 coefficients, offline): the model whose 5-year
    span holds the date, else the nearest, extrapolated (said in the name)."""
    from pygeomag import GeoMag

    ep = max([e for e in _WMM if e <= year] or [min(_WMM)])
    inside = ep <= year < ep + 5
    r = GeoMag(coefficients_file=f"wmm/{_WMM[ep]}").calculate(
        glat=lat_deg, glon=lon_deg, alt=h_m / 1000.0, time=year, allow_date_outside_lifespan=True
    )
    name = f"WMM{ep}" + ("" if inside else f" extrapolated to {year:.1f}")
    return float(r.d), float(r.i), float(r.f) / 1000.0, name


def gnss_year(gnss: GnssData) -> float | None:
    """The decimal year of the first fix with a GPS date; else of its stamps where they are
    Unix time (a ROS bag's header stamps: NavSatFix carries no GPS time); else None."""
    wk = np.asarray(gnss.gps_week)
    ok = np.flatnonzero((wk > 0) & (np.asarray(gnss.gps_tow_ms) >= 0))
    if not ok.size:
        t0 = float(gnss.time_us[0]) * 1e-6 if len(gnss) else 0.0
        if UNIX_2000_S < t0 < UNIX_2100_S:
            return 1970.0 + t0 / (365.25 * 86400.0)
        return None
    k = int(ok[0])
    sec = float(wk[k]) * 604800.0 + float(gnss.gps_tow_ms[k]) / 1000.0  # since 1980-01-06
    return 1980.0 + 5.0 / 365.25 + sec / (365.25 * 86400.0)


def hard_iron(f: FloatArray, total_ut: float) -> FloatArray | None:
    """A residual hard-iron offset (uT, body axes): the centre of the sphere the field
    samples ``f`` lie on (linear least squares of |f - b|^2 = r^2), where their directions
    spread over enough of the sphere (:data:`HARD_IRON_SPREAD`) and the centre found is
    plausible (under :data:`HARD_IRON_MAX` of the model's field); else None."""
    u = f / np.linalg.norm(f, axis=1, keepdims=True)
    spread = np.sqrt(np.maximum(np.linalg.eigvalsh(np.cov(u.T)), 0.0))
    if spread.min() <= HARD_IRON_SPREAD:
        return None
    a = np.column_stack([2 * f, np.ones(len(f))])
    b = np.linalg.lstsq(a, np.sum(f * f, axis=1), rcond=None)[0][:3]
    return b if np.linalg.norm(b) < HARD_IRON_MAX * total_ut else None


def mag_source(
    mags: tuple[MagData, ...], gnss: GnssData, cfg: SensorConfig
) -> tuple[MagHeading | None, dict[str, Any]]:
    """(the heading source or None, what was found): the first magnetometer's heading at
    :data:`MAG_DT_S`, the declination and inclination of the model at the flight's median fix
    and date, samples whose norm is off the model's by more than :data:`MAG_NORM_TOL` dropped
    (motor currents), a residual hard-iron offset removed where the field turns enough."""
    info: dict[str, Any] = {"use": bool(cfg.mag.use)}
    if not cfg.mag.use or not mags or len(mags[0]) < 10:
        info["reason"] = "off by [mag] use" if mags else "no magnetometer"
        return None, info
    year = gnss_year(gnss)
    fix = gnss.has_fix
    if not fix.any():
        info["reason"] = "no GNSS position for the field model"
        return None, info
    if year is None:  # the field changes by about 0.1 deg a year: far under heading_sd_deg
        year = UNDATED_YEAR
        info["date"] = f"unknown (no GPS time in the log): the field model at {year:.1f}"
    m = mags[0]
    decl, incl, total, model = field_model(
        float(np.median(gnss.lat_deg[fix])),
        float(np.median(gnss.lon_deg[fix])),
        float(np.median(gnss.height_m[fix])),
        year,
    )
    fin = np.isfinite(m.field_ut).all(axis=1) & (np.linalg.norm(m.field_ut, axis=1) > 0)
    f, tm = m.field_ut[fin].copy(), m.t[fin]
    if len(f) < 10:
        info.update(name=m.name, reason="no valid magnetometer samples (zero or not finite)")
        return None, info
    b = hard_iron(f, total)
    info["hard_iron"] = "not estimated: the field does not turn enough"
    if b is not None:
        f -= b
        info["hard_iron"] = [round(float(x), 2) for x in b]
    good = np.abs(np.linalg.norm(f, axis=1) / total - 1.0) <= MAG_NORM_TOL
    info.update(
        name=m.name,
        model=model,
        declination_deg=round(decl, 2),
        inclination_deg=round(incl, 2),
        field_ut=round(total, 2),
        samples=len(f),
        norm_rejected=int((~good).sum()),
        heading_sd_deg=cfg.mag.heading_sd_deg,
    )
    t = tm[good]
    if t.size < 10:
        info["reason"] = "the field's norm disagrees with the model (interference)"
        return None, info
    k = np.unique(np.clip(np.searchsorted(t, np.arange(t[0], t[-1], MAG_DT_S)), 0, t.size - 1))
    tk, fk, n = t[k], f[good][k], k.size
    sd = np.radians(cfg.mag.heading_sd_deg) * np.sqrt(MAG_CORR_S / MAG_DT_S)
    src = MagHeading(
        tk,
        fk,
        np.full(n, np.radians(decl)),
        np.full(n, np.radians(incl)),
        sd,
        np.radians(MAG_INCL_TOL_DEG),
    )
    return src, info
