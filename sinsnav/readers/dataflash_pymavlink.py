"""ArduPilot DataFlash logs decoded by pymavlink's ``DFReader`` (``--reader pymavlink``).

The reference decoder: every record is decoded by pymavlink (its struct layouts, scaling and
string rules, its resynchronisation over damaged bytes), and the values it returns are put
into the same per-message-type columns as :class:`sinsnav.readers.dataflash.DataFlashLog`
holds; the common stream is then built from them by the same code
(:func:`sinsnav.readers.dataflash.build_stream`), so the two decoders give the same
:class:`~sinsnav.types.LogStream` for a log both can read (tests/readers/test_pymavlink.py).

It is slower (pure Python, one attribute at a time; about 1 s per MB), and used

* when asked for: ``read_log(path, reader="pymavlink")``, ``sinsnav process/info --reader
  pymavlink``;
* as the fallback when sinsnav's decoder refuses a file that looks like a DataFlash log
  (:func:`sinsnav.readers.dataflash.read`); the stream's warnings and the summary's notes
  say so, and ``stream.meta["decoder"]`` is ``"pymavlink"``.

pymavlink prints what it skips to stderr; that text is caught here and becomes the stream's
notes (a library does not print).
"""

from __future__ import annotations

import array
import contextlib
import io
import os
import re
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import LogReadError
from ..types import LogStream
from . import dataflash as df

FORMAT_NAME = df.FORMAT_NAME
DECODER = "pymavlink"
_SKIPPED = re.compile(r"Skipped (\d+) bad bytes in log at offset (\d+)")


def sniff(path: str | Path, head: bytes) -> bool:
    """As sinsnav's DataFlash reader (never picked by sniffing: the registry lists it as an
    alternative decoder)."""
    return df.sniff(path, head)


@contextlib.contextmanager
def _silenced() -> Iterator[io.StringIO]:
    """What pymavlink prints while it reads, caught: Python's prints (into the yielded
    buffer) and its C indexer's, which writes to file descriptor 2 directly."""
    said = io.StringIO()
    with contextlib.ExitStack() as stack:
        try:
            sys.stderr.flush()
            saved = os.dup(2)
        except (OSError, ValueError, AttributeError):
            saved = None
        if saved is not None:
            sink = stack.enter_context(tempfile.TemporaryFile())
            os.dup2(sink.fileno(), 2)

            def restore() -> None:
                os.dup2(saved, 2)
                os.close(saved)

            stack.callback(restore)
        stack.enter_context(contextlib.redirect_stderr(said))
        stack.enter_context(contextlib.redirect_stdout(said))
        yield said


