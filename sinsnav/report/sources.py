"""What the report takes from the log itself besides the solution: the onboard estimator's
attitude (for the comparison figure) and the IMU health records (vibration, clipping, error
counts), which ``process`` copies into its outputs (``<name>.onboard.csv``,
``<name>.vibration.csv`` and the summary's ``onboard_attitude`` and ``imu_health``):
:func:`stored_extras`. Outputs written before ``process`` copied them have neither; for those
the log is read again, when it is still there and unchanged (:func:`load_extras`).

IMU health is read where the format's reader reads it (``LogStream.imu_health``: ArduPilot
DataFlash, PX4 ULog's ``vehicle_imu_status``); a format without it reports "not available".
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import SinsnavError
from ..files import file_sha256
from ..types import AttitudeRef, ImuHealth
from .data import FlightOutputs


@dataclass
class LogExtras:
    """What was read from the log (``None``/empty where it was not), and why not."""

    attitude_ref: AttitudeRef | None = None
    health: ImuHealth | None = None
    notes: list[str] = field(default_factory=list)


def _not_read(fmt: str) -> str:
    return f"IMU health records are not read for {fmt or 'this'} logs"


def stored_extras(flight: FlightOutputs) -> LogExtras | None:
    """The extras as ``process`` copied them into the outputs; None for outputs written
    before it did (their summary has no ``imu_health``)."""
    s = flight.summary
    if "imu_health" not in s:
        return None
    out = LogExtras()
    att, on = s.get("onboard_attitude"), flight.onboard
    if att and on is not None and on["time_s"].size:
        out.attitude_ref = AttitudeRef(
            time_us=np.round(on["time_s"] * 1e6).astype(np.int64),
            roll_deg=on["roll_deg"],
            pitch_deg=on["pitch_deg"],
            yaw_deg=on["yaw_deg"],
            name=str(att.get("name", "onboard")),
        )
    else:
        out.notes.append("the log has no onboard attitude estimate")
    h = s["imu_health"]
    if h is None:
        out.notes.append(_not_read((s.get("input") or {}).get("format", "")))
        return out
    health = ImuHealth(
        clip={str(k): int(v) for k, v in (h.get("clip") or {}).items()},
        errors={str(k): (int(v[0]), int(v[1])) for k, v in (h.get("errors") or {}).items()},
        available=[str(a) for a in h.get("available") or ()],
    )
    vib = flight.vibration
    if vib is not None:
        for k in h.get("vibration_series") or ():
            m = vib["imu"] == k
            health.vibe_t[k], health.vibe[k] = vib["time_s"][m], vib["vibe"][m]
    out.health = health
    return out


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
            if file_sha256(path) != want:
                out.notes.append(f"the log {path} has changed since it was processed")
                return out
        except OSError as err:
            out.notes.append(f"cannot read the log {path}: {err.strerror or err}")
            return out
    try:
        # The reader's warnings are already in the summary's notes: do not repeat them.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            stream = read_log(path)
    except SinsnavError as err:
        out.notes.append(f"cannot read the log again: {err}")
        return out
    except Exception as err:
        out.notes.append(f"cannot read the log again ({type(err).__name__}: {err})")
        return out
    out.health = stream.imu_health
    if out.health is None:
        out.notes.append(_not_read(inp.get("format", "")))
    if stream.attitude_ref:
        out.attitude_ref = stream.attitude_ref[0]
    else:
        out.notes.append("the log has no onboard attitude estimate")
    return out
