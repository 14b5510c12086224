"""What the report takes from the original log, when it still exists: the onboard estimator's
attitude (for the comparison figure) and the IMU health records (vibration, clipping, error
counts), which the common stream does not carry.

IMU health is format-specific: :data:`HEALTH_READERS` maps a format name (as in
``summary.input.format``) to a function of the log path; a format without one reports "not
available". A new format is one function and one line.
"""

from __future__ import annotations

import hashlib
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import SinsnavError
from ..types import AttitudeRef, LogStream


@dataclass
class ImuHealth:
    """IMU health records of a log, per IMU instance (``series`` names like ``IMU[0]``).

    vibe_t : dict series -> (N,) s.  vibe : dict series -> (N, 3) m/s^2 (VibeX/Y/Z, the
    autopilot's vibration metric: standard deviation of the high-passed acceleration).
    clip : dict series -> total accelerometer clipping events over the log.
    errors : dict series -> (gyro errors, accel errors) over the log.
    available : what was found, one phrase each (for the report's text).
    """

    vibe_t: dict[str, np.ndarray] = field(default_factory=dict)
    vibe: dict[str, np.ndarray] = field(default_factory=dict)
    clip: dict[str, int] = field(default_factory=dict)
    errors: dict[str, tuple[int, int]] = field(default_factory=dict)
    available: list[str] = field(default_factory=list)


@dataclass
class LogExtras:
    """What was read from the log (``None``/empty where it was not), and why not."""

    attitude_ref: AttitudeRef | None = None
    health: ImuHealth | None = None
    notes: list[str] = field(default_factory=list)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _increase(counter: np.ndarray) -> int:
    """Events a cumulative counter counted while the log recorded (what it held at the first
    record happened before, and a drop, e.g. a reboot, restarts the count)."""
    c = np.asarray(counter, dtype=float)
    c = c[np.isfinite(c)]
    d = np.diff(c)
    return int(np.sum(d[d > 0]))


def _dataflash(path: Path) -> tuple[LogStream, ImuHealth]:
    """ArduPilot: VIBE (VibeX/Y/Z; Clip0..2 in older logs, Clip with an IMU field in newer)
    and the IMU records' error counts (EG/EA, older ErrG/ErrA). One index for both."""
    from ..readers import dataflash

    log = dataflash.index_log(path)
    stream = dataflash.build_stream(log)
    h = ImuHealth()
    if (
        "VIBE" in log
        and log.count("VIBE")
        and all(log.has("VIBE", c) for c in ("VibeX", "VibeY", "VibeZ"))
    ):
        t = log.boot_time_us("VIBE").astype(float) * 1e-6
        v = np.column_stack(
            [np.asarray(log.column("VIBE", c), float) for c in ("VibeX", "VibeY", "VibeZ")]
        )
        if log.has("VIBE", "IMU"):
            inst = np.asarray(log.column("VIBE", "IMU")).astype(int)
            for k in np.unique(inst).tolist():
                m = inst == k
                h.vibe_t[f"IMU[{k}]"], h.vibe[f"IMU[{k}]"] = t[m], v[m]
                if log.has("VIBE", "Clip"):
                    h.clip[f"IMU[{k}]"] = _increase(log.column("VIBE", "Clip")[m])
        else:
            h.vibe_t["IMU"], h.vibe["IMU"] = t, v
            for k in range(3):
                if log.has("VIBE", f"Clip{k}"):
                    h.clip[f"IMU[{k}]"] = _increase(log.column("VIBE", f"Clip{k}"))
        h.available.append("VIBE (vibration, clipping)")
    for name in ("IMU", "IMU2", "IMU3"):
        if name not in log or not log.count(name):
            continue
        for ge, ae in (("EG", "EA"), ("ErrG", "ErrA")):
            if log.has(name, ge) and log.has(name, ae):
                if log.has(name, "I"):
                    inst = np.asarray(log.column(name, "I")).astype(int)
                    for k in np.unique(inst).tolist():
                        m = inst == k
                        h.errors[f"IMU[{k}]"] = (
                            _increase(log.column(name, ge)[m]),
                            _increase(log.column(name, ae)[m]),
                        )
                else:
                    h.errors[name] = (
                        _increase(log.column(name, ge)),
                        _increase(log.column(name, ae)),
                    )
                break
    if h.errors:
        h.available.append("IMU error counts")
    return stream, h


#: format name -> function(path) -> (stream, ImuHealth)
HEALTH_READERS: dict[str, Callable[[Path], tuple[LogStream, ImuHealth]]] = {
    "ardupilot-dataflash": _dataflash,
}


def load_extras(summary: dict[str, Any]) -> LogExtras:
    """Read the log named in ``summary.input.path`` if it is still there and unchanged
    (same SHA-256 as when it was processed, where the summary has it)."""
    from ..readers import read_log

    inp = summary.get("input", {}) or {}
    path_s = inp.get("path")
    out = LogExtras()
    if not path_s:
        out.notes.append("the summary names no input log")
        return out
    path = Path(path_s)
    if not path.exists():
        out.notes.append(f"the log {path} is no longer there")
        return out
    want = inp.get("sha256")
    if want and path.is_file():
        try:
            if _sha256(path) != want:
                out.notes.append(f"the log {path} has changed since it was processed")
                return out
        except OSError as err:
            out.notes.append(f"cannot read the log {path}: {err.strerror or err}")
            return out
    fmt = inp.get("format", "")
    try:
        # The reader's warnings are already in the summary's notes: do not repeat them.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if fmt in HEALTH_READERS:
                stream, out.health = HEALTH_READERS[fmt](path)
            else:
                stream = read_log(path)
                out.notes.append(f"IMU health records are not read for {fmt or 'this'} logs")
    except SinsnavError as err:
        out.notes.append(f"cannot read the log again: {err}")
        return out
    except Exception as err:
        out.notes.append(f"cannot read the log again ({type(err).__name__}: {err})")
        return out
    if stream.attitude_ref:
        out.attitude_ref = stream.attitude_ref[0]
    else:
        out.notes.append("the log has no onboard attitude estimate")
    return out
