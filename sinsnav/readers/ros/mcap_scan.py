"""MCAP files (bare, or the storage files of a ROS 2 bag folder) by a compiled walk over
their records, like :func:`~sinsnav.readers.ros.ros1.scan_ros1` for ROS 1: no index or footer
needed (a file cut off by a crash gives everything before the cut), chunks decompressed
within the limits of :mod:`sinsnav.limits`, only the wanted channels' payloads kept.

Records (MCAP specification): ``<u8 opcode><u64 length><body>``; Schema (0x03), Channel
(0x04), Message (0x05: channel id u16, sequence u32, log time u64, publish time u64, data),
Chunk (0x06: start u64, end u64, uncompressed size u64, crc u32, compression string, records
u64 + bytes), Footer (0x02) ends the file; the rest is skipped.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from ...limits import Budget, LimitError, decompress, max_chunk_bytes
from ..common import Notes, walk_records
from .decode import MCAP_MAGIC, RawTopic, _ros2_name

OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x02, 0x03, 0x04, 0x05, 0x06
MESSAGE_HEAD = 22  # channel id, sequence, log time, publish time


@njit(cache=True)
def _u64(buf: np.ndarray, i: int) -> int:
    v = np.int64(0)
    for k in range(7, -1, -1):
        v = (v << 8) | np.int64(buf[i + k])
    return int(v)


@njit(cache=True)
def _walk_pass(buf: np.ndarray, start: int, end: int, out: np.ndarray, fill: bool):
    k = 0
    i = start
    status = 0
    while i + 9 <= end:  # an opcode byte and a u64 length fit
        if buf[i + 8] >= 0x40:  # a length of 2^62 bytes or more: damage
            status = 1
            break
        ln = _u64(buf, i + 1)
        b0 = i + 9
        if b0 + ln > end:
            status = 2
            break
        op = buf[i]
        if fill:
            out[k, 0] = op
            out[k, 1] = b0
            out[k, 2] = ln
            if op == 5 and ln >= 22:
                out[k, 3] = np.int64(buf[b0]) | (np.int64(buf[b0 + 1]) << 8)
                out[k, 4] = _u64(buf, b0 + 6)
        k += 1
        i = b0 + ln
        if op == 2:  # the footer: what follows is the closing magic
            status = 3
            break
    if status == 0 and i < end:  # a record head cut by ``end``
        status = 2
    return k, i, status


def walk(buf: np.ndarray, start: int, end: int) -> tuple[np.ndarray, int, int]:
    """Records in ``buf[start:end]``: ((k, 5) int64 rows of opcode, body offset, body
    length, channel id and log time (messages only), the offset reached, a status: 0 clean
    end, 1 damage at the offset, 2 a record cut by ``end``, 3 the footer read)."""
    return walk_records(_walk_pass, buf, start, end, 5)


def _string(b: bytes, i: int) -> tuple[str, int]:
    n = int.from_bytes(b[i : i + 4], "little")
    if i + 4 + n > len(b):
        raise ValueError("a string runs past its record")
    return b[i + 4 : i + 4 + n].decode("utf-8", "replace"), i + 4 + n


class McapScan:
    """Schemas, channels and the wanted messages of one or more MCAP files."""

    def __init__(
        self,
        path: Path,
        notes: Notes,
        wanted: Callable[[str, str], bool],
        budget: Budget,
        message_compression: str | None = None,
    ) -> None:
        self.path, self.notes, self.wanted, self.budget = path, notes, wanted, budget
        self.message_compression = message_compression  # rosbag2 "message" mode: zstd
        self.schemas: dict[int, tuple[str, str, str]] = {}  # id -> name, encoding, text
        self.channels: dict[int, tuple[str, str, str]] = {}  # id -> topic, type, encoding
        self.counts: dict[str, int] = {}
        self.raws: dict[str, list[bytes]] = {}
        self.times: dict[str, list[int]] = {}
        self.records = 0

    def _meta_record(self, op: int, body: bytes) -> None:
        if op == OP_SCHEMA:
            sid = int.from_bytes(body[0:2], "little")
            name, i = _string(body, 2)
            enc, i = _string(body, i)
            n = int.from_bytes(body[i : i + 4], "little")
            self.schemas[sid] = (name, enc, body[i + 4 : i + 4 + n].decode("utf-8", "replace"))
        elif op == OP_CHANNEL:
            cid = int.from_bytes(body[0:2], "little")
            sid = int.from_bytes(body[2:4], "little")
            topic, i = _string(body, 4)
            enc, i = _string(body, i)
            sch = self.schemas.get(sid, ("", "", ""))
            self.channels.setdefault(cid, (topic, _ros2_name(sch[0]), enc))

    def records_of(self, buf: np.ndarray, start: int, end: int, where: str) -> tuple[int, int]:
        """Take the records of ``buf[start:end]``; returns (offset reached, walk status)."""
        rows, reached, status = walk(buf, start, end)
        self.records += len(rows)
        ops = rows[:, 0]
        for r in np.flatnonzero((ops == OP_SCHEMA) | (ops == OP_CHANNEL)).tolist():
            b0, ln = int(rows[r, 1]), int(rows[r, 2])
            self._meta_record(int(ops[r]), buf[b0 : b0 + ln].tobytes())
        msg = rows[(ops == OP_MESSAGE) & (rows[:, 2] >= MESSAGE_HEAD)]
        self.budget.add_messages(len(msg))
        self._messages(buf, msg)
        for r in np.flatnonzero(ops == OP_CHUNK).tolist():
            b0, ln = int(rows[r, 1]), int(rows[r, 2])
            if ln > max_chunk_bytes():
                raise LimitError(
                    f"{where}chunk at byte {b0 - 9}: a chunk record of {ln} bytes, "
                    f"more than the {max_chunk_bytes() >> 20} MiB limit "
                    "(SINSNAV_MAX_CHUNK_MB)",
                    self.path,
                )
            self._chunk(buf[b0 : b0 + ln].tobytes(), f"{where}chunk at byte {b0 - 9}")
        return reached, status

    def _messages(self, buf: np.ndarray, msg: np.ndarray) -> None:
        for cid in np.unique(msg[:, 3]).tolist():
            ch = self.channels.get(cid)
            if ch is None:
                continue
            sel = msg[msg[:, 3] == cid]
            self.counts[ch[0]] = self.counts.get(ch[0], 0) + len(sel)
            if ch[2] != "cdr" or not self.wanted(ch[0], ch[1]):
                continue
            raws = self.raws.setdefault(ch[0], [])
            for b0, ln in zip(sel[:, 1].tolist(), sel[:, 2].tolist(), strict=True):
                raws.append(buf[b0 + MESSAGE_HEAD : b0 + ln].tobytes())
            self.times.setdefault(ch[0], []).extend(sel[:, 4].tolist())
            if self.message_compression:
                k = len(raws) - len(sel)
                for j in range(k, len(raws)):
                    raws[j] = decompress(
                        self.message_compression,
                        raws[j],
                        self.path,
                        f"a message of {ch[0]}",
                        self.budget,
                    )

    def _chunk(self, body: bytes, where: str) -> None:
        if len(body) < 28:
            raise ValueError(f"{where}: a chunk record of {len(body)} bytes")
        size = int.from_bytes(body[16:24], "little")
        comp, i = _string(body, 28)
        n = int.from_bytes(body[i : i + 8], "little")
        data = body[i + 8 : i + 8 + n]
        if comp:
            if comp not in ("zstd", "lz4"):
                self.notes.add(f"chunk compression {comp!r} is not supported: chunk skipped")
                return
            data = decompress(comp, data, self.path, where, self.budget, expected=size)
        else:
            self.budget.add_bytes(0)
        chunk = np.frombuffer(data, np.uint8)
        reached, status = self.records_of(chunk, 0, chunk.size, "")
        if status in (1, 2):
            self.notes.add(
                f"{where}: damaged records inside the chunk at byte {reached}: "
                "rest of the chunk skipped"
            )

    def scan_file(self, path: Path) -> dict[str, Any]:
        """Read one MCAP file; returns its meta (truncated, records)."""
        from ...files import check_regular

        check_regular(path, ValueError, "MCAP file")
        buf = (
            np.memmap(path, dtype=np.uint8, mode="r")
            if path.stat().st_size
            else np.zeros(0, np.uint8)
        )
        if buf[:8].tobytes() != MCAP_MAGIC:
            raise ValueError("not an MCAP file (no magic)")
        problem = None
        try:
            reached, status = self.records_of(buf, 8, buf.size, "")
            if status != 3:
                problem = (
                    "cut off: no footer"
                    if status == 2 or reached >= buf.size
                    else f"damaged record at byte {reached}"
                )
        except LimitError:
            raise
        except (ValueError, IndexError) as err:
            problem = str(err)
        if problem and not self.records:
            raise ValueError(f"no MCAP record could be read ({problem})")
        if problem:
            self.notes.add(
                f"the MCAP file is damaged or cut off after {self.records} records "
                f"({problem}): read record by record, using the messages before"
            )
        return {"truncated": problem is not None, "mcap_records": self.records}

    def topics(self) -> dict[str, RawTopic]:
        from .decode import _fill

        topics: dict[str, RawTopic] = {}
        for topic, typ, enc in self.channels.values():
            if topic in topics:
                continue
            t = RawTopic(
                topic=topic,
                msgtype=typ,
                dialect="cdr" if enc == "cdr" else enc,
                count=self.counts.get(topic, 0),
            )
            if topic in self.raws:
                _fill(t, self.raws[topic], self.times[topic])
                t.count = self.counts.get(topic, 0)
            topics[topic] = t
        return topics

    def msgdefs(self) -> list[tuple[str, str]]:
        """(type, ros2msg text) of the schemas (to register in a type store)."""
        return [
            (_ros2_name(n), text)
            for n, enc, text in self.schemas.values()
            if enc == "ros2msg" and text
        ]
