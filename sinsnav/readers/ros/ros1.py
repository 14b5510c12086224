"""ROS 1 bags (format 2.0) -> the common stream, format ``ros1-bag``: our own compiled scan of
the records (no index needed, so a bag cut off by a crash still reads up to the cut;
uncompressed, bz2 and lz4 chunks). ROS 2 files are handed on to :mod:`.ros2`. See the
package docstring for messages, frames and clocks.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from ...errors import LogReadError, SinsnavError
from ...limits import Budget, decompress
from ...types import (
    LogStream,
)
from ..common import Notes, walk_records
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
    return int(
        np.int64(buf[i])
        | (np.int64(buf[i + 1]) << 8)
        | (np.int64(buf[i + 2]) << 16)
        | (np.int64(buf[i + 3]) << 24)
    )


# the record header fields the walk reads, as bytes to compare in compiled code
_OP, _CONN, _TIME = (np.frombuffer(name, np.uint8) for name in (b"op", b"conn", b"time"))


@njit(cache=True)
def _named(buf: np.ndarray, f0: int, nl: int, name: np.ndarray) -> bool:
    """Whether the header field name at ``buf[f0:f0 + nl]`` is ``name``."""
    if nl != name.size:
        return False
    for q in range(nl):  # noqa: SIM110 (numba compiles no generator for all())
        if buf[f0 + q] != name[q]:
            return False
    return True


def _walk_ros1(buf: np.ndarray, start: int, end: int) -> tuple[np.ndarray, int, int]:
    """Walk ROS 1 records in ``buf[start:end]``: <u32 header length><header><u32 data
    length><data>, header fields <u32 length>name=value.

    Returns ((k, 8) int64 rows of op, conn, sec, nsec, header offset, header length, data
    offset, data length, one per record; a record cut by ``end`` whose header is complete is
    the last row), the offset reached and a status: 0 clean end, 1 a malformed record at the
    offset, 2 a record cut by ``end``.
    """
    return walk_records(_walk_ros1_pass, buf, start, end, 8)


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
            if _named(buf, f0, nl, _OP) and v0 < f1:
                o = int(buf[v0])
            elif _named(buf, f0, nl, _CONN) and v0 + 4 <= f1:
                c = _rd32(buf, v0)
            elif _named(buf, f0, nl, _TIME) and v0 + 8 <= f1:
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
        ln = int.from_bytes(raw[i : i + 4], "little")
        f = raw[i + 4 : i + 4 + ln]
        i += 4 + ln
        k = f.find(b"=")
        if k > 0:
            out[f[:k].decode("ascii", "replace")] = f[k + 1 :]
    return out


class _Scan:
    """What the walk over a ROS 1 bag collects: connections, message counts and the wanted
    payloads (gathered per chunk into compact arrays)."""

    def __init__(
        self, path: Path, notes: Notes, wanted: Callable[[str, str], bool] | None, budget: Budget
    ) -> None:
        self.path, self.notes, self.wanted, self.budget = path, notes, wanted, budget
        self.conns: dict[int, dict[str, Any]] = {}
        self.counts: dict[int, int] = {}  # messages per connection, kept or not
        self.pieces: list[np.ndarray] = []  # data arrays the message offsets refer to
        self.parts: list[tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        self.compressed: dict[str, int] = {}
        self.lost = 0

    def add_conn(self, h: dict[str, bytes], data: bytes) -> None:
        if "conn" not in h:
            return
        cid = int.from_bytes(h["conn"][:4], "little")
        f = _fields(data)
        if cid in self.conns:
            return
        self.conns[cid] = {
            "topic": (h.get("topic") or f.get("topic") or b"").decode("utf-8", "replace"),
            "type": f.get("type", b"").decode("utf-8", "replace"),
            "md5": f.get("md5sum", b"").decode("ascii", "replace"),
            "msgdef": f.get("message_definition", b"").decode("utf-8", "replace"),
        }

    def chunk_bytes(
        self, buf: np.ndarray, h: dict[str, bytes], at: int, d0: int, end: int
    ) -> np.ndarray | None:
        """A chunk's records, decompressed within the limits; None for a chunk skipped."""
        comp = h.get("compression", b"none").decode("ascii", "replace")
        if comp == "none":
            return buf[d0:end]
        self.compressed[comp] = self.compressed.get(comp, 0) + 1
        if comp not in ("bz2", "lz4"):
            self.notes.add(f"chunk compression {comp!r} is not supported: chunk skipped")
            self.lost += 1
            return None
        size = int.from_bytes(h.get("size", b"\0\0\0\0")[:4], "little")
        try:
            out = decompress(
                comp,
                buf[d0:end].tobytes(),
                self.path,
                f"chunk at byte {at}",
                self.budget,
                expected=size,
            )
        except (OSError, ValueError, RuntimeError, EOFError) as err:
            self.notes.add(f"a {comp} chunk at byte {at} cannot be decompressed ({err}): skipped")
            self.lost += 1
            return None
        return np.frombuffer(out, np.uint8)

    def add_chunk(self, chunk: np.ndarray, at: int) -> None:
        irec, _reach, ist = _walk_ros1(chunk, 0, chunk.size)
        iop, icn, isec, insec, ihoff, ihlen, idoff, idlen = irec.T
        if ist == 1:
            self.notes.add(
                f"malformed record inside the chunk at byte {at}: rest of the chunk skipped"
            )
        for q in np.flatnonzero(iop == 7).tolist():
            a, b = int(idoff[q]), int(idlen[q])
            if a + b <= chunk.size:
                self.add_conn(
                    _fields(chunk[int(ihoff[q]) : int(ihoff[q] + ihlen[q])].tobytes()),
                    chunk[a : a + b].tobytes(),
                )
        m = (iop == 2) & (idoff + idlen <= chunk.size)
        self.budget.add_messages(int(m.sum()))
        for c in np.unique(icn[m]).tolist():
            self.counts[c] = self.counts.get(c, 0) + int((icn[m] == c).sum())
        if self.wanted is not None:
            keep_ids = np.array(
                [
                    c
                    for c, info in self.conns.items()
                    if self.wanted(info["topic"], _ros2_name(info["type"]))
                ],
                np.int64,
            )
            m &= np.isin(icn, keep_ids)
        if m.any():
            # only the wanted payloads, gathered into one compact array
            starts, lens = idoff[m], idlen[m]
            new_off = np.concatenate([[0], np.cumsum(lens)[:-1]])
            gather = np.repeat(starts - new_off, lens) + np.arange(int(lens.sum()))
            self.parts.append((len(self.pieces), icn[m], isec[m] * 10**9 + insec[m], new_off, lens))
            self.pieces.append(np.asarray(chunk)[gather])

    def topics(self) -> dict[str, RawTopic]:
        """The collected messages by topic (one data array for all of them)."""
        conns, counts = self.conns, self.counts
        if not self.parts:
            out: dict[str, RawTopic] = {}
            for c, info in conns.items():
                t0 = out.setdefault(
                    info["topic"],
                    RawTopic(
                        topic=info["topic"],
                        msgtype=_ros2_name(info["type"]),
                        dialect="ros1",
                        md5=info["md5"],
                        msgdef=info["msgdef"],
                    ),
                )
                t0.count += counts.get(c, 0)
            return out
        bases = np.cumsum([0] + [p.size for p in self.pieces])
        data = np.concatenate(self.pieces)
        cid = np.concatenate([p[1] for p in self.parts])
        tns = np.concatenate([p[2] for p in self.parts])
        offs = np.concatenate([p[3] + bases[p[0]] for p in self.parts])
        lens = np.concatenate([p[4] for p in self.parts])
        unknown = np.setdiff1d(np.unique(cid), np.array(sorted(conns), np.int64))
        if unknown.size:
            self.notes.add(
                f"{int(np.isin(cid, unknown).sum())} messages of {unknown.size} "
                "connections without a connection record: skipped"
            )
        by_topic: dict[str, list[int]] = {}
        for c, info in conns.items():
            by_topic.setdefault(info["topic"], []).append(c)
        topics: dict[str, RawTopic] = {}
        for topic, cids in by_topic.items():
            sel = np.flatnonzero(np.isin(cid, np.array(cids, np.int64)))
            info = conns[cids[0]]
            topics[topic] = RawTopic(
                topic=topic,
                msgtype=_ros2_name(info["type"]),
                dialect="ros1",
                count=sum(counts.get(c, 0) for c in cids),
                md5=info["md5"],
                msgdef=info["msgdef"],
                data=data,
                offs=offs[sel],
                lens=lens[sel],
                recv_ns=tns[sel],
            )
        return topics


