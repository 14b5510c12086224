"""Readers: one module per log format, picked from a registry by suffix and magic bytes.

A reader module exposes ``read(path, **options) -> LogStream`` and ``sniff(path, head: bytes) -> bool`` (head: the first 4 KiB, empty for a folder).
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

    def load(self):
        return importlib.import_module(f"{__name__}.{self.module}")


REGISTRY: tuple[ReaderSpec, ...] = (
    ReaderSpec("ardupilot-dataflash", "dataflash", (".bin",)),
    ReaderSpec("px4-ulog", "ulog", (".ulg",)),
    ReaderSpec("ros1-bag", "ros.ros1", (".bag",)),
    ReaderSpec("ros2-bag", "ros.ros2", (".db3", ".mcap")),
)

# Suffixes a folder scan picks up (batch processing).
KNOWN_SUFFIXES = tuple(s for spec in REGISTRY for s in spec.suffixes)


def find_reader(path: str | Path) -> ReaderSpec:
    """The reader for a file: by magic bytes first, then by suffix."""
    p = Path(path)
    if not p.exists():
        raise LogReadError("no such file or folder", p)
    head = b""
    if not p.is_dir():
        check_regular(p, LogReadError, "log file")  # a FIFO would block, a device never end
        head = read_head(p, 4096)
    for spec in REGISTRY:
        mod = spec.load()
        if mod.sniff(p, head):
            return spec
    suffix = p.suffix.lower()
    for spec in REGISTRY:
        if suffix in spec.suffixes:
            raise LogReadError(
                f"the file has the suffix {p.suffix} but its content is not a {spec.name} log",
                p,
            )
    known = ", ".join(KNOWN_SUFFIXES)
    raise UnknownFormatError(f"unknown log format (sinsnav reads {known})", p)


def read_log(path: str | Path, **options: Any) -> LogStream:
    """Read any supported log into the common stream."""
    spec = find_reader(path)
    # impossible values (latitude 214 deg, 21,000 km heights, 10 km/s) are refused here, once
    # for every format, per sample and counted, never passed on
    return refuse_implausible(spec.load().read(Path(path), **options))
