"""PX4 ULog (``.ulg``) reader, through pyulog.

What is read, and how (PX4 semantics checked against the PX4 source, v1.11-v1.15)
    IMU     ``sensor_combined``: the selected IMU at the full logged rate. ``gyro_rad`` and
            ``accelerometer_m_s2`` are the delta angle / delta velocity of one integration
            interval divided by its length (``gyro_integral_dt``, ``accelerometer_integral_dt``:
            microseconds, uint32; seconds, float, in logs before 2018) -> ``ImuKind.AVERAGE``.
            ``timestamp`` is the gyro's ``timestamp_sample`` of the last sample integrated, i.e.
            the END of the interval; the accelerometer's end is ``timestamp +
            accelerometer_timestamp_relative`` (0 in every log here; statistics in
            ``meta["imu_accel_offset_us"]``, a warning if it exceeds half an interval).
            ``vehicle_imu[k]`` (one per IMU, usually logged at ~2 Hz): delta_angle /
            delta_angle_dt and delta_velocity / delta_velocity_dt at ``timestamp_sample`` (end
            of the interval) -> AVERAGE.
    IMUs    numbered as the log numbers them: ``vehicle_imu`` multi_id k is instance k.
            ``sensor_combined`` is the IMU that ``sensor_selection`` names (matched by
            accel_device_id); it takes that instance's number and replaces its 2 Hz
            ``vehicle_imu`` series (same sensor, full rate). ``stream.imus`` lists the
            full-rate IMU first (the default for processing), then the others by instance.
    Temp.   ``vehicle_imu_status.temperature_accel`` (~1 Hz), else ``sensor_accel.temperature``,
            matched to the IMU by device id and interpolated linearly onto the IMU stamps
            (held for at most 2 s beyond the first/last reading, NaN further). A series that is
            exactly 0.0 throughout is "not simulated" (SITL writes 0) and is taken as not
            logged: a real MEMS temperature sensor never reads an unbroken exact 0.0.
    GNSS    ``vehicle_gps_position`` (the receiver EKF2 uses, first) and ``sensor_gps[k]``.
            Both field generations: legacy ``lat``/``lon`` int32 1e-7 deg, ``alt`` /
            ``alt_ellipsoid`` int32 mm; v1.14+ ``latitude_deg``/``longitude_deg`` and
            ``altitude_msl_m``/``altitude_ellipsoid_m`` doubles. Height above MSL; undulation =
            ellipsoid - MSL where the receiver gives both and they differ (equal values mean
            "not reported"). ``vel_n/e/d_m_s`` valid where ``vel_ned_valid``. Accuracies:
            ``eph``/``epv`` (m, 1 sigma), ``s_variance_m_s`` (despite its name the speed
            accuracy in m/s, as EKF2 uses it). Dual-antenna ``heading`` (rad, NaN when not
            available) -> ``yaw_deg`` 0-360. ``time_utc_usec`` -> GPS week / time of week
            (GPS = UTC + leap seconds of that date). Stamp: ``timestamp``, as EKF2 uses it,
            so that ``EKF2_GPS_DELAY`` applies to it (``timestamp_sample`` is 0 in v1.15
            logs). Fix types as PX4 numbers them (0-1 none, 2 2D, 3 3D, 4 DGPS, 5/6 RTK);
            8 (extrapolated, no measurement) -> 1.
    Params  ``EKF2_GPS_POS_*`` minus ``EKF2_IMU_POS_*`` (body FRD, m) -> lever arm;
            ``EKF2_GPS_DELAY`` (ms) -> delay (:func:`log_config`).
    Mag     ``vehicle_magnetometer[k]`` (calibrated, gauss -> uT); else ``sensor_mag[k]``
            (uncalibrated, said in a warning); else the magnetometer in old ``sensor_combined``.
    Onboard ``vehicle_attitude`` (quaternion body FRD -> NED, Hamilton, w first -> Z-Y-X Euler,
            yaw 0-360); ``vehicle_global_position`` (MSL, velocity from the
            ``vehicle_local_position`` record of the same sample) and
            ``vehicle_local_position`` (x, y, z about its reference, PX4's azimuthal-equidistant
            map projection inverted, height ref_alt - z).
    Camera  ``camera_capture`` (else ``camera_trigger``) -> CameraEvents.
    Health  ``vehicle_imu_status[k]`` (the IMU whose ``vehicle_imu`` has its accel_device_id,
            else instance k): accelerometer and gyro clipping per axis and the error counts,
            cumulative counters counted while the log recorded -> ``stream.imu_health`` and
            ``meta["imu_counters"]`` (the IMU choice). Its vibration metric is not read (not
            ArduPilot's VIBE; see :func:`_imu_health`).
    Frames  PX4 is body FRD and world NED already: no conversion.
    Time    ``timestamp_sample`` where a topic has it (and it is non-zero), else ``timestamp``:
            the boot clock in microseconds (SITL: the simulation clock, which can be epoch us).

Bad input: a missing file, a wrong magic or a header pyulog cannot parse raise
:class:`LogReadError` naming the file. A file cut mid-message, corrupt data pyulog skipped,
dropped or unordered samples, and topics lacking fields give partial data with a warning
(``warnings.warn`` and ``stream.warnings``). Every exception from pyulog is re-wrapped.

Writing: pyulog cannot write ULog; :func:`ulog_bytes` writes the format itself (version 1,
packed little-endian messages, as PX4's logger does) and :func:`write_ulog` a stream as the
PX4 topics this reader reads (for the simulator's cross-format round trip).
"""

from __future__ import annotations

import contextlib
import io
import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import LogReadError
from ..jit import njit
from ..time import gps_minus_utc_s, utc_us_to_gps
from ..types import (
    AttitudeRef,
    BaroData,
    CameraEvents,
    Gap,
    GnssData,
    HeightDatum,
    ImuData,
    ImuHealth,
    ImuKind,
    LogStream,
    MagData,
    PositionRef,
    find_gaps,
)
from .common import (
    Notes,
    counter_rise,
    finish_stream,
    finite_rows,
    gnss_log_config,
    order_by_time,
    quat_to_euler_deg,
)

FORMAT_NAME = "px4-ulog"


ULOG_MAGIC = b"ULog\x01\x12\x35"


HEADER_LEN = 16  # magic (7), version (1), timestamp (8)


RELATIVE_TIMESTAMP_INVALID = 2**31 - 1


GAUSS_TO_UT = 100.0


SITL_HW = "PX4_SITL"


