"""The ROS message types sinsnav reads, the raw messages of a topic (:class:`RawTopic`), and
their vectorised decoding from ROS 1 and little-endian CDR bytes (checked against rosbags'
deserialiser on the first message; a topic whose layout differs falls back to it).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..common import Notes

FORMAT_ROS1 = "ros1-bag"


FORMAT_ROS2 = "ros2-bag"  # folders, .db3 and .mcap files (sinsnav.readers.ros.ros2)


ROS1_MAGIC = b"#ROSBAG V2.0\n"


SQLITE_MAGIC = b"SQLite format 3\x00"


MCAP_MAGIC = b"\x89MCAP0\r\n"


IMU_T = "sensor_msgs/msg/Imu"


FIX_T = "sensor_msgs/msg/NavSatFix"


MAG_T = "sensor_msgs/msg/MagneticField"


TEMP_T = "sensor_msgs/msg/Temperature"


TWIST_T = "geometry_msgs/msg/TwistStamped"


TWISTC_T = "geometry_msgs/msg/TwistWithCovarianceStamped"


STRING_T = "std_msgs/msg/String"


ODOM_T = "nav_msgs/msg/Odometry"


INFO_TOPIC = "/sinsnav/stream_info"


TYPES_READ = (IMU_T, FIX_T, MAG_T, TEMP_T, TWIST_T, TWISTC_T, ODOM_T)


# what damaged input makes numpy, the standard library and the container libraries raise
DAMAGE_ERRORS = (
    ValueError,
    TypeError,
    KeyError,
    IndexError,
    OverflowError,
    EOFError,
    UnicodeDecodeError,
    MemoryError,
    RuntimeError,
    AttributeError,
    OSError,
)


TESLA_TO_UT = 1e6


EPOCH_2000_NS = 946_684_800 * 10**9


@dataclass
class RawTopic:
    """All messages of one topic: payloads in one byte array.

    data : (B,) uint8.  offs, lens : (N,) int64 payload offsets and lengths in ``data``.
    recv_ns : (N,) int64 receive (log) time.  dialect : "ros1" or "cdr".
    """

    topic: str
    msgtype: str
    dialect: str
    count: int = 0
    md5: str = ""
    msgdef: str = ""
    data: np.ndarray = field(default_factory=lambda: np.empty(0, np.uint8))
    offs: np.ndarray = field(default_factory=lambda: np.empty(0, np.int64))
    lens: np.ndarray = field(default_factory=lambda: np.empty(0, np.int64))
    recv_ns: np.ndarray = field(default_factory=lambda: np.empty(0, np.int64))
    deserialize: Callable[[bytes], Any] | None = None

    def raw(self, i: int) -> bytes:
        o, n = int(self.offs[i]), int(self.lens[i])
        return self.data[o : o + n].tobytes()


def _fill(t: RawTopic, raws: list[bytes], times: list[int]) -> None:
    lens = np.fromiter((len(x) for x in raws), np.int64, len(raws))
    t.data = np.frombuffer(b"".join(raws), np.uint8)
    t.offs = np.concatenate([[0], np.cumsum(lens)[:-1]]).astype(np.int64)
    t.lens = lens
    # receive times are uint64 in the containers: a damaged one beyond int64 is unknown (0)
    t.recv_ns = np.fromiter((x if 0 <= x < 2**63 else 0 for x in times), np.int64, len(times))
    t.count = len(raws)


def _take(data: np.ndarray, pos: np.ndarray, nbytes: int) -> np.ndarray:
    """(N, nbytes) bytes at each position; positions that would run past the end (masked
    out by the caller) are clipped so that damaged input cannot raise here."""
    if data.size < nbytes:
        return np.zeros((pos.size, nbytes), np.uint8)
    pos = np.clip(pos, 0, data.size - nbytes)
    return data[pos[:, None] + np.arange(nbytes)]


def _u32(data, pos):
    return _take(data, pos, 4).copy().view("<u4")[:, 0].astype(np.int64)


def _i32(data, pos):
    return _take(data, pos, 4).copy().view("<i4")[:, 0].astype(np.int64)


def _f64(data, pos, k):
    return _take(data, pos, 8 * k).copy().view("<f8").reshape(pos.size, k)


def _align(rel: np.ndarray, a: int) -> np.ndarray:
    return (rel + a - 1) // a * a


_SIZES = {"f8": 8, "u2": 2, "i1": 1, "u1": 1}


def _decode_fast(t: RawTopic) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Columns of every message by the standard layout; (columns, ok mask)."""
    data, offs, lens = t.data, t.offs, t.lens
    n = offs.size
    end = offs + lens
    ok = np.ones(n, bool)
    if t.dialect == "ros1":
        ok &= lens >= 16
        p = np.where(ok, offs, 0)
        sec = _u32(data, p + 4)  # after the u32 seq
        nsec = _u32(data, p + 8)
        flen = _u32(data, p + 12)
        ok &= 16 + flen <= lens
        base = p
        rel = 16 + np.where(ok, flen, 0)
        frame_at = p + 16
    else:
        ok &= lens >= 16
        p = np.where(ok, offs, 0)
        ok &= (_take(data, p, 2) == np.array([0, 1], np.uint8)).all(axis=1)
        base = p + 4
        sec = _i32(data, base)
        nsec = _u32(data, base + 4)
        flen = _u32(data, base + 8)
        ok &= 16 + flen <= lens
        rel = 12 + np.where(ok, flen, 0)
        frame_at = base + 12
    cols: dict[str, np.ndarray] = {"stamp_ns": sec * 10**9 + nsec}
    for name, kind, cnt in _LAYOUTS[t.msgtype]:
        if kind == "str":  # a string: u32 length, then its bytes (skipped)
            if t.dialect == "cdr":
                rel = _align(rel, 4)
            pos = base + rel
            ok &= pos + 4 <= end
            ln = _u32(data, np.where(ok, pos, 0))
            ok &= pos + 4 + ln <= end
            rel = rel + 4 + np.where(ok, ln, 0)
            continue
        size = _SIZES[kind]
        if t.dialect == "cdr":
            rel = _align(rel, size)
        pos = base + rel
        ok &= pos + size * cnt <= end
        pos = np.where(ok, pos, 0)
        if kind == "f8":
            v = _f64(data, pos, cnt)
            cols[name] = v[:, 0] if cnt == 1 and name in ("temp", "var") else v
        elif kind == "u2":
            cols[name] = _take(data, pos, 2).copy().view("<u2")[:, 0].astype(np.int64)
        elif kind == "i1":
            cols[name] = _take(data, pos, 1).copy().view("i1")[:, 0].astype(np.int64)
        else:
            cols[name] = data[pos].astype(np.int64)
        rel = rel + size * cnt
    if n:
        f0 = int(frame_at[np.argmax(ok)]) if ok.any() else 0
        fl = int(flen[np.argmax(ok)]) if ok.any() else 0
        cols["frame_id"] = np.array(
            [data[f0 : f0 + fl].tobytes().rstrip(b"\0").decode("utf-8", "replace")], dtype=object
        )
    return cols, ok


