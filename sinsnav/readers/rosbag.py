"""ROS 1 bags (``.bag``) and the machinery shared with ROS 2 bags (folders with
``metadata.yaml``, ``.db3`` and ``.mcap`` files: :mod:`sinsnav.readers.mcap_ros2`, format
``ros2-bag``) -> the common stream.

Sources of messages
    ROS 1 (format 2.0): our own scanner (:func:`scan_ros1`), a compiled walk over the records
    that does not need the bag's index, so that a bag cut off by a crash (or an unindexed
    ``.bag.active``) still gives everything before the cut; uncompressed, bz2 and lz4 chunks.
    The file is memory-mapped and only the payloads of the types read are kept (a bag full
    of camera images costs no memory). Checked message for message against rosbags' reader.
    ROS 2: rosbags (``AnyReader``: sqlite3 and mcap storage, folders or bare files).
Decoding
    sensor_msgs/Imu, NavSatFix, MagneticField, Temperature, geometry_msgs/TwistStamped and
    TwistWithCovarianceStamped are decoded vectorised from the serialised bytes (ROS 1 and
    little-endian CDR layouts), after checking the layout on the first message against rosbags'
    deserialiser; a topic whose layout differs (another message definition, big-endian CDR)
    falls back to rosbags' deserialiser per message.
Topics
    Detected by message type: every ``sensor_msgs/Imu`` topic is an IMU (the one with most
    messages first), every ``NavSatFix`` topic a receiver. ``imu_topic=`` / ``gnss_topic=``
    choose one (then only that one is read); ``gnss_vel_topic=`` the GNSS velocity
    (auto: a TwistStamped / TwistWithCovarianceStamped topic whose name says GNSS or
    velocity, never a ``cmd_vel``); ``mag_topic=``.
Frames and units (REP-103: ROS is ENU world, FLU body; converted here, once)
    IMU gyro and accel: FLU -> FRD, (x, y, z) -> (x, -y, -z). At rest a ROS IMU reads +g on
    its up axis, so FRD reads (0, 0, -g) when level. Samples (``ImuKind.SAMPLE``) unless
    ``imu_kind="average"``. A covariance element 0 of -1 marks a missing quantity: an IMU
    topic without gyro or accel is not an IMU.
    ``Imu.orientation`` (quaternion ENU <- FLU, valid where covariance[0] != -1 and the norm is
    1) -> AttitudeRef: ``mat_nb = T @ R(q) @ D`` with ``T`` = ENU->NED (swap x/y, negate z) and
    ``D`` = diag(1, -1, -1) (FRD -> FLU), then Z-Y-X Euler.
    NavSatFix: height above the WGS-84 ellipsoid by the message's definition (many drivers put
    MSL there: ``gnss_height_datum="msl"`` says so). Status -1 -> no fix, 0 (fix) -> 3D,
    1 (SBAS) and 2 (GBAS) -> DGPS (NavSatFix cannot say RTK). ``position_covariance`` (ENU,
    m^2) -> h_acc = sqrt((var_E + var_N) / 2), v_acc = sqrt(var_U), where the covariance type
    is not 0 (unknown).
    Velocity: twist.linear ENU -> NED (y, x, -z), matched to the fix of the same stamp (within
    half a fix interval, at most 0.1 s); without a velocity topic every fix has
    ``vel_valid=False`` (position-only updates).
    MagneticField: tesla -> uT, FLU -> FRD. IMU temperature: a sensor_msgs/Temperature topic
    in the IMU topic's namespace (``/imu/temperature`` for ``/imu/data``), interpolated.
    No parameters: lever arm and GNSS delay come from the config (or ``/sinsnav/stream_info``).
Time
    Header stamps (epoch ns) -> integer microseconds since the Unix epoch: the log clock.
    Messages with a zero header stamp take their receive time (with a warning). Stamps are
    sorted and duplicates dropped (warning). GPS week / time of week are derived from the fix
    stamps taken as UTC (GPS = UTC + the leap seconds in force at that date: 16 s before
    2015-07-01, 17 s to 2016-12-31, 18 s since 2017), for stamps after 2000.
Writers (for the simulator's cross-format round trip)
    :func:`write_bag` (ROS 1), :func:`write_ros2_bag` (sqlite3 or mcap storage) and
    :func:`write_mcap_ros2` (a bare ``.mcap``) write a stream as Imu / NavSatFix /
    TwistWithCovarianceStamped / MagneticField topics plus ``/sinsnav/stream_info``
    (std_msgs/String, JSON: IMU kind, height datum, undulation, lever arm and delay), which this
    reader honours, so that a stream survives the trip.
"""

from __future__ import annotations

import bz2
import json
import math
import os
import re
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import LogReadError, MissingDataError, SinsnavError
from ..jit import njit
from ..rotations import euler_to_mat, mat_to_euler, mat_to_quat, quat_to_mat
from ..types import (
    AttitudeRef,
    Gap,
    GnssData,
    HeightDatum,
    ImuData,
    ImuKind,
    LogStream,
    MagData,
    find_gaps,
)
from .common import Notes, order_by_time, utc_us_to_gps

FORMAT_ROS1 = "ros1-bag"
FORMAT_ROS2 = "ros2-bag"  # folders, .db3 and .mcap files (sinsnav.readers.mcap_ros2)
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
INFO_TOPIC = "/sinsnav/stream_info"
TYPES_READ = (IMU_T, FIX_T, MAG_T, TEMP_T, TWIST_T, TWISTC_T)

# what damaged input makes numpy, the standard library and the container libraries raise
DAMAGE_ERRORS = (ValueError, TypeError, KeyError, IndexError, OverflowError, EOFError,
                 UnicodeDecodeError, MemoryError, RuntimeError, AttributeError, OSError)

TESLA_TO_UT = 1e6
EPOCH_2000_NS = 946_684_800 * 10**9
VEL_MATCH_MAX_S = 0.1
T_ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # ENU <-> NED
D_FRD_FLU = np.diag([1.0, -1.0, -1.0])  # FRD <-> FLU

# NavSatStatus.status -> GnssData.fix_type
_NAVSAT_FIX = {-1: 1, 0: 3, 1: 4, 2: 4}
_VEL_NAME = re.compile(r"(gps|gnss|fix|navsat|ublox|nmea|novatel|septentrio|rtk|vel)", re.IGNORECASE)


# --------------------------------------------------------------------------------------------
# Frame conversions (REP-103 -> the package conventions), vectorised
# --------------------------------------------------------------------------------------------


def flu_to_frd(v: np.ndarray) -> np.ndarray:
    """Body vectors FLU -> FRD (the same map back): (x, y, z) -> (x, -y, -z)."""
    v = np.asarray(v, np.float64)
    return v * np.array([1.0, -1.0, -1.0])


def enu_to_ned(v: np.ndarray) -> np.ndarray:
    """World vectors ENU -> NED (the same map back): (e, n, u) -> (n, e, -u)."""
    v = np.asarray(v, np.float64)
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], -1)