PX4_EARTH_RADIUS_M = 6371000.0  # CONSTANTS_RADIUS_OF_EARTH, PX4's map projection sphere


TEMP_HOLD_US = 2_000_000


# The topics read (pyulog parses nothing else, which keeps big logs fast).
TOPICS = (
    "sensor_combined", "vehicle_imu", "vehicle_imu_status", "sensor_accel", "sensor_selection",
    "vehicle_gps_position", "sensor_gps", "vehicle_magnetometer", "sensor_mag",
    "vehicle_attitude", "vehicle_global_position", "vehicle_local_position", "camera_capture",
    "camera_trigger", "vehicle_air_data", "sensor_baro",
)  # fmt: skip


_ULOG_TYPES = np.zeros(256, np.bool_)


for _c in b"BFIMPQADRLCSO":
    _ULOG_TYPES[_c] = True


_MAV_TYPE_VEHICLE = {
    1: "plane", 2: "copter", 3: "copter", 4: "helicopter", 7: "blimp", 10: "rover",
    11: "boat", 12: "sub", 13: "copter", 14: "copter", 15: "copter", 19: "vtol", 20: "vtol",
    21: "vtol", 22: "vtol", 23: "vtol", 29: "copter",
}  # fmt: skip


@njit
def _walk(buf: np.ndarray, start: int, types: np.ndarray):
    """Step over ULog messages (uint16 size, uint8 type, body) from ``start``.

    Returns (messages walked, offset reached, status): status 0 clean end of file, 1 an
    unknown message type at the offset (corruption), 2 a message cut by the end of the file.
    """
    n = buf.size
    i = start
    k = 0
    while i < n:
        if i + 3 > n:
            return k, i, 2
        size = int(buf[i]) | (int(buf[i + 1]) << 8)
        if not types[buf[i + 2]]:
            return k, i, 1
        if i + 3 + size > n:
            return k, i, 2
        i += 3 + size
        k += 1
    return k, i, 0


def sniff(path: str | Path, head: bytes) -> bool:
    """True if the file starts with the ULog magic."""
    return head.startswith(ULOG_MAGIC)


class _SeekSafeBytes(io.BytesIO):
    """The file object pyulog reads from. For a message of unknown type pyulog seeks back by
    the body size it asked for; after a short read at the end of the file that lands before
    where it started, and pyulog loops forever (a damaged definitions section near the end of
    a cut file). Here a relative seek back right after a short read is shortened by what the
    read did not return, which is where pyulog meant to go."""

    _short = 0

    def read(self, n: int | None = -1) -> bytes:
        data = super().read(n)
        self._short = n - len(data) if n is not None and n >= 0 else 0
        return data

    def seek(self, offset: int, whence: int = 0) -> int:
        if whence == 1 and offset < 0 and self._short:
            offset += self._short
        self._short = 0
        return super().seek(offset, whence)


_ULOG_BASE_TYPES = frozenset((
    "int8_t", "uint8_t", "int16_t", "uint16_t", "int32_t", "uint32_t", "int64_t", "uint64_t",
    "float", "double", "bool", "char",
))  # fmt: skip


def check_formats(path: Path, buf: bytes) -> int:
    """Refuse a ULog whose format definitions nest too deeply or fan out too widely, before
    pyulog expands them (it expands every format, wanted or not: 139 crafted bytes took
    minutes and gigabytes). Parses the definitions section (the ``F`` messages up to the
    first ``A``/``L``/``C`` message) itself; returns the number of formats."""
    from ..limits import LimitError, max_ulog_depth, max_ulog_fields

    formats: dict[str, list[tuple[str, int]]] = {}
    i, n = HEADER_LEN, len(buf)
    while i + 3 <= n:
        size = buf[i] | (buf[i + 1] << 8)
        t = buf[i + 2]
        if t in b"ALC" or i + 3 + size > n:
            break
        if t == ord("F"):
            text = buf[i + 3 : i + 3 + size].split(b"\0", 1)[0].decode("utf-8", "replace")
            name, _, body = text.partition(":")
            fields = []
            for f in body.split(";"):
                typ = f.strip().split(" ", 1)[0]
                count = 1
                if "[" in typ and typ.endswith("]"):
                    typ, _, num = typ[:-1].partition("[")
                    count = int(num) if num.isdigit() else 1
                if typ:
                    fields.append((typ, count))
            formats[name] = fields
        i += 3 + size
    depth_max, fields_max = max_ulog_depth(), max_ulog_fields()
    memo: dict[str, tuple[int, int]] = {}

    def expand(name: str, depth: int) -> tuple[int, int]:
        """(flattened field count, nesting depth) of a format."""
        if depth > depth_max:
            raise LimitError(
                f"ULog format {name!r} nests more than {depth_max} levels deep "
                "(limit SINSNAV_MAX_ULOG_DEPTH): refused",
                path,
            )
        if name in memo:
            return memo[name]
        memo[name] = (fields_max + 1, depth_max + 1)  # a cycle: refused below
        total, deep = 0, 1
        for typ, count in formats[name]:
            if typ in formats and typ not in _ULOG_BASE_TYPES:
                f, d = expand(typ, depth + 1)
                total += count * f
                deep = max(deep, d + 1)
            else:
                total += count
            if total > fields_max or deep > depth_max:
                raise LimitError(
                    f"ULog format {name!r} expands to more than {fields_max} fields or "
                    f"{depth_max} levels of nested types (limits SINSNAV_MAX_ULOG_FIELDS, "
                    "SINSNAV_MAX_ULOG_DEPTH): refused",
                    path,
                )
        memo[name] = (total, deep)
        return memo[name]

    for name in formats:
        expand(name, 1)
    return len(formats)


def _parse(path: Path, buf: bytes, notes: Notes):
    from pyulog import ULog

    check_formats(path, buf)

    out = io.StringIO()
    try:
        with contextlib.redirect_stdout(out), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ulog = ULog(_SeekSafeBytes(buf), list(TOPICS))
    except Exception as err:  # pyulog raises many types on damaged input
        raise LogReadError(f"cannot parse the ULog: {type(err).__name__}: {err}", path) from err
    said = [s.strip() for s in out.getvalue().splitlines() if s.strip()]
    for line in list(dict.fromkeys(said))[:5]:
        notes.add(f"pyulog: {line}")
    return ulog