def _stamp_of(m: Any) -> int:
    st = m.header.stamp
    return int(st.sec) * 10**9 + int(st.nanosec)


def _obj_columns(msgtype: str, msgs: list[Any]) -> dict[str, np.ndarray]:
    """Columns from deserialised messages (the fallback, and the check of the fast path)."""

    def v3(v):
        return [v.x, v.y, v.z]

    cols: dict[str, Any] = {"stamp_ns": np.array([_stamp_of(m) for m in msgs], np.int64)}
    if msgtype == IMU_T:
        cols["q"] = np.array(
            [[m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w] for m in msgs],
            float,
        ).reshape(-1, 4)
        cols["ocov"] = np.array([m.orientation_covariance for m in msgs], float).reshape(-1, 9)
        cols["gyro"] = np.array([v3(m.angular_velocity) for m in msgs], float).reshape(-1, 3)
        cols["gcov"] = np.array([m.angular_velocity_covariance for m in msgs], float).reshape(-1, 9)
        cols["acc"] = np.array([v3(m.linear_acceleration) for m in msgs], float).reshape(-1, 3)
        cols["acov"] = np.array([m.linear_acceleration_covariance for m in msgs], float).reshape(
            -1, 9
        )
    elif msgtype == FIX_T:
        cols["status"] = np.array([m.status.status for m in msgs], np.int64)
        cols["service"] = np.array([m.status.service for m in msgs], np.int64)
        cols["lla"] = np.array(
            [[m.latitude, m.longitude, m.altitude] for m in msgs], float
        ).reshape(-1, 3)
        cols["cov"] = np.array([m.position_covariance for m in msgs], float).reshape(-1, 9)
        cols["cov_type"] = np.array([m.position_covariance_type for m in msgs], np.int64)
    elif msgtype == MAG_T:
        cols["field"] = np.array([v3(m.magnetic_field) for m in msgs], float).reshape(-1, 3)
        cols["cov"] = np.array([m.magnetic_field_covariance for m in msgs], float).reshape(-1, 9)
    elif msgtype == TEMP_T:
        cols["temp"] = np.array([m.temperature for m in msgs], float)
        cols["var"] = np.array([m.variance for m in msgs], float)
    elif msgtype in (TWIST_T, TWISTC_T):
        tw = [m.twist.twist if msgtype == TWISTC_T else m.twist for m in msgs]
        cols["lin"] = np.array([v3(x.linear) for x in tw], float).reshape(-1, 3)
        cols["ang"] = np.array([v3(x.angular) for x in tw], float).reshape(-1, 3)
        if msgtype == TWISTC_T:
            cols["cov"] = np.array([m.twist.covariance for m in msgs], float).reshape(-1, 36)
    elif msgtype == ODOM_T:
        cols["pose"] = np.array(
            [
                [*v3(m.pose.pose.position), *v3(m.pose.pose.orientation), m.pose.pose.orientation.w]
                for m in msgs
            ],
            float,
        ).reshape(-1, 7)
        cols["lin"] = np.array([v3(m.twist.twist.linear) for m in msgs], float).reshape(-1, 3)
        cols["ang"] = np.array([v3(m.twist.twist.angular) for m in msgs], float).reshape(-1, 3)
    cols["frame_id"] = np.array([msgs[0].header.frame_id if msgs else ""], dtype=object)
    return cols


