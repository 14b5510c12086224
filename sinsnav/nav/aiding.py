"""The aiding sources of one log, built from its stream: GNSS position and velocity with the
noise they are trusted with, the barometer tied to the GNSS height datum, zero-velocity
updates where the vehicle stands on the ground.

:mod:`.measurements` holds the models (what a source predicts, its H and R); this module
decides what feeds them. Every time here is on the clock the solution is solved on.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config import SensorConfig
from ..types import BaroData, BoolArray, FloatArray, GnssData
from .measurements import (
    POS_SD_FLOOR_M,
    VEL_SD_FLOOR_MPS,
    BaroHeight,
    GnssPosition,
    GnssVelocity,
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
    cannot be tied to the GNSS heights).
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

    @property
    def has_velocity(self) -> bool:
        return bool(self.vel_ok.any())

    def sources(self) -> list[Any]:
        """The sources every segment uses: GNSS position and velocity, the barometer."""
        return [self.position, self.velocity] + ([self.baro] if self.baro else [])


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


def consistent_fixes(
    t: FloatArray,
    lat_rad: FloatArray,
    lon_rad: FloatArray,
    h_m: FloatArray,
    vel: FloatArray,
    vel_ok: BoolArray,
    vel_sd: FloatArray,
) -> BoolArray:
    """(M,) per fix: its step from the previous fix is consistent (see :data:`STEP_TOL_M`).
    The first fix and the first after a gap are not (nothing to test them against). A fix
    that jumps fails, and so does the one after it (the step back)."""
    return step_checks(t, lat_rad, lon_rad, h_m, vel, vel_ok, vel_sd)[0]


def step_checks(
    t: FloatArray,
    lat_rad: FloatArray,
    lon_rad: FloatArray,
    h_m: FloatArray,
    vel: FloatArray,
    vel_ok: BoolArray,
    vel_sd: FloatArray,
) -> tuple[BoolArray, BoolArray]:
    """(consistent, tested), (M,) each: the step into each fix passed, and it was tested
    (not the first fix, nor the first after a gap, nor the second without velocities)."""
    m = t.size
    out = np.zeros(m, bool)
    tested = np.zeros(m, bool)
    if m < 2:
        return out, tested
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
    return out, tested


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
    agree, _ = step_checks(tg[fix], lat, lon, h_ell[fix], gnss.vel_ned[fix], vv[fix], vel_sd[fix])
    pos = GnssPosition(tg[fix], lat, lon, h_ell[fix], pos_sd[fix], lever, agree)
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