def read(path: str | Path, imu: int | None = None, **options: Any) -> LogStream:
    """Read a PX4 ULog into the common stream (see the module docstring for what and how).

    ``imu``, if given, must name an IMU instance of the log (MissingDataError otherwise).
    Other options are accepted and ignored (the registry passes the same options to every
    reader).
    """
    from ..files import check_regular

    p = Path(path)
    if p.is_dir():
        raise LogReadError("is a folder, not a ULog file", p)
    check_regular(p, LogReadError, "log file")
    try:
        buf = p.read_bytes()
    except FileNotFoundError:
        raise LogReadError("no such file", p) from None
    except OSError as err:
        raise LogReadError(f"cannot read: {err.strerror or err}", p) from err
    if not buf:
        raise LogReadError("the file is empty", p)
    if not buf.startswith(ULOG_MAGIC):
        raise LogReadError(
            f"not a PX4 ULog (the file starts with {buf[:7]!r}, not the ULog magic)", p
        )
    if len(buf) < HEADER_LEN:
        raise LogReadError(f"too short for a ULog header ({len(buf)} bytes)", p)
    notes = Notes(p)
    ulog = _parse(p, buf, notes)
    try:
        return _build(p, buf, ulog, notes, imu)
    except LogReadError:
        raise
    except (
        ValueError,
        TypeError,
        KeyError,
        IndexError,
        OverflowError,
        FloatingPointError,
        ZeroDivisionError,
        AttributeError,
        MemoryError,
    ) as err:
        # a damaged file pyulog accepted: fields of the wrong type or shape
        raise LogReadError(f"the ULog holds damaged data ({type(err).__name__}: {err})", p) from err


class _Topics:
    """The parsed topics: (name, multi_id) -> {field: array}."""

    def __init__(self, ulog) -> None:
        self.d: dict[tuple[str, int], dict[str, np.ndarray]] = {}
        for ds in ulog.data_list:
            data = ds.data
            if "timestamp" in data and len(data["timestamp"]):
                self.d[(ds.name, int(ds.multi_id))] = data

    def get(self, name: str, k: int = 0) -> dict[str, np.ndarray] | None:
        return self.d.get((name, k))

    def instances(self, name: str) -> list[int]:
        return sorted(k for n, k in self.d if n == name)

    def counts(self) -> dict[str, int]:
        return {f"{n}[{k}]": int(v["timestamp"].size) for (n, k), v in sorted(self.d.items())}


def _f(d: dict[str, np.ndarray], name: str) -> np.ndarray | None:
    v = d.get(name)
    return None if v is None else np.asarray(v)


def _vec(d: dict[str, np.ndarray], names: tuple[str, str, str]) -> np.ndarray | None:
    cols = [_f(d, n) for n in names]
    if any(c is None for c in cols):
        return None
    return np.column_stack([np.asarray(c, np.float64) for c in cols])


def _stamp(d: dict[str, np.ndarray], sample: bool = True) -> np.ndarray:
    """Sample stamps: ``timestamp_sample`` where present and non-zero, else ``timestamp``."""
    t = np.asarray(d["timestamp"]).astype(np.int64)
    if sample and "timestamp_sample" in d:
        ts = np.asarray(d["timestamp_sample"]).astype(np.int64)
        t = np.where(ts > 0, ts, t)
    return t


def _mode(a: np.ndarray | None) -> int | None:
    if a is None or not a.size:
        return None
    vals, counts = np.unique(np.asarray(a).astype(np.int64), return_counts=True)
    return int(vals[np.argmax(counts)])


def _temperature_sources(tp: _Topics, sitl: bool, notes: Notes) -> dict[Any, tuple]:
    """device id (or ("instance", k) where ids are not logged) -> (t_us, temp_c, topic)."""
    out: dict[Any, tuple] = {}
    for topic, field, dev_field in (
        ("vehicle_imu_status", "temperature_accel", "accel_device_id"),
        ("sensor_accel", "temperature", "device_id"),
    ):
        for k in tp.instances(topic):
            d = tp.get(topic, k)
            assert d is not None
            temp = _f(d, field)
            if temp is None:
                continue
            temp = temp.astype(np.float64)
            t = _stamp(d)
            ok = np.isfinite(temp)
            if ok.any() and np.all(temp[ok] == 0.0):
                notes.add(
                    f"{topic}[{k}].{field} reads exactly 0 throughout"
                    f"{' (SITL)' if sitl else ''}: taken as not logged"
                )
                continue
            if not ok.any():
                continue
            dev = _mode(_f(d, dev_field))
            key = dev if dev else ("instance", k)
            if key not in out:
                out[key] = (t[ok], temp[ok], f"{topic}[{k}].{field}")
    return out


def _interp_temp(t: np.ndarray, src: tuple | None) -> tuple[np.ndarray | None, str | None]:
    if src is None:
        return None, None
    ts, temp, name = src
    o = np.argsort(ts, kind="stable")
    ts, temp = ts[o].astype(np.float64), temp[o]
    out = np.interp(t.astype(np.float64), ts, temp)
    far = (t < ts[0] - TEMP_HOLD_US) | (t > ts[-1] + TEMP_HOLD_US)
    out[far] = np.nan
    return out, name


def _imu_series(t, gyro, accel, kind, temp, inst, name, path, notes) -> ImuData | None:
    ok = finite_rows(gyro, accel)
    if not ok.all():
        notes.add(f"{name}: dropped {int((~ok).sum())} samples with non-finite values")
    idx = np.flatnonzero(ok)
    idx = idx[order_by_time(t[idx], name, notes, glitches=True)]
    if not idx.size:
        return None
    return ImuData(
        time_us=t[idx],
        gyro=gyro[idx],
        accel=accel[idx],
        kind=kind,
        temperature_c=None if temp is None else temp[idx],
        instance=inst,
        name=name,
        source=str(path),
    )


def _build_imus(
    tp: _Topics, path: Path, notes: Notes, sitl: bool, meta: dict
) -> tuple[ImuData, ...]:
    temps = _temperature_sources(tp, sitl, notes)
    vimu: dict[int, dict[str, np.ndarray]] = {}
    for k in tp.instances("vehicle_imu"):
        vimu[k] = tp.get("vehicle_imu", k)  # type: ignore[assignment]
    vdev = {k: _mode(_f(d, "accel_device_id")) for k, d in vimu.items()}

    def temp_for(t: np.ndarray, dev: int | None, k: int):
        src = temps.get(dev) if dev else None
        if src is None:
            src = temps.get(("instance", k))
        return _interp_temp(t, src)

    out: list[ImuData] = []
    temp_src: dict[str, str | None] = {}
    replaced: int | None = None  # the vehicle_imu instance sensor_combined stands for
    sc = tp.get("sensor_combined")
    if sc is not None:
        got = _sensor_combined(sc, tp, vimu, vdev, temp_for, path, notes, meta)
        if got is not None:
            d, temp_src["sensor_combined"], replaced = got
            out.append(d)
            if replaced is not None:
                meta["replaced_by_sensor_combined"] = f"vehicle_imu[{replaced}]"
    for k, v in sorted(vimu.items()):
        if k == replaced:
            continue
        got_v = _vehicle_imu(k, v, lambda t, k=k: temp_for(t, vdev.get(k), k), path, notes)
        if got_v is not None:
            out.append(got_v[0])
            temp_src[f"vehicle_imu[{k}]"] = got_v[1]
    meta["imu_temperature_from"] = temp_src
    return tuple(out)