def _same(a: dict[str, np.ndarray], b: dict[str, np.ndarray], i: int) -> bool:
    for k, v in b.items():
        if k == "frame_id":
            continue
        x = np.asarray(a[k][i], float)
        y = np.asarray(v[0], float)
        if x.shape != y.shape or not np.array_equal(x, y, equal_nan=True):
            return False
    return True


def decode(t: RawTopic, notes: Notes) -> dict[str, np.ndarray]:
    """The columns of a topic of a known type, every message that could be decoded."""
    if t.offs.size == 0:
        return {}
    deser = t.deserialize
    if deser is None and t.dialect == "ros1":
        try:
            deser = _ros1_deserializer(t)
        except Exception:  # a damaged message definition: fast path alone
            deser = None
    fast_ok = t.dialect in ("ros1", "cdr")
    cols: dict[str, np.ndarray] = {}
    ok = np.zeros(t.offs.size, bool)
    if fast_ok:
        cols, ok = _decode_fast(t)
        if ok.any() and deser is not None:
            i = int(np.argmax(ok))
            try:
                ref = _obj_columns(t.msgtype, [deser(t.raw(i))])
                fast_ok = _same(cols, ref, i)
            except Exception:  # the deserialiser rejects it: layout stands
                fast_ok = True
            if not fast_ok:
                notes.add(
                    f"{t.topic}: not the standard {t.msgtype} layout; decoded message by message"
                )
        elif not ok.any():
            fast_ok = False
    if not fast_ok:
        if deser is None:
            notes.add(f"{t.topic}: cannot be decoded (no message definition)")
            return {}
        msgs, idx = [], []
        bad = 0
        for i in range(t.offs.size):
            try:
                msgs.append(deser(t.raw(i)))
                idx.append(i)
            except Exception:  # a damaged message: skipped, counted
                bad += 1
        if bad:
            notes.add(f"{t.topic}: {bad} of {t.offs.size} messages cannot be decoded: skipped")
        if not msgs:
            return {}
        cols = _obj_columns(t.msgtype, msgs)
        cols["recv_ns"] = t.recv_ns[np.array(idx, np.int64)]
        return cols
    bad = int((~ok).sum())
    if bad:
        notes.add(f"{t.topic}: {bad} of {ok.size} messages are malformed: skipped")
    out = {k: (v[ok] if k != "frame_id" else v) for k, v in cols.items()}
    out["recv_ns"] = t.recv_ns[ok]
    return out


