"""Composing the outputs from the filter's record and the smoothed errors.

The forward filter records its nominal state at the output times; the smoother gives the
error of that nominal at the filter epochs. A solution row is the nominal corrected by the
smoothed error interpolated between the two epochs around its instant (:func:`compose`); the
forward solution is the nominal itself with the forward covariance. The same composition
gives the state at each exact camera trigger instant (:func:`event_part`). :func:`join` puts
the segments' solutions together, on the log clock.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..geo import earth
from ..geo.rotations import (
    euler_error_jacobian,
    mat_to_euler,
    quat_to_mat,
    rotvec_to_mat,
)
from ..time import LogClock, gps_offset_s, week_tow
from ..types import FloatArray, IntArray
from .filter import FilterHistory, ForwardCov, ImuArrays, InnovationTable, PackedCov
from .inputs import NavInputs
from .segments import EventRows, Solved, output_times
from .states import ATT, BA, BG, POS, VEL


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
    def concat(parts: list[Solution]) -> Solution:
        if len(parts) == 1:  # one segment: its arrays as they are (no copy of an hour's rows)
            return parts[0]
        return Solution(
            **{
                k: np.concatenate([getattr(p, k) for p in parts])
                for k in Solution.__dataclass_fields__
            }
        )


def _euler_sd(rpy_rad: np.ndarray, p_att: np.ndarray) -> np.ndarray:
    M = euler_error_jacobian(rpy_rad[:, 0], rpy_rad[:, 1], rpy_rad[:, 2])
    cov = M @ p_att @ np.transpose(M, (0, 2, 1))
    sd: np.ndarray = np.degrees(np.sqrt(np.maximum(np.diagonal(cov, axis1=1, axis2=2), 0.0)))
    return sd


def compose(
    t_out: FloatArray,
    nav: np.ndarray,
    x: np.ndarray,
    pdiag: np.ndarray,
    patt: np.ndarray,
    ba: np.ndarray,
    bg: np.ndarray,
    undulation: float,
    q_free: np.ndarray,
    mat_bv: np.ndarray | None = None,
) -> Solution:
    """Correct nominal states ``nav`` (K,10) by error estimates ``x`` (K,15); ``pdiag``
    (K,15) is the diagonal of their covariance and ``patt`` (K,3,3) its attitude block;
    biases ``ba``/``bg`` are the compensations in force; ``q_free`` (K,4) the free-running
    attitude; ``mat_bv`` the IMU-to-vehicle rotation the reported attitude is turned by."""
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
    dphi = 0.5 * np.stack(
        [d[:, 2, 1] - d[:, 1, 2], d[:, 0, 2] - d[:, 2, 0], d[:, 1, 0] - d[:, 0, 1]], 1
    )
    return Solution(
        t=t_out,
        lat_deg=np.degrees(lat_c),
        lon_deg=np.degrees(lon_c),
        alt_m=h_c - undulation,
        vel=vel,
        rpy_deg=np.stack([np.degrees(roll), np.degrees(pitch), np.mod(np.degrees(yaw), 360.0)], 1),
        sd_pos=sd[:, POS],
        sd_vel=sd[:, VEL],
        sd_rpy_deg=_euler_sd(rpy, patt),
        accel_bias=ba + x[:, BA],
        gyro_drift=bg + x[:, BG],
        sd_accel_bias=sd[:, BA],
        sd_gyro_drift=sd[:, BG],
        dphi=dphi,
        sd_dphi=sd[:, ATT],
    )


def interp_cov(
    p_a: np.ndarray, p_b: np.ndarray, ia: np.ndarray, ib: np.ndarray, a: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal (K,15) and attitude block (K,3,3) of (1-a) p_a[ia] + a p_b[ib], without
    building (K,15,15) arrays (an hour at 50 Hz would need gigabytes)."""
    return ForwardCov.of(p_a, p_b).interp(ia, ib, a)


