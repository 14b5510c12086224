"""Measurements as plug-ins: each knows its times and returns (innovation, H, R) for an event.

A measurement source is an object with

* ``name`` (str) and ``components`` (names of its rows, e.g. ("pn", "pe", "pd")),
* ``times`` : (M,) float seconds on the log clock, the instant each event is valid,
* ``gate`` : chi-square threshold of the normalised innovation squared for the whole event
  (``inf`` for no gating),
* ``kind`` : which compiled model of :func:`measure` computes its (nu, H, R),
* ``rows()`` : (M, D) float array, one row per event, ``times`` first (the small spec the
  compiled filter reads), and ``params()`` : (P,) float array of its constant parameters,
* ``evaluate(j, ctx) -> (nu, H, R)``: innovation nu = predicted (INS) - measured, H the
  Jacobian of the prediction with respect to the error state, R the noise covariance (the
  same compiled model, called from Python).

``ctx`` is an :class:`EpochContext` with the nominal state at the epoch and the time between
the event and the epoch. A new aiding source is one new class plus one compiled model
function, dispatched by its ``kind`` in :func:`measure`; the filter does not change.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from ..geo import earth
from .gates import GATE_1DOF, GATE_2DOF, GATE_3DOF
from .linalg import copy2, skew3
from .states import N_STATES

# Floors on receiver-reported accuracies: receivers (u-blox in particular) report optimistic
# values, and an RTK fix of 1 cm would make one fix outweigh the whole inertial solution.
POS_SD_FLOOR_M = 0.05
VEL_SD_FLOOR_MPS = 0.03

# the compiled models of measure(), by kind
KIND_GNSS_POS, KIND_GNSS_VEL, KIND_ZUPT, KIND_BARO = 0, 1, 2, 3
KIND_NHC, KIND_ODOMETRY, KIND_MAG_HEADING = 4, 5, 6
KIND_ZERO_RATE = 20  # heading hold at rest (numbered apart from the other kinds)


@dataclass
class EpochContext:
    t: float  # epoch time, s
    nav: np.ndarray  # (10,) nominal [lat, lon, h, v(3), q(4)]
    mat_nb: np.ndarray  # (3, 3)
    omega_b: np.ndarray  # (3,) bias-corrected angular rate at the epoch, rad/s
    accel_n: np.ndarray  # (3,) mean kinematic acceleration over the last interval, m/s^2


class _Compiled:
    """A source whose (nu, H, R) is the compiled model of its ``kind`` (:func:`measure`)."""

    kind: int

    def rows(self) -> np.ndarray:
        raise NotImplementedError

    def params(self) -> np.ndarray:
        raise NotImplementedError

    def evaluate(self, j: int, ctx: EpochContext) -> Model:
        return _evaluate(self, j, ctx)


class GnssPosition(_Compiled):
    """INS minus GNSS antenna position, metres NED (the paper's eq. 8-9 position rows)."""

    name, components, gate, kind = "gnss_pos", ("pn", "pe", "pd"), GATE_3DOF, KIND_GNSS_POS

    def __init__(
        self,
        t_valid: ArrayLike,
        lat_rad: ArrayLike,
        lon_rad: ArrayLike,
        h_m: ArrayLike,
        sd_ned: ArrayLike,
        lever_arm_b: ArrayLike,
        consistent: ArrayLike | None = None,
        jumped: ArrayLike | None = None,
    ) -> None:
        self.times = np.asarray(t_valid, float)
        self.lat = np.asarray(lat_rad, float)
        self.lon = np.asarray(lon_rad, float)
        self.h = np.asarray(h_m, float)
        self.sd = np.asarray(sd_ned, float)  # (M, 3)
        self.lever = np.asarray(lever_arm_b, float)
        # (M,) the step from the previous fix agrees with the receiver's own velocities (or a
        # smooth track): what lets the filter re-anchor on fixes it rejects (see filter.py)
        self.consistent = (
            np.zeros(self.times.size, bool) if consistent is None else np.asarray(consistent, bool)
        )
        # (M,) the step into the fix was tested and failed (a jump, or the step back from
        # one): refused by the filter whatever its innovation, never a reset (see filter.py)
        self.jumped = (
            np.zeros(self.times.size, bool) if jumped is None else np.asarray(jumped, bool)
        )

    def rows(self) -> np.ndarray:
        flag = np.where(self.jumped, -1.0, self.consistent.astype(float))
        return np.column_stack([self.times, self.lat, self.lon, self.h, self.sd, flag])

    def params(self) -> np.ndarray:
        return self.lever.copy()


class GnssVelocity(_Compiled):
    """INS minus GNSS antenna velocity, m/s NED."""

    name, components, gate, kind = "gnss_vel", ("vn", "ve", "vd"), GATE_3DOF, KIND_GNSS_VEL

    def __init__(
        self, t_valid: ArrayLike, vel_ned: ArrayLike, sd: ArrayLike, lever_arm_b: ArrayLike
    ) -> None:
        self.times = np.asarray(t_valid, float)
        self.vel = np.asarray(vel_ned, float)
        self.sd = np.asarray(sd, float)  # (M, 3)
        self.lever = np.asarray(lever_arm_b, float)

    def rows(self) -> np.ndarray:
        return np.column_stack([self.times, self.vel, self.sd])

    def params(self) -> np.ndarray:
        return self.lever.copy()


class ZeroVelocity(_Compiled):
    """Zero-velocity update where the vehicle was detected at rest (on the ground)."""

    name, components, gate, kind = "zupt", ("zvn", "zve", "zvd"), GATE_3DOF, KIND_ZUPT

    def __init__(self, times: ArrayLike, sd_mps: float = 0.02) -> None:
        self.times = np.asarray(times, float)
        self.sd_mps = sd_mps

    def rows(self) -> np.ndarray:
        return self.times[:, None].copy()

    def params(self) -> np.ndarray:
        return np.array([self.sd_mps], float)


class BaroHeight(_Compiled):
    """Barometric height: the barometer's altitude plus an offset to the GNSS height datum,
    a down-position measurement. The offset is fixed from the GNSS (a robust median, see
    :func:`baro_offset`); baro drift and the offset's error are covered by a wide sd. It holds
    the vertical channel where GNSS height glitches or drops out."""

    # Not gated: barometer errors are metres (drift, prop wash), never the hundreds of metres
    # of a GNSS glitch, and the vertical channel must stay held when the GNSS is rejected.
    name, components, gate, kind = "baro", ("bd",), math.inf, KIND_BARO

    def __init__(self, times: ArrayLike, h_m: ArrayLike, sd_m: float = 2.0) -> None:
        self.times = np.asarray(times, float)
        self.h = np.asarray(h_m, float)
        self.sd_m = sd_m

    def rows(self) -> np.ndarray:
        return np.column_stack([self.times, self.h])

    def params(self) -> np.ndarray:
        return np.array([self.sd_m], float)


class ZeroRate(_Compiled):
    """Heading hold at rest: on the ground the heading does not change, so the vertical (NED)
    component of the bias-corrected gyro, averaged over a window, equals the Earth rate's.
    It observes the vertical gyro bias and stops the nominal heading from wandering (which
    would rotate the body-fixed accelerometer bias in the filter's eyes).

    Each event is at an IMU sample instant (the filter's epoch is then that sample) and its
    row holds the window's mean raw gyro minus that sample's raw gyro, so the compiled model
    rebuilds the bias-corrected window mean from the epoch's rate alone. sd : (M,) rad/s, the
    white noise of the window mean (gyro PSD over the window), floored."""

    name, components, gate, kind = "zero_rate", ("wd",), GATE_1DOF, KIND_ZERO_RATE

    def __init__(self, times: ArrayLike, dgyro: ArrayLike, sd: ArrayLike) -> None:
        self.times = np.asarray(times, float)
        self.dgyro = np.asarray(dgyro, float)  # (M, 3) window mean minus the epoch's sample
        self.sd = np.asarray(sd, float)  # (M,)

    def rows(self) -> np.ndarray:
        return np.column_stack([self.times, self.dgyro, self.sd])

    def params(self) -> np.ndarray:
        return np.zeros(1)


class NonHolonomic(_Compiled):
    """A ground vehicle does not slide sideways or leave the ground: the lateral and vertical
    velocity in the vehicle frame are zero (within ``sd_mps``, (M,) or one for all: skid,
    suspension, the IMU away from the axle a turn is about). Rows: t, sd; params: the
    IMU-to-vehicle rotation ``mat_vb`` (row-major: vehicle = mat_vb @ IMU)."""

    name, components, gate, kind = "nhc", ("vy", "vz"), GATE_2DOF, KIND_NHC

    def __init__(self, times: ArrayLike, mat_vb: ArrayLike, sd_mps: ArrayLike = 0.1) -> None:
        self.times = np.asarray(times, float)
        self.mat_vb = np.asarray(mat_vb, float)
        self.sd = np.broadcast_to(np.asarray(sd_mps, float), self.times.shape).copy()

    def rows(self) -> np.ndarray:
        return np.column_stack([self.times, self.sd])

    def params(self) -> np.ndarray:
        return self.mat_vb.ravel().copy()


class OdometrySpeed(_Compiled):
    """Wheel odometry: the forward speed in the vehicle frame (rows: t, speed, sd; params:
    ``mat_vb`` as :class:`NonHolonomic`)."""

    name, components, gate, kind = "odometry", ("vx",), GATE_1DOF, KIND_ODOMETRY

    def __init__(
        self, times: ArrayLike, speed_mps: ArrayLike, sd_mps: ArrayLike, mat_vb: ArrayLike
    ) -> None:
        arrays = (np.asarray(x, float) for x in (times, speed_mps, sd_mps, mat_vb))
        self.times, self.speed, self.sd, self.mat_vb = arrays

    def rows(self) -> np.ndarray:
        return np.column_stack([self.times, self.speed, self.sd])

    def params(self) -> np.ndarray:
        return self.mat_vb.ravel().copy()


class MagHeading(_Compiled):
    """Magnetometer heading: the body-frame field turned into NED with the filter's attitude
    (tilt compensation), its horizontal direction against the model's declination. Rows: t,
    field (3, body FRD, any unit), declination, model inclination (rad); params: sd (rad),
    the inclination tolerance (rad): a field whose dip disagrees (motor currents, iron) is
    skipped, and so is one too steep to give a direction (horizontal part under a tenth)."""

    name, components, gate, kind = "mag", ("yaw",), GATE_1DOF, KIND_MAG_HEADING

    def __init__(
        self,
        times: ArrayLike,
        field_b: ArrayLike,
        decl_rad: ArrayLike,
        incl_rad: ArrayLike,
        sd_rad: float,
        incl_tol_rad: float,
    ) -> None:
        arrays = (np.asarray(x, float) for x in (times, field_b, decl_rad, incl_rad))
        self.times, self.field, self.decl, self.incl = arrays
        self.sd_rad = float(sd_rad)
        self.incl_tol_rad = float(incl_tol_rad)

    def rows(self) -> np.ndarray:
        return np.column_stack([self.times, self.field, self.decl, self.incl])

    def params(self) -> np.ndarray:
        return np.array([self.sd_rad, self.incl_tol_rad], float)


# (nu, H, R) of one event: innovation, measurement matrix, measurement covariance
Model = tuple[np.ndarray, np.ndarray, np.ndarray]


class _Source(Protocol):
    kind: int

    def rows(self) -> np.ndarray: ...
    def params(self) -> np.ndarray: ...


def _evaluate(src: _Source, j: int, ctx: EpochContext) -> Model:
    row = np.ascontiguousarray(src.rows()[j], dtype=float)
    model: Model = measure(
        src.kind,
        row,
        np.ascontiguousarray(src.params(), dtype=float),
        ctx.t,
        np.ascontiguousarray(ctx.nav, dtype=float),
        np.ascontiguousarray(ctx.mat_nb, dtype=float),
        np.ascontiguousarray(ctx.omega_b, dtype=float),
        np.ascontiguousarray(ctx.accel_n, dtype=float),
    )
    return model


@njit(cache=True)
def _gnss_pos(
    row: np.ndarray, par: np.ndarray, t_ep: float, nav: np.ndarray, c_nb: np.ndarray
) -> Model:
    """INS minus GNSS antenna position (row: t, lat, lon, h, sd_n, sd_e, sd_d, consistent
    (1, 0, or -1 where the fix jumped);
    par: lever)."""
    lat, lon, h = nav[0], nav[1], nav[2]
    rm, rn = earth.radii(lat)
    dt = t_ep - row[0]  # the epoch is dt after the fix's instant
    lever_n = c_nb @ par[0:3]
    nu = np.empty(3)
    nu[0] = (lat - row[1]) * (rm + h) + lever_n[0] - nav[3] * dt
    nu[1] = (lon - row[2]) * (rn + h) * np.cos(lat) + lever_n[1] - nav[4] * dt
    nu[2] = -(h - row[3]) + lever_n[2] - nav[5] * dt
    H = np.zeros((3, N_STATES))
    for k in range(3):
        H[k, k] = 1.0
    copy2(H[:, 6:9], -skew3(lever_n))
    return nu, H, np.diag(row[4:7] ** 2)


@njit(cache=True)
def _gnss_vel(
    row: np.ndarray, par: np.ndarray, v_fix: np.ndarray, c_nb: np.ndarray, omega_b: np.ndarray
) -> Model:
    """INS minus GNSS antenna velocity (row: t, vn, ve, vd, sd(3); par: lever; v_fix: the INS
    velocity at the fix's instant)."""
    lever = par[0:3].copy()
    wxl = np.array(
        [
            omega_b[1] * lever[2] - omega_b[2] * lever[1],
            omega_b[2] * lever[0] - omega_b[0] * lever[2],
            omega_b[0] * lever[1] - omega_b[1] * lever[0],
        ]
    )
    lever_v = c_nb @ wxl
    nu = v_fix + lever_v - row[1:4]
    H = np.zeros((3, N_STATES))
    for k in range(3):
        H[k, 3 + k] = 1.0
    copy2(H[:, 6:9], -skew3(lever_v))
    copy2(H[:, 12:15], -(c_nb @ skew3(lever)))
    return nu, H, np.diag(row[4:7] ** 2)


@njit(cache=True)
def _zupt(par: np.ndarray, nav: np.ndarray) -> Model:
    H = np.zeros((3, N_STATES))
    for k in range(3):
        H[k, 3 + k] = 1.0
    return nav[3:6].copy(), H, np.eye(3) * par[0] ** 2


@njit(cache=True)
def _baro(row: np.ndarray, par: np.ndarray, t_ep: float, nav: np.ndarray) -> Model:
    dt = t_ep - row[0]
    h_ins = nav[2] + nav[5] * dt  # back to the sample's instant (vd is down)
    H = np.zeros((1, N_STATES))
    H[0, 2] = 1.0
    return np.array([-(h_ins - row[1])]), H, np.full((1, 1), par[0] ** 2)


@njit(cache=True)
def _zero_rate(row: np.ndarray, nav: np.ndarray, c_nb: np.ndarray, omega_b: np.ndarray) -> Model:
    """Vertical NED rate of the window mean minus the Earth rate's (row: t, dgyro(3), sd)."""
    w_n = c_nb @ (omega_b + row[1:4])
    w_ie_d = -earth.OMEGA_IE * np.sin(nav[0])
    H = np.zeros((1, N_STATES))
    copy2(H[:, 12:15], c_nb[2:3, :])  # the gyro drift residual, body axes
    copy2(H[:, 6:9], -skew3(w_n)[2:3, :])  # (I + [psi x]) rotates the rate
    return np.array([w_n[2] - w_ie_d]), H, np.full((1, 1), row[4] ** 2)


@njit(cache=True)
def _vehicle_vel(mat_vb: np.ndarray, nav: np.ndarray, c_nb: np.ndarray) -> Model:
    """Velocity in the vehicle frame, its H (velocity and attitude columns), no R."""
    c_vn = mat_vb @ c_nb.T
    v = nav[3:6].copy()
    H = np.zeros((3, N_STATES))
    copy2(H[:, 3:6], c_vn)
    # v_n = (I - [psi x]) v_n (true) with the tilt error psi: d(C_vn v)/d psi = C_vn [v x]
    copy2(H[:, 6:9], c_vn @ skew3(v))
    return c_vn @ v, H, np.zeros((0, 0))


@njit(cache=True)
def _nhc(row: np.ndarray, par: np.ndarray, nav: np.ndarray, c_nb: np.ndarray) -> Model:
    v, H, _ = _vehicle_vel(par[0:9].reshape(3, 3), nav, c_nb)
    return v[1:3].copy(), H[1:3].copy(), np.eye(2) * row[1] ** 2


@njit(cache=True)
def _odometry(row: np.ndarray, par: np.ndarray, nav: np.ndarray, c_nb: np.ndarray) -> Model:
    v, H, _ = _vehicle_vel(par[0:9].reshape(3, 3), nav, c_nb)
    return np.array([v[0] - row[1]]), H[0:1].copy(), np.full((1, 1), row[2] ** 2)


@njit(cache=True)
def _mag_heading(row: np.ndarray, par: np.ndarray, c_nb: np.ndarray) -> Model:
    """Heading of the tilt-compensated field minus the declination (row: t, field(3), decl,
    incl; par: sd, inclination tolerance)."""
    m = c_nb @ row[1:4]
    hh = m[0] ** 2 + m[1] ** 2
    dip = np.arctan2(m[2], np.sqrt(hh))
    if hh <= 0.01 * (hh + m[2] ** 2) or abs(dip - row[5]) > par[1]:
        return np.zeros(0), np.zeros((0, N_STATES)), np.zeros((0, 0))
    nu = np.arctan2(m[1], m[0]) - row[4]
    nu = (nu + np.pi) % (2.0 * np.pi) - np.pi
    H = np.zeros((1, N_STATES))
    H[0, 6] = -m[2] * m[0] / hh
    H[0, 7] = -m[2] * m[1] / hh
    H[0, 8] = 1.0
    return np.array([nu]), H, np.full((1, 1), par[0] ** 2)


@njit(cache=True)
def measure(
    kind: int,
    row: np.ndarray,
    par: np.ndarray,
    t_ep: float,
    nav: np.ndarray,
    c_nb: np.ndarray,
    omega_b: np.ndarray,
    accel_n: np.ndarray,
) -> Model:
    """(nu, H, R) of one event of a source of this ``kind`` (its ``rows()[j]`` and
    ``params()``) at an epoch at time t_ep with nominal ``nav``, mat_nb ``c_nb``, the
    bias-corrected rate ``omega_b`` and the mean kinematic acceleration ``accel_n``. A model
    may return an empty nu: the event is then skipped."""
    if kind == KIND_GNSS_POS:
        return _gnss_pos(row, par, t_ep, nav, c_nb)
    if kind == KIND_GNSS_VEL:
        # the epoch is t_ep - row[0] after the fix's instant
        v_fix = nav[3:6] - accel_n * (t_ep - row[0])
        return _gnss_vel(row, par, v_fix, c_nb, omega_b)
    if kind == KIND_ZUPT:
        return _zupt(par, nav)
    if kind == KIND_BARO:
        return _baro(row, par, t_ep, nav)
    if kind == KIND_ZERO_RATE:
        return _zero_rate(row, nav, c_nb, omega_b)
    if kind == KIND_NHC:
        return _nhc(row, par, nav, c_nb)
    if kind == KIND_ODOMETRY:
        return _odometry(row, par, nav, c_nb)
    if kind == KIND_MAG_HEADING:
        return _mag_heading(row, par, c_nb)
    return np.zeros(0), np.zeros((0, N_STATES)), np.zeros((0, 0))


def baro_offset(
    t_gnss: ArrayLike, h_gnss: ArrayLike, v_acc: ArrayLike, t_baro: np.ndarray, alt_baro: np.ndarray
) -> float | None:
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
