"""Helpers every reader shares: warnings collected per file, time ordering, GPS time."""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from ..errors import LogReadError
from ..geo.rotations import mat_to_euler, quat_to_mat


def read_head(path: Path, n: int) -> bytes:
    """The first n bytes of a file; LogReadError (naming it) if unreadable or empty."""
    try:
        with path.open("rb") as fh:
            head = fh.read(n)
    except OSError as err:
        raise LogReadError(f"cannot read: {err.strerror or err}", path) from err
    if not head:
        raise LogReadError("the file is empty", path)
    return head


@contextmanager
def reading(path: Path, what: str) -> Iterator[None]:
    """Turn the OS errors of reading a log into a LogReadError naming it (``what`` the kind of
    file expected, for a folder given instead: "a ULog file")."""
    try:
        yield
    except FileNotFoundError:
        raise LogReadError("no such file", path) from None
    except IsADirectoryError:
        raise LogReadError(f"is a folder, not {what}", path) from None
    except OSError as err:
        raise LogReadError(f"cannot read: {err.strerror or err}", path) from err


def finish_stream(stream, notes: Notes, nav_params, imu: int | None):
    """A reader's last step: its navigation parameters (``nav_params(stream)``) into the
    stream's metadata, its warnings said once, and the IMU instance asked for checked
    (MissingDataError naming the instances the log has)."""
    stream.meta["nav_params"] = nav_params(stream)
    notes.emit()
    if imu is not None:
        stream.imu(imu)
    return stream


class Notes:
    """Collects a reader's warnings (one line each, said once) and emits them at the end."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.lines: list[str] = []

    def add(self, line: str) -> None:
        if line not in self.lines:
            self.lines.append(line)

    def emit(self) -> None:
        for line in self.lines:
            warnings.warn(f"{self.path}: {line}", stacklevel=3)

    def prefixed(self) -> tuple[str, ...]:
        return tuple(f"{self.path}: {line}" for line in self.lines)


def order_by_time(t: np.ndarray, what: str, notes: Notes, glitches: bool = False
                  ) -> np.ndarray:
    """Indices that sort ``t`` (stable) and keep the first of equal stamps. Unordered or
    duplicate stamps are said in the notes, with counts.

    glitches : first drop isolated stamps far outside their neighbours' order (``t[i]``
        more than twice the interval ``t[i+1] - t[i-1]`` beyond it): for a source logged in
        time order (ULog), where such a stamp is a damaged value, not a late message (ROS).
        Two swapped samples are not glitches: they are sorted.
    """
    t = np.asarray(t, np.int64)
    if t.size < 2:
        return np.arange(t.size)
    d = np.diff(t)
    if (d > 0).all():
        return np.arange(t.size)
    idx = np.arange(t.size)
    parts = []
    if glitches:
        # on the sequence without repeats (a sample repeated until the next: old PX4 magnetometer)
        first = np.flatnonzero(np.r_[True, d != 0])
        bad = _glitches(t[first].astype(np.float64))
        if bad.any():
            parts.append(f"{int(bad.sum())} isolated stamps out of sequence dropped")
            drop = np.zeros(t.size, bool)
            for a, b in zip(first[bad], np.r_[first[1:], t.size][bad]):
                drop[a:b] = True
            idx = idx[~drop]
    ts0 = t[idx]
    d = np.diff(ts0)
    order = idx[np.argsort(ts0, kind="stable")]
    ts = t[order]
    keep = np.ones(ts.size, bool)
    keep[1:] = ts[1:] != ts[:-1]
    back = int((d < 0).sum())
    dup = int(ts.size - keep.sum())
    if back:
        parts.append(f"{back} out of order (sorted by time stamp)")
    if dup:
        parts.append(f"{dup} duplicate stamps dropped")
    if parts:
        notes.add(f"{what}: {', '.join(parts)} of {t.size} samples")
    return order[keep]


def _glitches(x: np.ndarray) -> np.ndarray:
    """Isolated values far outside their neighbours' order (see :func:`order_by_time`);
    the first and last value against the next two (a wider margin: a gap may be real)."""
    n = x.size
    bad = np.zeros(n, bool)
    if n < 3:
        return bad
    lo, hi, v = x[:-2], x[2:], x[1:-1]
    w = hi - lo
    bad[1:-1] = (lo <= hi) & ((v > hi + 2 * w) | (v < lo - 2 * w))
    w0 = x[2] - x[1]
    if w0 > 0 and (x[0] > x[2] + 2 * w0 or x[0] < x[1] - 1000 * w0 - 10e6):
        bad[0] = True
    w1 = x[-2] - x[-3]
    if w1 > 0 and (x[-1] < x[-3] - 2 * w1 or x[-1] > x[-2] + 1000 * w1 + 10e6):
        bad[-1] = True
    return bad




def quat_to_euler_deg(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Roll, pitch, yaw (deg, yaw 0-360) of quaternions [w, x, y, z] that rotate body FRD
    into NED (normalised first)."""
    q = np.asarray(q, np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    r, p, y = mat_to_euler(quat_to_mat(q))
    return np.degrees(r), np.degrees(p), np.mod(np.degrees(y), 360.0)
