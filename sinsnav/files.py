"""Files written safely: atomically (a temporary file in the same folder, then a rename),
so an interrupted run never leaves half a file, with the permissions a plain file would get.
"""

from __future__ import annotations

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
