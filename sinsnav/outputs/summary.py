"""``<name>.summary.json``: the run's facts, figures and notes (:func:`build`), written
atomically (:func:`write_summary`).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..config import SensorConfig
from ..files import atomic_write, file_sha256
from ..nav.filter import InnovationColumns
from ..nav.gates import HEADING_AIDS
from ..nav.inputs import NavInputs
from ..nav.segments import MODEL_FAILURE_SIGMAS, SegmentSolution, Solved, model_failures
from ..nav.solution import Joined, Solution
from ..options import DEFAULT_OPTIONS, ProcessOptions
from ..time import LogClock
from ..types import AttitudeRef, ImuHealth

# The fastest each kind of vehicle plausibly moves over the ground (m/s): a solution faster
# than this is not to be trusted there (a glitch let through, a diverged filter).
VEHICLE_SPEED_MAX_MPS = {
    "copter": 30.0, "helicopter": 50.0, "blimp": 10.0, "rover": 20.0, "boat": 20.0,
    "sub": 5.0, "plane": 70.0, "vtol": 70.0,
}  # fmt: skip
SPEED_MAX_ANY_MPS = 70.0  # a vehicle of a kind the log does not say


def _json_default(o: Any):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o)}")


def write_summary(summary: dict, out_dir: Path, stem: str) -> Path:
    p = out_dir / f"{stem}.summary.json"
    atomic_write(p, json.dumps(summary, indent=2, default=_json_default) + "\n")
    return p


def _rms(a: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(a**2))) if a.size else None


def _counts(segments: list[SegmentSolution]) -> dict[str, dict[str, int]]:
    counts: dict[str, dict[str, int]] = {}
    for sg in segments:
        for name, c in sg.hist.counts.items():
            d = counts.setdefault(name, {"used": 0, "rejected": 0, "resets": 0})
            for k in d:
                d[k] += c[k]
    return counts


def _nis(innovations: Sequence[tuple]) -> dict[str, float | None]:
    """RMS of the accepted normalised innovations per component."""
    nis: dict[str, float | None] = {}
    cols = InnovationColumns.of(innovations)
    first = np.unique(cols.component, return_index=True)[1]
    for c in cols.component[np.sort(first)].tolist():  # in the order they first come
        nis[c] = _rms(cols.normalised[cols.of_component(c) & cols.accepted])
    return nis


def _stats(sol: Solution) -> dict[str, Any]:
    return {
        "median_sd_pos_m": np.median(sol.sd_pos, axis=0).round(4).tolist(),
        "median_sd_vel_mps": np.median(sol.sd_vel, axis=0).round(5).tolist(),
        "median_sd_rpy_deg": np.median(sol.sd_rpy_deg, axis=0).round(4).tolist(),
        "max_sd_yaw_deg": float(np.max(sol.sd_rpy_deg[:, 2]).round(4)),
    }


def speed_check(sol: Solution, vehicle_type: str, rate_hz: float) -> dict[str, Any]:
    """The solution's horizontal speed against what the vehicle can do
    (:data:`VEHICLE_SPEED_MAX_MPS`): p95, maximum, the limit and the time spent above it."""
    hs = np.hypot(sol.vel[:, 0], sol.vel[:, 1])
    limit = VEHICLE_SPEED_MAX_MPS.get(vehicle_type, SPEED_MAX_ANY_MPS)
    return {
        "horizontal_p95_mps": round(float(np.percentile(hs, 95)), 3) if hs.size else None,
        "horizontal_max_mps": round(float(hs.max()), 3) if hs.size else None,
        "limit_mps": limit,
        "vehicle": vehicle_type if vehicle_type in VEHICLE_SPEED_MAX_MPS else "unknown",
        "over_limit_s": round(float(np.count_nonzero(hs > limit)) / rate_hz, 3),
    }


def speed_note(speed: dict[str, Any]) -> str | None:
    """The summary's note where the solution moves faster than the vehicle can."""
    if not speed["over_limit_s"]:
        return None
    kind = "vehicle" if speed["vehicle"] == "unknown" else speed["vehicle"]
    return (
        f"the solution moves faster than a {kind} can ({speed['limit_mps']:g} m/s) for "
        f"{speed['over_limit_s']:.1f} s (up to {speed['horizontal_max_mps']:.1f} m/s, p95 "
        f"{speed['horizontal_p95_mps']:.1f} m/s): it is not to be trusted there"
    )


def _heading_aids(sg: SegmentSolution) -> dict[str, int]:
    """Per heading source of the segment (:data:`HEADING_AIDS`), its accepted updates."""
    return {
        HEADING_AIDS[name]: int(c["used"])
        for name, c in sg.hist.counts.items()
        if name in HEADING_AIDS and c["used"]
    }


def _segment(sg: SegmentSolution, clock: LogClock) -> dict[str, Any]:
    al = sg.alignment
    return {
        "start_s": clock.log_s(sg.hist.epoch_t[0]),
        "end_s": clock.log_s(sg.hist.epoch_t[-1]),
        "stationary_start": al.stationary,
        "tilt_from": al.tilt_source,
        "heading_from": al.heading_source,
        "heading_sd_deg": al.yaw_sd_deg,
        "heading_source": al.heading_kind,
        "heading_aided_by": _heading_aids(sg),
        **({"gsf": al.gsf} if al.gsf is not None else {}),
    }