def smoothed_error_at(
    hist: FilterHistory, xs: np.ndarray, e: IntArray, a: np.ndarray
) -> tuple[np.ndarray, IntArray]:
    """The smoothed error (K, 15) at instants in the intervals after epochs ``e`` at fractions
    ``a`` (K, 1): interpolated between the smoothed error after the update at ``e`` and the
    one before the update at ``e + 1``; with the epochs ``e + 1``."""
    e1 = np.minimum(e + 1, hist.epoch_t.size - 1)
    return (1 - a) * xs[e] + a * (xs[e1] + hist.dx[e1]), e1


COMPOSE_ROWS = 16384  # output rows composed at a time: their intermediates stay a few MB


def forward_and_smoothed(
    hist: FilterHistory,
    xs: np.ndarray,
    ps: np.ndarray | PackedCov | ForwardCov,
    q_free: np.ndarray,
    undulation: float,
    mat_bv: np.ndarray | None = None,
) -> tuple[Solution, Solution]:
    """A segment's forward and smoothed solutions at its output times, composed in blocks
    of :data:`COMPOSE_ROWS` rows into arrays of the full length (an hour's per-row
    intermediates are never held whole). ``ps``: the smoothed covariances, or already
    what the rows need of them (``ForwardCov.both(ps)``)."""
    n = hist.out_t.size
    fwd = smo = None
    covs = (hist.forward_cov(), ps if isinstance(ps, ForwardCov) else ForwardCov.both(ps))
    for r0 in range(0, max(n, 1), COMPOSE_ROWS):
        rows = slice(r0, min(n, r0 + COMPOSE_ROWS))
        f, m = _rows_forward_and_smoothed(hist, xs, covs, q_free, undulation, mat_bv, rows)
        fwd, smo = _put(fwd, f, r0, n), _put(smo, m, r0, n)
    assert fwd is not None and smo is not None
    return fwd, smo


def _put(dst: Solution | None, part: Solution, r0: int, n: int) -> Solution:
    """``part``'s rows into ``dst`` from row r0 (``dst`` made, n rows, where None)."""
    if dst is None:
        dst = Solution(
            **{
                k: np.empty((n, *getattr(part, k).shape[1:]), getattr(part, k).dtype)
                for k in Solution.__dataclass_fields__
            }
        )
    for k in Solution.__dataclass_fields__:
        v = getattr(part, k)
        getattr(dst, k)[r0 : r0 + v.shape[0]] = v
    return dst


def _rows_forward_and_smoothed(
    hist: FilterHistory,
    xs: np.ndarray,
    covs: tuple[ForwardCov, ForwardCov],
    q_free: np.ndarray,
    undulation: float,
    mat_bv: np.ndarray | None,
    rows: slice,
) -> tuple[Solution, Solution]:
    """The forward and smoothed solutions at the output rows ``rows``; ``covs``: the
    forward covariances' parts, and the smoothed ones' (as both posterior and prior)."""
    e = hist.out_epoch[rows]
    a = hist.out_alpha[rows, None]
    x, e1 = smoothed_error_at(hist, xs, e, a)
    # forward: the nominal itself; covariance between posterior at e and prior at e+1
    fd, fa = covs[0].interp(e, e1, a)
    zero = np.zeros((e.size, 15))
    t_out, nav, qf, ba, bg = (
        hist.out_t[rows],
        hist.out_nav[rows],
        q_free[rows],
        hist.ba[e],
        hist.bg[e],
    )
    fwd = compose(t_out, nav, zero, fd, fa, ba, bg, undulation, qf, mat_bv)
    sd_, sa = covs[1].interp(e, e1, a)
    smo = compose(t_out, nav, x, sd_, sa, ba, bg, undulation, qf, mat_bv)
    return fwd, smo