class PymavlinkLog(df.DataFlashLog):
    """A DataFlash log as pymavlink decodes it, with :class:`DataFlashLog`'s queries.

    ``offsets(name)`` are record numbers in file order (not byte offsets): the stream builder
    uses them only to order records of different types.
    """

    decoder = DECODER

    def __init__(self, path: Path) -> None:
        try:
            from pymavlink import DFReader
        except ImportError as err:  # a core dependency; only a broken install lacks it
            raise LogReadError(f"pymavlink is not installed ({err})", path) from err
        self.path = path
        self.notes = []
        self.formats = {}
        self._offsets = {}
        self._raw = {}
        self._cols = {}
        self.buf = np.empty(0, np.uint8)  # no byte buffer: values come from pymavlink
        values: dict[str, list[list[Any]]] = {}
        seq: dict[str, list[int]] = {}
        layout: dict[str, tuple[str, tuple[str, ...]]] = {}
        others: dict[str, int] = {}  # records of a redefined type in another layout
        n = 0
        end = 0
        try:
            with _silenced() as said:
                r = DFReader.DFReader_binary(str(path))
                try:
                    size = int(r.data_len)
                    while True:
                        m = r.recv_msg()
                        if m is None:
                            break
                        end = int(r.offset)
                        name = m.get_type()
                        fmt = m.fmt
                        key = (fmt.format, tuple(fmt.columns))
                        if name not in layout:
                            layout[name] = key
                            values[name] = []
                            seq[name] = []
                            self.formats[name] = df.Format.build(
                                int(fmt.type), name, int(fmt.len), fmt.format, ",".join(fmt.columns)
                            )
                        elif layout[name] != key:
                            others[name] = others.get(name, 0) + 1
                            continue
                        cols = self.formats[name].columns[: len(fmt.format)]
                        values[name].append([getattr(m, c) for c in cols])
                        seq[name].append(n)
                        n += 1
                finally:
                    r.close()
        except LogReadError:
            raise
        except Exception as err:
            raise LogReadError(
                f"pymavlink's DFReader cannot read it ({type(err).__name__}: "
                f"{' '.join(str(err).split())})",
                path,
            ) from err
        if n == 0 or "FMT" not in layout:
            raise LogReadError(
                "not an ArduPilot DataFlash log (pymavlink's DFReader found no records)", path
            )
        for name, k in others.items():
            self.notes.append(
                f"message {name} is defined twice with different layouts; kept "
                f"the first ({layout[name][0]}), dropped {k} records of the other"
            )
        self.size = size
        self.record_count = n
        self.fmt_count = len(values.get("FMT", []))
        self.skipped = [(int(o), int(k)) for k, o in _SKIPPED.findall(said.getvalue())]
        tail = size - end
        self.truncated_at = None
        if tail > 0:
            with open(path, "rb") as fh:
                fh.seek(end)
                head = fh.read(2)
            if head[:1] == bytes((df.HEAD1,)) and (len(head) < 2 or head[1] == df.HEAD2):
                self.truncated_at = end  # a record cut by the end of the file
            else:
                self.skipped.append((end, tail))
        for name, rows in values.items():
            self._offsets[name] = np.asarray(seq[name], np.int64)
            self._fill(name, rows)

    def _fill(self, name: str, rows: list[list[Any]]) -> None:
        """Columns of one type from pymavlink's values, typed as DataFlashLog types them."""
        f = self.formats[name]
        for i, col in enumerate(f.columns[: len(f.format)]):
            ch = f.format[i]
            vals = [r[i] for r in rows]
            spec = df.FORMAT_CHARS.get(ch)
            if ch in df._STRING_CHARS or spec is None:
                v = np.array(vals, dtype=object)
            elif vals and isinstance(vals[0], array.array):
                v = np.array([list(x) for x in vals], dtype=np.int16)
            elif spec[1] is not None:
                v = np.asarray(vals, dtype=np.float64)
            else:
                v = np.asarray(vals, dtype=spec[0])
            self._cols[(name, col)] = v

    def raw(self, name: str) -> np.ndarray:
        raise LogReadError(f"raw bytes of {name} are not kept by the pymavlink decoder", self.path)

    def forget(self, name: str, column: str | None = None) -> None:
        """Nothing: the columns pymavlink decoded are all this log has (none is decoded
        again from the file)."""

    def column(self, name: str, column: str) -> np.ndarray:
        key = (name, column)
        if key not in self._cols:
            f = self.formats[name]
            f.index(column)  # raises for an unknown column, as DataFlashLog does
            raise LogReadError(f"column {name}.{column} was not decoded", self.path)
        return self._cols[key]


def index_log(path: str | Path) -> PymavlinkLog:
    """Decode a file with pymavlink. Raises LogReadError when it is missing, empty, a folder,
    or holds no DataFlash record pymavlink can decode."""
    p = Path(path)
    if not p.exists():
        raise LogReadError("no such file", p)
    if p.is_dir():
        raise LogReadError("is a folder, not a DataFlash log", p)
    if p.stat().st_size == 0:
        raise LogReadError("the file is empty", p)
    return PymavlinkLog(p)


def read(path: str | Path, imu: int | None = None, **options: Any) -> LogStream:
    """Read a DataFlash log with pymavlink into the common stream (see
    :func:`sinsnav.readers.dataflash.read`; the same options)."""
    return df.build_stream(index_log(path), imu=imu)


def log_config(stream: LogStream, imu: int | None = None, gnss: int | None = None):
    return df.log_config(stream, imu, gnss)


def read_refused(
    path: str | Path, refusal: LogReadError, imu: int | None = None, **options: Any
) -> LogStream:
    """A DataFlash log sinsnav's decoder refused (:class:`sinsnav.readers.dataflash.RefusedLog`),
    decoded with pymavlink's DFReader instead, said in the stream's warnings and
    ``meta["decoder"]``; where pymavlink finds no data either, the first refusal stands."""
    if not isinstance(refusal, df.RefusedLog):
        raise refusal
    try:
        log = index_log(path)
    except LogReadError:
        raise refusal from None
    if not set(log.names()) - df._FORMAT_RECORDS:  # no data at all: the refusal stands
        raise refusal from None
    log.notes.insert(
        0,
        f"sinsnav's DataFlash decoder refused this file ({refusal.detail}); "
        "decoded with pymavlink's DFReader instead",
    )
    return df.build_stream(log, imu=imu)
