"""The capture time of a photo from its EXIF data, read with Pillow.

A minimal reader of the one thing matching photos to triggers needs: ``DateTimeOriginal``
(tag 0x9003 in the Exif IFD), with ``SubSecTimeOriginal`` (0x9291) and
``OffsetTimeOriginal`` (0x9011) where the camera writes them; ``DateTimeDigitized`` (0x9004)
and IFD0's ``DateTime`` (0x0132) are the fall-backs, in that order.

Files understood
    JPEG (Pillow's JPEG reader walks the markers up to the first scan and keeps the Exif APP1
    segment). TIFF-based files (TIFF, DNG and the raw formats built on TIFF: NEF, CR2, ARW, PEF,
    ...): Pillow's Exif reader reads the IFDs straight from the file, whatever the pixel
    format. Both byte orders. Anything else, or a file without these tags, gives None; a
    damaged structure gives None too, never an exception or a warning: one bad photo must not
    stop a flight's export. No pixel is decoded, so Pillow's decompression-bomb limit on the
    pixel count (which would refuse the largest survey cameras) does not apply.

Time
    EXIF times are the camera clock's wall time, "YYYY:MM:DD HH:MM:SS", normally without a
    time zone. :attr:`ExifTime.seconds` is that wall time read as if it were UTC (POSIX
    seconds), plus the sub-seconds, minus ``OffsetTimeOriginal`` when the camera gives it. The
    camera clock's offset from the log's time (time zone, clock error) is not known here;
    :mod:`sinsnav.outputs.events` estimates it from the photos and triggers together.
"""

from __future__ import annotations

import io
import re
import struct
import warnings
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from PIL import Image, JpegImagePlugin

TAG_DATETIME = 0x0132
TAG_EXIF_IFD = 0x8769
TAG_DATETIME_ORIGINAL = 0x9003
TAG_DATETIME_DIGITIZED = 0x9004
TAG_OFFSET_TIME_ORIGINAL = 0x9011
TAG_SUBSEC_ORIGINAL = 0x9291
TAG_SUBSEC_DIGITIZED = 0x9292
TAG_SUBSEC = 0x9290

_DATE_RE = re.compile(r"^\s*(\d{4})[:\-/](\d{2})[:\-/](\d{2})[ T](\d{2}):(\d{2}):(\d{2})")
_OFFSET_RE = re.compile(r"^\s*([+-])(\d{2}):?(\d{2})")
_TIFF_MAGIC = (b"II*\0", b"MM\0*")
# what Pillow raises on damaged files (it wraps most in OSError or SyntaxError)
_DAMAGE = (
    OSError,
    ValueError,
    SyntaxError,
    EOFError,
    IndexError,
    KeyError,
    TypeError,
    struct.error,
)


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


def _text(value: Any) -> str:
    """An ASCII tag's value as text ("" where it is missing or of another type)."""
    if isinstance(value, bytes):
        value = value.decode("latin-1")
    return value.split("\0", 1)[0] if isinstance(value, str) else ""


def _parse(ifd0: Any, exif: Any) -> ExifTime | None:
    for tag, sub, name, src in (
        (TAG_DATETIME_ORIGINAL, TAG_SUBSEC_ORIGINAL, "DateTimeOriginal", exif),
        (TAG_DATETIME_DIGITIZED, TAG_SUBSEC_DIGITIZED, "DateTimeDigitized", exif),
        (TAG_DATETIME, TAG_SUBSEC, "DateTime", ifd0),
    ):
        m = _DATE_RE.match(_text(src.get(tag)))
        if not m:
            continue
        try:
            y, mo, d, h, mi, s = (int(x) for x in m.groups())
            wall = datetime(y, mo, d, h, mi, s)
        except ValueError:
            continue
        digits = _text(exif.get(sub)).strip()
        subsec = int(digits) / 10 ** len(digits) if digits.isdigit() else 0.0
        offset = None
        if tag == TAG_DATETIME_ORIGINAL:
            om = _OFFSET_RE.match(_text(exif.get(TAG_OFFSET_TIME_ORIGINAL)))
            if om:
                sign = -1 if om.group(1) == "-" else 1
                offset = sign * (int(om.group(2)) * 3600 + int(om.group(3)) * 60)
        return ExifTime(wall, subsec, offset, name)
    return None


def _read(fh) -> ExifTime | None:
    head = fh.read(4)
    fh.seek(0)
    if head[:2] == b"\xff\xd8":
        # the JPEG reader, not Image.open: no format probing, no pixel-count limit
        ex = JpegImagePlugin.JpegImageFile(fh).getexif()
    elif head in _TIFF_MAGIC:
        ex = Image.Exif()
        ex.load_from_fp(fh)
    else:
        return None
    return _parse(ex, ex.get_ifd(TAG_EXIF_IFD) or {})


def capture_time(path: str | Path) -> ExifTime | None:
    """The photo's capture time (see the module docstring), or None if it has none."""
    try:
        with Path(path).open("rb") as fh, warnings.catch_warnings():
            warnings.simplefilter("ignore")  # Pillow's notes on damaged tags: None says it
            return _read(fh)
    except _DAMAGE:
        return None


def minimal_jpeg(
    wall: str, subsec: str | None = None, offset: str | None = None, big_endian: bool = False
) -> bytes:
    """The bytes of a tiny JPEG (8 x 8 grey pixels) whose Exif IFD holds DateTimeOriginal
    (and optionally SubSecTimeOriginal, OffsetTimeOriginal): for tests and synthetic photos.
    ``wall`` is "YYYY:MM:DD HH:MM:SS"."""
    ex = Image.Exif()
    ex.endian = ">" if big_endian else "<"
    sub = ex.get_ifd(TAG_EXIF_IFD)
    sub[TAG_DATETIME_ORIGINAL] = wall
    if subsec is not None:
        sub[TAG_SUBSEC_ORIGINAL] = subsec
    if offset is not None:
        sub[TAG_OFFSET_TIME_ORIGINAL] = offset
    buf = io.BytesIO()
    Image.new("L", (8, 8), 128).save(buf, "JPEG", exif=ex)
    return buf.getvalue()
