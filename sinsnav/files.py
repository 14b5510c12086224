"""Files written safely: atomically (a temporary file in the same folder, then a rename),
so an interrupted run never leaves half a file, with the permissions a plain file would get;
and files' content hashes (whether outputs are up to date).
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

from .errors import SinsnavError


def atomic_write(path: Path, data: bytes | str) -> None:
    """Write a file atomically: temporary file beside it, fsync, rename."""
    path = Path(path)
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
            fh.write(data.encode() if isinstance(data, str) else data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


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