def _sensor_combined(
    sc, tp: _Topics, vimu: dict, vdev: dict, temp_for, path: Path, notes: Notes, meta: dict
) -> tuple[ImuData, str | None, int | None] | None:
    """``sensor_combined`` as an IMU: (the series, its temperature's source, the vehicle_imu
    instance it stands for or None), or None where it cannot be used."""
    gyro = _vec(sc, ("gyro_rad[0]", "gyro_rad[1]", "gyro_rad[2]"))
    acc = _vec(sc, ("accelerometer_m_s2[0]", "accelerometer_m_s2[1]", "accelerometer_m_s2[2]"))
    if gyro is None or acc is None:
        notes.add("sensor_combined lacks gyro_rad or accelerometer_m_s2: not used")
        return None
    t = _stamp(sc, sample=False)
    sel_dev = _selected_device(tp, notes)
    # the instance number: the vehicle_imu of the selected device, which it replaces
    replaced = None
    match = [k for k, dev in vdev.items() if sel_dev is not None and dev == sel_dev]
    if match:
        sc_inst = replaced = match[0]
    elif not vimu:
        sc_inst = 0
    elif sel_dev is None and 0 in vimu:
        sc_inst = replaced = 0
        notes.add("no sensor_selection: sensor_combined taken as IMU instance 0")
    else:
        sc_inst = max(vimu) + 1
        notes.add(
            f"sensor_combined's IMU (device {sel_dev}) is none of the "
            f"vehicle_imu instances: numbered {sc_inst}"
        )
    _sensor_combined_timing(sc, t, notes, meta)
    temp, tname = temp_for(t, sel_dev, sc_inst)
    d = _imu_series(t, gyro, acc, ImuKind.AVERAGE, temp, sc_inst, "sensor_combined", path, notes)
    return None if d is None else (d, tname, replaced)


def _selected_device(tp: _Topics, notes: Notes) -> int | None:
    """The accelerometer device of ``sensor_selection`` (its first), noting a switch."""
    sel = tp.get("sensor_selection")
    if sel is None or _f(sel, "accel_device_id") is None:
        return None
    ids = np.asarray(sel["accel_device_id"]).astype(np.int64)
    if np.unique(ids).size > 1:
        ts = _stamp(sel)
        first = int(ts[np.flatnonzero(ids != ids[0])[0]])
        notes.add(
            f"sensor_selection switches IMU at t={first * 1e-6:.3f} s: "
            "sensor_combined mixes IMUs from there on (biases jump)"
        )
    return int(ids[0])


def _sensor_combined_timing(sc, t: np.ndarray, notes: Notes, meta: dict) -> None:
    """The accelerometer's stamp offset from the gyro's and the integration interval, into
    the metadata (an offset over half an interval noted)."""
    rel = _f(sc, "accelerometer_timestamp_relative")
    if rel is not None:
        r = rel.astype(np.int64)
        r = r[r != RELATIVE_TIMESTAMP_INVALID]
        if r.size:
            meta["imu_accel_offset_us"] = {
                "median": float(np.median(r)),
                "max_abs": float(np.abs(r).max()),
            }
            if t.size > 1 and np.abs(np.median(r)) > 0.5 * np.median(np.diff(t)):
                notes.add(
                    f"sensor_combined: accelerometer stamps are "
                    f"{np.median(r):.0f} us from the gyro's (median): more than "
                    "half an interval; both taken at the gyro stamp"
                )
    idt = _f(sc, "gyro_integral_dt")
    if idt is not None and idt.size:
        # uint32 us since 2018; float seconds in older logs
        dt_us = idt.astype(np.float64) * (1e6 if idt.dtype.kind == "f" else 1.0)
        meta["imu_integral_dt_us"] = float(np.median(dt_us))


def _vehicle_imu(
    k: int, d: dict, temp_at, path: Path, notes: Notes
) -> tuple[ImuData, str | None] | None:
    """One ``vehicle_imu`` instance (delta angles and velocities over their intervals) as an
    IMU, and its temperature's source; None where it cannot be used."""
    da = _vec(d, ("delta_angle[0]", "delta_angle[1]", "delta_angle[2]"))
    dv = _vec(d, ("delta_velocity[0]", "delta_velocity[1]", "delta_velocity[2]"))
    dta, dtv = _f(d, "delta_angle_dt"), _f(d, "delta_velocity_dt")
    if da is None or dv is None or dta is None or dtv is None:
        notes.add(f"vehicle_imu[{k}] lacks delta angle/velocity fields: not used")
        return None
    dta = dta.astype(np.float64) * 1e-6
    dtv = dtv.astype(np.float64) * 1e-6
    good = (dta > 0) & (dtv > 0)
    if not good.all():
        notes.add(f"vehicle_imu[{k}]: dropped {int((~good).sum())} samples with zero dt")
    with np.errstate(divide="ignore", invalid="ignore"):
        gyro = da / dta[:, None]
        acc = dv / dtv[:, None]
    t = _stamp(d)
    gi = np.flatnonzero(good)
    temp, tname = temp_at(t[gi])
    s = _imu_series(
        t[gi], gyro[gi], acc[gi], ImuKind.AVERAGE, temp, k, f"vehicle_imu[{k}]", path, notes
    )
    return None if s is None else (s, tname)


