"""Files written safely: atomically (a temporary file in the same folder, then a rename),
so an interrupted run never leaves half a file, with the permissions a plain file would get;
and files' content hashes (whether outputs are up to date).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import socket
import stat
import tempfile
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Self

from .errors import SinsnavError


def atomic_write(
    path: Path, data: bytes | str | Iterable[bytes], *, digest: bool = False
) -> str | None:
    """Write a file atomically: temporary file beside it, fsync, rename. ``data``: the
    contents, or an iterable of byte blocks written in turn (never held whole). With
    ``digest``, returns the SHA-256 of what was written (:func:`file_sha256` of the file),
    hashed block by block as it is written instead of reading the file again; else None."""
    path = Path(path)
    h = hashlib.sha256() if digest else None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as err:
        raise SinsnavError(f"cannot write into {path.parent}: {err.strerror}", path) from err
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; outputs are ordinary files
        with os.fdopen(fd, "wb") as fh:
            if isinstance(data, str):
                data = data.encode()
            for block in [data] if isinstance(data, bytes) else data:
                fh.write(block)
                if h is not None:
                    h.update(block)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return None if h is None else h.hexdigest()


class BackgroundHash:
    """:func:`file_sha256` of a file computed in a thread while the caller goes on (hashlib
    hashes without the interpreter lock, so on a second core), e.g. a log's hash while it is
    read and processed. :meth:`result` waits for it and raises what hashing raised."""

    def __init__(self, path: str | Path) -> None:
        import threading

        self._value: str | None = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(
            target=self._run, args=(path,), name="sinsnav-hash", daemon=True
        )
        self._thread.start()

    def _run(self, path: str | Path) -> None:
        try:
            self._value = file_sha256(path)
        except BaseException as err:  # handed to the caller by result()
            self._error = err

    def result(self) -> str:
        self._thread.join()
        if self._error is not None:
            raise self._error
        assert self._value is not None
        return self._value


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file, or of a folder (a ROS 2 bag): its files' relative names and contents
    in name order."""
    h = hashlib.sha256()
    p = Path(path)
    if p.is_dir():
        for f in sorted(p.rglob("*")):
            if f.is_file():
                h.update(f.relative_to(p).as_posix().encode())
                h.update(f.read_bytes())
        return h.hexdigest()
    with p.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


# --------------------------------------------------------------------------------------------
# Input files from strangers: only regular files, bounded reads
# --------------------------------------------------------------------------------------------


def _kind(mode: int) -> str:
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    if stat.S_ISDIR(mode):
        return "a folder"
    return "not a regular file"


