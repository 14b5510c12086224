"""What a log's navigation is solved from (:func:`prepare`): the chosen IMU, the clock the
solution is solved on, the aiding sources, the rest detection and the camera triggers.

A log clock that runs off GPS time (old ArduPilot boards: 7.7 % on the erle PXF logs) would
scale every integrated angle and velocity, so such a log is solved on GPS seconds: every
stamp of the stream is moved (:func:`sinsnav.time.rescale_stamps`) and the outputs go back to
the log clock (:func:`sinsnav.nav.solution.join`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..config import SensorConfig
from ..errors import MissingDataError
from ..geo.rotations import euler_to_mat
from ..time import LogClock, rescale_stamps
from ..types import BoolArray, FloatArray, GnssData, ImuData, ImuKind, LogStream
from . import aiding as aid
from . import vehicle as veh
from .align import rest_mask
from .filter import ImuArrays

MIN_IMU_SAMPLES = 10
OUTPUT_RATE_MAX_HZ = 50.0  # default output rate: the IMU's, at most this


@dataclass
class NavInputs:
    """``stream``, ``imu``, ``aiding``, ``rest``, ``cam_t`` and ``heading_resets`` are on the
    solve clock (``clock``); ``log`` and ``imu_log`` as read.

    imu_rate_hz : the IMU's rate on the solve clock.  rate_hz : output rows per log-clock
    second.  mat_bv : IMU to vehicle axes (the board trim), for the reported attitude, or
    None.  rest : (N,) at rest, per IMU sample.  cam_t : camera trigger instants, s.
    heading_resets : (time s, deg) of the onboard estimator's heading resets.
    imu_log_rate_hz : the chosen IMU's median rate on the log clock (``imu_log.rate_hz``,
    kept for the summary: :func:`without_samples` empties ``imu_log``).
    """

    log: LogStream
    stream: LogStream
    clock: LogClock
    imu_log: ImuData
    imu: ImuArrays
    imu_rate_hz: float
    rate_hz: float
    mat_bv: np.ndarray | None
    aiding: aid.Aiding
    rest: BoolArray
    cam_t: FloatArray
    heading_resets: list[tuple[float, Any]]
    imu_log_rate_hz: float


def choose_imu(stream: LogStream, instance: int | None) -> ImuData:
    """The IMU to solve with: ``--imu N``, else the reader's first."""
    return stream.imu(instance)


def _mount(
    stream: LogStream, solve: LogStream, gnss: GnssData, arr: ImuArrays, cfg: SensorConfig
) -> veh.Mount | None:
    """A ground vehicle's IMU-to-vehicle rotation: the config's, the log's, else the motion's."""
    if cfg.imu_mount_rpy_deg is not None:
        return veh.mount_from_rpy(cfg.imu_mount_rpy_deg, "config [imu] mount_rpy_deg")
    if stream.imu_to_vehicle_rpy_deg is not None:
        return veh.mount_from_rpy(stream.imu_to_vehicle_rpy_deg, "log")
    odom = solve.odometry[0] if solve.odometry else None
    st, sp = veh.speed_series(odom, gnss)
    return veh.mount_from_motion(arr.t, arr.gyro, arr.accel, st, sp)


def vehicle_aiding(
    stream: LogStream,
    solve: LogStream,
    gnss: GnssData,
    arr: ImuArrays,
    aiding: aid.Aiding,
    cfg: SensorConfig,
    vehicle: str,
) -> np.ndarray | None:
    """The magnetometer and a ground vehicle's sources into ``aiding`` (``aiding.vehicle``
    says what was found); returns the IMU-to-vehicle rotation ``mat_bv`` of a ground vehicle
    whose mount is known, else None (the log's board trim stands)."""
    mag, info = aid.mag_source(solve.mags, gnss, cfg)
    if mag is not None:
        aiding.extra.append(mag)
    kind, why = veh.detect(stream, gnss, vehicle)
    aiding.vehicle = {"type": kind, "type_from": why, "mag": info}
    if kind != "ground":
        return None
    mount = _mount(stream, solve, gnss, arr, cfg)
    if mount is None:
        aiding.vehicle["mount"] = "unknown (too little driving): no vehicle constraints"
        return None
    if not veh.trusted(mount):
        aiding.vehicle["mount"] = (
            f"not trusted (estimated from the motion, coherence {mount.coherence:.2f} < "
            f"{veh.MIN_MOUNT_COHERENCE:g}: the accelerations do not follow a wheeled "
            "vehicle's): no vehicle constraints"
        )
        return None
    odom = solve.odometry[0] if solve.odometry else None
    aiding.vehicle.update(
        mount_rpy_deg=[round(x, 2) for x in mount.rpy_deg],
        mount_from=mount.source,
        mount_coherence=None if mount.coherence is None else round(mount.coherence, 3),
        odometry=None if odom is None else odom.name,
    )
    aiding.extra.extend(veh.ground_sources(arr.t, arr.gyro, mount, odom))
    mat_bv: np.ndarray = mount.mat_vb.T.copy()
    return mat_bv


