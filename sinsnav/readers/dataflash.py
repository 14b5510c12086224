"""ArduPilot DataFlash (``.bin``) reader: a vectorised decoder of our own, validated record for
record against pymavlink's ``DFReader`` (tests/readers/test_dataflash.py).

How it works
    1. The whole file is read into one ``uint8`` array.
    2. A compiled loop (:func:`_walk`) steps from record to record: a record is the header
       ``0xA3 0x95``, a message id and a body whose length the message's FMT record gives. FMT
       records are interpreted inside the loop, so a type defined half way through the log is
       walked correctly. Where the bytes at the expected position are not a record start
       (corruption), the loop searches for the next header whose record is followed by another
       header (or by the end of the file): a lone ``0xA3 0x95`` inside garbage is not enough.
       A record cut by the end of the file marks the log truncated.
    3. Each message type is decoded at once: its bodies are gathered into an ``(N, L)`` byte
       array and viewed through a numpy structured dtype built from the FMT format string.
       Scaled format characters are scaled exactly as pymavlink scales them (division by
       ``1/mult``), so the values match pymavlink bit for bit.

Format characters (pymavlink ``FORMAT_TO_STRUCT``)::

    a int16[32]   b int8    B uint8    g float16  h int16   H uint16   i int32   I uint32
    f float32     d float64 n char[4]  N char[16] Z char[64]
    c int16 *0.01 C uint16 *0.01  e int32 *0.01  E uint32 *0.01  L int32 *1e-7 (deg)
    M int8 (flight mode; pymavlink reads it signed) q int64  Q uint64

FMTU/UNIT/MULT records only label units in pymavlink (they never scale values), so they do not
change any value here either.

Field versions handled (see ../shared/logs/README.md)
    4.x:  ``IMU`` with instance field ``I`` and temperature ``T``; ``GPS``/``GPA``/``MAG``/
          ``BARO`` with ``I``; ``XKF1``/``NKF1`` with core ``C``.
    3.4:  ``IMU``/``IMU2``/``IMU3`` with ``Temp``; ``GPS``/``GPS2``, ``GPA``/``GPA2``;
          ``MAG``/``MAG2``/``MAG3``; ``BARO``/``BAR2``/``BAR3``; ``NKF1`` (core 0).
    3.3:  ``TimeMS`` (boot ms) instead of ``TimeUS``; no IMU temperature; GPS ``TimeMS`` is the
          GPS time of week and the boot stamp is ``T``; accuracy from ``UBX3`` (u-blox
          hAcc/vAcc/sAcc) where logged; ``EKF1``.
"""

from __future__ import annotations

import contextlib
import errno
import math
import mmap
import os
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from ..errors import LogReadError
from ..jit import njit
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
from .common import Notes, counter_rise, finish_stream, finite_rows, gnss_log_config, take

FORMAT_NAME = "ardupilot-dataflash"


def _board_trim(params: dict[str, float]) -> tuple[float, float, float] | None:
    """IMU -> vehicle rotation from AHRS_TRIM_X/Y (rad): ArduPilot reports the vehicle's attitude
    as the board's rotated by the inverse trim (AP_AHRS rotateXYinv(trim))."""
    tx = float(params.get("AHRS_TRIM_X", 0.0) or 0.0)
    ty = float(params.get("AHRS_TRIM_Y", 0.0) or 0.0)
    if tx == 0.0 and ty == 0.0:
        return None
    return (-math.degrees(tx), -math.degrees(ty), 0.0)


HEAD1 = 0xA3
HEAD2 = 0x95
FMT_TYPE = 0x80
FMT_LEN = 89  # 3 header bytes + B B n N Z


def _format_chars(spec: str) -> dict[str, tuple[Any, float | None]]:
    """{char: (numpy dtype, multiplier or None)} from comma-separated "char dtype [multiplier]"."""
    table: dict[str, tuple[Any, float | None]] = {}
    for entry in spec.split(","):
        ch, dtype, *mult = entry.split()
        table[ch] = (dtype, float(mult[0]) if mult else None)
    return table


# format char -> (numpy dtype, multiplier), after pymavlink DFReader.FORMAT_TO_STRUCT: "a" is
# 32 int16, the scaled integers carry their multiplier
FORMAT_CHARS: dict[str, tuple[Any, float | None]] = {
    "a": (("<i2", (32,)), None),
    **_format_chars(
        "b <i1, B <u1, g <f2, h <i2, H <u2, i <i4, I <u4, f <f4, d <f8, n S4, N S16, Z S64,"
        " c <i2 0.01, C <u2 0.01, e <i4 0.01, E <u4 0.01, L <i4 1e-7, M <i1, q <i8, Q <u8"
    ),
}

_STRING_CHARS = frozenset("nNZ")

# ArduPilot 1 mG = 0.1 uT
_MILLIGAUSS_TO_UT = 0.1

# Lag (s) ArduPilot's u-blox driver assumes per receiver generation when GPS_DELAY_MS is 0
# (AP_GPS_UBLOX::get_lag): unknown generation 0.22 s, 5/6 series 0.22 s, 7/M8/F9/M9/M10
# 0.12 s, +0.04 s in a moving-baseline role. The generation is read from the log's
# "u-blox N HW: <hwVersion>" message, with u-blox's MON-VER hardware version codes.
_UBLOX_HW_GENERATION = {
    "00040005": ("u-blox 5", 0.22),
    "00040007": ("u-blox 6", 0.22),
    "00070000": ("u-blox 7", 0.12),
    "00080000": ("u-blox M8", 0.12),
    "00190000": ("u-blox F9/M9", 0.12),
    "000A0000": ("u-blox M10", 0.12),
}
GPS_WORST_LAG_S = 0.22  # AP_GPS GPS_WORST_LAG_SEC, also the u-blox driver's unknown-generation lag
GPS_BACKEND_DEFAULT_LAG_S = 0.2  # AP_GPS_Backend::get_lag, for drivers not tabulated here
_GPS_TYPE_NAMES = {
    0: "none",
    1: "auto",
    2: "u-blox",
    5: "NMEA",
    6: "SiRF",
    7: "HIL",
    8: "SwiftNav",
    9: "DroneCAN",
    10: "SBF",
    11: "GSOF",
    13: "ERB",
    14: "MAVLink",
    15: "NovAtel",
    16: "Hemisphere NMEA",
    17: "u-blox moving-baseline base",
    18: "u-blox moving-baseline rover",
    19: "MSP",
    20: "AllyStar",
    21: "External AHRS",
    22: "DroneCAN moving-baseline base",
    23: "DroneCAN moving-baseline rover",
    24: "Unicore NMEA",
    25: "Unicore moving-baseline NMEA",
    26: "SBF dual antenna",
}
_UBLOX_TYPES = {2, 17, 18}

_VEHICLE_BUILD = {
    1: "rover",
    2: "copter",
    3: "plane",
    4: "tracker",
    7: "sub",
    12: "blimp",
    13: "helicopter",
}
_FIRMWARE_RE = re.compile(
    r"^(ArduCopter|ArduPlane|ArduRover|ArduSub|APM:Copter|APM:Plane|APM:Rover|APMrover2|"
    r"ArduRover2|Rover|Blimp|AntennaTracker|ArduTracker|AP_Periph)\s+V\S+"
)


# --------------------------------------------------------------------------------------------
# Compiled kernels
# --------------------------------------------------------------------------------------------


@njit
def _is_start(buf: np.ndarray, i: int, lengths: np.ndarray) -> bool:
    """A header with a message id whose length is known, starting at i."""
    return i + 2 < buf.size and buf[i] == HEAD1 and buf[i + 1] == HEAD2 and lengths[buf[i + 2]] >= 3


_HEAD1_X8 = np.uint64(0xA3A3A3A3A3A3A3A3)
_ONES_X8 = np.uint64(0x0101010101010101)
_HIGH_X8 = np.uint64(0x8080808080808080)