def check_regular(
    path: str | os.PathLike[str], error: type[Exception] = SinsnavError, what: str = "file"
) -> os.stat_result:
    """The file's stat if it is a regular file (symlinks followed); else ``error`` naming
    it: a FIFO would block a reader forever, a device (``/dev/zero``) never ends."""
    p = Path(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise error("no such file", p) from None
    except OSError as err:
        raise error(f"cannot read: {err.strerror or err}", p) from err
    if not stat.S_ISREG(st.st_mode):
        raise error(f"is {_kind(st.st_mode)}, not a regular {what}: refused", p)
    return st


def read_regular(
    path: str | os.PathLike[str],
    limit: int,
    error: type[SinsnavError] = SinsnavError,
    what: str = "file",
) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes; ``error`` naming the file for
    anything else. Opened without blocking, so a FIFO swapped in after a check cannot hang."""
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise error(f"no such {what}", p) from None
    except OSError as err:
        raise error(f"cannot read: {err.strerror or err}", p) from err
    with os.fdopen(fd, "rb") as fh:
        st = os.fstat(fh.fileno())
        if not stat.S_ISREG(st.st_mode):
            raise error(f"is {_kind(st.st_mode)}, not a regular {what}: refused", p)
        if st.st_size > limit:
            raise error(
                f"the {what} is {st.st_size} bytes, more than the {limit} bytes a "
                f"{what} may have: refused",
                p,
            )
        try:
            data = fh.read(limit + 1)
        except OSError as err:
            raise error(f"cannot read: {err.strerror or err}", p) from err
    if len(data) > limit:
        raise error(f"the {what} grew past {limit} bytes while read: refused", p)
    return data


# --------------------------------------------------------------------------------------------
# Output names from log names
# --------------------------------------------------------------------------------------------

MAX_NAME_BYTES = 180  # leaves room for ".innovations.csv" and a temporary file's suffix


def safe_name(name: str) -> str:
    """An output name made from a log's name that is one plain file name: no separators,
    control characters or NUL, not empty, ``.`` or ``..``, not hidden (temporary files are
    hidden), not longer than :data:`MAX_NAME_BYTES` bytes. Ordinary names pass unchanged."""
    s = "".join(
        "_" if (c in "/\\" or ord(c) < 32 or ord(c) == 127 or "\ud800" <= c <= "\udfff") else c
        for c in name
    )
    if s.startswith(".") or not s:
        s = "_" + s
    if s in ("_.", "_.."):
        s = s.replace(".", "_")
    b = s.encode("utf-8", "replace")
    if len(b) > MAX_NAME_BYTES:
        s = b[:MAX_NAME_BYTES].decode("utf-8", "ignore")
    return s


def is_inside(root: str | os.PathLike[str], path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` (resolved: symlinks of its existing part followed, ``..`` removed)
    lies inside the folder ``root`` (resolved alike)."""
    r = os.path.realpath(root)
    p = os.path.realpath(path)
    return p == r or p.startswith(r.rstrip(os.sep) + os.sep)


def terminal_safe(text: str) -> str:
    """Text with control characters (newlines, escape sequences) shown as escapes, so that a
    log's name cannot break or drive the terminal."""
    if text.isprintable():
        return text
    out = []
    for c in text:
        if c.isprintable() or c == " ":
            out.append(c)
        elif c == "\n":
            out.append("\\n")
        elif c == "\t":
            out.append("\\t")
        elif ord(c) < 256:
            out.append(f"\\x{ord(c):02x}")
        else:
            out.append(f"\\u{ord(c):04x}" if ord(c) < 65536 else f"\\U{ord(c):08x}")
    return "".join(out)


# --------------------------------------------------------------------------------------------
# Temporary files and leftovers
# --------------------------------------------------------------------------------------------

# tempfile.mkstemp's random part (8 characters of this alphabet)
_TMP_RANDOM = r"[a-z0-9_]+"


def leftover_pattern(name: str) -> re.Pattern[str]:
    """Temporary files that :func:`atomic_write` makes for ``<name>.<anything>`` (and for
    ``name`` itself): ``.<name>.<kind>.<ext>.<random>.tmp``, ``.<name>.mcap.<random>.tmp``,
    ``.batch.csv.<random>.tmp`` (for ``name`` = ``batch.csv``). Only names made from ``name`` and an
    output suffix (no
    further dot-separated name part), so that a log ``a`` never matches ``a.b``'s files."""
    suffix = (
        r"(?:(?:trajectory|forward|states|innovations|events|geotags)\.csv|summary\.json"
        r"|report\.html|geo\.txt|mcap)"
    )
    return re.compile(rf"\.{re.escape(name)}(?:\.{suffix})?\.{_TMP_RANDOM}\.tmp")


def remove_leftovers(folder: str | os.PathLike[str], name: str) -> int:
    """Remove the temporary files a killed run left for ``name`` in ``folder`` (call it only
    while holding ``name``'s :class:`PrefixLock`); returns how many."""
    pat = leftover_pattern(name)
    n = 0
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return 0
    for e in entries:
        if pat.fullmatch(e.name) and e.is_file(follow_symlinks=False):
            try:
                os.unlink(e.path)
                n += 1
            except OSError:
                pass
    return n


# --------------------------------------------------------------------------------------------
# One run per output prefix
# --------------------------------------------------------------------------------------------


class BusyError(SinsnavError):
    """Another run is writing the same outputs."""


class PrefixLock:
    """A lock file ``.<name>.lock`` next to the outputs: one run per output prefix at a time.

    Created exclusively (``O_CREAT | O_EXCL``, which shared file systems honour too) holding
    ``pid host time``; removed on release (``with`` block, also on an exception or Ctrl-C).
    A lock left by a run that died is stale: on the same host when its process is gone, on
    another host when older than ``stale_s`` (default a day); a stale lock is taken over.
    ``acquire(wait_s)`` waits up to ``wait_s`` for a live one, then raises :class:`BusyError`.
    """

    def __init__(self, folder: str | os.PathLike[str], name: str, stale_s: float = 86400.0) -> None:
        self.path = Path(folder, f".{name}.lock")
        self.stale_s = stale_s
        self.held = False
        self._made: list[Path] = []  # folders created for the lock, removed again if empty

    def _holder(self) -> tuple[int, str, float] | None:
        try:
            text = self.path.read_text(encoding="utf-8", errors="replace")
            st = self.path.stat()
        except OSError:
            return None
        parts = text.split()
        try:
            return int(parts[0]), parts[1], st.st_mtime
        except (IndexError, ValueError):
            return -1, "?", st.st_mtime

    def _stale(self, holder: tuple[int, str, float]) -> bool:
        pid, host, mtime = holder
        if host == socket.gethostname() and pid > 0:
            if pid == os.getpid():
                return False
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                return True
            except OSError:
                return False
            return False
        return time.time() - mtime > self.stale_s or (pid <= 0 and time.time() - mtime > 60)

    def acquire(self, wait_s: float = 0.0) -> Self:
        missing = [p for p in (self.path.parent, *self.path.parent.parents) if not p.exists()]
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._made = missing
        end = time.monotonic() + wait_s
        while True:
            try:
                fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
            except FileExistsError:
                holder = self._holder()
                if holder is None:
                    continue  # released meanwhile
                if self._stale(holder):
                    self._take_over(holder)
                    continue
                if time.monotonic() >= end:
                    pid, host, _ = holder
                    raise BusyError(
                        f"busy: another sinsnav run (pid {pid} on {host}) is writing these "
                        f"outputs ({self.path.name}); run again when it has finished",
                        self.path,
                    ) from None
                time.sleep(0.2)
                continue
            except FileNotFoundError:
                # the folder was removed meanwhile (another run's failed log, empty): again
                self.path.parent.mkdir(parents=True, exist_ok=True)
                continue
            except OSError as err:
                raise SinsnavError(
                    f"cannot create the lock file: {err.strerror}", self.path
                ) from err
            with os.fdopen(fd, "w") as fh:
                fh.write(f"{os.getpid()} {socket.gethostname()} {time.time():.0f}\n")
            self.held = True
            return self

    def _take_over(self, stale: tuple[int, str, float]) -> None:
        """Move a stale lock aside (atomic: of two runs only one moves it); should a live
        lock have replaced it meanwhile, put that one back."""
        grave = self.path.with_name(f"{self.path.name}.stale.{os.getpid()}")
        try:
            os.rename(self.path, grave)
        except OSError:
            return
        try:
            text = grave.read_text(encoding="utf-8", errors="replace").split()
            moved = int(text[0]) if text else -1
        except (OSError, ValueError):
            moved = -1
        if moved != stale[0]:
            with contextlib.suppress(OSError):  # fails if a third run holds it now: it wins
                os.link(grave, self.path)
        with contextlib.suppress(OSError):
            os.unlink(grave)

    def release(self) -> None:
        if self.held:
            self.held = False
            with contextlib.suppress(OSError):
                os.unlink(self.path)
        for d in self._made:  # deepest first: a failed log leaves no empty folder behind
            try:
                d.rmdir()
            except OSError:
                break
        self._made = []

    def __enter__(self) -> Self:
        return self if self.held else self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()