def prepare(
    stream: LogStream,
    cfg: SensorConfig,
    imu_instance: int | None = None,
    rate_hz: float | None = None,
    sat_range: FloatArray | None = None,
    vehicle: str = "auto",
) -> NavInputs:
    """The inputs of a log's navigation. Raises MissingDataError without an IMU, a GNSS fix
    or an output rate. sat_range : (N, 2) per sample of the IMU, the gyro and accelerometer
    range of saturated samples (0 elsewhere; ``ImuChoice.saturation_ranges``), or None.
    vehicle : "air", "ground" or "auto" (:func:`sinsnav.nav.vehicle.detect`)."""
    imu_log = choose_imu(stream, imu_instance)
    gnss_log = stream.primary_gnss()
    clock = LogClock.of(stream, int(imu_log.time_us[0]))
    solve = rescale_stamps(stream, clock)
    imu = solve.imus[stream.imus.index(imu_log)]
    gnss = solve.gnss[stream.gnss.index(gnss_log)]
    if len(imu) < MIN_IMU_SAMPLES:
        raise MissingDataError(f"{imu.name} has only {len(imu)} samples", stream.source)
    arr = ImuArrays(
        t=imu.t,
        gyro=np.ascontiguousarray(imu.gyro),
        accel=np.ascontiguousarray(imu.accel),
        average=imu.kind == ImuKind.AVERAGE,
        sat_range=sat_range,
    )
    log_rate = imu_log.rate_hz
    rate = rate_hz if rate_hz else min(OUTPUT_RATE_MAX_HZ, log_rate)
    rpy = stream.imu_to_vehicle_rpy_deg
    mat_bv = None if rpy is None else euler_to_mat(*np.radians(rpy))
    if not (rate > 0 and np.isfinite(rate)):
        raise MissingDataError("cannot determine an output rate", stream.source)
    aiding = aid.build(gnss, solve.baros, cfg)
    aid.screen_velocity(aiding, arr.t, arr.accel, arr.gyro, sat_range)
    mat_vehicle = vehicle_aiding(stream, solve, gnss, arr, aiding, cfg, vehicle)
    if mat_vehicle is not None:
        mat_bv = mat_vehicle
    cam = stream.camera  # as logged: the trigger instants move exactly, not rounded to 1 us
    cam_t = clock.to_gps(cam.t) if cam is not None and len(cam) else np.zeros(0)
    resets = [(clock.solve_s(tr), d) for tr, d in stream.meta.get("attitude_resets") or ()]
    return NavInputs(
        stream,
        solve,
        clock,
        imu_log,
        arr,
        imu.rate_hz,
        rate,
        mat_bv,
        aiding,
        rest_mask(arr, aiding),
        cam_t,
        resets,
        log_rate,
    )


_NO_SAMPLE = np.zeros(0, np.int64)


def _without_imu_samples(stream: LogStream) -> LogStream:
    return replace(stream, imus=tuple(s.select(_NO_SAMPLE) for s in stream.imus))


def without_log_samples(inp: NavInputs) -> NavInputs:
    """``inp`` with every IMU series of its streams emptied to no sample, ``imu`` (the chosen
    IMU's arrays the filter runs on) kept: once what the later stages take from the log's
    own samples is taken (the temperature at the output rows:
    :class:`~sinsnav.nav.solution.OutputTemperature`), solving needs no more of them.
    Where nothing else holds the log (``process_file``'s own), its time stamps and
    temperatures go before the forward pass (4 h at 400 Hz: 92 MB)."""
    log = _without_imu_samples(inp.log)
    solve = log if inp.stream is inp.log else _without_imu_samples(inp.stream)
    k = inp.log.imus.index(inp.imu_log)
    return replace(inp, log=log, stream=solve, imu_log=log.imus[k])


def without_samples(inp: NavInputs) -> NavInputs:
    """``inp`` once solved and its camera triggers composed, for the stages after (joining
    the solutions, the summary), which need the IMU's name and rate but none of its samples:
    every IMU series of its streams and ``imu`` emptied to no sample. Where nothing else
    holds the log (``process_file``'s own), an hour at 400 Hz frees about 100 MB before the
    outputs are composed."""
    a = inp.imu
    empty = ImuArrays(a.t[:0].copy(), a.gyro[:0].copy(), a.accel[:0].copy(), a.average)
    return replace(without_log_samples(inp), imu=empty)
