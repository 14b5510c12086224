"""Measurements as plug-ins: each knows its times and returns (innovation, H, R) for an event.

A measurement source is an object with

* ``name`` (str) and ``components`` (names of its rows, e.g. ("pn", "pe", "pd")),
* ``times`` : (M,) float seconds on the log clock, the instant each event is valid,
* ``gate`` : chi-square threshold of the normalised innovation squared for the whole event
  (``inf`` for no gating),
* ``evaluate(j, ctx) -> (nu, H, R) | None``: innovation nu = predicted (INS) - measured, H the
  Jacobian of the prediction with respect to the error state, R the noise covariance.

``ctx`` is an :class:`EpochContext` with the nominal state at the epoch and the time between
the event and the epoch. A new aiding source is one new class; the filter does not change.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..geo import earth
from ..geo.rotations import skew
from .states import ATT, BG, N_STATES, POS, VEL

# Floors on receiver-reported accuracies: receivers (u-blox in particular) report optimistic
# values, and an RTK fix of 1 cm would make one fix outweigh the whole inertial solution.
POS_SD_FLOOR_M = 0.05
VEL_SD_FLOOR_MPS = 0.03
# chi-square 3-dof at 1 - 1e-4: a fix this inconsistent with the inertial solution is a glitch.
GATE_3DOF = 21.11


def _picks(block: slice) -> np.ndarray:
    """H (3, 15) of a measurement of the three states of ``block`` (further columns added)."""
    H = np.zeros((3, N_STATES))
    H[:, block] = np.eye(3)
    return H


@dataclass
class EpochContext:
    t: float  # epoch time, s
    nav: np.ndarray  # (10,) nominal [lat, lon, h, v(3), q(4)]
    mat_nb: np.ndarray  # (3, 3)
    omega_b: np.ndarray  # (3,) bias-corrected angular rate at the epoch, rad/s
    accel_n: np.ndarray  # (3,) mean kinematic acceleration over the last interval, m/s^2


class GnssPosition:
    """INS minus GNSS antenna position, metres NED (the paper's eq. 8-9 position rows)."""

    name = "gnss_pos"
    components = ("pn", "pe", "pd")
    gate = GATE_3DOF

    def __init__(self, t_valid, lat_rad, lon_rad, h_m, sd_ned, lever_arm_b):
        self.times = np.asarray(t_valid, float)
        self.lat = np.asarray(lat_rad, float)
        self.lon = np.asarray(lon_rad, float)
        self.h = np.asarray(h_m, float)
        self.sd = np.asarray(sd_ned, float)  # (M, 3)
        self.lever = np.asarray(lever_arm_b, float)

    def evaluate(self, j: int, ctx: EpochContext):
        lat, lon, h = ctx.nav[0], ctx.nav[1], ctx.nav[2]
        rm, rn = earth.radii(lat)
        dt = ctx.t - self.times[j]  # the epoch is dt after the fix's instant
        lever_n = ctx.mat_nb @ self.lever
        v = ctx.nav[3:6]
        pred = np.array([
            (lat - self.lat[j]) * (rm + h),
            (lon - self.lon[j]) * (rn + h) * np.cos(lat),
            -(h - self.h[j]),
        ])
        nu = pred + lever_n - v * dt
        H = _picks(POS)
        H[:, ATT] = -skew(lever_n)
        return nu, H, np.diag(self.sd[j] ** 2)


class GnssVelocity:
    """INS minus GNSS antenna velocity, m/s NED."""

    name = "gnss_vel"
    components = ("vn", "ve", "vd")
    gate = GATE_3DOF

    def __init__(self, t_valid, vel_ned, sd, lever_arm_b):
        self.times = np.asarray(t_valid, float)
        self.vel = np.asarray(vel_ned, float)
        self.sd = np.asarray(sd, float)  # (M, 3)
        self.lever = np.asarray(lever_arm_b, float)

    def evaluate(self, j: int, ctx: EpochContext):
        dt = ctx.t - self.times[j]
        wxl = np.cross(ctx.omega_b, self.lever)
        lever_v = ctx.mat_nb @ wxl
        nu = ctx.nav[3:6] - ctx.accel_n * dt + lever_v - self.vel[j]
        H = _picks(VEL)
        H[:, ATT] = -skew(lever_v)
        H[:, BG] = -ctx.mat_nb @ skew(self.lever)
        return nu, H, np.diag(self.sd[j] ** 2)


class ZeroVelocity:
    """Zero-velocity update where the vehicle was detected at rest (on the ground)."""

    name = "zupt"
    components = ("zvn", "zve", "zvd")
    gate = GATE_3DOF

    def __init__(self, times, sd_mps: float = 0.02):
        self.times = np.asarray(times, float)
        self.sd_mps = sd_mps

    def evaluate(self, j: int, ctx: EpochContext):
        return ctx.nav[3:6].copy(), _picks(VEL), np.eye(3) * self.sd_mps**2


# chi-square 1-dof at 1 - 1e-4
GATE_1DOF = 15.14


class BaroHeight:
    """Barometric height: the barometer's altitude plus an offset to the GNSS height datum,
    a down-position measurement. The offset is fixed from the GNSS (a robust median, see
    :func:`baro_offset`); baro drift and the offset's error are covered by a wide sd. It holds
    the vertical channel where GNSS height glitches or drops out."""

    name = "baro"
    components = ("bd",)
    # Not gated: barometer errors are metres (drift, prop wash), never the hundreds of metres
    # of a GNSS glitch, and the vertical channel must stay held when the GNSS is rejected.
    gate = math.inf

    def __init__(self, times, h_m, sd_m: float = 2.0):
        self.times = np.asarray(times, float)
        self.h = np.asarray(h_m, float)
        self.sd_m = sd_m

    def evaluate(self, j: int, ctx: EpochContext):
        dt = ctx.t - self.times[j]
        h_ins = ctx.nav[2] + ctx.nav[5] * dt  # back to the sample's instant (vd is down)
        H = np.zeros((1, N_STATES))
        H[0, POS.start + 2] = 1.0
        return np.array([-(h_ins - self.h[j])]), H, np.array([[self.sd_m**2]])


def baro_offset(t_gnss, h_gnss, v_acc, t_baro, alt_baro) -> float | None:
    """GNSS height minus baro altitude: the median over the fixes whose vertical accuracy is
    no worse than 1.5 times the median (glitching fixes report large accuracies)."""
    t_gnss = np.asarray(t_gnss, float)
    if t_gnss.size < 5 or np.asarray(t_baro).size < 5:
        return None
    d = np.asarray(h_gnss, float) - np.interp(t_gnss, t_baro, alt_baro)
    va = np.asarray(v_acc, float)
    ok = np.isfinite(d)
    if np.isfinite(va).any():
        good = np.isfinite(va) & (va <= 1.5 * np.nanmedian(va))
        if good.sum() >= 5:
            ok &= good
    return float(np.median(d[ok])) if ok.sum() >= 5 else None