def _strings(t: RawTopic) -> list[str]:
    out = []
    for i in range(t.offs.size):
        raw = t.raw(i)
        try:
            if t.dialect == "ros1":
                ln = int.from_bytes(raw[:4], "little")
                out.append(raw[4 : 4 + ln].decode("utf-8"))
            else:
                ln = int.from_bytes(raw[4:8], "little")
                out.append(raw[8 : 8 + ln].rstrip(b"\0").decode("utf-8"))
        except (UnicodeDecodeError, ValueError):
            continue
    return out


def _layout(spec: str) -> list[tuple[str, str, int]]:
    """(name, kind, count) fields from comma-separated "name [count]kind": "lla 3f8" is three
    float64, "status i1" one int8, "child str" a string."""
    fields = []
    for entry in spec.split(","):
        name, kind = entry.split()
        digits = len(kind) - len(kind.lstrip("0123456789"))
        fields.append((name, kind[digits:], int(kind[:digits] or 1)))
    return fields


# a twist with its covariance (TwistWithCovariance)
_TWIST_COV = _layout("lin 3f8, ang 3f8, cov 36f8")

# per type: the layout after the header, (ROS 1, CDR)
_LAYOUTS: dict[str, list[tuple[str, str, int]]] = {
    IMU_T: _layout("q 4f8, ocov 9f8, gyro 3f8, gcov 9f8, acc 3f8, acov 9f8"),
    FIX_T: _layout("status i1, service u2, lla 3f8, cov 9f8, cov_type u1"),
    MAG_T: _layout("field 3f8, cov 9f8"),
    TEMP_T: _layout("temp f8, var f8"),
    TWIST_T: _layout("lin 3f8, ang 3f8"),
    TWISTC_T: _TWIST_COV,
    # child_frame_id, pose (position, orientation, covariance), twist (linear, angular, cov.)
    ODOM_T: [*_layout("child str, pose 7f8, pcov 36f8"), *_TWIST_COV],
}


def _ros2_name(ros1_type: str) -> str:
    if "/msg/" in ros1_type or "/" not in ros1_type:
        return ros1_type
    pkg, name = ros1_type.split("/", 1)
    return f"{pkg}/msg/{name}"


def _ros1_deserializer(t: RawTopic) -> Callable[[bytes], Any]:
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    if t.msgdef:
        ts = get_typestore(Stores.EMPTY)
        ts.register(get_types_from_msg(t.msgdef, t.msgtype))
    else:
        ts = get_typestore(Stores.ROS1_NOETIC)
    return lambda raw: ts.deserialize_ros1(raw, t.msgtype)