@dataclass
class Joined:
    """The log's solutions and innovations on the log clock, with the IMU temperature and the
    GPS time (week, time of week s) at the output rows; ``gps_offset_s``: GPS seconds since
    the GPS epoch minus the solve clock, or None where the log has no GPS time."""

    forward: Solution
    smoothed: Solution
    temp_c: FloatArray
    gps_time: tuple[np.ndarray, np.ndarray] | None
    gps_offset_s: float | None
    innovations: Sequence[tuple[Any, ...]]  # rows of INNOVATION_COLUMNS
    notes: list[str]


def _temperature_at(inp: NavInputs, t_out: FloatArray) -> FloatArray:
    """The IMU temperature at the times ``t_out`` (solve clock; NaN where not logged),
    interpolated on the log clock, from the inputs' IMU samples."""
    t, clock = inp.imu.t, inp.clock
    if clock.corrected:
        t_out, t = clock.to_log(t_out), clock.to_log(t)
    temp_c = inp.imu_log.temperature_c
    if not np.isfinite(temp_c).any():
        return np.full(t_out.size, np.nan)
    temp: FloatArray = np.interp(t_out, t, temp_c)
    return temp


def _output_rows(solved: Solved) -> FloatArray:
    return np.concatenate([sg.hist.out_t for sg in solved.segments])


def output_temperature(inp: NavInputs, solved: Solved) -> FloatArray:
    """The IMU temperature at the segments' output rows (NaN where not logged), interpolated
    on the log clock: what :func:`join` gives, from the inputs' IMU samples."""
    return _temperature_at(inp, _output_rows(solved))


@dataclass
class OutputTemperature:
    """The IMU temperature at every output row the log can have: the output times
    (:func:`~sinsnav.nav.segments.output_times`, k / ``rate_hz`` on the log clock) over its
    whole IMU span, from row ``k0`` on, ``temp_c`` (G,). Taken before solving (:meth:`of`),
    it lets the log's IMU temperatures and time stamps go during the forward pass (4 h at
    400 Hz: 92 MB); :meth:`at` gives what :func:`output_temperature` would, to the bit
    (each segment's rows are times of this grid, computed alike)."""

    k0: int
    temp_c: FloatArray
    rate_hz: float
    clock: LogClock

    @staticmethod
    def of(inp: NavInputs) -> OutputTemperature:
        t, clock = inp.imu.t, inp.clock
        grid = output_times(float(t[0]), float(t[-1]), inp.rate_hz, clock)
        k0 = int(np.rint(clock.to_log(grid[0]) * inp.rate_hz)) if grid.size else 0
        return OutputTemperature(k0, _temperature_at(inp, grid), inp.rate_hz, clock)

    def at(self, solved: Solved) -> FloatArray:
        """The temperature at the segments' output rows."""
        t_out = _output_rows(solved)
        k = np.rint(self.clock.to_log(t_out) * self.rate_hz).astype(np.int64)
        i = k - self.k0
        if t_out.size and (
            i.min() < 0
            or i.max() >= self.temp_c.size
            or not np.array_equal(self.clock.to_gps(k / self.rate_hz), t_out)
        ):
            raise RuntimeError("the output rows are not on the log's output grid")
        temp: FloatArray = self.temp_c[i]
        return temp


def _innovations_on_log_clock(
    parts: list[Sequence[tuple[Any, ...]]], clock: LogClock
) -> Sequence[tuple[Any, ...]]:
    """The segments' innovation rows in turn, their times on the log clock: the filter's
    tables joined as tables (no row made a tuple yet: 4 h at 400 Hz has 450,000), rows given
    otherwise as a list (:meth:`sinsnav.time.LogClock.rows_to_log`)."""
    if not all(isinstance(p, InnovationTable) for p in parts):
        return clock.rows_to_log([r for p in parts for r in p])
    table = InnovationTable.concat([p for p in parts if isinstance(p, InnovationTable)])
    if not clock.corrected or not len(table):
        return table
    return table.with_times(np.asarray(clock.to_log(table.times()), float))


