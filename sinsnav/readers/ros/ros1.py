"""ROS 1 bags (format 2.0) -> the common stream, format ``ros1-bag``: our own compiled scan of
the records (no index needed, so a bag cut off by a crash still reads up to the cut;
uncompressed, bz2 and lz4 chunks). ROS 2 files are handed on to :mod:`.ros2`. See the
package docstring for messages, frames and clocks.
"""

from __future__ import annotations

import bz2
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from ...errors import LogReadError, SinsnavError
from ...types import (
    LogStream,
)
from ..common import Notes
from .decode import (
    DAMAGE_ERRORS,
    FORMAT_ROS1,
    MCAP_MAGIC,
    ROS1_MAGIC,
    SQLITE_MAGIC,
    RawTopic,
    _ros2_name,
)
from .stream import _wanted, build_stream


@njit(cache=True)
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


@njit(cache=True)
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




def sniff(path: str | Path, head: bytes) -> bool:
    """A ROS 1 bag: the magic ``#ROSBAG V`` (any version; :func:`read` says which it
    supports). ROS 2 bags are :mod:`sinsnav.readers.ros.ros2`'s."""
    return head.startswith(b"#ROSBAG V")


def read(path: str | Path, imu: int | None = None, **options: Any) -> LogStream:
    """Read a ROS 1 bag (or, handed on to :func:`sinsnav.readers.ros.ros2.read`, a ROS 2 bag)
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
    from . import ros2 as mcap_ros2

    return mcap_ros2.read(p, imu=imu, **options)


def _head(p: Path) -> bytes:
    try:
        with p.open("rb") as fh:
            return fh.read(64)
    except OSError as err:
        raise LogReadError(f"cannot read: {err.strerror or err}", p) from err
