"""Readers: one module per log format, picked from a registry by suffix and magic bytes.

A reader module exposes ``read(path, **options) -> LogStream`` and
``sniff(path, head: bytes) -> bool`` (head: the first 4 KiB, empty for a folder).
A new format is one new module and one line in :data:`REGISTRY`.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import LogReadError, UnknownFormatError
from ..files import check_regular
from ..types import LogStream
from .common import read_head, refuse_implausible


@dataclass(frozen=True)
class ReaderSpec:
    name: str  # the format name reported by ``info`` and in summaries
    module: str  # module under sinsnav.readers
    suffixes: tuple[str, ...]  # lower-case, with the dot
    title: str = ""  # the format for people, with its article: "an ArduPilot DataFlash log"
    # who decodes: "sinsnav" (the reader picked by sniffing), or another decoder of the same
    # format, used only when asked for by name (read_log(..., reader=...)) or as a fallback
    decoder: str = "sinsnav"

    def load(self):
        return importlib.import_module(f"{__name__}.{self.module}")


REGISTRY: tuple[ReaderSpec, ...] = (
    ReaderSpec("ardupilot-dataflash", "dataflash", (".bin",), "an ArduPilot DataFlash log"),
    ReaderSpec("px4-ulog", "ulog", (".ulg",), "a PX4 ULog log"),
    ReaderSpec("ros1-bag", "ros.ros1", (".bag",), "a ROS 1 bag"),
    ReaderSpec("ros2-bag", "ros.ros2", (".db3", ".mcap"), "a ROS 2 bag (sqlite3 or MCAP)"),
    # pymavlink's DFReader: the reference decoder of DataFlash logs (--reader pymavlink)
    ReaderSpec(
        "ardupilot-dataflash",
        "dataflash_pymavlink",
        (".bin",),
        "an ArduPilot DataFlash log",
        decoder="pymavlink",
    ),
)

# The decoders a caller may name (read_log's ``reader``).
DECODERS = tuple(dict.fromkeys(spec.decoder for spec in REGISTRY))

# Suffixes a folder scan picks up (batch processing).
KNOWN_SUFFIXES = tuple(dict.fromkeys(s for spec in REGISTRY for s in spec.suffixes))


def find_reader(path: str | Path) -> ReaderSpec:
    """The reader for a file: by magic bytes first, then by suffix."""
    p = Path(path)
    if not p.exists():
        raise LogReadError("no such file or folder", p)
    head = b""
    if not p.is_dir():
        check_regular(p, LogReadError, "log file")  # a FIFO would block, a device never end
        head = read_head(p, 4096)
    primary = [spec for spec in REGISTRY if spec.decoder == "sinsnav"]
    for spec in primary:
        mod = spec.load()
        if mod.sniff(p, head):
            return spec
    suffix = p.suffix.lower()
    for spec in primary:
        if suffix in spec.suffixes:
            raise LogReadError(
                f"the file has the suffix {p.suffix} but its content is not {spec.title}", p
            )
    known = ", ".join(KNOWN_SUFFIXES)
    raise UnknownFormatError(f"unknown log format (sinsnav reads {known})", p)


def read_log(path: str | Path, reader: str = "sinsnav", **options: Any) -> LogStream:
    """Read any supported log into the common stream.

    reader : ``"sinsnav"`` (default): the format's reader, found by sniffing the content;
        another decoder by name (:data:`DECODERS`; ``"pymavlink"``: the file is read as a
        DataFlash log by pymavlink's DFReader, whatever its content looks like).
    """
    if reader == "sinsnav":
        spec = find_reader(path)
    else:
        named = next((s for s in REGISTRY if s.decoder == reader), None)
        if named is None:
            raise LogReadError(f"unknown reader {reader!r} (known: {', '.join(DECODERS)})", path)
        if not Path(path).exists():
            raise LogReadError("no such file or folder", path)
        spec = named
    # impossible values (latitude 214 deg, 21,000 km heights, 10 km/s) are refused here, once
    # for every format, per sample and counted, never passed on
    try:
        stream = spec.load().read(Path(path), **options)
    except LogReadError as refusal:
        stream = _another_decoder(spec, Path(path), refusal, options)
    return refuse_implausible(stream)


def _another_decoder(
    spec: ReaderSpec, path: Path, refusal: LogReadError, options: dict[str, Any]
) -> LogStream:
    """A log the format's own decoder refused, given to another decoder of the same format
    that reads refused logs (``read_refused``); else the refusal stands."""
    for other in REGISTRY:
        if other.name == spec.name and other.decoder != spec.decoder:
            mod = other.load()
            if hasattr(mod, "read_refused"):
                return mod.read_refused(path, refusal, **options)
    raise refusal
