"""Writing a stream as ROS bags, for the simulator's cross-format round trip:
:func:`write_bag` (ROS 1), :func:`write_ros2_bag` (sqlite3 or mcap storage) and
:func:`write_mcap_ros2` (a bare ``.mcap``): Imu / NavSatFix / TwistWithCovarianceStamped /
MagneticField topics plus ``/sinsnav/stream_info`` (std_msgs/String, JSON: IMU kind, height
datum, undulation, lever arm and delay), which the ROS readers honour.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from ..geo.frames import enu_to_ned, flu_to_frd, mat_nb_to_ros_quat
from ..geo.rotations import euler_to_mat
from ..readers.ros.decode import (
    FIX_T,
    IMU_T,
    INFO_TOPIC,
    MAG_T,
    STRING_T,
    TEMP_T,
    TESLA_TO_UT,
    TWISTC_T,
)
from ..types import AttitudeRef, GnssData, ImuData, LogStream, MagData


def _stream_info(stream: LogStream, log_config: dict | None) -> str:
    imu = stream.imus[0] if stream.imus else None
    g = (
        stream.primary_gnss()
        if any(x.has_fix.any() for x in stream.gnss)
        else (stream.gnss[0] if stream.gnss else None)
    )
    und = None
    if g is not None and np.isfinite(g.undulation_m).any():
        und = float(np.nanmedian(g.undulation_m))
    d = {
        "sinsnav_stream_info": 1,
        "source": stream.source,
        "source_format": stream.format,
        "firmware": stream.firmware,
        "vehicle_type": stream.vehicle_type,
        "imu_kind": imu.kind.value if imu is not None else None,
        "height_datum": g.height_datum.value if g is not None else None,
        "undulation_m": und,
        "log_config": log_config or {},
    }
    return json.dumps(d)


# (topic, msgtype, time_ns, message)
_Message = tuple[str, str, int, Any]


class _Kit:
    """The typestore's message classes and the pieces every message repeats: the header of
    the bag's ROS version, a Vector3 from a row, the all-zero covariance."""

    def __init__(self, ts, ros1: bool) -> None:
        self.T = ts.types
        self.ros1 = ros1
        self.zeros9 = np.zeros(9)

    def header(self, tns: int, frame: str):
        st = self.T["builtin_interfaces/msg/Time"](sec=int(tns // 10**9), nanosec=int(tns % 10**9))
        Header = self.T["std_msgs/msg/Header"]
        return (
            Header(seq=0, stamp=st, frame_id=frame)
            if self.ros1
            else Header(stamp=st, frame_id=frame)
        )

    def v3(self, row) -> Any:
        return self.T["geometry_msgs/msg/Vector3"](
            x=float(row[0]), y=float(row[1]), z=float(row[2])
        )


def _imu_orientation(imu: ImuData, attitude_ref: tuple[AttitudeRef, ...]) -> np.ndarray | None:
    """ROS quaternions (x, y, z, w) of the first attitude reference interpolated onto the IMU
    stamps, or None where there is none (of two samples or more)."""
    if not attitude_ref or len(attitude_ref[0]) <= 1:
        return None
    ar = attitude_ref[0]
    r = np.interp(imu.t, ar.t, np.unwrap(np.radians(ar.roll_deg)))
    p = np.interp(imu.t, ar.t, np.unwrap(np.radians(ar.pitch_deg)))
    y = np.interp(imu.t, ar.t, np.unwrap(np.radians(ar.yaw_deg)))
    return mat_nb_to_ros_quat(euler_to_mat(r, p, y))


def _imu_messages(k: _Kit, imu: ImuData, q: np.ndarray | None, topic: str) -> list[_Message]:
    """sensor_msgs/Imu, FRD -> FLU; orientation covariance -1 (none) where ``q`` is None."""
    g = flu_to_frd(imu.gyro)
    a = flu_to_frd(imu.accel)
    no_q = np.array([-1.0] + [0.0] * 8)
    Imu, Quat = k.T[IMU_T], k.T["geometry_msgs/msg/Quaternion"]
    out: list[_Message] = []
    for i in range(len(imu)):
        tns = int(imu.time_us[i]) * 1000
        qi = (
            Quat(x=0.0, y=0.0, z=0.0, w=1.0)
            if q is None
            else Quat(x=float(q[i, 0]), y=float(q[i, 1]), z=float(q[i, 2]), w=float(q[i, 3]))
        )
        msg = Imu(
            header=k.header(tns, "imu_link"),
            orientation=qi,
            orientation_covariance=no_q if q is None else k.zeros9,
            angular_velocity=k.v3(g[i]),
            angular_velocity_covariance=k.zeros9,
            linear_acceleration=k.v3(a[i]),
            linear_acceleration_covariance=k.zeros9,
        )
        out.append((topic, IMU_T, tns, msg))
    return out


def _temperature_messages(k: _Kit, imu: ImuData, topic: str) -> list[_Message]:
    """sensor_msgs/Temperature at about 10 Hz (and the last finite sample)."""
    temp = imu.temperature_c
    ok = np.flatnonzero(np.isfinite(temp))
    if not ok.size:
        return []
    step = max(1, round(imu.rate_hz / 10.0)) if np.isfinite(imu.rate_hz) else 1
    sel = np.unique(np.append(ok[::step], ok[-1]))
    Temp = k.T[TEMP_T]
    out: list[_Message] = []
    for i in sel.tolist():
        tns = int(imu.time_us[i]) * 1000
        msg = Temp(header=k.header(tns, "imu_link"), temperature=float(temp[i]), variance=0.0)
        out.append((topic, TEMP_T, tns, msg))
    return out


def _fix_message(k: _Kit, gn: GnssData, i: int, tns: int) -> Any:
    """NavSatFix of fix ``i``: status from the fix type, covariance from h/v accuracy."""
    f = int(gn.fix_type[i])
    status = -1 if f < 3 else 0 if f == 3 else 1
    h, v = float(gn.h_acc_m[i]), float(gn.v_acc_m[i])
    known = math.isfinite(h) and math.isfinite(v)
    cov = np.diag([h * h, h * h, v * v]).ravel() if known else k.zeros9
    return k.T[FIX_T](
        header=k.header(tns, "gps"),
        status=k.T["sensor_msgs/msg/NavSatStatus"](status=status, service=1),
        latitude=float(gn.lat_deg[i]),
        longitude=float(gn.lon_deg[i]),
        altitude=float(gn.height_m[i]),
        position_covariance=cov,
        position_covariance_type=2 if known else 0,
    )


def _velocity_message(k: _Kit, v_enu: np.ndarray, s_acc: float, tns: int) -> Any:
    """TwistWithCovarianceStamped of one ENU velocity, covariance from the speed accuracy."""
    vc = np.zeros(36)
    if math.isfinite(s_acc):
        vc[[0, 7, 14]] = s_acc * s_acc
    twist = k.T["geometry_msgs/msg/Twist"](linear=k.v3(v_enu), angular=k.v3((0.0, 0.0, 0.0)))
    return k.T[TWISTC_T](
        header=k.header(tns, "gps"),
        twist=k.T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=vc),
    )


def _gnss_messages(k: _Kit, gn: GnssData, topics: dict[str, str]) -> list[_Message]:
    """NavSatFix for every fix, and its velocity where the velocity is valid."""
    v_enu = enu_to_ned(gn.vel_ned)
    out: list[_Message] = []
    for i in range(len(gn)):
        tns = int(gn.time_us[i]) * 1000
        out.append((topics["gnss"], FIX_T, tns, _fix_message(k, gn, i, tns)))
        if gn.vel_valid[i]:
            vel = _velocity_message(k, v_enu[i], float(gn.s_acc_mps[i]), tns)
            out.append((topics["gnss_vel"], TWISTC_T, tns, vel))
    return out


def _mag_messages(k: _Kit, m: MagData, topic: str) -> list[_Message]:
    """sensor_msgs/MagneticField, FRD microtesla -> FLU tesla."""
    f_t = flu_to_frd(m.field_ut) / TESLA_TO_UT
    Mag = k.T[MAG_T]
    out: list[_Message] = []
    for i in range(len(m)):
        tns = int(m.time_us[i]) * 1000
        msg = Mag(
            header=k.header(tns, "imu_link"),
            magnetic_field=k.v3(f_t[i]),
            magnetic_field_covariance=k.zeros9,
        )
        out.append((topic, MAG_T, tns, msg))
    return out


def _ros_messages(
    stream: LogStream, ts, ros1: bool, log_config: dict | None, topics: dict[str, str]
) -> list[_Message]:
    """(topic, msgtype, time_ns, message) of a stream, in time order (a stable sort: at one
    stamp, IMU before temperature before GNSS before magnetometer)."""
    k = _Kit(ts, ros1)
    out: list[_Message] = [
        (INFO_TOPIC, STRING_T, 0, k.T[STRING_T](data=_stream_info(stream, log_config)))
    ]
    if stream.imus:
        imu = stream.imus[0]
        out += _imu_messages(k, imu, _imu_orientation(imu, stream.attitude_ref), topics["imu"])
        out += _temperature_messages(k, imu, topics["temp"])
    if stream.gnss:
        gn = max(stream.gnss, key=lambda x: int(x.has_fix.sum()))
        out += _gnss_messages(k, gn, topics)
    if stream.mags:
        out += _mag_messages(k, stream.mags[0], topics["mag"])
    out.sort(key=lambda r: r[2])
    return out


# the topic of each kind of message written
_TOPICS = {
    "imu": "/imu/data",
    "gnss": "/fix",
    "gnss_vel": "/fix_velocity",
    "mag": "/imu/mag",
    "temp": "/imu/temperature",
}


def _replace_into(tmp: Path, path: Path) -> None:
    if path.is_dir():
        shutil.rmtree(path)
    elif path.exists():
        path.unlink()
    os.replace(tmp, path)


def write_bag(stream: LogStream, path: str | Path, log_config: dict | None = None) -> Path:
    """Write a stream as a ROS 1 bag (uncompressed, v2.0): the first IMU on ``/imu/data``
    (FRD -> FLU; orientation from the first attitude reference, if any), the primary receiver
    on ``/fix`` (NavSatFix, height as the stream has it, covariance from h/v accuracy) and
    ``/fix_velocity`` (TwistWithCovarianceStamped, ENU), the first magnetometer on
    ``/imu/mag``, the IMU temperature on ``/imu/temperature`` (sensor_msgs/Temperature, 10 Hz),
    and ``/sinsnav/stream_info``. Header and receive stamps are the stream's
    microseconds as nanoseconds. Written atomically (temporary file, then rename)."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    msgs = _ros_messages(stream, ts, True, log_config, _TOPICS)
    return _write_atomically(Path(path), Writer, ts, ts.serialize_ros1, msgs)


def write_ros2_bag(
    stream: LogStream, path: str | Path, storage: str = "sqlite3", log_config: dict | None = None
) -> Path:
    """Write a stream as a ROS 2 bag folder (``storage`` "sqlite3" or "mcap"), the same topics
    as :func:`write_bag`, CDR, message definitions of ROS 2 Humble."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    plugin = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}[storage]
    ts = get_typestore(Stores.ROS2_HUMBLE)
    msgs = _ros_messages(stream, ts, False, log_config, _TOPICS)
    return _write_atomically(
        Path(path),
        lambda p: Writer(p, version=9, storage_plugin=plugin),
        ts,
        ts.serialize_cdr,
        msgs,
    )


def _write_atomically(path: Path, writer, ts, serialize, msgs) -> Path:
    """The messages (topic, type, stamp ns, message) through a rosbags ``writer(path)``
    into a temporary bag beside ``path``, then renamed to it."""
    with _folder_beside(path) as tmpd:
        tmp = tmpd / path.name
        with writer(tmp) as w:
            conns: dict[str, Any] = {}
            for topic, typ, tns, msg in msgs:
                if topic not in conns:
                    conns[topic] = w.add_connection(topic, typ, typestore=ts)
                w.write(conns[topic], max(tns, 1), serialize(msg, typ))
        _replace_into(tmp, path)
    return path


@contextmanager
def _folder_beside(path: Path) -> Iterator[Path]:
    """A temporary folder beside ``path`` (so that a rename out of it stays on one file
    system), removed with whatever is left in it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmpd = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
    try:
        yield tmpd
    finally:
        shutil.rmtree(tmpd, ignore_errors=True)


def write_mcap_ros2(stream: LogStream, path: str | Path, log_config: dict | None = None) -> Path:
    """Write a stream as one bare ``.mcap`` file with ROS 2 (CDR) messages and ``ros2msg``
    schemas, the topics of :func:`write_bag`."""
    path = Path(path)
    with _folder_beside(path) as tmpd:
        bag = write_ros2_bag(stream, tmpd / "bag", storage="mcap", log_config=log_config)
        os.replace(next(bag.glob("*.mcap")), path)
    return path
