"""Helpers every reader shares: warnings collected per file, time ordering, GPS time."""

from __future__ import annotations

import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import LogReadError
from ..geo.rotations import mat_to_euler, quat_to_mat


def walk_records(
    kernel: Callable[..., tuple[int, int, int]], buf: np.ndarray, start: int, end: int, width: int
) -> tuple[np.ndarray, int, int]:
    """Run a compiled record walker ``kernel(buf, start, end, out, fill)`` over
    ``buf[start:end]`` in two passes: count the records, then fill a (k, width) int64 table
    (growing the array inside the compiled loop would cost seconds of compilation). Returns
    the table, the offset reached and the walker's status."""
    k, _, _ = kernel(buf, start, end, np.empty((0, width), np.int64), False)
    out = np.zeros((k, width), np.int64)
    k, reached, status = kernel(buf, start, end, out, True)
    return out[:k], int(reached), int(status)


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


def gnss_log_config(nav: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """A reader's :func:`nav_params` in the schema form of ``sinsnav.config.resolve(
    log_params=...)``: ``{"gnss": {"lever_arm_m": [x, y, z], "delay_s": s}}``, keys the log
    does not give omitted."""
    g: dict[str, Any] = {}
    if nav.get("lever_arm_m") is not None:
        g["lever_arm_m"] = [float(x) for x in nav["lever_arm_m"]]
    if nav.get("delay_s") is not None:
        g["delay_s"] = float(nav["delay_s"])
    return {"gnss": g} if g else {}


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


def counter_rise(counter: np.ndarray) -> int:
    """Events a cumulative counter counted while the log recorded (a drop, e.g. a reboot,
    restarts the count; NaN readings are skipped)."""
    c = np.asarray(counter, dtype=float)
    d = np.diff(c[np.isfinite(c)])
    return int(np.sum(d[d > 0]))


def order_by_time(t: np.ndarray, what: str, notes: Notes, glitches: bool = False) -> np.ndarray:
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
            for a, b in zip(first[bad], np.r_[first[1:], t.size][bad], strict=True):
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


def take(rows: np.ndarray, **columns: np.ndarray | None) -> dict[str, Any]:
    """The columns at ``rows`` (a boolean mask or an index array), as keyword arguments of a
    record type; a column that is None (not logged) stays None, so its field is filled."""
    return {k: None if v is None else v[rows] for k, v in columns.items()}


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


# --------------------------------------------------------------------------------------------
# Plausibility: values no receiver or sensor can produce are refused, per sample, once for
# every format (the registry's read_log applies it), never passed to the filter
# --------------------------------------------------------------------------------------------

HEIGHT_RANGE_M = (-500.0, 50_000.0)  # the Dead Sea shore is -430 m; balloons reach 40-50 km
MAX_GNSS_SPEED_MPS = 600.0  # receivers stop reporting at 515 m/s (export rules); jets ~300
MAX_GYRO_RAD_S = 100.0  # 5730 deg/s; the widest MEMS gyros measure 4000 deg/s (70 rad/s)
MAX_ACCEL_MPS2 = 4000.0  # ~408 g; the widest MEMS accelerometers measure 400 g


def _gnss_bad(g: Any) -> tuple[np.ndarray, str]:
    """Samples of a receiver with a fix whose position or speed is impossible, and the first
    offending value (for the note)."""
    fix = g.has_fix
    with np.errstate(invalid="ignore"):
        tests = (
            ("latitude", g.lat_deg, "deg", np.abs(g.lat_deg) > 90.0),
            ("longitude", g.lon_deg, "deg", np.abs(g.lon_deg) > 180.0),
            (
                "height",
                g.height_m,
                "m",
                (g.height_m < HEIGHT_RANGE_M[0]) | (g.height_m > HEIGHT_RANGE_M[1]),
            ),
            (
                "speed",
                np.linalg.norm(g.vel_ned, axis=1),
                "m/s",
                g.vel_valid & (np.linalg.norm(g.vel_ned, axis=1) > MAX_GNSS_SPEED_MPS),
            ),
        )
    bad = np.zeros(len(g), bool)
    first = ""
    for name, v, unit, b in tests:
        b = b & fix
        if b.any() and not first:
            first = f"{name} {float(v[np.argmax(b)]):.6g} {unit}"
        bad |= b
    return bad, first


def finite_rows(*arrays: np.ndarray) -> np.ndarray:
    """(N,) bool: the rows where every (N, k) array is finite (an IMU's gyro and
    accelerometer samples). The whole arrays are tested first: one reduction over all
    elements takes a fraction of one per row of 3, and a log's samples are nearly always
    all finite."""
    n = arrays[0].shape[0]
    if all(np.isfinite(a).all() for a in arrays):
        return np.ones(n, bool)
    ok = np.ones(n, bool)
    for a in arrays:
        ok &= np.isfinite(a).all(axis=1)
    return ok


def _beyond(v: np.ndarray, limit: float) -> np.ndarray:
    """Rows of (N, 3) ``v`` with a component beyond +-``limit``. The whole array's extremes
    are checked first: a reduction over all elements takes a fraction of one per row (3
    elements each), and a log's samples are nearly always all within range."""
    if not v.size or (v.max() <= limit and v.min() >= -limit):
        return np.zeros(v.shape[0], bool)
    return np.abs(v).max(axis=1) > limit


def _imu_bad(imu: Any) -> tuple[np.ndarray, str]:
    g = _beyond(imu.gyro, MAX_GYRO_RAD_S)
    a = _beyond(imu.accel, MAX_ACCEL_MPS2)
    first = ""
    if g.any():
        first = f"rate {float(np.abs(imu.gyro[np.argmax(g)]).max()):.6g} rad/s"
    elif a.any():
        first = f"specific force {float(np.abs(imu.accel[np.argmax(a)]).max()):.6g} m/s^2"
    return g | a, first


def refuse_implausible(stream: Any) -> Any:
    """The stream without the GNSS samples (with a fix) outside WGS-84 ranges (latitude,
    longitude), outside :data:`HEIGHT_RANGE_M`, or faster than :data:`MAX_GNSS_SPEED_MPS`, and
    without the IMU samples beyond :data:`MAX_GYRO_RAD_S` or :data:`MAX_ACCEL_MPS2`; an IMU
    left empty is dropped. Counts per series in ``meta["refused_samples"]`` (the summary
    shows them) and one warning each. Raises MissingDataError (saying why) where nothing
    usable is left: every IMU sample, or every GNSS fix, impossible."""
    import dataclasses

    refused: dict[str, int] = {}
    lines: list[str] = []

    def keep(series: Any, bad: np.ndarray, first: str, label: str) -> Any:
        n = int(bad.sum())
        if not n:
            return series
        refused[label] = n
        lines.append(
            f"{label}: {n} of {len(series)} samples refused as impossible (first: {first})"
        )
        return series.select(~bad)

    imus = []
    for imu in stream.imus:
        out = keep(
            imu,
            *_imu_bad(imu),
            f"{imu.name}[{imu.instance}]" if not imu.name.endswith("]") else imu.name,
        )
        if len(out):
            imus.append(out)
    gnss = tuple(
        keep(g, *_gnss_bad(g), f"{g.name}[{g.instance}]" if not g.name.endswith("]") else g.name)
        for g in stream.gnss
    )
    if not refused:
        return stream
    from ..errors import MissingDataError

    had_fix = any(g.has_fix.any() for g in stream.gnss)
    if stream.imus and not imus:
        raise MissingDataError("no usable IMU sample: " + "; ".join(lines), stream.source)
    if had_fix and not any(g.has_fix.any() for g in gnss):
        raise MissingDataError("no usable GNSS fix: " + "; ".join(lines), stream.source)
    for line in lines:
        warnings.warn(f"{stream.source}: {line}", stacklevel=3)
    return dataclasses.replace(
        stream,
        imus=tuple(imus),
        gnss=gnss,
        warnings=tuple(stream.warnings) + tuple(f"{stream.source}: {x}" for x in lines),
        meta={**stream.meta, "refused_samples": refused},
    )
