"""The capture time of a photo from its EXIF data, without a third-party dependency.

A minimal reader of the one thing matching photos to triggers needs: ``DateTimeOriginal``
(tag 0x9003 in the Exif IFD), with ``SubSecTimeOriginal`` (0x9291) and
``OffsetTimeOriginal`` (0x9011) where the camera writes them; ``DateTimeDigitized`` (0x9004)
and IFD0's ``DateTime`` (0x0132) are the fall-backs, in that order.

Files understood
    JPEG: the markers are walked from SOI up to the first scan (SOS); the first APP1 segment
    that starts with ``Exif\\0\\0`` holds a TIFF structure. TIFF-based files (TIFF, DNG and the
    raw formats built on TIFF: NEF, CR2, ARW, ORF, PEF, ...): the file itself is the TIFF
    structure. Both byte orders (``II`` / ``MM``). Anything else, or a file without these
    tags, gives None; a damaged structure (offsets outside the data, loops) gives None too,
    never an exception: one bad photo must not stop a flight's export.

Time
    EXIF times are the camera clock's wall time, "YYYY:MM:DD HH:MM:SS", normally without a
    time zone. :attr:`ExifTime.seconds` is that wall time read as if it were UTC (POSIX
    seconds), plus the sub-seconds, minus ``OffsetTimeOriginal`` when the camera gives it. The
    camera clock's offset from the log's time (time zone, clock error) is not known here;
    :mod:`sinsnav.outputs.events` estimates it from the photos and triggers together.
"""

from __future__ import annotations

import mmap
import re
import struct
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

TAG_DATETIME = 0x0132
TAG_EXIF_IFD = 0x8769
TAG_DATETIME_ORIGINAL = 0x9003
TAG_DATETIME_DIGITIZED = 0x9004
TAG_OFFSET_TIME_ORIGINAL = 0x9011
TAG_SUBSEC_ORIGINAL = 0x9291
TAG_SUBSEC_DIGITIZED = 0x9292
TAG_SUBSEC = 0x9290

_ASCII = 2
_MAX_ENTRIES = 4096
_DATE_RE = re.compile(rb"^\s*(\d{4})[:\-/](\d{2})[:\-/](\d{2})[ T](\d{2}):(\d{2}):(\d{2})")
_OFFSET_RE = re.compile(rb"^\s*([+-])(\d{2}):?(\d{2})")


@dataclass(frozen=True)
class ExifTime:
    """A photo's capture time as the camera recorded it.

    wall : the camera clock's wall time (naive).  subsec_s : the sub-second part (0 where not
    recorded).  utc_offset_s : the camera's stated offset from UTC (OffsetTimeOriginal), or
    None.  tag : which tag it came from (``DateTimeOriginal``, ...).
    """

    wall: datetime
    subsec_s: float
    utc_offset_s: int | None
    tag: str

    @property
    def seconds(self) -> float:
        """POSIX seconds: the wall time as if UTC, plus sub-seconds, minus the stated offset."""
        s = self.wall.replace(tzinfo=UTC).timestamp() + self.subsec_s
        return s - (self.utc_offset_s or 0)


class _Tiff:
    def __init__(self, buf, base: int = 0) -> None:
        self.buf, self.base = buf, base
        order = bytes(buf[base:base + 2])
        if order == b"II":
            self.e = "<"
        elif order == b"MM":
            self.e = ">"
        else:
            raise ValueError("not a TIFF header")
        if self.u16(2) != 42:
            raise ValueError("not a TIFF header")

    def _get(self, off: int, n: int) -> bytes:
        a = self.base + off
        if off < 0 or a + n > len(self.buf):
            raise ValueError("offset outside the data")
        return bytes(self.buf[a:a + n])

    def u16(self, off: int) -> int:
        return struct.unpack(self.e + "H", self._get(off, 2))[0]

    def u32(self, off: int) -> int:
        return struct.unpack(self.e + "I", self._get(off, 4))[0]

    def ifd(self, off: int) -> dict[int, tuple[int, int, int]]:
        """tag -> (type, count, offset of the value field) of one IFD."""
        n = self.u16(off)
        if n > _MAX_ENTRIES:
            raise ValueError("implausible IFD")
        out = {}
        for k in range(n):
            p = off + 2 + 12 * k
            tag, typ, cnt = struct.unpack(self.e + "HHI", self._get(p, 8))
            out[tag] = (typ, cnt, p + 8)
        return out

    def ascii(self, entry: tuple[int, int, int] | None) -> bytes | None:
        if entry is None or entry[0] != _ASCII or entry[1] == 0 or entry[1] > 256:
            return None
        _, cnt, p = entry
        off = p if cnt <= 4 else self.u32(p)
        return self._get(off, cnt).split(b"\0", 1)[0]