def ros_quat_to_mat_nb(q_xyzw: np.ndarray) -> np.ndarray:
    """mat_nb (FRD -> NED) from ROS orientation quaternions (x, y, z, w) that rotate FLU
    vectors into ENU: ``mat_nb = T @ R(q) @ D``."""
    q = np.asarray(q_xyzw, np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    r_ef = quat_to_mat(np.stack([q[..., 3], q[..., 0], q[..., 1], q[..., 2]], -1))
    return T_ENU_NED @ r_ef @ D_FRD_FLU


def mat_nb_to_ros_quat(mat_nb: np.ndarray) -> np.ndarray:
    """ROS orientation quaternions (x, y, z, w), ENU <- FLU, from mat_nb (inverse of
    :func:`ros_quat_to_mat_nb`)."""
    r_ef = T_ENU_NED @ np.asarray(mat_nb, np.float64) @ D_FRD_FLU
    q = mat_to_quat(r_ef)
    return np.stack([q[..., 1], q[..., 2], q[..., 3], q[..., 0]], -1)


# --------------------------------------------------------------------------------------------
# ROS 1 scanner
# --------------------------------------------------------------------------------------------


@njit
def _rd32(buf: np.ndarray, i: int) -> int:
    return (np.int64(buf[i]) | (np.int64(buf[i + 1]) << 8) | (np.int64(buf[i + 2]) << 16)
            | (np.int64(buf[i + 3]) << 24))


def _walk_ros1(buf: np.ndarray, start: int, end: int) -> tuple[np.ndarray, int, int]:
    """Walk ROS 1 records in ``buf[start:end]``: <u32 header length><header><u32 data
    length><data>, header fields <u32 length>name=value.

    Returns ((k, 8) int64 rows of op, conn, sec, nsec, header offset, header length, data
    offset, data length, one per record; a record cut by ``end`` whose header is complete is
    the last row), the offset reached and a status: 0 clean end, 1 a malformed record at the
    offset, 2 a record cut by ``end``. Two passes (count, then fill): growing the array inside
    the compiled loop would cost seconds of compilation.
    """
    k, _, _ = _walk_ros1_pass(buf, start, end, np.empty((0, 8), np.int64), False)
    out = np.empty((k, 8), np.int64)
    k, reached, status = _walk_ros1_pass(buf, start, end, out, True)
    return out[:k], int(reached), int(status)


@njit
def _walk_ros1_pass(buf: np.ndarray, start: int, end: int, out: np.ndarray, fill: bool):
    k = 0
    i = start
    status = 0
    while i < end:
        if i + 4 > end:
            status = 2
            break
        hl = _rd32(buf, i)
        h0 = i + 4
        h1 = h0 + hl
        if hl < 4 or hl > (1 << 24):
            status = 1
            break
        if h1 + 4 > end:
            status = 2
            break
        dl = _rd32(buf, h1)
        d0 = h1 + 4
        o = -1
        c = -1
        s = 0
        ns = 0
        j = h0
        bad = False
        while j < h1:
            if j + 4 > h1:
                bad = True
                break
            fl = _rd32(buf, j)
            f0 = j + 4
            f1 = f0 + fl
            if f1 > h1:
                bad = True
                break
            e = f0
            while e < f1 and buf[e] != 61:
                e += 1
            nl = e - f0
            v0 = e + 1
            if nl == 2 and buf[f0] == 111 and buf[f0 + 1] == 112 and v0 < f1:
                o = np.int64(buf[v0])
            elif nl == 4 and buf[f0] == 99 and buf[f0 + 1] == 111 and buf[f0 + 2] == 110 \
                    and buf[f0 + 3] == 110 and v0 + 4 <= f1:
                c = _rd32(buf, v0)
            elif nl == 4 and buf[f0] == 116 and buf[f0 + 1] == 105 and buf[f0 + 2] == 109 \
                    and buf[f0 + 3] == 101 and v0 + 8 <= f1:
                s = _rd32(buf, v0)
                ns = _rd32(buf, v0 + 4)
            j = f1
        if bad or o < 0:
            status = 1
            break
        if fill:
            out[k, 0] = o
            out[k, 1] = c
            out[k, 2] = s
            out[k, 3] = ns
            out[k, 4] = h0
            out[k, 5] = hl
            out[k, 6] = d0
            out[k, 7] = dl
        k += 1
        if d0 + dl > end:
            # cut by the end: reported (its header is complete) for the caller to use what
            # data there is (a chunk cut by the end of the file)
            status = 2
            i = d0 + dl
            break
        i = d0 + dl
    return k, i, status


def _fields(raw: bytes) -> dict[str, bytes]:
    """A ROS 1 header block: <u32 len>name=value ... -> {name: value}."""
    out: dict[str, bytes] = {}
    i = 0
    n = len(raw)
    while i + 4 <= n:
        ln = int.from_bytes(raw[i:i + 4], "little")
        f = raw[i + 4:i + 4 + ln]
        i += 4 + ln
        k = f.find(b"=")
        if k > 0:
            out[f[:k].decode("ascii", "replace")] = f[k + 1:]
    return out


def _ros2_name(ros1_type: str) -> str:
    if "/msg/" in ros1_type or "/" not in ros1_type:
        return ros1_type
    pkg, name = ros1_type.split("/", 1)
    return f"{pkg}/msg/{name}"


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
        return self.data[o:o + n].tobytes()


def scan_ros1(path: Path, buf: np.ndarray, notes: Notes,
              wanted: Callable[[str, str], bool] | None = None
              ) -> tuple[dict[str, RawTopic], dict]:
    """Every message of a ROS 1 (v2.0) bag by a linear walk over its records.

    buf : (n,) uint8, the file (a memory map does: only the chunks walked are paged in).
    wanted : (topic, ROS 2 type name) -> keep its payloads; the others are counted only (a bag
        of camera images keeps none of them in memory). None keeps everything.
    Returns ({topic: RawTopic}, meta). Raises LogReadError where no record can be read.
    """
    n = buf.size
    start = len(ROS1_MAGIC)
    rec, reached, status = _walk_ros1(buf, start, n)
    op, hoff, hlen, doff, dlen = rec[:, 0], rec[:, 4], rec[:, 5], rec[:, 6], rec[:, 7]
    meta: dict[str, Any] = {"chunks": 0, "truncated_at": None}
    if not op.size:
        raise LogReadError("no ROS 1 record could be read after the magic (damaged bag)", path)
    truncated = status == 2
    if status == 1:
        notes.add(f"malformed record at byte {reached}: the rest of the bag is ignored")
    if truncated:
        meta["truncated_at"] = int(reached if doff[-1] + dlen[-1] <= n else hoff[-1] - 4)
    conns: dict[int, dict[str, Any]] = {}
    counts: dict[int, int] = {}  # messages per connection, kept or not
    pieces: list[np.ndarray] = []  # data arrays the message offsets refer to
    msg_parts: list[tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
    compressed: dict[str, int] = {}
    lost = 0

    def add_conn(h: dict[str, bytes], data: bytes) -> None:
        if "conn" not in h:
            return
        cid = int.from_bytes(h["conn"][:4], "little")
        f = _fields(data)
        if cid in conns:
            return
        conns[cid] = {
            "topic": (h.get("topic") or f.get("topic") or b"").decode("utf-8", "replace"),
            "type": f.get("type", b"").decode("utf-8", "replace"),
            "md5": f.get("md5sum", b"").decode("ascii", "replace"),
            "msgdef": f.get("message_definition", b"").decode("utf-8", "replace"),
        }

    for r in range(op.size):
        o = int(op[r])
        h0, hl, d0, dl = int(hoff[r]), int(hlen[r]), int(doff[r]), int(dlen[r])
        cut = d0 + dl > n
        if o == 7:
            if not cut:
                add_conn(_fields(buf[h0:h0 + hl].tobytes()), buf[d0:d0 + dl].tobytes())
            continue
        if o != 5:
            continue
        meta["chunks"] += 1
        h = _fields(buf[h0:h0 + hl].tobytes())
        comp = h.get("compression", b"none").decode("ascii", "replace")
        size = int.from_bytes(h.get("size", b"\0\0\0\0")[:4], "little")
        end = min(d0 + dl, n)
        if comp == "none":
            chunk = buf[d0:end]
        else:
            compressed[comp] = compressed.get(comp, 0) + 1
            raw = buf[d0:end].tobytes()
            try:
                if comp == "bz2":
                    dec = bz2.BZ2Decompressor()
                    out = dec.decompress(raw, max_length=max(size, 1))
                elif comp == "lz4":
                    import lz4.frame

                    out = lz4.frame.decompress(raw)
                else:
                    notes.add(f"chunk compression {comp!r} is not supported: chunk skipped")
                    lost += 1
                    continue
            except (OSError, ValueError, RuntimeError, EOFError) as err:
                notes.add(f"a {comp} chunk at byte {h0 - 4} cannot be decompressed ({err}): "
                          "skipped")
                lost += 1
                continue
            chunk = np.frombuffer(out, np.uint8)
        irec, _reach, ist = _walk_ros1(chunk, 0, chunk.size)
        iop, icn, isec, insec, ihoff, ihlen, idoff, idlen = irec.T
        if ist == 1:
            notes.add(f"malformed record inside the chunk at byte {h0 - 4}: rest of the chunk "
                      "skipped")
        for q in np.flatnonzero(iop == 7).tolist():
            a, b = int(idoff[q]), int(idlen[q])
            if a + b <= chunk.size:
                add_conn(_fields(chunk[int(ihoff[q]):int(ihoff[q] + ihlen[q])].tobytes()),
                         chunk[a:a + b].tobytes())
        m = (iop == 2) & (idoff + idlen <= chunk.size)
        for c in np.unique(icn[m]).tolist():
            counts[c] = counts.get(c, 0) + int((icn[m] == c).sum())
        if wanted is not None:
            keep_ids = np.array([c for c, info in conns.items()
                                 if wanted(info["topic"], _ros2_name(info["type"]))], np.int64)
            m &= np.isin(icn, keep_ids)
        if m.any():
            # only the wanted payloads, gathered into one compact array
            starts, lens = idoff[m], idlen[m]
            new_off = np.concatenate([[0], np.cumsum(lens)[:-1]])
            gather = np.repeat(starts - new_off, lens) + np.arange(int(lens.sum()))
            msg_parts.append((len(pieces), icn[m], isec[m] * 10**9 + insec[m], new_off, lens,
                              np.zeros(0)))
            pieces.append(np.asarray(chunk)[gather])
    meta["compression"] = compressed
    if lost:
        meta["lost_chunks"] = lost
    if truncated:
        at = meta["truncated_at"]
        notes.add(f"truncated: the bag ends inside a record at byte {at} (file size {n}); "
                  "using the messages before the cut")
    meta["truncated"] = truncated
    # one data array for everything (uncompressed chunks are views of the file)
    bases = np.cumsum([0] + [p.size for p in pieces])
    data = np.concatenate(pieces) if pieces else np.empty(0, np.uint8)
    if not msg_parts:
        topics0: dict[str, RawTopic] = {}
        for c, info in conns.items():
            t0 = topics0.setdefault(info["topic"], RawTopic(
                topic=info["topic"], msgtype=_ros2_name(info["type"]), dialect="ros1",
                md5=info["md5"], msgdef=info["msgdef"]))
            t0.count += counts.get(c, 0)
        return topics0, {**meta, "connections": conns}
    cid = np.concatenate([p[1] for p in msg_parts])
    tns = np.concatenate([p[2] for p in msg_parts])
    offs = np.concatenate([p[3] + bases[p[0]] for p in msg_parts])
    lens = np.concatenate([p[4] for p in msg_parts])
    topics: dict[str, RawTopic] = {}
    unknown = np.setdiff1d(np.unique(cid), np.array(sorted(conns), np.int64))
    if unknown.size:
        notes.add(f"{int(np.isin(cid, unknown).sum())} messages of {unknown.size} connections "
                  "without a connection record: skipped")
    by_topic: dict[str, list[int]] = {}
    for c, info in conns.items():
        by_topic.setdefault(info["topic"], []).append(c)
    for topic, cids in by_topic.items():
        sel = np.flatnonzero(np.isin(cid, np.array(cids, np.int64)))
        info = conns[cids[0]]
        topics[topic] = RawTopic(topic=topic, msgtype=_ros2_name(info["type"]), dialect="ros1",
                                 count=sum(counts.get(c, 0) for c in cids), md5=info["md5"],
                                 msgdef=info["msgdef"], data=data, offs=offs[sel],
                                 lens=lens[sel], recv_ns=tns[sel])
    return topics, {**meta, "connections": conns}


def _ros1_deserializer(t: RawTopic) -> Callable[[bytes], Any]:
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    if t.msgdef:
        ts = get_typestore(Stores.EMPTY)
        ts.register(get_types_from_msg(t.msgdef, t.msgtype))
    else:
        ts = get_typestore(Stores.ROS1_NOETIC)
    return lambda raw: ts.deserialize_ros1(raw, t.msgtype)


# --------------------------------------------------------------------------------------------
# ROS 2 (rosbags) and MCAP (mcap library, for damaged files)
# --------------------------------------------------------------------------------------------


def read_ros2_topics(path: Path, notes: Notes, wanted: Callable[[str, str], bool]
                     ) -> tuple[dict[str, RawTopic], dict]:
    """The messages of the wanted (topic, type) connections of a ROS 2 bag (folder, .db3 or
    .mcap) through rosbags. Every rosbags error is re-raised as LogReadError."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    topics: dict[str, RawTopic] = {}
    meta: dict[str, Any] = {}
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as r:
            ts = r.typestore
            all_conns = list(r.connections)
            distro = [getattr(x, "ros_distro", None) for x in r.readers]
            meta["ros_distro"] = next((str(d) for d in distro if d), None)
            chosen = [c for c in all_conns if wanted(c.topic, c.msgtype)]
            for c in all_conns:
                t = topics.get(c.topic)
                if t is None:
                    topics[c.topic] = RawTopic(topic=c.topic, msgtype=c.msgtype, dialect="cdr",
                                               count=int(c.msgcount))
                else:
                    t.count += int(c.msgcount)
            chunks: dict[str, list[bytes]] = {}
            times: dict[str, list[int]] = {}
            if chosen:
                for c, tstamp, raw in r.messages(connections=chosen):
                    chunks.setdefault(c.topic, []).append(bytes(raw))
                    times.setdefault(c.topic, []).append(tstamp)
    except SinsnavError:
        raise
    except Exception as err:  # rosbags (and sqlite, yaml, zstd) raise many types when damaged
        raise LogReadError(f"cannot read the ROS 2 bag: {type(err).__name__}: {err}",
                           path) from err
    for name, raws in chunks.items():
        t = topics[name]
        _fill(t, raws, times[name])
        t.deserialize = _cdr_deserializer(ts, t.msgtype)
    return topics, meta


def _cdr_deserializer(ts: Any, typ: str) -> Callable[[bytes], Any]:
    return lambda raw: ts.deserialize_cdr(raw, typ)


def _fill(t: RawTopic, raws: list[bytes], times: list[int]) -> None:
    lens = np.fromiter((len(x) for x in raws), np.int64, len(raws))
    t.data = np.frombuffer(b"".join(raws), np.uint8)
    t.offs = np.concatenate([[0], np.cumsum(lens)[:-1]]).astype(np.int64)
    t.lens = lens
    # receive times are uint64 in the containers: a damaged one beyond int64 is unknown (0)
    t.recv_ns = np.fromiter((x if 0 <= x < 2**63 else 0 for x in times), np.int64, len(times))
    t.count = len(raws)


def read_mcap_stream(path: Path, notes: Notes, wanted: Callable[[str, str], bool]
                     ) -> tuple[dict[str, RawTopic], dict]:
    """The messages of an MCAP file read record by record with the mcap library (no index,
    no footer needed), up to the first damaged record. ROS 2 (cdr) channels only."""
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    schemas: dict[int, tuple[str, str, str]] = {}
    channels: dict[int, tuple[str, str, str]] = {}
    raws: dict[str, list[bytes]] = {}
    times: dict[str, list[int]] = {}
    counts: dict[str, int] = {}
    n = 0
    problem = None
    try:
        with path.open("rb") as fh:
            for rec in StreamReader(fh, skip_magic=False).records:
                n += 1
                if isinstance(rec, Schema):
                    schemas[rec.id] = (rec.name, rec.encoding, rec.data.decode("utf-8", "replace"))
                elif isinstance(rec, Channel):
                    sch = schemas.get(rec.schema_id, ("", "", ""))
                    channels[rec.id] = (rec.topic, _ros2_name(sch[0]), rec.message_encoding)
                elif isinstance(rec, Message):
                    ch = channels.get(rec.channel_id)
                    if ch is None:
                        continue
                    counts[ch[0]] = counts.get(ch[0], 0) + 1
                    if ch[2] == "cdr" and wanted(ch[0], ch[1]):
                        raws.setdefault(ch[0], []).append(bytes(rec.data))
                        times.setdefault(ch[0], []).append(int(rec.log_time))
    except Exception as err:  # noqa: BLE001 - the mcap library raises many types here
        problem = f"{type(err).__name__}: {err}".rstrip(": ")
    if not n:
        raise LogReadError(f"no MCAP record could be read ({problem})", path)
    if problem:
        notes.add(f"the MCAP file is damaged or cut off after {n} records ({problem}): read "
                  "record by record, using the messages before")
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    for name, enc, text in schemas.values():
        if enc == "ros2msg" and text:
            try:
                ts.register(get_types_from_msg(text, _ros2_name(name)))
            except Exception:  # noqa: BLE001, S110 - a damaged schema: defaults stay
                pass
    topics: dict[str, RawTopic] = {}
    for topic, typ, enc in channels.values():
        if topic in topics:
            continue
        t = RawTopic(topic=topic, msgtype=typ, dialect="cdr" if enc == "cdr" else enc,
                     count=counts.get(topic, 0))
        if topic in raws:
            _fill(t, raws[topic], times[topic])
            t.deserialize = _cdr_deserializer(ts, typ)
        topics[topic] = t
    return topics, {"truncated": problem is not None, "mcap_records": n}


# --------------------------------------------------------------------------------------------
# Vectorised decoders (layouts of ROS 1 and little-endian CDR), with per-message fallback
# --------------------------------------------------------------------------------------------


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


# per type: the layout after the header, (ROS 1, CDR): list of (name, kind, count)
_LAYOUTS: dict[str, list[tuple[str, str, int]]] = {
    IMU_T: [("q", "f8", 4), ("ocov", "f8", 9), ("gyro", "f8", 3), ("gcov", "f8", 9),
            ("acc", "f8", 3), ("acov", "f8", 9)],
    FIX_T: [("status", "i1", 1), ("service", "u2", 1), ("lla", "f8", 3), ("cov", "f8", 9),
            ("cov_type", "u1", 1)],
    MAG_T: [("field", "f8", 3), ("cov", "f8", 9)],
    TEMP_T: [("temp", "f8", 1), ("var", "f8", 1)],
    TWIST_T: [("lin", "f8", 3), ("ang", "f8", 3)],
    TWISTC_T: [("lin", "f8", 3), ("ang", "f8", 3), ("cov", "f8", 36)],
}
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
        cols["frame_id"] = np.array([data[f0:f0 + fl].tobytes().rstrip(b"\0")
                                     .decode("utf-8", "replace")], dtype=object)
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
        cols["q"] = np.array([[m.orientation.x, m.orientation.y, m.orientation.z,
                               m.orientation.w] for m in msgs], float).reshape(-1, 4)
        cols["ocov"] = np.array([m.orientation_covariance for m in msgs], float).reshape(-1, 9)
        cols["gyro"] = np.array([v3(m.angular_velocity) for m in msgs], float).reshape(-1, 3)
        cols["gcov"] = np.array([m.angular_velocity_covariance for m in msgs],
                                float).reshape(-1, 9)
        cols["acc"] = np.array([v3(m.linear_acceleration) for m in msgs], float).reshape(-1, 3)
        cols["acov"] = np.array([m.linear_acceleration_covariance for m in msgs],
                                float).reshape(-1, 9)
    elif msgtype == FIX_T:
        cols["status"] = np.array([m.status.status for m in msgs], np.int64)
        cols["service"] = np.array([m.status.service for m in msgs], np.int64)
        cols["lla"] = np.array([[m.latitude, m.longitude, m.altitude] for m in msgs],
                               float).reshape(-1, 3)
        cols["cov"] = np.array([m.position_covariance for m in msgs], float).reshape(-1, 9)
        cols["cov_type"] = np.array([m.position_covariance_type for m in msgs], np.int64)
    elif msgtype == MAG_T:
        cols["field"] = np.array([v3(m.magnetic_field) for m in msgs], float).reshape(-1, 3)
        cols["cov"] = np.array([m.magnetic_field_covariance for m in msgs],
                               float).reshape(-1, 9)
    elif msgtype == TEMP_T:
        cols["temp"] = np.array([m.temperature for m in msgs], float)
        cols["var"] = np.array([m.variance for m in msgs], float)
    elif msgtype in (TWIST_T, TWISTC_T):
        tw = [m.twist.twist if msgtype == TWISTC_T else m.twist for m in msgs]
        cols["lin"] = np.array([v3(x.linear) for x in tw], float).reshape(-1, 3)
        cols["ang"] = np.array([v3(x.angular) for x in tw], float).reshape(-1, 3)
        if msgtype == TWISTC_T:
            cols["cov"] = np.array([m.twist.covariance for m in msgs], float).reshape(-1, 36)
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
        except Exception:  # noqa: BLE001 - a damaged message definition: fast path alone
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
            except Exception:  # noqa: BLE001 - the deserialiser rejects it: layout stands
                fast_ok = True
            if not fast_ok:
                notes.add(f"{t.topic}: not the standard {t.msgtype} layout; decoded message "
                          "by message")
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
            except Exception:  # noqa: BLE001 - a damaged message: skipped, counted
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
                out.append(raw[4:4 + ln].decode("utf-8"))
            else:
                ln = int.from_bytes(raw[4:8], "little")
                out.append(raw[8:8 + ln].rstrip(b"\0").decode("utf-8"))
        except (UnicodeDecodeError, ValueError):
            continue
    return out


# --------------------------------------------------------------------------------------------
# Entry points
# --------------------------------------------------------------------------------------------


def sniff(path: str | Path, head: bytes) -> bool:
    """A ROS 1 bag: the magic ``#ROSBAG V`` (any version; :func:`read` says which it
    supports). ROS 2 bags are :mod:`sinsnav.readers.mcap_ros2`'s."""
    return head.startswith(b"#ROSBAG V")


def read(path: str | Path, imu: int | None = None, **options: Any) -> LogStream:
    """Read a ROS 1 bag (or, handed on to :func:`sinsnav.readers.mcap_ros2.read`, a ROS 2 bag)
    into the common stream (see the module docstring).

    Options: ``imu_topic``, ``gnss_topic``, ``gnss_vel_topic``, ``mag_topic`` (topic names),
    ``imu_kind`` ("sample" or "average"), ``gnss_height_datum`` ("ellipsoid" or "msl").
    ``imu``, if given, must name an IMU instance (MissingDataError otherwise).
    """
    p = Path(path)
    if not p.exists():
        raise LogReadError("no such file or folder", p)
    if p.is_file() and p.name == "metadata.yaml":
        p = p.parent
    notes = Notes(p)
    if p.is_file():
        head = _head(p)
        if head.startswith(b"#ROSBAG V") and not head.startswith(ROS1_MAGIC):
            raise LogReadError(f"ROS bag version {head[9:12].decode('ascii', 'replace')} is "
                               "not supported (only 2.0)", p)
        if head.startswith(ROS1_MAGIC):
            try:
                buf = np.memmap(p, dtype=np.uint8, mode="r")
                topics, meta = scan_ros1(p, buf, notes, _wanted(options))
            except SinsnavError:
                raise
            except DAMAGE_ERRORS as err:
                raise LogReadError(f"the bag is damaged ({type(err).__name__}: {err})",
                                   p) from err
            meta["file_size"] = int(buf.size)
            return build_stream(p, FORMAT_ROS1, topics, meta, notes, imu, options)
        if not head.startswith((SQLITE_MAGIC, MCAP_MAGIC)):
            raise LogReadError("not a ROS bag (no ROS 1 magic, not a ROS 2 .db3, .mcap or "
                               "folder)", p)
    from . import mcap_ros2

    return mcap_ros2.read(p, imu=imu, **options)


def _head(p: Path) -> bytes:
    try:
        with p.open("rb") as fh:
            return fh.read(64)
    except OSError as err:
        raise LogReadError(f"cannot read: {err.strerror or err}", p) from err


def _size(p: Path) -> int:
    if p.is_file():
        return p.stat().st_size
    return sum(f.stat().st_size for f in p.rglob("*") if f.is_file())


def _wanted(options: dict[str, Any]) -> Callable[[str, str], bool]:
    return lambda topic, typ: typ in TYPES_READ or (typ == STRING_T and topic == INFO_TOPIC)


def log_config(stream: LogStream) -> dict[str, dict[str, Any]]:
    """ROS bags carry no lever arm or GNSS delay; a stream written by :func:`write_bag` and
    friends carries them in ``/sinsnav/stream_info`` (returned here in the schema form of
    ``sinsnav.config.resolve(log_params=...)``)."""
    cfg = (stream.meta.get("stream_info") or {}).get("log_config") or {}
    return {k: dict(v) for k, v in cfg.items() if isinstance(v, dict)}


def nav_params(stream: LogStream) -> dict[str, Any]:
    g = log_config(stream).get("gnss", {})
    lever = g.get("lever_arm_m")
    delay = g.get("delay_s")
    src = "/sinsnav/stream_info" if g else None
    return {
        "antenna_pos_m": None, "antenna_param": None, "imu_pos_m": None, "imu_param": None,
        "lever_arm_m": list(lever) if lever is not None else None,
        "delay_s": delay,
        "delay_source": src or "a ROS bag carries no GNSS delay or lever arm: configure them",
    }


# --------------------------------------------------------------------------------------------
# Building the stream
# --------------------------------------------------------------------------------------------


def _pick(topics: dict[str, RawTopic], types: tuple[str, ...], chosen: str | None, what: str,
          path: Path) -> list[RawTopic]:
    """Topics of the given types, most messages first; only ``chosen`` if it is given."""
    have = [t for t in topics.values() if t.msgtype in types]
    if chosen is not None:
        t = topics.get(chosen)
        if t is None or t.msgtype not in types:
            names = ", ".join(sorted(x.topic for x in have)) or "none"
            got = "" if t is None else f" (it is {t.msgtype})"
            raise MissingDataError(f"no {what} topic {chosen!r} in the bag{got}; "
                                   f"{'/'.join(x.rsplit('/', 1)[-1] for x in types)} topics: "
                                   f"{names}", path)
        return [t]
    return sorted(have, key=lambda t: (-t.count, t.topic))


def _times(cols: dict[str, np.ndarray], topic: str, notes: Notes) -> np.ndarray:
    """Header stamps in us; zero stamps take the receive time (said)."""
    st = cols["stamp_ns"].astype(np.int64)
    zero = st <= 0
    if zero.any():
        notes.add(f"{topic}: {int(zero.sum())} of {st.size} messages have a zero header stamp: "
                  "their receive time is used")
        st = np.where(zero, cols["recv_ns"], st)
    return st // 1000


def _info(topics: dict[str, RawTopic], notes: Notes) -> dict[str, Any]:
    t = topics.get(INFO_TOPIC)
    if t is None or t.msgtype != STRING_T or not t.offs.size:
        return {}
    for text in _strings(t)[::-1]:
        try:
            d = json.loads(text)
        except ValueError:
            continue
        if isinstance(d, dict) and d.get("sinsnav_stream_info"):
            return d
    return {}


def _build_imus(topics, path, notes, options, info, meta):
    imus: list[ImuData] = []
    atts: list[AttitudeRef] = []
    kind_opt = options.get("imu_kind") or info.get("imu_kind") or "sample"
    try:
        kind = ImuKind(kind_opt)
    except ValueError:
        raise MissingDataError(f"imu_kind must be 'sample' or 'average', not {kind_opt!r}",
                               path) from None
    temps = [t for t in topics.values() if t.msgtype == TEMP_T]
    chosen = _pick(topics, (IMU_T,), options.get("imu_topic"), "IMU", path)
    frames = {}
    for t in chosen:
        if not t.offs.size:
            notes.add(f"{t.topic}: no messages")
            continue
        c = decode(t, notes)
        if not c:
            continue
        frames[t.topic] = str(c["frame_id"][0])
        tu = _times(c, t.topic, notes)
        gyro = flu_to_frd(c["gyro"])
        acc = flu_to_frd(c["acc"])
        has = (c["gcov"][:, 0] != -1) & (c["acov"][:, 0] != -1)
        fin = np.isfinite(gyro).all(axis=1) & np.isfinite(acc).all(axis=1)
        use = has & fin
        if not use.any():
            notes.add(f"{t.topic}: no angular velocity or acceleration (covariance -1): not an "
                      "IMU")
        else:
            if (~use).any():
                notes.add(f"{t.topic}: dropped {int((~use).sum())} samples without (finite) "
                          "rates or accelerations")
            idx = np.flatnonzero(use)
            idx = idx[order_by_time(tu[idx], t.topic, notes)]
            temp = _temperature_for(t.topic, temps, tu[idx], notes)
            imus.append(ImuData(time_us=tu[idx], gyro=gyro[idx], accel=acc[idx], kind=kind,
                                temperature_c=temp, instance=len(imus), name=t.topic,
                                source=str(path)))
        q = c["q"]
        qn = np.linalg.norm(q, axis=1)
        ov = (c["ocov"][:, 0] != -1) & np.isfinite(q).all(axis=1) & (np.abs(qn - 1) < 0.01)
        if ov.any():
            idx = np.flatnonzero(ov)
            idx = idx[order_by_time(tu[idx], f"{t.topic}.orientation", Notes(path))]
            r, pch, y = mat_to_euler(ros_quat_to_mat_nb(q[idx]))
            atts.append(AttitudeRef(time_us=tu[idx], roll_deg=np.degrees(r),
                                    pitch_deg=np.degrees(pch),
                                    yaw_deg=np.mod(np.degrees(y), 360.0),
                                    name=f"{t.topic}.orientation", source=str(path),
                                    heading_valid=False))
    meta["imu_topics"] = [d.name for d in imus]
    meta["imu_kind_from"] = ("option" if options.get("imu_kind") else
                             INFO_TOPIC if info.get("imu_kind") else
                             "default (sensor_msgs/Imu values are samples)")
    meta["frame_ids"] = frames
    return tuple(imus), tuple(atts)


def _temperature_for(imu_topic: str, temps: list[RawTopic], t_us: np.ndarray, notes: Notes):
    """sensor_msgs/Temperature of the IMU's namespace (e.g. /imu/temperature for
    /imu/data), interpolated onto the IMU stamps."""
    ns = imu_topic.rsplit("/", 1)[0]
    for tt in temps:
        if tt.topic.rsplit("/", 1)[0] != ns or not tt.offs.size:
            continue
        c = decode(tt, notes)
        if not c:
            continue
        tu = _times(c, tt.topic, notes)
        v = c["temp"]
        ok = np.isfinite(v)
        if not ok.any():
            continue
        o = np.argsort(tu[ok], kind="stable")
        return np.interp(t_us.astype(float), tu[ok][o].astype(float), v[ok][o])
    return None


def _vel_topic(topics: dict[str, RawTopic], fix_topic: str | None, chosen: str | None,
               path: Path) -> RawTopic | None:
    if chosen is not None:
        return _pick(topics, (TWIST_T, TWISTC_T), chosen, "GNSS velocity", path)[0]
    cands = [t for t in topics.values() if t.msgtype in (TWIST_T, TWISTC_T)
             and "cmd" not in t.topic.lower() and _VEL_NAME.search(t.topic)]
    if not cands:
        return None
    ns = fix_topic.rsplit("/", 1)[0] if fix_topic else None
    cands.sort(key=lambda t: (t.topic.rsplit("/", 1)[0] != ns, -t.count, t.topic))
    return cands[0]


def _build_gnss(topics, path, notes, options, info, meta) -> tuple[GnssData, ...]:
    chosen = _pick(topics, (FIX_T,), options.get("gnss_topic"), "GNSS", path)
    datum_opt = options.get("gnss_height_datum") or info.get("height_datum") or "ellipsoid"
    try:
        datum = HeightDatum(datum_opt)
    except ValueError:
        raise MissingDataError(f"gnss_height_datum must be 'ellipsoid' or 'msl', not "
                               f"{datum_opt!r}", path) from None
    out = []
    vel_used = None
    for t in chosen:
        if not t.offs.size:
            notes.add(f"{t.topic}: no messages")
            continue
        c = decode(t, notes)
        if not c:
            continue
        tu = _times(c, t.topic, notes)
        idx = order_by_time(tu, t.topic, notes)
        tu = tu[idx]
        c = {k: (v[idx] if k != "frame_id" else v) for k, v in c.items()}
        n = tu.size
        lat, lon, alt = c["lla"][:, 0], c["lla"][:, 1], c["lla"][:, 2]
        st = c["status"]
        fix = np.full(n, 1, np.int64)
        for s, f in _NAVSAT_FIX.items():
            fix[st == s] = f
        hpos = np.isfinite(lat) & np.isfinite(lon) & (np.abs(lat) <= 90) & (np.abs(lon) <= 360)
        fix = np.where(~hpos, np.minimum(fix, 1), fix)
        fix = np.where(hpos & (fix >= 3) & ~np.isfinite(alt), 2, fix)
        cov = c["cov"]
        known = c["cov_type"] != 0
        with np.errstate(invalid="ignore"):
            h = np.sqrt(0.5 * (cov[:, 0] + cov[:, 4]))
            v = np.sqrt(cov[:, 8])
        h_acc = np.where(known & np.isfinite(h) & (h > 0), h, np.nan)
        v_acc = np.where(known & np.isfinite(v) & (v > 0), v, np.nan)
        vel = np.full((n, 3), np.nan)
        vvalid = np.zeros(n, bool)
        s_acc = np.full(n, np.nan)
        vt = _vel_topic(topics, t.topic, options.get("gnss_vel_topic"), path) if not out \
            else None
        if vt is not None and vt.offs.size:
            vc = decode(vt, notes)
            if vc:
                tv = _times(vc, vt.topic, notes)
                o = order_by_time(tv, vt.topic, notes)
                tv = tv[o]
                lin = enu_to_ned(vc["lin"][o])
                tol = VEL_MATCH_MAX_S * 1e6
                if n > 1:
                    tol = min(tol, 0.5 * float(np.median(np.diff(tu))))
                j = np.clip(np.searchsorted(tv, tu), 1, max(tv.size - 1, 1))
                if tv.size > 1:
                    j = np.where(np.abs(tv[j - 1] - tu) <= np.abs(tv[j] - tu), j - 1, j)
                else:
                    j = np.zeros(n, np.int64)
                near = np.abs(tv[j] - tu) <= tol
                vel[near] = lin[j[near]]
                vvalid = near & (fix >= 3) & np.isfinite(vel).all(axis=1)
                if "cov" in vc:
                    cv = vc["cov"][o][j]
                    with np.errstate(invalid="ignore"):
                        s = np.sqrt(0.5 * (cv[:, 0] + cv[:, 7]))
                    s_acc = np.where(near & np.isfinite(s) & (s > 0), s, np.nan)
                vel_used = vt.topic
                if not vvalid.any():
                    notes.add(f"{vt.topic}: no velocity message matches a fix stamp: "
                              "position-only updates")
        week, tow = utc_us_to_gps(tu)
        epoch_ok = tu * 1000 > EPOCH_2000_NS
        week = np.where(epoch_ok, week, -1)
        tow = np.where(epoch_ok, tow, -1)
        und = info.get("undulation_m")
        und_a = None if und is None else np.full(n, float(und))
        out.append(GnssData(time_us=tu, lat_deg=lat, lon_deg=lon, height_m=alt, vel_ned=vel,
                            vel_valid=vvalid, fix_type=fix, height_datum=datum,
                            undulation_m=und_a, h_acc_m=h_acc, v_acc_m=v_acc, s_acc_mps=s_acc,
                            gps_week=week, gps_tow_ms=tow, instance=len(out), name=t.topic,
                            source=str(path)))
    meta["gnss_topics"] = [g.name for g in out]
    meta["gnss_velocity_topic"] = vel_used
    meta["gnss_height_datum_from"] = ("option" if options.get("gnss_height_datum") else
                                      INFO_TOPIC if info.get("height_datum") else
                                      "NavSatFix definition (ellipsoid)")
    if out and any(g.gps_week[0] >= 0 for g in out if len(g)):
        meta["gps_time_from"] = "NavSatFix header stamps taken as UTC (leap seconds by date)"
    if out and vel_used is None:
        meta["gnss_velocity"] = "none in the bag: position-only GNSS updates"
    return tuple(out)


def _build_mags(topics, path, notes, options) -> tuple[MagData, ...]:
    out = []
    for t in _pick(topics, (MAG_T,), options.get("mag_topic"), "magnetometer", path):
        if not t.offs.size:
            continue
        c = decode(t, notes)
        if not c:
            continue
        tu = _times(c, t.topic, notes)
        f = flu_to_frd(c["field"]) * TESLA_TO_UT
        ok = np.isfinite(f).all(axis=1)
        idx = np.flatnonzero(ok)
        idx = idx[order_by_time(tu[idx], t.topic, notes)]
        if idx.size:
            out.append(MagData(time_us=tu[idx], field_ut=f[idx], instance=len(out),
                               name=t.topic, source=str(path)))
    return tuple(out)


def build_stream(path: Path, fmt: str, topics: dict[str, RawTopic], meta: dict, notes: Notes,
                 imu: int | None, options: dict[str, Any]) -> LogStream:
    try:
        info = _info(topics, notes)
        imus, atts = _build_imus(topics, path, notes, options, info, meta)
        gnss = _build_gnss(topics, path, notes, options, info, meta)
        mags = _build_mags(topics, path, notes, options)
    except SinsnavError:
        raise
    except DAMAGE_ERRORS as err:
        raise LogReadError(f"the bag holds damaged data ({type(err).__name__}: {err})",
                           path) from err
    if not topics:
        notes.add("the bag holds no messages")
    gaps: list[Gap] = []
    for d in (*imus, *gnss):
        gaps.extend(find_gaps(d.name, d.time_us))
    meta["topics"] = {t.topic: {"type": t.msgtype, "count": t.count}
                      for t in sorted(topics.values(), key=lambda x: x.topic)}
    meta["time_source"] = "header stamps (us since the Unix epoch)"
    meta.pop("connections", None)
    if info:
        meta["stream_info"] = info
    distro = meta.get("ros_distro")
    firmware = (info.get("firmware") or
                ("ROS 1" if fmt == FORMAT_ROS1 else f"ROS 2 {distro}" if distro else "ROS 2"))
    stream = LogStream(source=str(path), format=fmt, imus=imus, gnss=gnss, mags=mags,
                       attitude_ref=atts, params={}, firmware=firmware,
                       vehicle_type=str(info.get("vehicle_type", "")), gaps=tuple(gaps),
                       warnings=notes.prefixed(), truncated=bool(meta.get("truncated")),
                       meta=meta)
    meta["nav_params"] = nav_params(stream)
    notes.emit()
    if imu is not None:
        stream.imu(imu)
    return stream


# --------------------------------------------------------------------------------------------
# Writers (the simulator's cross-format round trip)
# --------------------------------------------------------------------------------------------


def _stream_info(stream: LogStream, log_config: dict | None) -> str:
    imu = stream.imus[0] if stream.imus else None
    g = stream.primary_gnss() if any(x.has_fix.any() for x in stream.gnss) else (
        stream.gnss[0] if stream.gnss else None)
    und = None
    if g is not None and np.isfinite(g.undulation_m).any():
        und = float(np.nanmedian(g.undulation_m))
    d = {"sinsnav_stream_info": 1, "source": stream.source, "source_format": stream.format,
         "firmware": stream.firmware, "vehicle_type": stream.vehicle_type,
         "imu_kind": imu.kind.value if imu is not None else None,
         "height_datum": g.height_datum.value if g is not None else None,
         "undulation_m": und, "log_config": log_config or {}}
    return json.dumps(d)


def _ros_messages(stream: LogStream, ts, ros1: bool, log_config: dict | None,
                  topics: dict[str, str]) -> list[tuple[str, str, int, Any]]:
    """(topic, msgtype, time_ns, message) of a stream, in time order."""
    T = ts.types
    Time = T["builtin_interfaces/msg/Time"]
    Header = T["std_msgs/msg/Header"]
    V3 = T["geometry_msgs/msg/Vector3"]
    Quat = T["geometry_msgs/msg/Quaternion"]

    def header(tns: int, frame: str):
        st = Time(sec=int(tns // 10**9), nanosec=int(tns % 10**9))
        return Header(seq=0, stamp=st, frame_id=frame) if ros1 else Header(stamp=st,
                                                                           frame_id=frame)

    out: list[tuple[str, str, int, Any]] = []
    out.append((INFO_TOPIC, STRING_T, 0, T[STRING_T](data=_stream_info(stream, log_config))))
    zeros9 = np.zeros(9)
    if stream.imus:
        imu = stream.imus[0]
        g = flu_to_frd(imu.gyro)
        a = flu_to_frd(imu.accel)
        q = None
        if stream.attitude_ref:
            ar = stream.attitude_ref[0]
            if len(ar) > 1:
                r = np.interp(imu.t, ar.t, np.unwrap(np.radians(ar.roll_deg)))
                p = np.interp(imu.t, ar.t, np.unwrap(np.radians(ar.pitch_deg)))
                y = np.interp(imu.t, ar.t, np.unwrap(np.radians(ar.yaw_deg)))
                q = mat_nb_to_ros_quat(euler_to_mat(r, p, y))
        no_q = np.array([-1.0] + [0.0] * 8)
        Imu = T[IMU_T]
        for i in range(len(imu)):
            tns = int(imu.time_us[i]) * 1000
            qi = Quat(x=0.0, y=0.0, z=0.0, w=1.0) if q is None else Quat(
                x=float(q[i, 0]), y=float(q[i, 1]), z=float(q[i, 2]), w=float(q[i, 3]))
            out.append((topics["imu"], IMU_T, tns, Imu(
                header=header(tns, "imu_link"), orientation=qi,
                orientation_covariance=no_q if q is None else zeros9,
                angular_velocity=V3(x=float(g[i, 0]), y=float(g[i, 1]), z=float(g[i, 2])),
                angular_velocity_covariance=zeros9,
                linear_acceleration=V3(x=float(a[i, 0]), y=float(a[i, 1]), z=float(a[i, 2])),
                linear_acceleration_covariance=zeros9)))
        temp = imu.temperature_c
        ok = np.flatnonzero(np.isfinite(temp))
        if ok.size:
            step = max(1, round(imu.rate_hz / 10.0)) if np.isfinite(imu.rate_hz) else 1
            sel = np.unique(np.append(ok[::step], ok[-1]))
            Temp = T[TEMP_T]
            for i in sel.tolist():
                tns = int(imu.time_us[i]) * 1000
                out.append((topics["temp"], TEMP_T, tns, Temp(
                    header=header(tns, "imu_link"), temperature=float(temp[i]), variance=0.0)))
    if stream.gnss:
        gn = max(stream.gnss, key=lambda x: int(x.has_fix.sum()))
        Fix, Status = T[FIX_T], T["sensor_msgs/msg/NavSatStatus"]
        TwC = T[TWISTC_T]
        TW = T["geometry_msgs/msg/TwistWithCovariance"]
        Tw = T["geometry_msgs/msg/Twist"]
        v_enu = enu_to_ned(gn.vel_ned)
        for i in range(len(gn)):
            tns = int(gn.time_us[i]) * 1000
            f = int(gn.fix_type[i])
            status = -1 if f < 3 else 0 if f == 3 else 1
            h, v = float(gn.h_acc_m[i]), float(gn.v_acc_m[i])
            known = math.isfinite(h) and math.isfinite(v)
            cov = np.diag([h * h, h * h, v * v]).ravel() if known else zeros9
            lat, lon, alt = (float(gn.lat_deg[i]), float(gn.lon_deg[i]), float(gn.height_m[i]))
            out.append((topics["gnss"], FIX_T, tns, Fix(
                header=header(tns, "gps"), status=Status(status=status, service=1),
                latitude=lat, longitude=lon, altitude=alt, position_covariance=cov,
                position_covariance_type=2 if known else 0)))
            if gn.vel_valid[i]:
                s = float(gn.s_acc_mps[i])
                vc = np.zeros(36)
                if math.isfinite(s):
                    vc[[0, 7, 14]] = s * s
                out.append((topics["gnss_vel"], TWISTC_T, tns, TwC(
                    header=header(tns, "gps"), twist=TW(
                        twist=Tw(linear=V3(x=float(v_enu[i, 0]), y=float(v_enu[i, 1]),
                                           z=float(v_enu[i, 2])),
                                 angular=V3(x=0.0, y=0.0, z=0.0)), covariance=vc))))
    if stream.mags:
        m = stream.mags[0]
        f = flu_to_frd(m.field_ut) / TESLA_TO_UT
        Mag = T[MAG_T]
        for i in range(len(m)):
            tns = int(m.time_us[i]) * 1000
            out.append((topics["mag"], MAG_T, tns, Mag(
                header=header(tns, "imu_link"),
                magnetic_field=V3(x=float(f[i, 0]), y=float(f[i, 1]), z=float(f[i, 2])),
                magnetic_field_covariance=zeros9)))
    out.sort(key=lambda r: r[2])
    return out


_DEFAULT_TOPICS = {"imu": "/imu/data", "gnss": "/fix", "gnss_vel": "/fix_velocity",
                   "mag": "/imu/mag", "temp": "/imu/temperature"}


def _replace_into(tmp: Path, path: Path) -> None:
    if path.is_dir():
        shutil.rmtree(path)
    elif path.exists():
        path.unlink()
    os.replace(tmp, path)


def write_bag(stream: LogStream, path: str | Path, log_config: dict | None = None,
              topics: dict[str, str] | None = None) -> Path:
    """Write a stream as a ROS 1 bag (uncompressed, v2.0): the first IMU on ``/imu/data``
    (FRD -> FLU; orientation from the first attitude reference, if any), the primary receiver
    on ``/fix`` (NavSatFix, height as the stream has it, covariance from h/v accuracy) and
    ``/fix_velocity`` (TwistWithCovarianceStamped, ENU), the first magnetometer on
    ``/imu/mag``, the IMU temperature on ``/imu/temperature`` (sensor_msgs/Temperature, 10 Hz),
    and ``/sinsnav/stream_info``. Header and receive stamps are the stream's
    microseconds as nanoseconds. Written atomically (temporary file, then rename)."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    ts = get_typestore(Stores.ROS1_NOETIC)
    tp = {**_DEFAULT_TOPICS, **(topics or {})}
    msgs = _ros_messages(stream, ts, True, log_config, tp)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent)) / path.name
    try:
        with Writer(tmp) as w:
            conns: dict[str, Any] = {}
            for topic, typ, tns, msg in msgs:
                if topic not in conns:
                    conns[topic] = w.add_connection(topic, typ, typestore=ts)
                w.write(conns[topic], max(tns, 1), ts.serialize_ros1(msg, typ))
        _replace_into(tmp, path)
    finally:
        shutil.rmtree(tmp.parent, ignore_errors=True)
    return path


def write_ros2_bag(stream: LogStream, path: str | Path, storage: str = "sqlite3",
                   log_config: dict | None = None, topics: dict[str, str] | None = None) -> Path:
    """Write a stream as a ROS 2 bag folder (``storage`` "sqlite3" or "mcap"), the same topics
    as :func:`write_bag`, CDR, message definitions of ROS 2 Humble."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    plugin = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}[storage]
    ts = get_typestore(Stores.ROS2_HUMBLE)
    tp = {**_DEFAULT_TOPICS, **(topics or {})}
    msgs = _ros_messages(stream, ts, False, log_config, tp)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmpd = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
    tmp = tmpd / path.name
    try:
        with Writer(tmp, version=9, storage_plugin=plugin) as w:
            conns: dict[str, Any] = {}
            for topic, typ, tns, msg in msgs:
                if topic not in conns:
                    conns[topic] = w.add_connection(topic, typ, typestore=ts)
                w.write(conns[topic], max(tns, 1), ts.serialize_cdr(msg, typ))
        _replace_into(tmp, path)
    finally:
        shutil.rmtree(tmpd, ignore_errors=True)
    return path


def write_mcap_ros2(stream: LogStream, path: str | Path, log_config: dict | None = None,
                    topics: dict[str, str] | None = None) -> Path:
    """Write a stream as one bare ``.mcap`` file with ROS 2 (CDR) messages and ``ros2msg``
    schemas, the topics of :func:`write_bag`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmpd = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
    try:
        bag = write_ros2_bag(stream, tmpd / "bag", storage="mcap", log_config=log_config,
                             topics=topics)
        inner = next(bag.glob("*.mcap"))
        os.replace(inner, path)
    finally:
        shutil.rmtree(tmpd, ignore_errors=True)
    return path


__all__ = ["FORMAT_ROS1", "FORMAT_ROS2", "RawTopic", "decode", "enu_to_ned",
           "flu_to_frd", "log_config", "mat_nb_to_ros_quat", "nav_params", "read",
           "read_mcap_stream", "read_ros2_topics", "ros_quat_to_mat_nb", "scan_ros1", "sniff",
           "write_bag", "write_mcap_ros2", "write_ros2_bag"]