def scan_ros1(
    path: Path,
    buf: np.ndarray,
    notes: Notes,
    wanted: Callable[[str, str], bool] | None = None,
    budget: Budget | None = None,
) -> tuple[dict[str, RawTopic], dict]:
    """Every message of a ROS 1 (v2.0) bag by a linear walk over its records.

    buf : (n,) uint8, the file (a memory map does: only the chunks walked are paged in).
    wanted : (topic, ROS 2 type name) -> keep its payloads; the others are counted only (a bag
        of camera images keeps none of them in memory). None keeps everything.
    budget : the log's decompression and message budget (:mod:`sinsnav.limits`; a new one by
        default): compressed chunks are decompressed within the limits.
    Returns ({topic: RawTopic}, meta). Raises LogReadError where no record can be read,
    :class:`~sinsnav.limits.LimitError` past a limit.
    """
    n = buf.size
    rec, reached, status = _walk_ros1(buf, len(ROS1_MAGIC), n)
    op, hoff, hlen, doff, dlen = rec[:, 0], rec[:, 4], rec[:, 5], rec[:, 6], rec[:, 7]
    meta: dict[str, Any] = {"chunks": 0, "truncated_at": None}
    if not op.size:
        raise LogReadError("no ROS 1 record could be read after the magic (damaged bag)", path)
    truncated = status == 2
    if status == 1:
        notes.add(f"malformed record at byte {reached}: the rest of the bag is ignored")
    if truncated:
        meta["truncated_at"] = int(reached if doff[-1] + dlen[-1] <= n else hoff[-1] - 4)
    scan = _Scan(path, notes, wanted, budget or Budget(path))
    for r in range(op.size):
        o = int(op[r])
        h0, hl, d0, dl = int(hoff[r]), int(hlen[r]), int(doff[r]), int(dlen[r])
        if o == 7:
            if d0 + dl <= n:
                scan.add_conn(_fields(buf[h0 : h0 + hl].tobytes()), buf[d0 : d0 + dl].tobytes())
        elif o == 5:
            meta["chunks"] += 1
            chunk = scan.chunk_bytes(
                buf, _fields(buf[h0 : h0 + hl].tobytes()), h0 - 4, d0, min(d0 + dl, n)
            )
            if chunk is not None:
                scan.add_chunk(chunk, h0 - 4)
    meta["compression"] = scan.compressed
    if scan.lost:
        meta["lost_chunks"] = scan.lost
    if truncated:
        notes.add(
            f"truncated: the bag ends inside a record at byte {meta['truncated_at']} "
            f"(file size {n}); using the messages before the cut"
        )
    meta["truncated"] = truncated
    return scan.topics(), {**meta, "connections": scan.conns}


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
            raise LogReadError(
                f"ROS bag version {head[9:12].decode('ascii', 'replace')} is "
                "not supported (only 2.0)",
                p,
            )
        if head.startswith(ROS1_MAGIC):
            try:
                buf = np.memmap(p, dtype=np.uint8, mode="r")
                topics, meta = scan_ros1(p, buf, notes, _wanted(options))
            except SinsnavError:
                raise
            except DAMAGE_ERRORS as err:
                raise LogReadError(f"the bag is damaged ({type(err).__name__}: {err})", p) from err
            meta["file_size"] = int(buf.size)
            return build_stream(p, FORMAT_ROS1, topics, meta, notes, imu, options)
        if not head.startswith((SQLITE_MAGIC, MCAP_MAGIC)):
            raise LogReadError(
                "not a ROS bag (no ROS 1 magic, not a ROS 2 .db3, .mcap or folder)", p
            )
    from . import ros2 as mcap_ros2

    return mcap_ros2.read(p, imu=imu, **options)


def _head(p: Path) -> bytes:
    try:
        with p.open("rb") as fh:
            return fh.read(64)
    except OSError as err:
        raise LogReadError(f"cannot read: {err.strerror or err}", p) from err