def _parse(t: _Tiff) -> ExifTime | None:
    ifd0 = t.ifd(t.u32(4))
    exif: dict[int, tuple[int, int, int]] = {}
    if TAG_EXIF_IFD in ifd0:
        _, _, p = ifd0[TAG_EXIF_IFD]
        exif_off = t.u32(p)
        if exif_off != t.u32(4):  # a pointer back to IFD0 would loop
            exif = t.ifd(exif_off)
    for tag, sub, name, src in ((TAG_DATETIME_ORIGINAL, TAG_SUBSEC_ORIGINAL, "DateTimeOriginal",
                                 exif),
                                (TAG_DATETIME_DIGITIZED, TAG_SUBSEC_DIGITIZED,
                                 "DateTimeDigitized", exif),
                                (TAG_DATETIME, TAG_SUBSEC, "DateTime", ifd0)):
        raw = t.ascii(src.get(tag))
        m = _DATE_RE.match(raw or b"")
        if not m:
            continue
        try:
            y, mo, d, hh, mi, ss = (int(x) for x in m.groups())
            wall = datetime(y, mo, d, hh, mi, ss)
        except ValueError:
            continue
        subsec = 0.0
        digits = t.ascii(exif.get(sub)) or b""
        digits = digits.strip()
        if digits.isdigit():
            subsec = int(digits) / 10 ** len(digits)
        offset = None
        if tag == TAG_DATETIME_ORIGINAL:
            om = _OFFSET_RE.match(t.ascii(exif.get(TAG_OFFSET_TIME_ORIGINAL)) or b"")
            if om:
                sign = -1 if om.group(1) == b"-" else 1
                offset = sign * (int(om.group(2)) * 3600 + int(om.group(3)) * 60)
        return ExifTime(wall, subsec, offset, name)
    return None


def _jpeg_app1(f) -> bytes | None:
    """The TIFF structure of a JPEG's Exif APP1 segment, or None."""
    if f.read(2) != b"\xff\xd8":
        return None
    while True:
        b = f.read(1)
        if not b:
            return None
        if b != b"\xff":
            return None  # lost sync: not a marker where one must be
        m = f.read(1)
        while m == b"\xff":  # fill bytes
            m = f.read(1)
        if not m:
            return None
        code = m[0]
        if code in (0xD8, 0x01) or 0xD0 <= code <= 0xD7:
            continue  # markers without a length
        if code in (0xD9, 0xDA):  # end of image, start of scan: no Exif before the data
            return None
        ln = f.read(2)
        if len(ln) < 2:
            return None
        n = struct.unpack(">H", ln)[0] - 2
        if n < 0:
            return None
        if code == 0xE1:
            data = f.read(n)
            if data[:6] == b"Exif\0\0":
                return data[6:]
        else:
            f.seek(n, 1)


def capture_time(path: str | Path) -> ExifTime | None:
    """The photo's capture time (see the module docstring), or None if it has none."""
    p = Path(path)
    try:
        with p.open("rb") as f:
            head = f.read(4)
            f.seek(0)
            if head[:2] == b"\xff\xd8":
                tiff = _jpeg_app1(f)
                return None if tiff is None else _parse(_Tiff(tiff))
            if head in (b"II*\0", b"MM\0*"):
                with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as mm:
                    return _parse(_Tiff(mm))
    except (OSError, ValueError, struct.error):
        return None
    return None


def exif_app1(wall: str, subsec: str | None = None, offset: str | None = None,
              big_endian: bool = False) -> bytes:
    """An APP1 segment (marker included) with DateTimeOriginal (and optionally
    SubSecTimeOriginal, OffsetTimeOriginal) in an Exif IFD: for tests and for writing
    synthetic photos. ``wall`` is "YYYY:MM:DD HH:MM:SS"."""
    e = ">" if big_endian else "<"
    tags = [(TAG_DATETIME_ORIGINAL, wall.encode() + b"\0")]
    if offset is not None:
        tags.append((TAG_OFFSET_TIME_ORIGINAL, offset.encode() + b"\0"))
    if subsec is not None:
        tags.append((TAG_SUBSEC_ORIGINAL, subsec.encode() + b"\0"))
    tags.sort()
    # header (8) | IFD0: 1 entry (2 + 12 + 4) | Exif IFD (2 + 12 n + 4) | string data
    ifd0_off = 8
    exif_off = ifd0_off + 2 + 12 + 4
    data_off = exif_off + 2 + 12 * len(tags) + 4
    out = (b"MM" if big_endian else b"II") + struct.pack(e + "HI", 42, ifd0_off)
    out += struct.pack(e + "H", 1) + struct.pack(e + "HHII", TAG_EXIF_IFD, 4, 1, exif_off)
    out += struct.pack(e + "I", 0)
    entries, blob = b"", b""
    for tag, val in tags:
        if len(val) <= 4:
            entries += struct.pack(e + "HHI", tag, _ASCII, len(val)) + val.ljust(4, b"\0")
        else:
            entries += struct.pack(e + "HHII", tag, _ASCII, len(val), data_off + len(blob))
            blob += val
    out += struct.pack(e + "H", len(tags)) + entries + struct.pack(e + "I", 0) + blob
    payload = b"Exif\0\0" + out
    return b"\xff\xe1" + struct.pack(">H", len(payload) + 2) + payload


def minimal_jpeg(wall: str, subsec: str | None = None, offset: str | None = None,
                 big_endian: bool = False) -> bytes:
    """The bytes of a tiny JPEG-framed file (SOI, an APP0, the Exif APP1, EOI) carrying only
    the capture time: enough for :func:`capture_time`, not a viewable image."""
    app0 = b"\xff\xe0" + struct.pack(">H", 16) + b"JFIF\0\x01\x01\0\0\x01\0\x01\0\0"
    return b"\xff\xd8" + app0 + exif_app1(wall, subsec, offset, big_endian) + b"\xff\xd9"