def _pos_fields(d: dict[str, np.ndarray]) -> tuple[Any, ...] | None:
    """(lat_deg, lon_deg, alt_msl_m, alt_ellipsoid_m or None, generation) of a GPS record."""
    if "latitude_deg" in d and "longitude_deg" in d and "altitude_msl_m" in d:
        ell = _f(d, "altitude_ellipsoid_m")
        return (
            d["latitude_deg"].astype(np.float64),
            d["longitude_deg"].astype(np.float64),
            d["altitude_msl_m"].astype(np.float64),
            None if ell is None else ell.astype(np.float64),
            "v1.14+ (latitude_deg, altitude_msl_m)",
        )
    if "lat" in d and "lon" in d and "alt" in d:

        def deg(a):
            return a.astype(np.float64) * (1e-7 if a.dtype.kind in "iu" else 1.0)

        def met(a):
            return a.astype(np.float64) * (1e-3 if a.dtype.kind in "iu" else 1.0)

        ell = _f(d, "alt_ellipsoid")
        return (
            deg(d["lat"]),
            deg(d["lon"]),
            met(d["alt"]),
            None if ell is None else met(ell),
            "legacy (lat/lon 1e-7 deg, alt mm)",
        )
    return None


def _gnss_series(
    d: dict[str, np.ndarray], name: str, inst: int, path: Path, notes: Notes
) -> tuple[GnssData | None, str | None]:
    pos = _pos_fields(d)
    if pos is None or "fix_type" not in d:
        notes.add(f"{name} lacks position or fix fields: not used")
        return None, None
    lat, lon, alt, ell, gen = pos
    t = _stamp(d, sample=False)
    n = t.size
    fix = d["fix_type"].astype(np.int64)
    fix = np.where((fix == 8) | (fix < 0) | (fix > 8), 1, fix)
    bad = (fix >= 3) & ~(np.isfinite(lat) & np.isfinite(lon) & np.isfinite(alt))
    if bad.any():
        notes.add(f"{name}: {int(bad.sum())} fixes with non-finite position taken as no fix")
        fix = np.where(bad, 1, fix)
    vel = _vec(d, ("vel_n_m_s", "vel_e_m_s", "vel_d_m_s"))
    if vel is None:
        vel = np.full((n, 3), np.nan)
        vvalid = np.zeros(n, bool)
    else:
        vf = _f(d, "vel_ned_valid")
        vvalid = np.ones(n, bool) if vf is None else vf.astype(bool)
        vvalid &= (fix >= 3) & np.isfinite(vel).all(axis=1)

    def acc(field: str) -> np.ndarray | None:
        a = _f(d, field)
        if a is None:
            return None
        a = a.astype(np.float64)
        return np.where(np.isfinite(a) & (a > 0), a, np.nan)

    und = None
    if ell is not None:
        u = ell - alt
        und = np.where(np.isfinite(u) & (u != 0.0) & (ell != 0.0), u, np.nan)
    yaw = None
    h = _f(d, "heading")
    if h is not None:
        h = h.astype(np.float64)
        yaw = np.where(np.isfinite(h), np.mod(np.degrees(h), 360.0), np.nan)
    week = tow = None
    tu = _f(d, "time_utc_usec")
    if tu is not None:
        week, tow = utc_us_to_gps(tu.astype(np.int64))
    sats = _f(d, "satellites_used")
    idx = order_by_time(t, name, notes, glitches=True)

    def sel(a):
        return None if a is None else a[idx]

    g = GnssData(
        time_us=t[idx],
        lat_deg=lat[idx],
        lon_deg=lon[idx],
        height_m=alt[idx],
        vel_ned=vel[idx],
        vel_valid=vvalid[idx],
        fix_type=fix[idx],
        num_sats=sel(None if sats is None else sats.astype(np.int64)),
        height_datum=HeightDatum.MSL,
        undulation_m=sel(und),
        h_acc_m=sel(acc("eph")),
        v_acc_m=sel(acc("epv")),
        s_acc_mps=sel(acc("s_variance_m_s")),
        yaw_deg=sel(yaw),
        gps_week=sel(week),
        gps_tow_ms=sel(tow),
        instance=inst,
        name=name,
        source=str(path),
    )
    return g, gen


def _build_gnss(tp: _Topics, path: Path, notes: Notes, meta: dict) -> tuple[GnssData, ...]:
    out = []
    gens: dict[str, str] = {}
    for topic in ("vehicle_gps_position", "sensor_gps"):
        for k in tp.instances(topic):
            d = tp.get(topic, k)
            assert d is not None
            name = topic if topic == "vehicle_gps_position" and k == 0 else f"{topic}[{k}]"
            g, gen = _gnss_series(d, name, k, path, notes)
            if g is not None and len(g):
                out.append(g)
                gens[name] = gen or ""
    meta["gnss_fields"] = gens
    return tuple(out)


def _vectors(tp: _Topics, topic: str, fields: tuple[str, str, str]) -> list[tuple]:
    """(stamps, (n, 3) values, instance, name) of each instance of a topic with the fields."""
    out = []
    for k in tp.instances(topic):
        d = tp.get(topic, k)
        assert d is not None
        v = _vec(d, fields)
        if v is not None:
            out.append((_stamp(d), v, k, f"{topic}[{k}]"))
    return out


def _build_mags(tp: _Topics, path: Path, notes: Notes) -> tuple[MagData, ...]:
    out = _vectors(
        tp,
        "vehicle_magnetometer",
        ("magnetometer_ga[0]", "magnetometer_ga[1]", "magnetometer_ga[2]"),
    )
    if not out:
        out = _vectors(tp, "sensor_mag", ("x", "y", "z"))
        for _, _, _, name in out:
            notes.add(f"{name}: magnetometer without calibration (no vehicle_magnetometer logged)")
    if not out:
        sc = tp.get("sensor_combined")
        if sc is not None:
            v = _vec(sc, ("magnetometer_ga[0]", "magnetometer_ga[1]", "magnetometer_ga[2]"))
            rel = _f(sc, "magnetometer_timestamp_relative")
            if v is not None and rel is not None:
                r = rel.astype(np.int64)
                ok = r != RELATIVE_TIMESTAMP_INVALID
                t = _stamp(sc, sample=False)[ok] + r[ok]
                out.append((t, v[ok], 0, "sensor_combined.magnetometer"))
    mags = []
    for t, v, k, name in out:
        ok = np.isfinite(v).all(axis=1)
        idx = np.flatnonzero(ok)
        # sensor_combined repeats a magnetometer sample until the next: same stamp, dropped
        # silently; other topics say so
        quiet = Notes(path) if name.startswith("sensor_combined") else notes
        idx = idx[order_by_time(t[idx], name, quiet, glitches=True)]
        if idx.size:
            mags.append(
                MagData(
                    time_us=t[idx],
                    field_ut=v[idx] * GAUSS_TO_UT,
                    instance=k,
                    name=name,
                    source=str(path),
                )
            )
    return tuple(mags)