def join(inp: NavInputs, solved: Solved, temp_c: FloatArray | None = None) -> Joined:
    """The segments' forward and smoothed solutions joined and put back on the log clock.
    ``temp_c``: the IMU temperature at the output rows where already taken
    (:func:`output_temperature`: the inputs may hold no IMU sample by now)."""
    temp = output_temperature(inp, solved) if temp_c is None else temp_c
    und, clock, notes = inp.aiding.undulation_m, inp.clock, []
    parts = [
        forward_and_smoothed(sg.hist, sg.xs, sg.smoothed_cov(), sg.q_free, und, inp.mat_bv)
        for sg in solved.segments
    ]
    fwd = Solution.concat([f for f, _ in parts])
    smo = Solution.concat([m for _, m in parts])
    del parts
    if clock.corrected:
        for sol in (fwd, smo):
            sol.t = clock.to_log(sol.t)
        notes.append(
            "solved on GPS time to undo the log clock's rate error the reader "
            "measured; outputs are on the log clock"
        )
    off = gps_offset_s(inp.aiding.gnss, inp.aiding.delay_s)
    gps_time = None if off is None else week_tow(clock.to_gps(smo.t) + off)
    innovations = _innovations_on_log_clock([sg.hist.innovations for sg in solved.segments], clock)
    return Joined(fwd, smo, temp, gps_time, off, innovations, notes)


# ---- the state at the camera triggers ---------------------------------------------------------


@dataclass
class EventPart:
    """The smoothed solution at one segment's triggers, at the IMU point.

    index : (k,) positions in the CameraEvents.  sol : a :class:`Solution` of k rows (the
    vehicle's attitude).  cov9 : (k, 9, 9) smoothed covariance of (pos, vel, att) errors.
    omega_n : (k, 3) rad/s, the body's rate against the Earth, NED.
    """

    index: np.ndarray
    sol: Solution
    cov9: np.ndarray
    omega_n: np.ndarray


def body_rate_n(
    t_imu: np.ndarray,
    gyro: np.ndarray,
    t: np.ndarray,
    mat_nb: np.ndarray,
    gyro_drift: np.ndarray,
    lat_rad: np.ndarray,
) -> np.ndarray:
    """(k, 3) rad/s: the body's rate against the Earth in NED at times ``t``, from the gyro
    (interpolated), its drift estimate and the Earth rate."""
    w = np.column_stack([np.interp(t, t_imu, gyro[:, j]) for j in range(3)]) - gyro_drift
    rate: np.ndarray = np.einsum("kij,kj->ki", mat_nb, w) - earth.earth_rate_n(lat_rad)
    return rate


def event_part(
    rows: EventRows,
    hist: FilterHistory,
    xs: np.ndarray,
    ps: np.ndarray | PackedCov,
    imu: ImuArrays,
    undulation: float,
    mat_bv: np.ndarray | None,
) -> EventPart:
    """The smoothed solution at a segment's camera triggers, composed exactly as
    :func:`forward_and_smoothed` composes the output rows, with what the camera's lever arm
    needs: the full (pos, vel, att) covariance and the body's rate."""
    e = rows.epoch
    a = rows.alpha[:, None]
    x, e1 = smoothed_error_at(hist, xs, e, a)
    a3 = a[:, :, None]
    p = (1 - a3) * PackedCov.rows_at(ps, e) + a3 * PackedCov.rows_at(ps, e1)
    sol = compose(
        rows.t,
        rows.nav,
        x,
        np.diagonal(p, axis1=1, axis2=2),
        p[:, ATT, ATT],
        hist.ba[e],
        hist.bg[e],
        undulation,
        rows.q_free,
        mat_bv,
    )
    w = body_rate_n(
        imu.t, imu.gyro, rows.t, quat_to_mat(rows.nav[:, 6:10]), sol.gyro_drift, rows.nav[:, 0]
    )
    return EventPart(rows.index, sol, p[:, :9, :9].copy(), w)