@njit(cache=True)
def _walk(
    buf: np.ndarray, words: np.ndarray, lengths: np.ndarray, fmt_type: int, start: int, stop: int
):
    """Walk the records of a DataFlash byte stream that start in ``buf[start:stop]``.

    buf : (n,) uint8, the whole file (a memory map); words: the same bytes as uint64 (the
    first n // 8 * 8), to skip garbage 8 bytes at a time.   lengths : (256,) int64 record lengths
    known (-1 unknown), updated in place by the FMT records met (so that a walk in windows
    carries them on). Returns (offsets (k,) int64 of the record starts in file order,
    truncated_at: offset of a record cut by the end of the file or -1, skip_start (m,) int64,
    skip_len (m,) int64: byte ranges skipped as garbage, the offset reached).
    An FMT record never redefines FMT itself (ArduPilot writes FMT as 89 bytes): one that
    tries is walked as an ordinary record, so that no FMT record is ever shorter than the
    89 bytes its fields are read from.
    """
    n = buf.size
    cap = min(max(1024, (stop - start) // 64), 1 << 22)
    offs = np.empty(cap, np.int64)
    k = 0
    scap = 16
    sk_start = np.empty(scap, np.int64)
    sk_len = np.empty(scap, np.int64)
    ns = 0
    trunc = -1
    i = start
    lim = n if stop >= n else stop + 4096  # how far a resynchronisation looks in this window
    while i < stop:
        if _is_start(buf, i, lengths):
            t = buf[i + 2]
            ln = lengths[t]
            if i + ln > n:
                trunc = i
                break
            # FMT records define a type's length: honour them as the walk meets them.
            if t == fmt_type and ln >= 5 and buf[i + 4] >= 3 and buf[i + 3] != fmt_type:
                lengths[buf[i + 3]] = buf[i + 4]
            if k == cap:
                cap *= 2
                grown = np.empty(cap, np.int64)
                for r in range(k):  # a loop, not a slice copy: see sinsnav/nav/linalg.py
                    grown[r] = offs[r]
                offs = grown
            offs[k] = i
            k += 1
            i += ln
            continue
        # A header cut by the end of the file (1 or 2 bytes left).
        if n - i < 3 and buf[i] == HEAD1 and (i + 1 == n or buf[i + 1] == HEAD2):
            trunc = i
            break
        # Garbage: resynchronise on the next header whose record is followed by another
        # record start, or which ends at (or is cut by) the end of the file.
        j = i + 1
        found = -1
        while j + 2 < lim:
            if buf[j] != HEAD1:  # the common case in garbage: skip 8 bytes at a time
                if j & 7 == 0 and j + 8 <= lim and (j >> 3) < words.size:
                    w = words[j >> 3] ^ _HEAD1_X8
                    if ((w - _ONES_X8) & ~w & _HIGH_X8) == 0:  # no byte of the 8 is HEAD1
                        j += 8
                        continue
                j += 1
                continue
            if _is_start(buf, j, lengths):
                e = j + lengths[buf[j + 2]]
                if e >= n or _is_start(buf, e, lengths):
                    found = j
                    break
                # an FMT record followed by the first record of the type it defines
                if (
                    buf[j + 2] == fmt_type
                    and e + 2 < n
                    and buf[e] == HEAD1
                    and buf[e + 1] == HEAD2
                    and buf[e + 2] == buf[j + 3]
                ):
                    found = j
                    break
            j += 1
        end = lim if found < 0 else found
        if ns == scap:
            scap *= 2
            g1 = np.empty(scap, np.int64)
            g2 = np.empty(scap, np.int64)
            for r in range(ns):
                g1[r] = sk_start[r]
                g2[r] = sk_len[r]
            sk_start = g1
            sk_len = g2
        sk_start[ns] = i
        sk_len[ns] = end - i
        ns += 1
        i = end
    return offs[:k], trunc, sk_start[:ns], sk_len[:ns], i


@njit
def _gather(buf: np.ndarray, offs: np.ndarray, start: int, width: int) -> np.ndarray:
    """Bytes ``buf[o + start : o + start + width]`` of each record o: (len(offs), width) uint8."""
    out = np.empty((offs.size, width), np.uint8)
    _gather_into(buf, offs, start, width, out)
    return out


@njit
def _gather_into(
    buf: np.ndarray, offs: np.ndarray, start: int, width: int, out: np.ndarray
) -> None:
    """:func:`_gather` into ``out`` (len(offs), width) uint8."""
    for r in range(offs.size):
        o = offs[r] + start
        for c in range(width):
            out[r, c] = buf[o + c]


# records gathered from a memory map between two releases of its pages: at most this many,
# lying within this many bytes of the file
GATHER_ROWS = 1 << 18
GATHER_BYTES = 16 << 20


def release_pages(buf: np.ndarray, start: int = 0, stop: int | None = None) -> None:
    """Give back the pages of a memory-mapped ``buf`` from byte ``start`` to ``stop`` (the
    end where None), whole pages only: read again, they are mapped again from the page
    cache. Resident pages of a mapping count in the process's memory, so a log's pages are
    let go once read (a 4-hour log holds 330 MB of them). A no-op for other buffers."""
    mm = getattr(buf, "_mmap", None)
    if mm is None:
        return
    a = -(-start // mmap.PAGESIZE) * mmap.PAGESIZE
    b = int(buf.size if stop is None else stop) // mmap.PAGESIZE * mmap.PAGESIZE
    if b > a:
        with contextlib.suppress(OSError, ValueError, AttributeError):
            mm.madvise(mmap.MADV_DONTNEED, a, b - a)


def _checked_gather(
    buf: np.ndarray, offs: np.ndarray, start: int, width: int, path: Path
) -> np.ndarray:
    """:func:`_gather`, after checking in Python that every record lies inside the buffer
    (the compiled loop does not check: a bad length must never read past the file)."""
    if width < 0 or (
        offs.size and (int(offs.min()) < 0 or int(offs.max()) + start + width > buf.size)
    ):
        raise LogReadError(
            f"a record of {width + start} bytes would run past the end of the "
            f"file ({buf.size} bytes): damaged format definitions",
            path,
        )
    if getattr(buf, "_mmap", None) is None:
        return _gather(buf, offs, start, width)
    # a memory map: in blocks of records (file order), each block's pages given back once
    # gathered, so that the file's pages never pile up beside what is decoded from them
    # (even a message type of a few records a second maps most of the file: each page
    # fault maps its neighbours too)
    out = np.empty((offs.size, width), np.uint8)
    if not offs.size:
        return out
    n = offs.size
    spans = np.searchsorted(offs, np.arange(GATHER_BYTES, int(offs[-1]) + 1, GATHER_BYTES))
    edges = np.unique(np.concatenate([spans, np.arange(0, n, GATHER_ROWS), [n]]))
    done = 0
    for a, b in zip(edges[:-1].tolist(), edges[1:].tolist(), strict=True):
        _gather_into(buf, offs[a:b], start, width, out[a:b])
        reached = int(offs[b - 1]) + start
        release_pages(buf, done, reached)
        done = max(done, reached // mmap.PAGESIZE * mmap.PAGESIZE)
    release_pages(buf, done)
    return out


WALK_WINDOW = 64 << 20  # bytes walked between two releases of the pages already walked


def _next_data(path: Path | None, i: int, n: int) -> int:
    """Where the file's next data (not a hole) starts at or after ``i`` (``n``: none); ``i``
    where the file system cannot say. A hole reads as zeros, which hold no record."""
    if path is None or not hasattr(os, "SEEK_DATA"):
        return i
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return i
    try:
        return os.lseek(fd, i, os.SEEK_DATA)
    except OSError as err:
        return n if err.errno == errno.ENXIO else i
    finally:
        os.close(fd)


def _walk_file(buf: np.ndarray, lengths: np.ndarray, path: Path | None = None):
    """:func:`_walk` over the whole buffer in windows; for a memory map, the pages walked are
    released after each window, so that even a file of gigabytes of garbage never holds more
    than a window in memory, and holes of a sparse file are skipped, not read."""
    n = buf.size
    mm = getattr(buf, "_mmap", None)
    parts: list[tuple] = []
    i = 0
    trunc = -1
    words = np.asarray(buf[: n - n % 8]).view(np.uint64)
    while i < n:
        nxt = _next_data(path, i, n) if i else 0
        if nxt > i:  # a hole: zeros, garbage to the walk
            parts.append(
                (np.empty(0, np.int64), np.array([i], np.int64), np.array([nxt - i], np.int64))
            )
            i = nxt
            continue
        offs, trunc, sk_s, sk_l, i = _walk(
            buf, words, lengths, FMT_TYPE, i, min(n, i + WALK_WINDOW)
        )
        parts.append((offs, sk_s, sk_l))
        if trunc >= 0:
            break
        if mm is not None and i < n:
            done = (i // mmap.PAGESIZE) * mmap.PAGESIZE
            try:
                mm.madvise(mmap.MADV_DONTNEED, 0, done)
            except (OSError, ValueError, AttributeError):
                mm = None
    offsets = np.concatenate([p[0] for p in parts]) if parts else np.empty(0, np.int64)
    sk_s = np.concatenate([p[1] for p in parts]) if parts else np.empty(0, np.int64)
    sk_l = np.concatenate([p[2] for p in parts]) if parts else np.empty(0, np.int64)
    if sk_s.size > 1:  # a skip split by a window boundary is one skip
        ends = sk_s + sk_l
        new = np.r_[True, sk_s[1:] != ends[:-1]]
        grp = np.cumsum(new) - 1
        sk_l = np.bincount(grp, weights=sk_l).astype(np.int64)
        sk_s = sk_s[new]
    return offsets, trunc, sk_s, sk_l


# --------------------------------------------------------------------------------------------
# Formats and the indexed log
# --------------------------------------------------------------------------------------------


def _to_str(raw: bytes) -> str:
    """pymavlink's string rule: UTF-8, else ISO-8859-1, then cut at the first NUL."""
    try:
        s = raw.decode("utf-8")
    except UnicodeDecodeError:
        s = raw.decode("ISO-8859-1")
    i = s.find("\0")
    return s if i < 0 else s[:i]


def _fmt_str(raw: bytes) -> str:
    """pymavlink's rule for FMT fields (name, format, columns)."""
    s = raw.decode(errors="backslashreplace")
    i = s.find("\0")
    return s if i < 0 else s[:i]


@dataclass(frozen=True)
class Format:
    """One message type as its FMT record defines it.

    dtype is the numpy structured dtype of the body (fields ``f0, f1, ...`` in format order),
    or None where the format cannot be decoded (``problem`` says why).
    """

    type: int
    name: str
    length: int
    format: str
    columns: tuple[str, ...]
    dtype: np.dtype | None
    problem: str = ""

    @staticmethod
    def build(mtype: int, name: str, length: int, fmt: str, columns: str) -> Format:
        cols = tuple(c for c in columns.split(",")) if columns else ()
        fields: list[tuple[str, Any]] = []
        problem = ""
        for i, ch in enumerate(fmt):
            spec = FORMAT_CHARS.get(ch)
            if spec is None:
                problem = f"unsupported format character {ch!r}"
                break
            fields.append((f"f{i}", spec[0]))
        dtype = None
        if not problem:
            dtype = np.dtype(fields)
            if dtype.itemsize + 3 != length:
                problem = f"format {fmt!r} is {dtype.itemsize + 3} bytes, FMT says {length}"
                dtype = None
        return Format(mtype, name, length, fmt, cols, dtype, problem)

    def index(self, column: str) -> int:
        try:
            i = self.columns.index(column)
        except ValueError:
            raise KeyError(f"{self.name} has no column {column!r}") from None
        if i >= len(self.format):
            raise KeyError(f"{self.name}.{column} has no format character")
        return i

    def has(self, column: str) -> bool:
        return column in self.columns[: len(self.format)]

    def same_layout(self, other: Format) -> bool:
        return (self.name, self.format, self.columns, self.length) == (
            other.name,
            other.format,
            other.columns,
            other.length,
        )


class DataFlashLog:
    """An indexed DataFlash log: where each record is, and decoders per message type.

    Values come out as pymavlink gives them (its scaling, its string rule), one numpy array per
    column, in file order. Build it with :func:`index_log`.
    """

    decoder = "sinsnav"  # who decoded the records (see sinsnav.readers.dataflash_pymavlink)

    def __init__(
        self,
        path: Path,
        buf: np.ndarray,
        offsets: np.ndarray,
        truncated_at: int,
        skipped: list[tuple[int, int]],
    ) -> None:
        self.path = path
        self.buf = buf
        self.size = int(buf.size)
        self.truncated_at: int | None = None if truncated_at < 0 else int(truncated_at)
        self.skipped = skipped
        self.record_count = int(offsets.size)
        self.notes: list[str] = []
        self.formats: dict[str, Format] = {}
        self._offsets: dict[str, np.ndarray] = {}
        self._raw: dict[str, np.ndarray] = {}
        self._cols: dict[tuple[str, str], np.ndarray] = {}
        self._build_index(offsets)

    # -- index -------------------------------------------------------------------------------

    def _build_index(self, offsets: np.ndarray) -> None:
        buf = self.buf
        types = buf[offsets + 2] if offsets.size else np.empty(0, np.uint8)
        fmt_offs = offsets[types == FMT_TYPE]
        fmt_fmt = Format.build(FMT_TYPE, "FMT", FMT_LEN, "BBnNZ", "Type,Length,Name,Format,Columns")
        assert fmt_fmt.dtype is not None
        # (type -> list of (offset from which the definition holds, Format)), in file order
        defs: dict[int, list[tuple[int, Format]]] = {FMT_TYPE: [(0, fmt_fmt)]}
        if fmt_offs.size:
            rec = _checked_gather(buf, fmt_offs, 3, FMT_LEN - 3, self.path)
            rec = rec.view(fmt_fmt.dtype).reshape(-1)
            for off, r in zip(fmt_offs.tolist(), rec.tolist(), strict=False):
                mtype, length, name, fmt, cols = r
                if mtype == FMT_TYPE:
                    continue  # FMT is fixed (the walk ignores such a record too)
                f = Format.build(
                    int(mtype), _fmt_str(name), int(length), _fmt_str(fmt), _fmt_str(cols)
                )
                lst = defs.setdefault(int(mtype), [])
                if lst and lst[-1][1].same_layout(f):
                    continue
                lst.append((off, f))
        self.fmt_count = int(fmt_offs.size)
        # per-type record offsets (stable sort keeps file order within a type)
        order = np.argsort(types, kind="stable")
        st = types[order]
        so = offsets[order]
        bounds = np.searchsorted(st, np.arange(257))
        for mtype in _distinct(st):
            offs = so[bounds[mtype] : bounds[mtype + 1]]
            dl = defs.get(mtype)
            if not dl:  # cannot happen: the walk only accepts types with a length
                continue
            # a type redefined half way: split its records by the definition in force
            starts = np.array([d[0] for d in dl], np.int64)
            seg = np.searchsorted(starts, offs, side="right") - 1
            for di, (_, f) in enumerate(dl):
                part = offs[seg == di]
                if not part.size:
                    continue
                if f.name in self.formats and not self.formats[f.name].same_layout(f):
                    keep_new = part.size > self._offsets[f.name].size
                    self.notes.append(
                        f"message {f.name} is defined twice with different layouts; "
                        "kept the definition with more records "
                        f"({f.format if keep_new else self.formats[f.name].format})"
                    )
                    if not keep_new:
                        continue
                    self._offsets[f.name] = part
                    self.formats[f.name] = f
                elif f.name in self.formats:
                    self._offsets[f.name] = np.sort(np.concatenate([self._offsets[f.name], part]))
                else:
                    self._offsets[f.name] = part
                    self.formats[f.name] = f

    # -- queries -----------------------------------------------------------------------------

    def names(self) -> list[str]:
        """Message names present (at least one record), sorted."""
        return sorted(self._offsets)

    def counts(self) -> dict[str, int]:
        """Record count per message name."""
        return {k: int(v.size) for k, v in sorted(self._offsets.items())}

    def __contains__(self, name: str) -> bool:
        return name in self._offsets

    def count(self, name: str) -> int:
        o = self._offsets.get(name)
        return 0 if o is None else int(o.size)

    def offsets(self, name: str) -> np.ndarray:
        """(N,) int64 byte offsets of the records of a type, file order."""
        return self._offsets[name]

    def has(self, name: str, column: str) -> bool:
        return name in self.formats and self.formats[name].has(column)

    def raw(self, name: str) -> np.ndarray:
        """(N,) structured array of the raw (unscaled) bodies of a message type."""
        if name not in self._raw:
            f = self.formats[name]
            if f.dtype is None:
                raise LogReadError(f"cannot decode message {name}: {f.problem}", self.path)
            offs = self._offsets[name]
            b = _checked_gather(self.buf, offs, 3, f.length - 3, self.path)
            self._raw[name] = b.view(f.dtype).reshape(-1)
        return self._raw[name]

    def column(self, name: str, column: str) -> np.ndarray:
        """One column of a message type, as pymavlink returns it.

        Scaled characters (c C e E L) -> float64 (divided by 1/mult, as pymavlink does);
        strings (n N Z) -> object array of str (``FILE.Data`` stays bytes, as in pymavlink);
        ``a`` -> (N, 32) int16; everything else its native numpy type (f -> float32 values).
        """
        key = (name, column)
        if key not in self._cols:
            f = self.formats[name]
            i = f.index(column)
            ch = f.format[i]
            v = self._field(name, i)
            mult = FORMAT_CHARS[ch][1]
            if mult is not None:
                # pymavlink divides by 1/mult for 0 < mult < 1 (more accurate than multiplying)
                v = v.astype(np.float64) / (1.0 / mult)
            elif ch in _STRING_CHARS:
                if ch == "Z" and name == "FILE":
                    # raw bytes, as pymavlink gives them (numpy drops trailing NULs: put back)
                    v = np.array([x.ljust(64, b"\0") for x in v.tolist()], dtype=object)
                else:
                    v = np.array([_to_str(x) for x in v.tolist()], dtype=object)
            self._cols[key] = v
        return self._cols[key]

    def _field(self, name: str, i: int) -> np.ndarray:
        """Field ``f{i}`` of a message type's raw bodies: from :meth:`raw` where it is
        decoded already, else gathered alone (only that field's bytes of each record are
        copied, not the whole bodies)."""
        key = f"f{i}"
        if name in self._raw:
            return self._raw[name][key]
        f = self.formats[name]
        if f.dtype is None:
            raise LogReadError(f"cannot decode message {name}: {f.problem}", self.path)
        fields = f.dtype.fields
        assert fields is not None  # a structured dtype (Format.build)
        dt, at = fields[key][:2]
        b = _checked_gather(self.buf, self._offsets[name], 3 + at, dt.itemsize, self.path)
        return b.view(np.dtype([(key, dt)])).reshape(-1)[key]

    def forget(self, name: str, column: str | None = None) -> None:
        """Drop what is decoded of a message type (its raw bodies and columns; with
        ``column``, only that column): decoded again when asked for."""
        if column is not None:
            self._cols.pop((name, column), None)
            return
        self._raw.pop(name, None)
        for key in [k for k in self._cols if k[0] == name]:
            del self._cols[key]

    def columns(self, name: str) -> dict[str, np.ndarray]:
        """All columns of a message type (see :meth:`column`)."""
        f = self.formats[name]
        return {c: self.column(name, c) for c in f.columns[: len(f.format)]}

    def boot_time_us(self, name: str) -> np.ndarray:
        """(N,) int64 boot-clock stamps of a type in microseconds: ``TimeUS``; ``TimeMS`` * 1000
        in old logs; for old GPS records (whose ``TimeMS`` is the GPS time of week) ``T`` *
        1000. Types without a stamp of their own get the stamp of the last stamped record before
        them in the file (-1 before any), which is what pymavlink does."""
        own = self._own_time_us(name)
        if own is not None:
            return own
        return self._file_clock(self._offsets[name])

    def _own_time_us(self, name: str) -> np.ndarray | None:
        f = self.formats[name]
        if f.has("TimeUS"):
            return self.column(name, "TimeUS").astype(np.int64)
        if _is_old_gps(f):
            return self.column(name, "T").astype(np.int64) * 1000
        if f.has("TimeMS"):
            return self.column(name, "TimeMS").astype(np.int64) * 1000
        return None

    def _file_clock(self, offs: np.ndarray) -> np.ndarray:
        if not hasattr(self, "_clock"):
            parts_o, parts_t = [], []
            for n, f in self.formats.items():
                if n not in self._offsets or f.dtype is None:
                    continue
                t = self._own_time_us(n)
                if t is not None:
                    parts_o.append(self._offsets[n])
                    parts_t.append(t)
            if parts_o:
                o = np.concatenate(parts_o)
                t = np.concatenate(parts_t)
                order = np.argsort(o, kind="stable")
                self._clock = (o[order], t[order])
            else:
                self._clock = (np.empty(0, np.int64), np.empty(0, np.int64))
        o, t = self._clock
        i = np.searchsorted(o, offs, side="left") - 1
        out = np.full(offs.size, -1, np.int64)
        ok = i >= 0
        out[ok] = t[i[ok]]
        return out


def _is_old_gps(f: Format) -> bool:
    """Old (3.3) GPS records: TimeMS is GPS time of week, the boot stamp is T."""
    return f.name.startswith("GPS") and f.has("T") and f.has("Week") and not f.has("TimeUS")


# --------------------------------------------------------------------------------------------
# Public entry points
# --------------------------------------------------------------------------------------------


# records that only describe other records
_FORMAT_RECORDS = {"FMT", "FMTU", "UNIT", "MULT"}


class RefusedLog(LogReadError):
    """The file was read but sinsnav's decoder does not take it for a DataFlash log (no FMT
    record, mostly bytes that are not records); the reader registry tries pymavlink's then."""


def sniff(path: str | Path, head: bytes) -> bool:
    """True if the first bytes look like a DataFlash log: an FMT record (header, id 0x80)
    whose name field is printable text."""
    i = head.find(bytes((HEAD1, HEAD2, FMT_TYPE)))
    while 0 <= i <= len(head) - 9:
        name = head[i + 5 : i + 9].rstrip(b"\0")
        length = head[i + 4]
        if (
            name
            and length >= 3
            and all(48 <= c <= 57 or 65 <= c <= 90 or 97 <= c <= 122 or c == 95 for c in name)
        ):
            return True
        i = head.find(bytes((HEAD1, HEAD2, FMT_TYPE)), i + 1)
    return False


def index_log(path: str | Path) -> DataFlashLog:
    """Read a file and index its records (no decoding yet).

    Raises LogReadError when the file is missing, empty or holds no FMT record.
    """
    from ..files import check_regular

    p = Path(path)
    if p.is_dir():
        raise LogReadError("is a folder, not a DataFlash log", p)
    st = check_regular(p, LogReadError, "log file")
    if st.st_size == 0:
        raise LogReadError("the file is empty", p)
    try:
        # memory-mapped, not read: only the pages walked and decoded are paged in
        buf = np.memmap(p, dtype=np.uint8, mode="r")
    except (OSError, ValueError) as err:
        raise LogReadError(f"cannot read: {getattr(err, 'strerror', None) or err}", p) from err
    lengths = np.full(256, -1, np.int64)
    lengths[FMT_TYPE] = FMT_LEN
    offsets, trunc, sk_s, sk_l = _walk_file(buf, lengths, p)
    types = buf[offsets + 2] if offsets.size else np.empty(0, np.uint8)
    if not np.any(types == FMT_TYPE):
        raise RefusedLog("not an ArduPilot DataFlash log (no FMT record found)", p)
    skipped = list(zip(sk_s.tolist(), sk_l.tolist(), strict=False))
    if 2 * int(sk_l.sum()) > buf.size:
        # A few FMT-looking bytes in some other binary file: refuse rather than return noise.
        raise RefusedLog(
            f"not an ArduPilot DataFlash log ({int(sk_l.sum())} of {buf.size} "
            "bytes are not DataFlash records)",
            p,
        )
    log = DataFlashLog(p, buf, offsets, int(trunc), skipped)
    release_pages(buf)  # the index read a byte of every record: every page of the file
    return log


def read(path: str | Path, imu: int | None = None, **options: Any) -> LogStream:
    """Read a DataFlash log into the common stream.

    All IMU instances are kept (``stream.imus``, numbered as the log numbers them); pick one
    with ``LogStream.imu(instance)``. ``imu``, if given, is checked to exist (MissingDataError
    otherwise) so that a wrong choice fails before any processing. Other options are accepted
    and ignored (the reader registry passes the same options to every reader).

    Warnings (``warnings.warn`` and ``stream.warnings``): truncation (file and byte offset),
    skipped garbage, dropped duplicate or backwards time stamps (with counts).

    A file this decoder refuses raises :class:`RefusedLog`; the reader registry then gives
    it to pymavlink's DFReader (:func:`sinsnav.readers.dataflash_pymavlink.read_refused`).
    """
    log = index_log(path)
    return build_stream(log, imu=imu)


# --------------------------------------------------------------------------------------------
# Building the common stream
# --------------------------------------------------------------------------------------------


def _clean_time(t: np.ndarray, what: str, notes: Notes) -> np.ndarray:
    """Mask keeping a strictly increasing subsequence of stamps.

    Duplicates and backwards stamps are dropped (keeping the first); a single stamp far ahead
    of both neighbours (a glitch) is dropped as well, so that it cannot swallow the samples
    after it. The counts go to the warnings.
    """
    n = t.size
    keep = np.ones(n, bool)
    if n < 2:
        return keep
    if n >= 3:
        # isolated forward spike: t[i] > t[i+1] while t[i-1] < t[i+1]
        spike = np.zeros(n, bool)
        spike[1:-1] = (t[1:-1] > t[2:]) & (t[:-2] < t[2:])
        keep &= ~spike
    tk = t[keep]
    prev_max = np.maximum.accumulate(tk)
    ok = np.ones(tk.size, bool)
    ok[1:] = tk[1:] > prev_max[:-1]
    idx = np.flatnonzero(keep)
    keep[idx[~ok]] = False
    dropped = n - int(keep.sum())
    if dropped:
        dup = int(np.sum(np.diff(t) == 0))
        notes.add(
            f"{what}: dropped {dropped} of {n} samples with duplicate or backwards time "
            f"stamps ({dup} exact duplicates)"
        )
    return keep


def _instances(
    log: DataFlashLog, name: str, numbered: tuple[str, ...], field: str
) -> list[tuple[str, int, str, np.ndarray | None]]:
    """The instances of a sensor: (message name, instance, series name, row mask or None).

    Newer logs number instances in a field (``IMU.I``); older ones use separate messages
    (``IMU``, ``IMU2``, ``IMU3``), numbered 0, 1, 2.
    """
    out: list[tuple[str, int, str, np.ndarray | None]] = []
    if name in log and log.has(name, field):
        inst = log.column(name, field).astype(np.int64)
        ks = _distinct(inst)
        for k in ks:  # one instance: every row, no mask (its copies would cost memory)
            out.append((name, int(k), f"{name}[{k}]", inst == k if len(ks) > 1 else None))
        return out
    for k, n in enumerate(numbered):
        if n in log and log.count(n):
            out.append((n, k, n, None))
    return out


def _col(
    log: DataFlashLog, name: str, column: str, mask: np.ndarray | None, dtype: Any = np.float64
) -> np.ndarray:
    v = log.column(name, column)
    if mask is not None:
        v = v[mask]
    return np.asarray(v, dtype=dtype)


def _first_col(
    log: DataFlashLog, name: str, columns: tuple[str, ...], mask: np.ndarray | None
) -> np.ndarray | None:
    """The first of some alternative columns that the message has (field versions), else None."""
    for c in columns:
        if log.has(name, c):
            return _col(log, name, c, mask)
    return None


def _time(log: DataFlashLog, name: str, mask: np.ndarray | None) -> np.ndarray:
    t = log.boot_time_us(name)
    return t if mask is None else t[mask]


def _distinct(v: np.ndarray) -> list[int]:
    """The distinct values of an integer array, ascending (``np.unique(v).tolist()``):
    counted where they are small non-negative numbers (instance numbers, message types),
    which takes a fraction of the sort or hash ``np.unique`` does over a log's rows."""
    if v.size and v.dtype.kind in "iu" and v.min() >= 0 and v.max() < 1 << 16:
        return np.flatnonzero(np.bincount(v)).tolist()
    return np.unique(v).tolist()


def _build_imus(log: DataFlashLog, notes: Notes) -> tuple[ImuData, ...]:
    out = []
    found = _instances(log, "IMU", ("IMU", "IMU2", "IMU3"), "I")
    for name, inst, series, mask in found:
        if not all(log.has(name, c) for c in ("GyrX", "GyrY", "GyrZ", "AccX", "AccY", "AccZ")):
            continue
        t = _time(log, name, mask)
        log.forget(name, "TimeUS")
        gyro = np.empty((t.size, 3))
        acc = np.empty((t.size, 3))
        for k in range(3):  # straight into the (N, 3) arrays: no per-axis copies kept
            for dst, c in ((gyro, ("GyrX", "GyrY", "GyrZ")[k]), (acc, ("AccX", "AccY", "AccZ")[k])):
                dst[:, k] = _col(log, name, c, mask)
                log.forget(name, c)  # copied: the column (a 4-hour log: 23 MB) can go
        temp = _first_col(log, name, ("T", "Temp"), mask)
        keep = _clean_time(t, series, notes)
        finite = finite_rows(gyro, acc)
        if not finite[keep].all():
            notes.add(
                f"{series}: dropped {int((~finite[keep]).sum())} samples with non-finite values"
            )
        keep &= finite
        if not keep.all():  # gyro and acc are this function's own: copied only to drop
            gyro, acc = gyro[keep], acc[keep]
        out.append(
            ImuData(
                time_us=t[keep],
                gyro=gyro,
                accel=acc,
                kind=ImuKind.SAMPLE,
                temperature_c=None if temp is None else temp[keep],
                instance=inst,
                name=series,
                source=str(log.path),
            )
        )
    for name in {d[0] for d in found}:
        log.forget(name)  # the samples are copied out: the columns (100s of MB) can go
    out.sort(key=lambda d: d.instance)
    return tuple(out)


def _imu_counters(log: DataFlashLog) -> dict[int, dict[str, int]]:
    """The IMU health counters the log keeps, per instance (for the IMU choice): gyro and
    accelerometer error counts (``EG``/``EA``, older ``ErrG``/``ErrA``) and accelerometer
    clipping events (``VIBE.Clip`` with an ``IMU`` field, older ``Clip0..2``)."""
    out: dict[int, dict[str, int]] = {}
    for name, inst, _series, mask in _instances(log, "IMU", ("IMU", "IMU2", "IMU3"), "I"):
        for ge, ae in (("EG", "EA"), ("ErrG", "ErrA")):
            if log.has(name, ge) and log.has(name, ae):
                d = out.setdefault(inst, {})
                d["gyro_errors"] = counter_rise(_col(log, name, ge, mask))
                d["accel_errors"] = counter_rise(_col(log, name, ae, mask))
                break
    if "VIBE" in log and log.count("VIBE"):
        if log.has("VIBE", "IMU") and log.has("VIBE", "Clip"):
            vi = log.column("VIBE", "IMU").astype(np.int64)
            for k in _distinct(vi):
                out.setdefault(int(k), {})["accel_clips"] = counter_rise(
                    _col(log, "VIBE", "Clip", vi == k)
                )
        else:
            for k in range(3):
                if log.has("VIBE", f"Clip{k}"):
                    out.setdefault(k, {})["accel_clips"] = counter_rise(
                        _col(log, "VIBE", f"Clip{k}", None)
                    )
    return out


def _imu_health(log: DataFlashLog, counters: dict[int, dict[str, int]]) -> ImuHealth:
    """The vibration metric (VIBE VibeX/Y/Z, per IMU where the record has an ``IMU`` field)
    and the counters of :func:`_imu_counters`, as the report shows them (empty where the
    log keeps neither)."""
    h = ImuHealth()
    axes = ("VibeX", "VibeY", "VibeZ")
    if "VIBE" in log and log.count("VIBE") and all(log.has("VIBE", c) for c in axes):
        t = log.boot_time_us("VIBE").astype(np.float64) * 1e-6
        v = np.column_stack([_col(log, "VIBE", c, None) for c in axes])
        if log.has("VIBE", "IMU"):
            inst = log.column("VIBE", "IMU").astype(np.int64)
            for k in _distinct(inst):
                h.vibe_t[f"IMU[{k}]"], h.vibe[f"IMU[{k}]"] = t[inst == k], v[inst == k]
        else:
            h.vibe_t["IMU"], h.vibe["IMU"] = t, v
        h.available.append("VIBE (vibration, clipping)")
    for k, c in sorted(counters.items()):
        if "accel_clips" in c:
            h.clip[f"IMU[{k}]"] = c["accel_clips"]
        if "gyro_errors" in c:
            h.errors[f"IMU[{k}]"] = (c["gyro_errors"], c["accel_errors"])
    if h.errors:
        h.available.append("IMU error counts")
    return h


def _match_rows(t_a: np.ndarray, t_b: np.ndarray) -> np.ndarray:
    """For each stamp of a, the index of the record of b with the same stamp, else -1.
    Both are sorted (file order of one receiver); the last of equal stamps in b wins."""
    if not t_b.size:
        return np.full(t_a.size, -1, np.int64)
    order = np.argsort(t_b, kind="stable")
    tb = t_b[order]
    j = np.searchsorted(tb, t_a, side="right") - 1
    ok = (j >= 0) & (tb[np.clip(j, 0, None)] == t_a)
    out = np.full(t_a.size, -1, np.int64)
    out[ok] = order[j[ok]]
    return out


def _build_gnss(log: DataFlashLog, notes: Notes) -> tuple[GnssData, ...]:
    out = []
    gps_inst = _instances(log, "GPS", ("GPS", "GPS2", "GPS3"), "I")
    gpa_inst = {inst: (n, m) for n, inst, _, m in _instances(log, "GPA", ("GPA", "GPA2"), "I")}
    ubx_inst: dict[int, tuple[str, np.ndarray | None]] = {}
    if "UBX3" in log and log.has("UBX3", "Instance") and log.has("UBX3", "hAcc"):
        ui = log.column("UBX3", "Instance").astype(np.int64)
        for k in _distinct(ui):
            ubx_inst[int(k)] = ("UBX3", ui == k)
    for name, inst, series, mask in gps_inst:
        f = log.formats[name]
        if not all(f.has(c) for c in ("Status", "Lat", "Lng", "Alt")):
            continue
        t = _time(log, name, mask)
        n = t.size
        lat = _col(log, name, "Lat", mask)
        lon = _col(log, name, "Lng", mask)
        alt = _col(log, name, "Alt", mask)
        fix = _col(log, name, "Status", mask, np.int64)
        sats = _col(log, name, "NSats", mask, np.int64) if f.has("NSats") else None
        vel = _gps_velocity(log, name, mask, n)
        vel_valid = (fix >= 3) & np.isfinite(vel).all(axis=1)
        week, tow = _gps_time(log, name, mask, n)
        acc = {k: np.full(n, np.nan) for k in ("hacc", "vacc", "sacc", "und", "yaw")}
        if inst in gpa_inst:
            _accuracy_from_gpa(log, name, mask, t, alt, *gpa_inst[inst], acc)
        elif inst in ubx_inst and f.has("T"):
            _accuracy_from_ubx3(log, name, mask, t, *ubx_inst[inst], acc)
        keep = _clean_time(t, series, notes)
        bad_pos = (fix >= 3) & ~(np.isfinite(lat) & np.isfinite(lon) & np.isfinite(alt))
        if (bad_pos & keep).any():
            notes.add(
                f"{series}: dropped {int((bad_pos & keep).sum())} fixes with non-finite position"
            )
            keep &= ~bad_pos
        out.append(
            GnssData(
                **take(
                    keep,
                    time_us=t,
                    lat_deg=lat,
                    lon_deg=lon,
                    height_m=alt,
                    vel_ned=vel,
                    vel_valid=vel_valid,
                    fix_type=fix,
                    num_sats=sats,
                    undulation_m=acc["und"],
                    h_acc_m=acc["hacc"],
                    v_acc_m=acc["vacc"],
                    s_acc_mps=acc["sacc"],
                    yaw_deg=acc["yaw"],
                    gps_week=week,
                    gps_tow_ms=tow,
                ),
                height_datum=HeightDatum.MSL,
                instance=inst,
                name=series,
                source=str(log.path),
            )
        )
    out.sort(key=lambda d: d.instance)
    return tuple(out)


def _gps_velocity(log: DataFlashLog, name: str, mask, n: int) -> np.ndarray:
    """NED velocity (n, 3) from ground speed, course and vertical speed; NaN where absent."""
    f = log.formats[name]
    vel = np.full((n, 3), np.nan)
    if f.has("Spd") and f.has("GCrs"):
        spd = _col(log, name, "Spd", mask)
        crs = np.radians(_col(log, name, "GCrs", mask))
        vel[:, 0] = spd * np.cos(crs)
        vel[:, 1] = spd * np.sin(crs)
        vel[:, 2] = _col(log, name, "VZ", mask) if f.has("VZ") else np.nan
    return vel


def _gps_time(log: DataFlashLog, name: str, mask, n: int) -> tuple[np.ndarray, np.ndarray]:
    """GPS week and time of week (ms) per record, -1 where the log has no GPS time."""
    f = log.formats[name]
    if f.has("GWk"):
        week = _col(log, name, "GWk", mask, np.int64)
        tow = _col(log, name, "GMS", mask, np.int64)
    elif f.has("Week"):
        week = _col(log, name, "Week", mask, np.int64)
        tow = _col(log, name, "TimeMS", mask, np.int64)
    else:
        week = np.full(n, -1, np.int64)
        tow = np.full(n, -1, np.int64)
    # week 0 is what the driver logs before it has GPS time: not a time.
    nogps = week <= 0
    return np.where(nogps, -1, week), np.where(nogps, -1, tow)


def _accuracy_from_gpa(
    log: DataFlashLog,
    name: str,
    mask,
    t: np.ndarray,
    alt: np.ndarray,
    gname: str,
    gmask,
    acc: dict[str, np.ndarray],
) -> None:
    """Accuracies, undulation and GPS yaw of a GPS series from its GPA records (in place)."""
    f = log.formats[name]
    # GPA is written right after its GPS record with the same stamp.
    j = _match_rows(t, _time(log, gname, gmask))
    ok = j >= 0
    jj = j[ok]
    gf = log.formats[gname]
    for dst, col in (("hacc", "HAcc"), ("vacc", "VAcc"), ("sacc", "SAcc")):
        if gf.has(col):
            a = _col(log, gname, col, gmask)[jj]
            # the driver logs 0 when the receiver gives no accuracy (SITL SAcc too)
            acc[dst][ok] = np.where(a > 0, a, np.nan)
    if gf.has("Und"):
        u = _col(log, gname, "Und", gmask)[jj]
        acc["und"][ok] = np.where(u == 0.0, np.nan, u)  # 0 is logged when not known
    elif gf.has("AEl"):
        ael = _col(log, gname, "AEl", gmask)[jj]
        acc["und"][ok] = np.where(ael == 0.0, np.nan, ael - alt[ok])
    if gf.has("YAcc") and f.has("Yaw"):
        yacc = _col(log, gname, "YAcc", gmask)[jj]
        y = _col(log, name, "Yaw", mask)[ok]
        # GPS yaw is meaningful only when the receiver reports its accuracy
        acc["yaw"][ok] = np.where(yacc > 0, y, np.nan)


def _accuracy_from_ubx3(
    log: DataFlashLog, name: str, mask, t: np.ndarray, uname: str, umask, acc: dict[str, np.ndarray]
) -> None:
    """Accuracies of a GPS series from the u-blox UBX3 records (in place)."""
    # UBX3 is written just before its GPS record, its ms stamp 0 or 1 ms earlier
    uo = log.offsets(uname) if umask is None else log.offsets(uname)[umask]
    go = log.offsets(name) if mask is None else log.offsets(name)[mask]
    ut = _time(log, uname, umask)
    j = np.searchsorted(uo, go) - 1
    jc = np.clip(j, 0, None)
    ok = (j >= 0) & (t - ut[jc] >= 0) & (t - ut[jc] <= 5000)
    if ok.any():
        ok[1:] &= j[1:] != j[:-1]  # one UBX3 per GPS record
    j = np.where(ok, j, -1)
    for dst, col in (("hacc", "hAcc"), ("vacc", "vAcc"), ("sacc", "sAcc")):
        if log.has(uname, col):
            a = _col(log, uname, col, umask)[j[ok]]
            acc[dst][ok] = np.where(a > 0, a, np.nan)


_R = TypeVar("_R", MagData, BaroData)


def _per_instance(
    log: DataFlashLog,
    notes: Notes,
    record: type[_R],
    sensor: tuple[str, tuple[str, ...]],
    columns: Callable[[str, np.ndarray | None], dict[str, np.ndarray | None] | None],
) -> tuple[_R, ...]:
    """One ``record`` per instance of ``sensor`` (its message name, and the separate names
    older logs number instances by) for which ``columns(name, mask)`` gives the record's
    columns (None: not logged), stamps cleaned, sorted by instance."""
    out = []
    for name, inst, series, mask in _instances(log, *sensor, "I"):
        cols = columns(name, mask)
        if cols is None:
            continue
        t = _time(log, name, mask)
        keep = _clean_time(t, series, notes)
        fields = take(keep, time_us=t, **cols)
        out.append(record(**fields, instance=inst, name=series, source=str(log.path)))
    return tuple(sorted(out, key=lambda d: d.instance))


def _build_mags(log: DataFlashLog, notes: Notes) -> tuple[MagData, ...]:
    def logged(name: str, mask: np.ndarray | None) -> dict[str, np.ndarray | None] | None:
        if not all(log.has(name, c) for c in ("MagX", "MagY", "MagZ")):
            return None
        m = np.column_stack([_col(log, name, c, mask) for c in ("MagX", "MagY", "MagZ")])
        return {"field_ut": m * _MILLIGAUSS_TO_UT}

    return _per_instance(log, notes, MagData, ("MAG", ("MAG", "MAG2", "MAG3")), logged)


def _build_baros(log: DataFlashLog, notes: Notes) -> tuple[BaroData, ...]:
    def logged(name: str, mask: np.ndarray | None) -> dict[str, np.ndarray | None] | None:
        if not log.has(name, "Alt"):
            return None
        return {
            "alt_m": _col(log, name, "Alt", mask),
            "pressure_pa": _first_col(log, name, ("Press",), mask),
            "temperature_c": _first_col(log, name, ("Temp",), mask),
        }

    return _per_instance(log, notes, BaroData, ("BARO", ("BARO", "BAR2", "BAR3")), logged)


def _build_camera(log: DataFlashLog, notes: Notes) -> CameraEvents | None:
    # CAM is the camera's feedback (the shutter really fired) where wired, TRIG the command;
    # prefer CAM.
    for name in ("CAM", "TRIG"):
        if name not in log or not log.count(name):
            continue
        f = log.formats[name]
        mask = None
        if f.has("I"):
            inst = log.column(name, "I").astype(np.int64)
            mask = inst == inst.min()
        t = _time(log, name, mask)
        n = t.size
        seq = _col(log, name, "Img", mask, np.int64) if f.has("Img") else np.arange(n)
        keep = _clean_time(t, name, notes)
        keep &= t >= 0  # old CAM records before any stamped record have no time
        cols = {
            k: _first_col(log, name, c, mask)
            for k, c in (
                ("lat_deg", ("Lat",)),
                ("lon_deg", ("Lng",)),
                ("alt_m", ("Alt",)),
                ("roll_deg", ("R", "Roll")),
                ("pitch_deg", ("P", "Pitch")),
                ("yaw_deg", ("Y", "Yaw")),
            )
        }
        return CameraEvents(
            **take(keep, time_us=t, seq=seq, **cols),
            name=name,
            source=str(log.path),
        )
    return None


def _core0(log: DataFlashLog, name: str) -> np.ndarray | None:
    if log.has(name, "C"):
        return log.column(name, "C").astype(np.int64) == 0
    return None


def _build_attitude(log: DataFlashLog, notes: Notes) -> tuple[AttitudeRef, ...]:
    out = []
    for name in ("ATT", "AHR2", "NKF1", "XKF1", "EKF1"):
        if name not in log or not all(log.has(name, c) for c in ("Roll", "Pitch", "Yaw")):
            continue
        mask = _core0(log, name)
        t = _time(log, name, mask)
        if not t.size:
            continue
        keep = _clean_time(t, name, notes)
        out.append(
            AttitudeRef(
                **take(
                    keep,
                    time_us=t,
                    roll_deg=_col(log, name, "Roll", mask),
                    pitch_deg=_col(log, name, "Pitch", mask),
                    yaw_deg=_col(log, name, "Yaw", mask),
                ),
                name=name,
                source=str(log.path),
            )
        )
    return tuple(out)


def _build_position(log: DataFlashLog, notes: Notes) -> tuple[PositionRef, ...]:
    out = []
    for name in ("POS", "AHR2"):
        if name not in log or not all(log.has(name, c) for c in ("Lat", "Lng", "Alt")):
            continue
        t = _time(log, name, None)
        lat = _col(log, name, "Lat", None)
        lon = _col(log, name, "Lng", None)
        alt = _col(log, name, "Alt", None)
        keep = _clean_time(t, name, notes)
        # 0/0 is what the autopilot logs before its estimate has a position
        keep &= ~((lat == 0.0) & (lon == 0.0))
        if not keep.any():
            continue
        out.append(
            PositionRef(
                **take(keep, time_us=t, lat_deg=lat, lon_deg=lon, height_m=alt),
                height_datum=HeightDatum.MSL,
                name=name,
                source=str(log.path),
            )
        )
    return tuple(out)


def _params(log: DataFlashLog) -> dict[str, float]:
    if "PARM" not in log or not (log.has("PARM", "Name") and log.has("PARM", "Value")):
        return {}
    names = log.column("PARM", "Name").tolist()
    values = log.column("PARM", "Value").astype(np.float64).tolist()
    # later records overwrite earlier: the last value wins
    return dict(zip(names, values, strict=False))


def _messages(log: DataFlashLog) -> list[tuple[int, str]]:
    if "MSG" not in log or not log.has("MSG", "Message"):
        return []
    t = log.boot_time_us("MSG").tolist()
    return list(zip(t, log.column("MSG", "Message").tolist(), strict=False))


def _firmware(log: DataFlashLog, messages: list[tuple[int, str]]) -> tuple[str, str, dict]:
    """(firmware, vehicle type, extra meta) from VER and MSG."""
    meta: dict[str, Any] = {}
    full = ""
    vehicle = ""
    if "VER" in log and log.has("VER", "FWS"):
        s = log.column("VER", "FWS")
        if s.size and s[0]:
            full = str(s[0])
        if log.has("VER", "BU"):
            vehicle = _VEHICLE_BUILD.get(int(log.column("VER", "BU")[0]), "")
    if not full:
        for _, text in messages:
            if _FIRMWARE_RE.match(text):
                full = text
                break
    for _, text in messages:
        if text.startswith("Frame: ") and "frame" not in meta:
            meta["frame"] = text[7:]
    fw = full
    m = re.match(r"^(.*?)\s*\(([0-9a-fA-F]{6,})\)\s*$", full)
    if m:
        fw = m.group(1)
        meta["firmware_git"] = m.group(2)
    meta["firmware_full"] = full
    if not vehicle:
        low = fw.lower()
        for key, v in (
            ("copter", "copter"),
            ("plane", "plane"),
            ("rover", "rover"),
            ("sub", "sub"),
            ("blimp", "blimp"),
            ("tracker", "tracker"),
        ):
            if key in low:
                vehicle = v
                break
    return fw, vehicle, meta


def build_stream(log: DataFlashLog, imu: int | None = None) -> LogStream:
    """The common stream from an indexed log (see :func:`read`)."""
    path = log.path
    notes = Notes(path)
    for line in log.notes:
        notes.add(line)
    truncated = log.truncated_at is not None
    if truncated:
        at = log.truncated_at
        assert at is not None
        tail = log.size - at
        notes.add(
            f"truncated: the file ends {tail} bytes into a record at byte {at} "
            f"(file size {log.size}); using the {log.record_count} records before the cut"
        )
    if log.skipped:
        total = sum(n for _, n in log.skipped)
        first = ", ".join(f"{n} at byte {s}" for s, n in log.skipped[:3])
        more = "" if len(log.skipped) <= 3 else f" and {len(log.skipped) - 3} more"
        notes.add(
            f"skipped {total} bytes that are not records ({first}{more}); "
            "resynchronised on the next valid record"
        )
    for name, f in log.formats.items():
        if f.dtype is None and log.count(name) and name in _USED:
            notes.add(f"cannot decode {name}: {f.problem}")
    imus = _build_imus(log, notes)
    gnss = _build_gnss(log, notes)
    gaps: list[Gap] = []
    for d in imus:
        gaps.extend(find_gaps(d.name, d.time_us))
    for g in gnss:
        gaps.extend(find_gaps(g.name, g.time_us))
    clock = _clock_rate(gnss)
    if clock is not None and abs(clock - 1.0) > CLOCK_RATE_TOLERANCE:
        notes.add(
            f"the log clock runs {100 * abs(1 - 1 / clock):.2f} % "
            f"{'slow' if clock > 1 else 'fast'} against GPS time (GPS time advances "
            f"{clock:.4f} s per log-clock second, fitted on the GPS records): intervals "
            "and rates on the log clock are off by that much"
        )
    params = _params(log)
    counters = _imu_counters(log)
    messages = _messages(log)
    firmware, vehicle, meta = _firmware(log, messages)
    meta.update(
        {
            "file_size": log.size,
            "record_count": log.record_count,
            "record_counts": log.counts(),
            "messages": messages,
            "truncated_at": log.truncated_at,
            "clock_rate_vs_gps": clock,
            "skipped_bytes": [list(s) for s in log.skipped],
            "imu_counters": counters,
            "decoder": log.decoder,
        }
    )
    stream = LogStream(
        source=str(path),
        format=FORMAT_NAME,
        imus=imus,
        gnss=gnss,
        mags=_build_mags(log, notes),
        baros=_build_baros(log, notes),
        camera=_build_camera(log, notes),
        attitude_ref=_build_attitude(log, notes),
        position_ref=_build_position(log, notes),
        params=params,
        firmware=firmware,
        vehicle_type=vehicle,
        gaps=tuple(gaps),
        warnings=notes.prefixed(),
        truncated=truncated,
        meta=meta,
        imu_to_vehicle_rpy_deg=_board_trim(params),
        imu_health=_imu_health(log, counters),
    )
    return finish_stream(stream, notes, nav_params, imu)


CLOCK_RATE_TOLERANCE = 1e-3  # 1000 ppm: far above crystal error, far below a broken clock


def _clock_rate(gnss: tuple[GnssData, ...]) -> float | None:
    """GPS seconds per log-clock second, fitted (least squares) on the receiver with the most
    GPS-time-stamped records; None with fewer than 10 such records or under 10 s of them.

    A healthy autopilot gives 1 within crystal error (< 1e-4). Some early Linux boards
    (Erle PXF, ArduCopter 3.3-dev of Nov 2014) ran their boot clock 8 % slow.
    """
    best: tuple[int, np.ndarray, np.ndarray, np.ndarray] | None = None
    for g in gnss:
        week = np.asarray(g.gps_week)
        ok = week > 0
        if best is None or int(ok.sum()) > best[0]:
            best = (int(ok.sum()), g.time_us[ok], week[ok], np.asarray(g.gps_tow_ms)[ok])
    if best is None or best[0] < 10:
        return None
    _, tb, wk, tow = best
    t = (tb - tb[0]) * 1e-6
    gt = ((wk - wk[0]) * 604800000 + tow - tow[0]) * 1e-3
    if t[-1] < 10.0:
        return None
    return float(np.polyfit(t, gt, 1)[0])


_USED = {
    "IMU",
    "IMU2",
    "IMU3",
    "GPS",
    "GPS2",
    "GPA",
    "GPA2",
    "UBX3",
    "MAG",
    "MAG2",
    "MAG3",
    "BARO",
    "BAR2",
    "BAR3",
    "CAM",
    "TRIG",
    "ATT",
    "AHR2",
    "NKF1",
    "XKF1",
    "EKF1",
    "POS",
    "PARM",
    "MSG",
    "VER",
}


# --------------------------------------------------------------------------------------------
# Parameters that matter to navigation
# --------------------------------------------------------------------------------------------


def _vec(params: dict[str, float], fmt: str) -> tuple[list[float] | None, str | None]:
    names = [fmt.format(a) for a in "XYZ"]
    if all(n in params for n in names):
        return [float(params[n]) for n in names], fmt.format("*")
    return None, None


def _antenna(params: dict[str, float], gps: int) -> tuple[list[float] | None, str | None]:
    # 4.5+: GPS1_POS_X; before: GPS_POS1_X
    for fmt in (f"GPS{gps + 1}_POS_{{}}", f"GPS_POS{gps + 1}_{{}}"):
        v, name = _vec(params, fmt)
        if v is not None:
            return v, name
    return None, None


def _gps_param(
    params: dict[str, float], gps: int, new: str, old: tuple[str, str]
) -> tuple[float | None, str | None]:
    for name in (f"GPS{gps + 1}_{new}", old[min(gps, 1)] if gps < 2 else ""):
        if name and name in params:
            return float(params[name]), name
    return None, None


def _driver_lag(
    params: dict[str, float], messages: list[tuple[int, str]], gps: int
) -> tuple[float | None, str]:
    """The lag ArduPilot's GPS driver assumes when GPS_DELAY_MS is 0 (AP_GPS::get_lag)."""
    gtype, tname = _gps_param(params, gps, "TYPE", ("GPS_TYPE", "GPS_TYPE2"))
    if gtype is None:
        return GPS_WORST_LAG_S, (
            f"GPS type not in the log: ArduPilot's worst-case lag {GPS_WORST_LAG_S} s"
        )
    gt = int(gtype)
    label = f"{tname}={gt} ({_GPS_TYPE_NAMES.get(gt, 'unknown type')})"
    if gt == 0:
        return None, f"{label}: no receiver configured"
    hw = None
    detected = None
    for _, text in messages:
        m = re.match(rf"u-blox {gps + 1} HW: (\S+)", text)
        if m:
            hw = m.group(1).upper()
        m = re.match(rf"GPS ?{gps + 1}: (?:detected|specified)(?: as)? (.+)", text)
        if m:
            detected = m.group(1)
    is_ublox = gt in _UBLOX_TYPES or (
        gt == 1 and (hw is not None or (detected is not None and "blox" in detected.lower()))
    )
    if gt == 1 and not is_ublox and detected is None:
        return GPS_WORST_LAG_S, (
            f"{label}, receiver not identified in the log: the u-blox "
            f"driver's unknown-generation lag {GPS_WORST_LAG_S} s"
        )
    if is_ublox:
        gen, lag = _UBLOX_HW_GENERATION.get(hw or "", (None, GPS_WORST_LAG_S))
        if gen is None:
            what = f"HW {hw} not tabulated" if hw else "generation not in the log"
            return lag, f"{label}, u-blox {what}: driver's unknown-generation lag {lag} s"
        if gt in (17, 18) and lag < 0.2:
            lag += 0.04  # the moving-baseline rover lags the base by about 40 ms
        return lag, f"{label}, {gen} (HW {hw}): u-blox driver default {lag:.2f} s"
    return GPS_BACKEND_DEFAULT_LAG_S, (
        f"{label}: driver default not tabulated here, ArduPilot's backend default "
        f"{GPS_BACKEND_DEFAULT_LAG_S} s"
    )


def nav_params(
    stream: LogStream, imu: int | None = None, gnss: int | None = None
) -> dict[str, Any]:
    """The log's parameters that matter to navigation, resolved, with their provenance.

    imu : IMU instance whose position ``INS_POS{imu+1}`` is used (default: the first IMU).
    gnss : GPS instance (default: the primary receiver, the one with most fixes).

    Returns a dict: ``antenna_pos_m`` / ``antenna_param``, ``imu_pos_m`` / ``imu_param``
    (body FRD, m, relative to the body origin), ``lever_arm_m`` (IMU -> antenna, body FRD,
    antenna minus IMU position; None where the log has no antenna position), ``delay_param``
    and ``delay_param_value`` (ms), ``delay_s`` and ``delay_source`` (why that value).

    Delay: ``GPS_DELAY_MS`` (4.5+: ``GPS1_DELAY_MS``) when positive; 0 means the driver's
    default, looked up as ArduPilot does (AP_GPS::get_lag): for u-blox the receiver
    generation from the log's "u-blox N HW:" message (7/M8/F9/M9/M10: 0.12 s; 5/6 and
    unknown: 0.22 s), other drivers 0.2 s. Firmware without that parameter (3.3, 3.4) gets the
    delay its EKF assumed (``EK3_GPS_DELAY``, ``EK2_GPS_DELAY``, ``EKF_POS_DELAY``).
    """
    params = stream.params
    messages = stream.meta.get("messages", [])
    if imu is None:
        imu = stream.imus[0].instance if stream.imus else 0
    if gnss is None:
        fixes = [(int(g.has_fix.sum()), -g.instance, g.instance) for g in stream.gnss]
        gnss = max(fixes)[2] if fixes else 0
    out: dict[str, Any] = {"imu_instance": imu, "gnss_instance": gnss}
    ant, ant_name = _antenna(params, gnss)
    ins, ins_name = _vec(params, f"INS_POS{imu + 1}_{{}}")
    out.update(antenna_pos_m=ant, antenna_param=ant_name, imu_pos_m=ins, imu_param=ins_name)
    if ant is not None:
        # INS_POS exists since the firmware that introduced GPS_POS; absent means 0.
        base = ins if ins is not None else [0.0, 0.0, 0.0]
        out["lever_arm_m"] = [a - b for a, b in zip(ant, base, strict=False)]
    else:
        out["lever_arm_m"] = None
    dval, dname = _gps_param(params, gnss, "DELAY_MS", ("GPS_DELAY_MS", "GPS_DELAY_MS2"))
    out.update(delay_param=dname, delay_param_value=dval)
    if dval is not None and dval > 0:
        out.update(delay_s=dval * 1e-3, delay_source=f"{dname}={dval:g} ms")
    elif dval is not None:
        lag, why = _driver_lag(params, messages, gnss)
        out.update(delay_s=lag, delay_source=f"{dname}=0 (driver default): {why}")
    else:
        out.update(delay_s=None, delay_source="no GPS delay parameter in the log")
        for ek, enable in (
            ("EK3_GPS_DELAY", "EK3_ENABLE"),
            ("EK2_GPS_DELAY", "EK2_ENABLE"),
            ("EKF_POS_DELAY", "EKF_ENABLE"),
        ):
            if ek in params and params.get(enable, 1.0) != 0.0:
                out.update(
                    delay_s=params[ek] * 1e-3,
                    delay_source=f"no GPS_DELAY_MS in this firmware: the EKF's {ek}="
                    f"{params[ek]:g} ms",
                )
                break
    if "SIM_GPS1_LAG_MS" in params or "SIM_GPS_LAG_MS" in params:
        out["sim_gps_lag_ms"] = params.get("SIM_GPS1_LAG_MS", params.get("SIM_GPS_LAG_MS"))
    return out


def log_config(
    stream: LogStream, imu: int | None = None, gnss: int | None = None
) -> dict[str, dict[str, Any]]:
    """The log's navigation parameters in the schema form of ``sinsnav.config.resolve(
    log_params=...)``: ``{"gnss": {"lever_arm_m": [x, y, z], "delay_s": s}}``, keys the log
    does not give omitted. See :func:`nav_params` for the rules (imu, gnss select instances).
    """
    return gnss_log_config(nav_params(stream, imu=imu, gnss=gnss))


__all__ = [
    "FORMAT_CHARS",
    "DataFlashLog",
    "Format",
    "build_stream",
    "index_log",
    "log_config",
    "nav_params",
    "read",
    "sniff",
]