def _isa_alt(p_pa: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return 44330.77 * (1.0 - np.power(p_pa / 101325.0, 0.190263))


def _build_baros(tp: _Topics, path: Path, notes: Notes) -> tuple[BaroData, ...]:
    items = []
    d = tp.get("vehicle_air_data")
    if d is not None and "baro_alt_meter" in d:
        items.append(
            (
                _stamp(d),
                d["baro_alt_meter"].astype(np.float64),
                _f(d, "baro_pressure_pa"),
                _f(d, "baro_temp_celcius"),
                0,
                "vehicle_air_data",
            )
        )
    else:
        for k in tp.instances("sensor_baro"):
            d = tp.get("sensor_baro", k)
            assert d is not None
            p = _f(d, "pressure")
            if p is None:
                continue
            p = p.astype(np.float64)
            if np.nanmedian(p) < 2000.0:  # millibar in logs before 2020
                p = p * 100.0
            alt = _f(d, "altitude")
            alt = _isa_alt(p) if alt is None else alt.astype(np.float64)
            items.append((_stamp(d), alt, p, _f(d, "temperature"), k, f"sensor_baro[{k}]"))
    out = []
    for t, alt, p, temp, k, name in items:
        idx = order_by_time(t, name, notes, glitches=True)
        out.append(
            BaroData(
                time_us=t[idx],
                alt_m=alt[idx],
                pressure_pa=None if p is None else np.asarray(p, float)[idx],
                temperature_c=None if temp is None else np.asarray(temp, float)[idx],
                instance=k,
                name=name,
                source=str(path),
            )
        )
    return tuple(out)


def _quat(d: dict[str, np.ndarray], prefix: str = "q") -> np.ndarray | None:
    return _vec4(d, tuple(f"{prefix}[{i}]" for i in range(4)))


def _vec4(d, names) -> np.ndarray | None:
    cols = [_f(d, n) for n in names]
    if any(c is None for c in cols):
        return None
    return np.column_stack([np.asarray(c, np.float64) for c in cols])


def _valid_quat(q: np.ndarray) -> np.ndarray:
    nrm = np.linalg.norm(q, axis=1)
    return np.isfinite(q).all(axis=1) & (np.abs(nrm - 1.0) < 0.01)


def _build_attitude(tp: _Topics, path: Path, notes: Notes, meta: dict) -> tuple[AttitudeRef, ...]:
    d = tp.get("vehicle_attitude")
    if d is None:
        return ()
    q = _quat(d)
    if q is None:
        notes.add("vehicle_attitude lacks q[0..3]: not used")
        return ()
    t = _stamp(d)
    idx = np.flatnonzero(_valid_quat(q))
    idx = idx[order_by_time(t[idx], "vehicle_attitude", notes, glitches=True)]
    if not idx.size:
        return ()
    meta["attitude_resets"] = _say_resets(d, t, notes)
    r, p, y = quat_to_euler_deg(q[idx])
    return (
        AttitudeRef(
            time_us=t[idx],
            roll_deg=r,
            pitch_deg=p,
            yaw_deg=y,
            name="vehicle_attitude",
            source=str(path),
        ),
    )


def _say_resets(d: dict[str, np.ndarray], t: np.ndarray, notes: Notes) -> list[tuple[int, float]]:
    """The onboard estimator's attitude resets (``quat_reset_counter`` steps) as (time us,
    yaw change deg of ``delta_q_reset``): an onboard heading taken before a reset is off by
    it. The first five are said in the notes."""
    c = _f(d, "quat_reset_counter")
    dq = _quat(d, "delta_q_reset")
    out: list[tuple[int, float]] = []
    if c is None or dq is None or c.size < 2:
        return out
    steps = np.flatnonzero(np.diff(c.astype(np.int64)) != 0) + 1
    for i in steps.tolist():
        if not _valid_quat(dq[i : i + 1])[0]:
            continue
        dyaw = float(quat_to_euler_deg(dq[i : i + 1])[2][0])
        dyaw = (dyaw + 180.0) % 360.0 - 180.0
        out.append((int(t[i]), round(dyaw, 3)))
        if abs(dyaw) >= 0.1 and len(out) <= 5:
            notes.add(
                f"vehicle_attitude: the onboard estimator reset its yaw by {dyaw:.1f} deg "
                f"at t={t[i] * 1e-6:.3f} s (an onboard heading before it is off by that)"
            )
    return out


def _reproject(x, y, lat0_deg, lon0_deg):
    """PX4 MapProjection::reproject (azimuthal equidistant on a 6371 km sphere): local x
    (north), y (east) in metres about (lat0, lon0) -> (lat_deg, lon_deg)."""
    lat0 = np.radians(lat0_deg)
    lon0 = np.radians(lon0_deg)
    xr = x / PX4_EARTH_RADIUS_M
    yr = y / PX4_EARTH_RADIUS_M
    c = np.hypot(xr, yr)
    sc, cc = np.sin(c), np.cos(c)
    s0, c0 = np.sin(lat0), np.cos(lat0)
    with np.errstate(invalid="ignore", divide="ignore"):
        lat = np.where(
            c > 0, np.arcsin(np.clip(cc * s0 + np.where(c > 0, xr * sc * c0 / c, 0.0), -1, 1)), lat0
        )
        lon = np.where(c > 0, lon0 + np.arctan2(yr * sc, c * c0 * cc - xr * s0 * sc), lon0)
    return np.degrees(lat), np.degrees(lon)


def _build_position(tp: _Topics, path: Path, notes: Notes) -> tuple[PositionRef, ...]:
    out = []
    lp = tp.get("vehicle_local_position")
    lp_t = _stamp(lp) if lp is not None else None
    lp_v = _vec(lp, ("vx", "vy", "vz")) if lp is not None else None
    gp = tp.get("vehicle_global_position")
    if gp is not None and all(k in gp for k in ("lat", "lon", "alt")):
        t = _stamp(gp)
        lat = gp["lat"].astype(np.float64) * (1e-7 if gp["lat"].dtype.kind in "iu" else 1.0)
        lon = gp["lon"].astype(np.float64) * (1e-7 if gp["lon"].dtype.kind in "iu" else 1.0)
        alt = gp["alt"].astype(np.float64)
        ok = np.isfinite(lat) & np.isfinite(lon) & ~((lat == 0) & (lon == 0))
        idx = np.flatnonzero(ok)
        idx = idx[order_by_time(t[idx], "vehicle_global_position", notes, glitches=True)]
        vel = None
        if lp_t is not None and lp_v is not None and idx.size:
            o = np.argsort(lp_t, kind="stable")
            j = np.clip(np.searchsorted(lp_t[o], t[idx]), 0, lp_t.size - 1)
            same = lp_t[o][j] == t[idx]
            vel = np.full((idx.size, 3), np.nan)
            vel[same] = lp_v[o][j[same]]
        if idx.size:
            out.append(
                PositionRef(
                    time_us=t[idx],
                    lat_deg=lat[idx],
                    lon_deg=lon[idx],
                    height_m=alt[idx],
                    vel_ned=vel,
                    height_datum=HeightDatum.MSL,
                    name="vehicle_global_position",
                    source=str(path),
                )
            )
    if lp is not None and all(k in lp for k in ("x", "y", "z", "ref_lat", "ref_lon", "ref_alt")):
        ref_lat = lp["ref_lat"].astype(np.float64)
        ref_lon = lp["ref_lon"].astype(np.float64)
        ok = np.isfinite(ref_lat) & np.isfinite(ref_lon) & ~((ref_lat == 0) & (ref_lon == 0))
        for flag in ("xy_global", "z_global", "xy_valid", "z_valid"):
            if flag in lp:
                ok &= lp[flag].astype(bool)
        if "ref_timestamp" in lp:
            ok &= lp["ref_timestamp"].astype(np.int64) > 0
        x, y, z = (lp[k].astype(np.float64) for k in ("x", "y", "z"))
        ok &= np.isfinite(x) & np.isfinite(y) & np.isfinite(z)
        idx = np.flatnonzero(ok)
        assert lp_t is not None
        idx = idx[order_by_time(lp_t[idx], "vehicle_local_position", notes, glitches=True)]
        if idx.size:
            lat, lon = _reproject(x[idx], y[idx], ref_lat[idx], ref_lon[idx])
            h = lp["ref_alt"].astype(np.float64)[idx] - z[idx]
            vel = None
            if lp_v is not None:
                vel = lp_v[idx].copy()
                for flag in ("v_xy_valid", "v_z_valid"):
                    if flag in lp:
                        vel[~lp[flag].astype(bool)[idx]] = np.nan
            out.append(
                PositionRef(
                    time_us=lp_t[idx],
                    lat_deg=lat,
                    lon_deg=lon,
                    height_m=h,
                    vel_ned=vel,
                    height_datum=HeightDatum.MSL,
                    name="vehicle_local_position",
                    source=str(path),
                )
            )
    return tuple(out)


def _build_camera(tp: _Topics, path: Path, notes: Notes) -> CameraEvents | None:
    for topic in ("camera_capture", "camera_trigger"):
        d = tp.get(topic)
        if d is None or "seq" not in d:
            continue
        t = _stamp(d, sample=False)
        idx = order_by_time(t, topic, notes, glitches=True)
        kw: dict[str, Any] = {}
        if topic == "camera_capture":
            for k in ("lat", "lon"):
                if k in d:
                    kw[f"{k}_deg"] = d[k].astype(np.float64)[idx]
            if "alt" in d:
                kw["alt_m"] = d["alt"].astype(np.float64)[idx]
            q = _quat(d)
            if q is not None:
                q = q[idx]
                ok = _valid_quat(q)
                rpy = np.full((idx.size, 3), np.nan)
                if ok.any():
                    rpy[ok] = np.column_stack(quat_to_euler_deg(q[ok]))
                kw.update(roll_deg=rpy[:, 0], pitch_deg=rpy[:, 1], yaw_deg=rpy[:, 2])
        return CameraEvents(
            time_us=t[idx], seq=d["seq"].astype(np.int64)[idx], name=topic, source=str(path), **kw
        )
    return None


def _params(ulog) -> dict[str, float]:
    params: dict[str, float] = {}
    for k, v in dict(ulog.initial_parameters).items():
        try:
            params[str(k)] = float(v)
        except (TypeError, ValueError):
            continue
    for _t, k, v in sorted(ulog.changed_parameters, key=lambda r: r[0]):
        try:
            params[str(k)] = float(v)
        except (TypeError, ValueError):
            continue
    return params


def _firmware(info: dict[str, Any]) -> str:
    rel = info.get("ver_sw_release")
    sysname = str(info.get("sys_name") or "PX4")
    if isinstance(rel, (int, np.integer)) and int(rel) > 0:
        r = int(rel)
        major, minor, patch, typ = (r >> 24) & 0xFF, (r >> 16) & 0xFF, (r >> 8) & 0xFF, r & 0xFF
        kind = (
            ""
            if typ == 255
            else "-rc"
            if typ >= 192
            else "-beta"
            if typ >= 128
            else "-alpha"
            if typ >= 64
            else "-dev"
        )
        return f"{sysname} v{major}.{minor}.{patch}{kind}"
    sw = info.get("ver_sw")
    return f"{sysname} {str(sw)[:8]}" if sw else sysname


def _imu_health(tp: _Topics) -> tuple[ImuHealth, dict[int, dict[str, int]]]:
    """The IMU health counters of ``vehicle_imu_status[k]`` (IMU instance k, as
    ``vehicle_imu[k]``), counted while the log recorded (they are cumulative): accelerometer
    and gyro clipping (per axis, summed) and error counts. As the report shows them (``clip``:
    accelerometer plus gyro clipping), and per instance for the IMU choice (the DataFlash
    reader's keys, with ``gyro_clips`` added). PX4's ``accel_vibration_metric`` is not read
    into the vibration series: it is a different metric from ArduPilot's VIBE (a filtered
    sample-to-sample difference, not a standard deviation), and the report's vibration
    thresholds are VIBE's."""
    h = ImuHealth()
    counters: dict[int, dict[str, int]] = {}
    by_device = {}  # accel device id -> the IMU instance (vehicle_imu multi_id)
    for k in tp.instances("vehicle_imu"):
        dev = _mode(_f(tp.get("vehicle_imu", k) or {}, "accel_device_id"))
        if dev:
            by_device[dev] = k
    for j in tp.instances("vehicle_imu_status"):
        d = tp.get("vehicle_imu_status", j)
        if d is None or not len(d.get("timestamp", ())):
            continue
        k = by_device.get(_mode(_f(d, "accel_device_id")) or 0, j)
        c: dict[str, int] = {}
        for sensor in ("accel", "gyro"):
            axes = [d[f] for f in (f"{sensor}_clipping[{i}]" for i in range(3)) if f in d]
            if axes:
                c[f"{sensor}_clips"] = sum(counter_rise(a) for a in axes)
        if "gyro_error_count" in d and "accel_error_count" in d:
            c["gyro_errors"] = counter_rise(d["gyro_error_count"])
            c["accel_errors"] = counter_rise(d["accel_error_count"])
            h.errors[f"IMU[{k}]"] = (c["gyro_errors"], c["accel_errors"])
        if "accel_clips" in c or "gyro_clips" in c:
            h.clip[f"IMU[{k}]"] = c.get("accel_clips", 0) + c.get("gyro_clips", 0)
        if c:
            counters[k] = c
    if h.clip:
        h.available.append("vehicle_imu_status (accelerometer and gyro clipping)")
    if h.errors:
        h.available.append("IMU error counts")
    return h, counters


def _build(p: Path, buf: bytes, ulog, notes: Notes, imu: int | None) -> LogStream:
    arr = np.frombuffer(buf, np.uint8)
    walked, reached, status = _walk(arr, HEADER_LEN, _ULOG_TYPES)
    truncated = False
    appended = [int(o) for o in getattr(ulog, "_appended_offsets", []) or [] if o]
    if status == 2:
        truncated = True
        notes.add(
            f"truncated: the file ends {len(buf) - reached} bytes into a message at byte "
            f"{reached} (file size {len(buf)}); using the {walked} messages before the cut"
        )
    elif status == 1 and not appended:
        notes.add(
            f"corrupt data from byte {reached} (an unknown message type)"
            + ("; pyulog resynchronised on the next sync marker" if ulog.file_corruption else "")
        )
    elif ulog.file_corruption:
        notes.add("pyulog found corrupt data and skipped it")
    info = dict(ulog.msg_info_dict)
    hw = str(info.get("ver_hw", ""))
    sitl = hw == SITL_HW
    tp = _Topics(ulog)
    meta: dict[str, Any] = {}
    imus = _build_imus(tp, p, notes, sitl, meta)
    # the full-rate IMU first (the default for processing), then the others by instance
    imus = tuple(sorted(imus, key=lambda d: (d.name != "sensor_combined", d.instance)))
    gnss = _build_gnss(tp, p, notes, meta)
    gaps: list[Gap] = []
    for d in (*imus, *gnss):
        gaps.extend(find_gaps(d.name, d.time_us))
    params = _params(ulog)
    health, meta["imu_counters"] = _imu_health(tp)
    drop = list(getattr(ulog, "dropouts", []) or [])
    if drop:
        total = sum(int(x.duration) for x in drop)
        notes.add(f"the logger dropped data {len(drop)} times ({total} ms in total)")
    messages = [(int(m.timestamp), str(m.message)) for m in getattr(ulog, "logged_messages", [])]
    vehicle = _MAV_TYPE_VEHICLE.get(int(params.get("MAV_TYPE", -1)), "")
    frame = f"SYS_AUTOSTART={int(params['SYS_AUTOSTART'])}" if "SYS_AUTOSTART" in params else None
    meta.update(
        {
            "file_size": len(buf),
            "truncated_at": reached if truncated else None,
            "topics": tp.counts(),
            "ver_hw": hw,
            "ver_sw": str(info.get("ver_sw", "")),
            "sys_name": str(info.get("sys_name", "")),
            "sitl": sitl,
            "frame": frame,
            "dropouts": [(int(x.timestamp), int(x.duration)) for x in drop],
            "appended_offsets": appended,
            "messages": messages,
            "start_timestamp_us": int(ulog.start_timestamp),
            "last_timestamp_us": int(ulog.last_timestamp),
        }
    )
    stream = LogStream(
        source=str(p),
        format=FORMAT_NAME,
        imus=imus,
        gnss=gnss,
        mags=_build_mags(tp, p, notes),
        baros=_build_baros(tp, p, notes),
        camera=_build_camera(tp, p, notes),
        attitude_ref=_build_attitude(tp, p, notes, meta),
        position_ref=_build_position(tp, p, notes),
        params=params,
        imu_health=health,
        firmware=_firmware(info),
        vehicle_type=vehicle,
        gaps=tuple(gaps),
        warnings=notes.prefixed(),
        truncated=truncated,
        meta=meta,
    )
    return finish_stream(stream, notes, nav_params, imu)


def nav_params(stream: LogStream) -> dict[str, Any]:
    """The log's navigation parameters with their provenance (the keys ``sinsnav info`` shows):
    ``antenna_pos_m``/``antenna_param`` (``EKF2_GPS_POS_*``), ``imu_pos_m``/``imu_param``
    (``EKF2_IMU_POS_*``), ``lever_arm_m`` (antenna minus IMU, body FRD, m; an absent IMU
    position counts as 0), ``delay_s``/``delay_source`` (``EKF2_GPS_DELAY``, ms)."""
    p = stream.params

    def vec(fmt: str) -> list[float] | None:
        names = [fmt.format(a) for a in "XYZ"]
        return [float(p[n]) for n in names] if all(n in p for n in names) else None

    ant = vec("EKF2_GPS_POS_{}")
    ins = vec("EKF2_IMU_POS_{}")
    out: dict[str, Any] = {
        "antenna_pos_m": ant,
        "antenna_param": "EKF2_GPS_POS_*" if ant is not None else None,
        "imu_pos_m": ins,
        "imu_param": "EKF2_IMU_POS_*" if ins is not None else None,
        "lever_arm_m": None
        if ant is None
        else [a - b for a, b in zip(ant, ins if ins is not None else [0.0, 0.0, 0.0], strict=True)],
    }
    if "EKF2_GPS_DELAY" in p and math.isfinite(p["EKF2_GPS_DELAY"]) and p["EKF2_GPS_DELAY"] >= 0:
        out.update(
            delay_s=p["EKF2_GPS_DELAY"] * 1e-3,
            delay_source=f"EKF2_GPS_DELAY={p['EKF2_GPS_DELAY']:g} ms",
        )
    else:
        out.update(delay_s=None, delay_source="no EKF2_GPS_DELAY in the log")
    return out


def log_config(stream: LogStream) -> dict[str, dict[str, Any]]:
    """The log's navigation parameters in the schema form of ``sinsnav.config.resolve(
    log_params=...)``: ``{"gnss": {"lever_arm_m": [x, y, z], "delay_s": s}}``; keys the log
    does not give are omitted."""
    return gnss_log_config(nav_params(stream))


__all__ = [
    "FORMAT_NAME",
    "Notes",
    "gps_minus_utc_s",
    "log_config",
    "nav_params",
    "order_by_time",
    "quat_to_euler_deg",
    "read",
    "sniff",
    "utc_us_to_gps",
]
