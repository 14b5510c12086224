"""Limits on what one input may cost: logs come from strangers (forums, fleets, upload pages).

Each limit has a default that a real log never reaches and a clear one-line error naming the
file when a file exceeds it (:class:`LimitError`, a :class:`~sinsnav.errors.LogReadError`).
The defaults can be changed through environment variables (the name beside each), for a
machine that really does process larger files:

=========================  ===========================  =====================================
limit                      default                      environment variable
=========================  ===========================  =====================================
decompressed chunk         256 MiB                      ``SINSNAV_MAX_CHUNK_MB``
decompressed per log       64 GiB                       ``SINSNAV_MAX_LOG_DECOMPRESSED_MB``
decompression ratio        1000:1 (past 16 MiB out)     ``SINSNAV_MAX_RATIO``
messages per log           100 million                  ``SINSNAV_MAX_MESSAGES``
ULog type nesting          8 levels                     ``SINSNAV_MAX_ULOG_DEPTH``
ULog fields per format     20,000 (after expansion)     ``SINSNAV_MAX_ULOG_FIELDS``
metadata.yaml / config     16 MiB / 1 MiB               (fixed)
SQLite work per query      2e9 virtual-machine steps    ``SINSNAV_MAX_SQLITE_STEPS``
network hidden units       1,000                        (fixed)
=========================  ===========================  =====================================

For scale: a ROS 1 bag chunk is 768 KiB by default and an MCAP chunk a few MiB; sensor data
compress 2-20:1; an hour of a 400 Hz IMU is 1.4 million messages; PX4's formats nest 2
levels and its widest format expands to ~260 fields (the PX4 logs in ../shared/logs: depth 2).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from .errors import LogReadError

MIB = 1 << 20


def _env(name: str, default: float) -> float:
    v = os.environ.get(name)
    if not v:
        return default
    try:
        x = float(v)
    except ValueError:
        return default
    return x if x > 0 else default


def max_chunk_bytes() -> int:
    return int(_env("SINSNAV_MAX_CHUNK_MB", 256) * MIB)


def max_log_decompressed_bytes() -> int:
    return int(_env("SINSNAV_MAX_LOG_DECOMPRESSED_MB", 64 * 1024) * MIB)


def max_ratio() -> float:
    return _env("SINSNAV_MAX_RATIO", 1000.0)


RATIO_FREE_BYTES = 16 * MIB  # the ratio is checked only past this much output of a chunk


def max_messages() -> int:
    return int(_env("SINSNAV_MAX_MESSAGES", 100e6))


def max_ulog_depth() -> int:
    return int(_env("SINSNAV_MAX_ULOG_DEPTH", 8))


def max_ulog_fields() -> int:
    return int(_env("SINSNAV_MAX_ULOG_FIELDS", 20_000))


def max_sqlite_steps() -> int:
    return int(_env("SINSNAV_MAX_SQLITE_STEPS", 2e9))


MAX_TEXT_FILE_BYTES = 1 * MIB  # a config TOML
MAX_METADATA_BYTES = 16 * MIB  # a ROS 2 metadata.yaml
MAX_MODEL_FILE_BYTES = 16 * MIB  # a network model JSON (1,000 units take ~60 KB)
MAX_HIDDEN_UNITS = 1000
NN_CHUNK_SAMPLES = 65536  # network inference in chunks of this many samples


class LimitError(LogReadError):
    """A file exceeds one of the limits above."""


@dataclass
class Budget:
    """What one log has spent so far: decompressed bytes and messages, checked against the
    limits as they grow. One per log read."""

    path: Path
    decompressed: int = 0
    messages: int = 0

    def __post_init__(self) -> None:
        self.max_log = max_log_decompressed_bytes()
        self.max_messages = max_messages()

    def _refused(self, what: str, variable: str) -> LimitError:
        return LimitError(f"more than {what} this log: refused (limit {variable})", self.path)

    def add_bytes(self, n: int) -> None:
        self.decompressed += n
        if self.decompressed > self.max_log:
            what = f"{self.max_log // MIB} MiB decompressed from"
            raise self._refused(what, "SINSNAV_MAX_LOG_DECOMPRESSED_MB")

    def add_messages(self, n: int) -> None:
        self.messages += n
        if self.messages > self.max_messages:
            raise self._refused(f"{self.max_messages} messages in", "SINSNAV_MAX_MESSAGES")


def decompress(
    kind: str,
    data: bytes | memoryview,
    path: Path,
    where: str,
    budget: Budget | None = None,
    expected: int | None = None,
) -> bytes:
    """Decompress one chunk (``bz2``, ``lz4`` frame or ``zstd``) without ever holding more
    than the limits allow: output is produced in steps and checked against the chunk limit,
    the ratio (past :data:`RATIO_FREE_BYTES`) and the log's budget as it grows.

    expected : the size the container claims (None: unknown); more output than claimed is an
        error too (a chunk that lies about its size).
    Raises :class:`LimitError` past a limit, ValueError where the data are not valid.
    """
    cap = max_chunk_bytes()
    ratio = max_ratio()
    if expected is not None and expected > cap:
        raise LimitError(
            f"{where}: a {kind} chunk claims {expected} bytes decompressed, more "
            f"than the {cap // MIB} MiB limit (SINSNAV_MAX_CHUNK_MB)",
            path,
        )
    stop = cap if expected is None else expected
    raw = bytes(data)
    dec = _decompressor(kind)
    out = bytearray()
    pending = raw
    while True:
        piece = dec.decompress(pending, max_length=min(4 * MIB, stop + 1 - len(out)))
        pending = b""
        out += piece
        if len(out) > stop:
            what = (
                f"more than the {expected} bytes it claims"
                if expected is not None
                else f"more than {cap // MIB} MiB (limit SINSNAV_MAX_CHUNK_MB)"
            )
            raise LimitError(f"{where}: a {kind} chunk decompresses to {what}", path)
        if len(out) > RATIO_FREE_BYTES and len(out) > ratio * max(len(raw), 1):
            raise LimitError(
                f"{where}: a {kind} chunk of {len(raw)} bytes decompresses to more "
                f"than {len(out)} bytes (ratio above {ratio:.0f}:1, limit "
                "SINSNAV_MAX_RATIO): a decompression bomb",
                path,
            )
        if dec.eof:
            rest = dec.unused_data
            if not rest:
                break
            dec = _decompressor(kind)  # concatenated frames / streams
            pending = rest
        elif not piece and dec.needs_input:
            break  # the input ends inside a frame: what it gave (a cut chunk)
    if budget is not None:
        budget.add_bytes(len(out))
    return bytes(out)


def _decompressor(kind: str):
    """A streaming decompressor with ``decompress(data, max_length)``, ``eof``,
    ``needs_input`` and ``unused_data`` (the interface of :class:`bz2.BZ2Decompressor`)."""
    if kind == "bz2":
        import bz2

        return bz2.BZ2Decompressor()
    if kind == "lz4":
        import lz4.frame

        return lz4.frame.LZ4FrameDecompressor()
    if kind == "zstd":
        try:
            from compression import zstd  # type: ignore[import-not-found]  # Python >= 3.14
        except ImportError:
            # rosbags' backport (unused-ignore: where it is installed, mypy finds it)
            from backports import zstd  # type: ignore[import-not-found,no-redef,unused-ignore]

        return zstd.ZstdDecompressor()
    raise ValueError(f"unsupported compression {kind!r}")


def decompress_file(kind: str, src: Path, dst: Path, budget: Budget) -> Path:
    """Decompress a whole file (rosbag2's "file" compression mode) into ``dst``, in steps,
    within the log's budget and the ratio limit (checked against the input read so far):
    a small file can never fill the temporary folder. Returns ``dst``."""
    from .files import check_regular

    check_regular(src, LogReadError, "storage file")
    ratio = max_ratio()
    dec = _decompressor(kind)
    read = written = 0
    try:
        with open(src, "rb") as fin, open(dst, "wb") as fout:
            pending = b""
            while True:
                if dec.needs_input and not pending:
                    pending = fin.read(MIB)
                    read += len(pending)
                    if not pending:
                        break
                piece = dec.decompress(pending, max_length=4 * MIB)
                pending = b""
                if dec.eof:
                    pending = dec.unused_data
                    dec = _decompressor(kind)
                if not piece:
                    continue
                written += len(piece)
                budget.add_bytes(len(piece))
                if written > RATIO_FREE_BYTES and written > ratio * max(read, 1):
                    raise LimitError(
                        f"the {kind}-compressed file decompresses to more than "
                        f"{written} bytes from {read} (ratio above {ratio:.0f}:1, "
                        "limit SINSNAV_MAX_RATIO): a decompression bomb",
                        src,
                    )
                fout.write(piece)
    except (OSError, ValueError, EOFError) as err:
        raise LogReadError(f"cannot decompress the {kind} storage file: {err}", src) from err
    return dst