def build(
    inp: NavInputs, solved: Solved, joined: Joined, cfg: SensorConfig, timing: dict[str, float]
) -> dict[str, Any]:
    """The summary of a processed log; every time in it is on the log clock."""
    stream, imu, aiding, segments = inp.log, inp.imu_log, inp.aiding, solved.segments
    counts = _counts(segments)
    gnss, und = aiding.gnss, aiding.undulation_m
    gp = counts.get("gnss_pos", {"used": 0, "rejected": 0, "resets": 0})
    n_ep = gp["used"] + gp["rejected"]
    speed = speed_check(joined.smoothed, stream.vehicle_type, inp.rate_hz)
    note = speed_note(speed)
    failures = model_failures(segments, cfg.imu, inp.clock)
    fail_notes = [
        f"model failure: {f['state']} reaches {f['value']:g} {f['unit']} (bound "
        f"{f['bound']:g} {f['unit']}, {MODEL_FAILURE_SIGMAS:g} configured sd) at "
        f"t={f['time_s']:.1f} s: the sensor model does not fit this log, and the "
        "states it couples to (heading, tilt) are not to be trusted"
        for f in failures
    ]
    return {
        "sinsnav_version": __version__,
        "input": {
            "path": str(Path(stream.source).resolve()) if stream.source else "",
            "format": stream.format,
            "firmware": stream.firmware,
            "decoder": stream.meta.get("decoder", "sinsnav"),
        },
        "config": cfg.to_dict(),
        "config_sources": cfg.sources,
        "config_sha256": cfg.hash(),
        "imu": {
            "instance": imu.instance,
            "name": imu.name,
            "rate_hz": round(inp.imu_log_rate_hz, 3),
            "kind": imu.kind.value,
        },
        "gnss": {
            "name": gnss.name,
            "instance": gnss.instance,
            "noise_from": aiding.noise_from,
            "velocity_updates": bool(gnss.vel_valid.any()),
            # velocity fixes refused before the filter: a change from both neighbours that
            # no attitude allows (nav.aiding.velocity_screen), of those tested
            "velocity_refused": aiding.vel_screen.get("refused", 0),
            "velocity_screened": aiding.vel_screen.get("tested", 0),
            # position fixes rejected because their step from the previous fix disagrees with
            # the receiver's own velocities (counted in epochs.rejected too)
            "position_jumped": int(aiding.position.jumped.sum()),
        },
        "height_datum": (
            f"{gnss.height_datum.value}"
            + (
                f" (geoid undulation {und:.2f} m added for the navigation, removed in outputs)"
                if und
                else ""
            )
        ),
        "output_rate_hz": inp.rate_hz,
        "epochs": {
            "gnss_position": n_ep,
            "used": gp["used"],
            "rejected": gp["rejected"],
            "resets": gp["resets"],
            "rejected_fraction": (gp["rejected"] / n_ep) if n_ep else 0.0,
        },
        "updates": counts,
        "nis_rms": _nis(joined.innovations),
        "segments": [_segment(sg, inp.clock) for sg in segments],
        "vehicle": aiding.vehicle,
        "skipped_segments": [s.as_dict() for s in solved.skipped],
        "gaps": [
            {"series": g.series, "start_s": g.start_us * 1e-6, "end_s": g.end_us * 1e-6}
            for g in stream.gaps
        ],
        "notes": (
            solved.notes
            + joined.notes
            + ([note] if note else [])
            + list(stream.warnings)
            + fail_notes
        ),
        "model_failures": failures,
        "refused_samples": dict(stream.meta.get("refused_samples") or {}),  # impossible values
        "forward": _stats(joined.forward),
        "smoothed": _stats(joined.smoothed),
        "speed": speed,
        "timing_s": {k: round(v, 4) for k, v in timing.items()},
    }


def logged(attitude: AttitudeRef | None, health: ImuHealth | None) -> dict[str, Any]:
    """What the outputs copy from the log itself (``<name>.onboard.csv``,
    ``<name>.vibration.csv``): the onboard estimate's record and rows, and the IMU health
    records' counts by series; ``None`` where the log has none (or its reader reads none)."""
    att = None if attitude is None else {"name": attitude.name, "rows": len(attitude)}
    if health is None:
        return {"onboard_attitude": att, "imu_health": None}
    return {
        "onboard_attitude": att,
        "imu_health": {
            "available": list(health.available),
            "vibration_series": list(health.vibe),
            "clip": dict(health.clip),
            "errors": {k: list(v) for k, v in health.errors.items()},
        },
    }


def run_options(options: ProcessOptions = DEFAULT_OPTIONS) -> dict[str, Any]:
    """The processing options as :func:`sinsnav.pipeline.process_file` records them
    (``summary["options"]``).

    With the log's hash, the config's hash and the version, they decide whether a log's
    outputs are up to date (batch resumption). Options that only some runs use (ROS topics,
    a network, photos) are recorded only when given, so that the summaries of runs without
    them stay as they were. ``passes`` is always recorded (summaries from before the option
    are out of date once); ``reader`` and ``vehicle`` only when not the default.
    """
    o = options
    out: dict[str, Any] = {
        "config_file": str(o.config_file) if o.config_file else None,
        "preset": o.preset,
        "imu": o.imu_instance,
        "rate_hz": o.rate_hz,
        "formats": list(o.formats),
        "passes": o.passes,
    }
    out.update(o.read_options())
    if o.nn_model is not None:  # the model, and its content, decide the network's outputs
        p = Path(o.nn_model)
        out["nn"] = {"model": str(o.nn_model), "sha256": file_sha256(p) if p.is_file() else None}
    if o.images is not None:  # the photos are named in the geotags
        out["images"] = {"folder": str(o.images), "match": o.match}
    if o.learn_imu != DEFAULT_OPTIONS.learn_imu:  # recorded only when not the default
        out["learn_imu"] = o.learn_imu
    if o.reader != "sinsnav":  # the decoder, recorded only when not the default
        out["reader"] = o.reader
    if o.vehicle != "auto":  # a forced vehicle type changes the constraints used
        out["vehicle"] = o.vehicle
    return out
