"""Writing a stream as a PX4 ULog (the message types and fields the ULog reader reads), for the
simulator's cross-format round trip and for tests that craft ULog files.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..readers.ulog import GAUSS_TO_UT, ULOG_MAGIC
from ..time import GPS_EPOCH_UNIX_S, WEEK_S, gps_minus_utc_s
from ..types import (
    HeightDatum,
    LogStream,
)

ULOG_TYPES = {
    "uint64_t": "<u8",
    "int64_t": "<i8",
    "uint32_t": "<u4",
    "int32_t": "<i4",
    "uint16_t": "<u2",
    "int16_t": "<i2",
    "uint8_t": "u1",
    "int8_t": "i1",
    "float": "<f4",
    "double": "<f8",
    "bool": "u1",
}


def _msg(kind: bytes, body: bytes) -> bytes:
    return len(body).to_bytes(2, "little") + kind + body


def _kv(type_name: str, key: str, value: Any) -> bytes:
    if type_name == "char":
        raw = str(value).encode()
        tk = f"char[{len(raw)}] {key}".encode()
    else:
        raw = np.array([value], ULOG_TYPES[type_name]).tobytes()
        tk = f"{type_name} {key}".encode()
    return bytes([len(tk)]) + tk + raw


# (topic name, multi id, fields (type, name, array length or 0), columns by field name)
Topic = tuple[str, int, list[tuple[str, str, int]], dict[str, Any]]


def _fields(layout: str) -> list[tuple[str, str, int]]:
    """A topic's fields from ULog's own notation (its format message):
    ``"uint64_t timestamp; float[3] gyro_rad"`` -> ``[("uint64_t", "timestamp", 0),
    ("float", "gyro_rad", 3)]``."""
    out = []
    for field in layout.split(";"):
        typ, name = field.split()
        count = 0
        if typ.endswith("]"):
            typ, n = typ[:-1].split("[")
            count = int(n)
        out.append((typ, name, count))
    return out


def _sampled_topic(name: str, t: np.ndarray, field: str, cols: dict[str, Any]) -> Topic:
    """A topic of ``timestamp`` and ``timestamp_sample`` (both ``t``) and one ``field``."""
    layout = _fields(f"uint64_t timestamp; uint64_t timestamp_sample; {field}")
    return (name, 0, layout, {"timestamp": t, "timestamp_sample": t, **cols})


def ulog_bytes(
    topics: list[Topic],
    params: dict[str, float | int] | None = None,
    info: dict[str, str | int] | None = None,
    start_us: int = 0,
) -> bytes:
    """A ULog file (version 1) from columns.

    topics : (name, multi_id, fields, columns): fields ``(type, name, count)`` in order, the
        first ``("uint64_t", "timestamp", 0)`` (count 0: a scalar; n: an array ``name[0..n-1]``);
        columns ``{"timestamp": ..., "gyro_rad[0]": ..., ...}`` of equal length.
    params : name -> value (int -> int32_t, float -> float).   info : key -> str / int.
    Data messages of all topics are interleaved in time order, each topic's own order kept.
    """
    out = [ULOG_MAGIC, bytes([1]), int(start_us).to_bytes(8, "little"), _msg(b"B", bytes(40))]
    for k, v in (info or {}).items():
        out.append(_msg(b"I", _kv("char" if isinstance(v, str) else "uint32_t", k, v)))
    formats_done: set[str] = set()
    rows: list[tuple[np.ndarray, list[bytes]]] = []
    for name, _mid, fields, _cols in topics:
        if name in formats_done:
            continue
        formats_done.add(name)
        spec = ";".join(f"{t}[{n}] {f}" if n else f"{t} {f}" for t, f, n in fields) + ";"
        out.append(_msg(b"F", f"{name}:{spec}".encode()))
    for k, pv in (params or {}).items():
        if isinstance(pv, (int, np.integer)) and not isinstance(pv, bool):
            out.append(_msg(b"P", _kv("int32_t", k, int(pv))))
        else:
            out.append(_msg(b"P", _kv("float", k, float(pv))))
    for msg_id, (name, mid, fields, cols) in enumerate(topics):
        out.append(_msg(b"A", bytes([mid]) + msg_id.to_bytes(2, "little") + name.encode()))
        dt = []
        vals = []
        for t, f, n in fields:
            for i in range(max(n, 1)):
                key = f"{f}[{i}]" if n else f
                dt.append((key, ULOG_TYPES[t]))
                vals.append(cols[key])
        rec = np.zeros(len(cols["timestamp"]), dtype=np.dtype(dt))
        for (key, _), v in zip(dt, vals, strict=True):
            rec[key] = v
        head = np.frombuffer(
            (rec.itemsize + 2).to_bytes(2, "little") + b"D" + msg_id.to_bytes(2, "little"), np.uint8
        )
        body = rec.view(np.uint8).reshape(rec.size, rec.itemsize)
        full = np.concatenate([np.broadcast_to(head, (rec.size, head.size)), body], axis=1)
        # merge key: the running maximum, so that a topic's own order is kept as given
        merge_key = (
            np.maximum.accumulate(np.asarray(cols["timestamp"], np.int64))
            if rec.size
            else np.empty(0, np.int64)
        )
        rows.append((merge_key, [r.tobytes() for r in full]))
    if rows:
        t_all = np.concatenate([r[0] for r in rows])
        msgs = [m for r in rows for m in r[1]]
        for k in np.argsort(t_all, kind="stable").tolist():
            out.append(msgs[k])
    return b"".join(out)


def _euler_quat(roll_deg, pitch_deg, yaw_deg) -> np.ndarray:
    from ..geo.rotations import euler_to_mat, mat_to_quat

    return mat_to_quat(
        euler_to_mat(np.radians(roll_deg), np.radians(pitch_deg), np.radians(yaw_deg))
    )


def write_ulog(stream: LogStream, path: str | Path, log_config: dict | None = None) -> Path:
    """Write a stream as a PX4 ULog this reader reads back: the first IMU as
    ``sensor_combined`` (its values as they are: sensor_combined values are interval averages,
    so give it an AVERAGE stream), temperature as ``vehicle_imu_status`` (10 Hz), the primary
    receiver as ``vehicle_gps_position`` in the v1.14+ fields, the first attitude reference as
    ``vehicle_attitude``, the first magnetometer as ``vehicle_magnetometer``, camera events as
    ``camera_capture``, and ``log_config``'s lever arm and delay as ``EKF2_GPS_POS_*`` /
    ``EKF2_GPS_DELAY``. Written atomically (temporary file, then rename)."""
    from ..files import atomic_write

    topics: list[Topic] = []
    if stream.imus:
        topics += _imu_topics(stream.imus[0])
    if stream.gnss:
        topics.append(_gnss_topic(max(stream.gnss, key=lambda x: int(x.has_fix.sum()))))
    if stream.attitude_ref:
        a = stream.attitude_ref[0]
        q = _euler_quat(a.roll_deg, a.pitch_deg, a.yaw_deg)
        qs = {f"q[{i}]": q[:, i] for i in range(4)}
        topics.append(_sampled_topic("vehicle_attitude", a.time_us, "float[4] q", qs))
    if stream.mags:
        m = stream.mags[0]
        ga = {f"magnetometer_ga[{i}]": m.field_ut[:, i] / GAUSS_TO_UT for i in range(3)}
        topics.append(
            _sampled_topic("vehicle_magnetometer", m.time_us, "float[3] magnetometer_ga", ga)
        )
    if stream.camera is not None and len(stream.camera):
        topics.append(_camera_topic(stream.camera))
    t0 = min((int(x[3]["timestamp"][0]) for x in topics if len(x[3]["timestamp"])), default=0)
    data = ulog_bytes(
        topics,
        _params(stream, log_config),
        {"sys_name": "PX4", "ver_hw": "SINSNAV_SIM"},
        start_us=max(t0, 0),
    )
    p = Path(path)
    atomic_write(p, data)
    return p


def _imu_topics(imu) -> list[Topic]:
    """``sensor_combined``, ``sensor_selection`` and (where the IMU has a temperature)
    ``vehicle_imu_status`` at 10 Hz."""
    dev = 1
    t = imu.time_us
    dt = np.diff(t, prepend=t[0] - (int(np.median(np.diff(t))) if t.size > 1 else 4000))
    cols = {
        "timestamp": t,
        "gyro_integral_dt": dt,
        "accelerometer_integral_dt": dt,
        "accelerometer_timestamp_relative": np.zeros(t.size, np.int64),
    }
    for i in range(3):
        cols[f"gyro_rad[{i}]"] = imu.gyro[:, i]
        cols[f"accelerometer_m_s2[{i}]"] = imu.accel[:, i]
    layout = _fields(
        "uint64_t timestamp; float[3] gyro_rad; uint32_t gyro_integral_dt; "
        "int32_t accelerometer_timestamp_relative; float[3] accelerometer_m_s2; "
        "uint32_t accelerometer_integral_dt"
    )
    topics: list[Topic] = [("sensor_combined", 0, layout, cols)]
    layout = _fields("uint64_t timestamp; uint32_t accel_device_id; uint32_t gyro_device_id")
    selection = {"timestamp": t[:1], "accel_device_id": [dev], "gyro_device_id": [dev]}
    topics.append(("sensor_selection", 0, layout, selection))
    temp = imu.temperature_c
    ok = np.isfinite(temp)
    if ok.any():
        tt, tv = t[ok], temp[ok]
        step = max(1, round(imu.rate_hz / 10.0)) if np.isfinite(imu.rate_hz) else 1
        sel = np.unique(np.append(np.arange(0, tt.size, step), tt.size - 1))
        layout = _fields("uint64_t timestamp; uint32_t accel_device_id; float temperature_accel")
        status = {
            "timestamp": tt[sel],
            "accel_device_id": np.full(sel.size, dev),
            "temperature_accel": tv[sel],
        }
        topics.append(("vehicle_imu_status", 0, layout, status))
    return topics


def _gnss_topic(g) -> Topic:
    """``vehicle_gps_position`` in the v1.14+ fields."""
    und = np.where(np.isfinite(g.undulation_m), g.undulation_m, 0.0)
    if g.height_datum == HeightDatum.MSL:
        msl, ell = g.height_m, g.height_m + und
    else:
        msl, ell = g.height_m - und, g.height_m
    gps_ok = (g.gps_week >= 0) & (g.gps_tow_ms >= 0)
    gps_us = (g.gps_week * WEEK_S * 1000 + g.gps_tow_ms) * 1000 + GPS_EPOCH_UNIX_S * 10**6
    utc = gps_us - gps_minus_utc_s(gps_us // 10**6) * 10**6
    # the leap seconds at the UTC instant (a fix within 18 s of a leap is off by 1 s)
    utc = gps_us - gps_minus_utc_s(utc // 10**6) * 10**6
    vel = np.where(g.vel_valid[:, None], g.vel_ned, 0.0)
    cols = {
        "timestamp": g.time_us,
        "time_utc_usec": np.where(gps_ok, utc, 0),
        "latitude_deg": g.lat_deg,
        "longitude_deg": g.lon_deg,
        "altitude_msl_m": msl,
        "altitude_ellipsoid_m": ell,
        "s_variance_m_s": g.s_acc_mps,
        "eph": g.h_acc_m,
        "epv": g.v_acc_m,
        "vel_n_m_s": vel[:, 0],
        "vel_e_m_s": vel[:, 1],
        "vel_d_m_s": vel[:, 2],
        "heading": np.radians(g.yaw_deg),
        "fix_type": np.clip(g.fix_type, 0, 255),
        "vel_ned_valid": g.vel_valid,
        "satellites_used": np.clip(g.num_sats, 0, 255),
    }
    layout = _fields(
        "uint64_t timestamp; uint64_t time_utc_usec; double latitude_deg; double longitude_deg; "
        "double altitude_msl_m; double altitude_ellipsoid_m; float s_variance_m_s; float eph; "
        "float epv; float vel_n_m_s; float vel_e_m_s; float vel_d_m_s; float heading; "
        "uint8_t fix_type; bool vel_ned_valid; uint8_t satellites_used"
    )
    return ("vehicle_gps_position", 0, layout, cols)


def _camera_topic(c) -> Topic:
    q = _euler_quat(np.nan_to_num(c.roll_deg), np.nan_to_num(c.pitch_deg), np.nan_to_num(c.yaw_deg))
    layout = _fields(
        "uint64_t timestamp; uint32_t seq; double lat; double lon; float alt; float[4] q; "
        "int8_t result"
    )
    return (
        "camera_capture",
        0,
        layout,
        {
            "timestamp": c.time_us,
            "seq": c.seq,
            "lat": c.lat_deg,
            "lon": c.lon_deg,
            "alt": c.alt_m,
            "result": np.ones(len(c), np.int64),
            **{f"q[{i}]": q[:, i] for i in range(4)},
        },
    )


def _params(stream: LogStream, log_config: dict | None) -> dict[str, float | int]:
    """The IMU position, ``log_config``'s GNSS lever arm and delay, and MAV_TYPE."""
    params: dict[str, float | int] = {
        "EKF2_IMU_POS_X": 0.0,
        "EKF2_IMU_POS_Y": 0.0,
        "EKF2_IMU_POS_Z": 0.0,
    }
    g_cfg = (log_config or {}).get("gnss", {})
    lever = g_cfg.get("lever_arm_m") or [0.0, 0.0, 0.0]
    for axis, v in zip("XYZ", lever, strict=False):
        params[f"EKF2_GPS_POS_{axis}"] = float(v)
    if g_cfg.get("delay_s") is not None:
        params["EKF2_GPS_DELAY"] = float(g_cfg["delay_s"]) * 1e3
    if stream.vehicle_type in ("copter", "plane", "rover"):
        params["MAV_TYPE"] = {"copter": 2, "plane": 1, "rover": 10}[stream.vehicle_type]
    return params
