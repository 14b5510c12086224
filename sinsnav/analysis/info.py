"""What a log holds, for ``sinsnav info``: a summary dict of a :class:`~sinsnav.types.LogStream`
(:func:`log_info`, JSON-ready) and its readable text form (:func:`format_info`).

The summary works for every reader's stream; reader-specific facts come from ``stream.meta``
(``nav_params``: the parameters that matter to navigation, resolved; ``frame``;
``truncated_at``; ``file_size``), and are left out where a reader does not provide them.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..types import GnssData, ImuData, LogStream

# fix_type numbers (GnssData) -> words
FIX_NAMES = {
    0: "no GPS",
    1: "no fix",
    2: "2D",
    3: "3D",
    4: "DGPS",
    5: "RTK float",
    6: "RTK fixed",
    7: "static",
    8: "PPP",
}


def _num(x: Any, nd: int = 6) -> Any:
    """A JSON-friendly number: Python float/int, NaN -> None, rounded to nd decimals."""
    if x is None:
        return None
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    v = float(x)
    if not math.isfinite(v):
        return None
    return round(v, nd)


def _range(a: np.ndarray, nd: int = 3) -> dict[str, float] | None:
    """{"min", "max"} of the finite values, None if there are none."""
    a = np.asarray(a, dtype=np.float64)
    a = a[np.isfinite(a)]
    if not a.size:
        return None
    return {"min": _num(a.min(), nd), "max": _num(a.max(), nd)}


def _rates(t_us: np.ndarray) -> tuple[float | None, float | None]:
    """(median rate, mean rate over the span) in Hz."""
    if t_us.size < 2:
        return None, None
    med = 1e6 / float(np.median(np.diff(t_us)))
    span = float(t_us[-1] - t_us[0]) * 1e-6
    return _num(med, 3), _num((t_us.size - 1) / span if span > 0 else float("nan"), 3)


def _imu_info(d: ImuData) -> dict[str, Any]:
    med, mean = _rates(d.time_us)
    return {
        "name": d.name,
        "instance": d.instance,
        "kind": d.kind.value,
        "samples": len(d),
        "rate_hz": med,
        "mean_rate_hz": mean,
        "start_s": _num(d.t[0], 3) if len(d) else None,
        "end_s": _num(d.t[-1], 3) if len(d) else None,
        "temperature_c": _range(_arr(d.temperature_c), 2),
    }


def _arr(a: np.ndarray | None) -> np.ndarray:
    """The stream's optional per-sample fields are arrays once built (NaN/-1 where absent)."""
    assert a is not None
    return a


def _gnss_info(g: GnssData) -> dict[str, Any]:
    med, mean = _rates(g.time_us)
    types, counts = np.unique(g.fix_type, return_counts=True)
    fix = np.asarray(g.has_fix)
    num_sats = _arr(g.num_sats)
    sats = num_sats[num_sats >= 0]
    return {
        "name": g.name,
        "instance": g.instance,
        "samples": len(g),
        "rate_hz": med,
        "mean_rate_hz": mean,
        "fix_types": {str(int(k)): int(c) for k, c in zip(types, counts, strict=True)},
        "fixes_3d_or_better": int(fix.sum()),
        "sats": _range(sats, 0) if sats.size else None,
        "sats_with_fix": _range(num_sats[fix & (num_sats >= 0)], 0),
        "h_acc_m": _range(_arr(g.h_acc_m)[fix], 3),
        "v_acc_m": _range(_arr(g.v_acc_m)[fix], 3),
        "s_acc_mps": _range(_arr(g.s_acc_mps)[fix], 3),
        "velocity_valid": int(g.vel_valid.sum()),
        "height_datum": g.height_datum.value,
        "undulation_m": _range(_arr(g.undulation_m), 3),
        "yaw_samples": int(np.isfinite(_arr(g.yaw_deg)).sum()),
        "gps_time": bool(np.any(_arr(g.gps_week) >= 0)),
        "start_s": _num(g.t[0], 3) if len(g) else None,
        "end_s": _num(g.t[-1], 3) if len(g) else None,
    }


def _series_info(items: Any) -> list[dict[str, Any]]:
    out = []
    for s in items:
        med, _ = _rates(s.time_us)
        out.append({"name": s.name, "samples": len(s), "rate_hz": med})
    return out


def log_info(stream: LogStream) -> dict[str, Any]:
    """A JSON-ready summary of a log: format and firmware, duration, each IMU instance (rate,
    temperature range), each GNSS receiver (rate, fix statistics, accuracy ranges), recording
    gaps, the navigation parameters (antenna and IMU positions, GNSS delay, lever arm),
    onboard estimates, camera events, truncation and the reader's warnings.

    Times are seconds on the log clock; rates in Hz (median of the sample intervals, and the
    mean over the span, which gaps lower); accuracy ranges over 3D-or-better fixes.
    """
    meta = stream.meta
    series = [
        *stream.imus,
        *stream.gnss,
        *stream.mags,
        *stream.baros,
        *stream.attitude_ref,
        *stream.position_ref,
    ]
    stamps = [s.time_us[s.time_us >= 0] for s in series if len(s)]
    stamps = [t for t in stamps if t.size]
    start = min(int(t[0]) for t in stamps) if stamps else None
    end = max(int(t[-1]) for t in stamps) if stamps else None
    nav = meta.get("nav_params") or {}
    nav_out = {
        k: (
            list(map(_num, v))
            if isinstance(v, (list, tuple))
            else (_num(v) if isinstance(v, (int, float, np.number)) else v)
        )
        for k, v in nav.items()
    }
    att = [a.name for a in stream.attitude_ref]
    pos = [p.name for p in stream.position_ref]
    return {
        "file": stream.source,
        "file_size": meta.get("file_size"),
        "format": stream.format,
        "decoder": meta.get("decoder", "sinsnav"),
        "firmware": stream.firmware,
        "vehicle_type": stream.vehicle_type,
        "frame": meta.get("frame"),
        "start_s": None if start is None else _num(start * 1e-6, 3),
        "end_s": None if end is None else _num(end * 1e-6, 3),
        "duration_s": None if start is None or end is None else _num((end - start) * 1e-6, 3),
        "truncated": bool(stream.truncated),
        "truncated_at_byte": meta.get("truncated_at"),
        "clock_rate_vs_gps": _num(meta.get("clock_rate_vs_gps"), 5),
        "imus": [_imu_info(d) for d in stream.imus],
        "gnss": [_gnss_info(g) for g in stream.gnss],
        "gaps": [
            {
                "series": g.series,
                "start_s": _num(g.start_us * 1e-6, 3),
                "end_s": _num(g.end_us * 1e-6, 3),
                "duration_s": _num(g.duration_s, 3),
            }
            for g in stream.gaps
        ],
        "nav_params": nav_out,
        "onboard_estimate": {"present": bool(att or pos), "attitude": att, "position": pos},
        "magnetometers": _series_info(stream.mags),
        "barometers": _series_info(stream.baros),
        "camera_events": 0 if stream.camera is None else len(stream.camera),
        "camera_record": None if stream.camera is None else stream.camera.name,
        "parameters": len(stream.params),
        "warnings": list(stream.warnings),
    }


def _rng(r: dict[str, float] | None, unit: str, fmt: str = "{:g}") -> str:
    if r is None:
        return "not logged"
    lo, hi = fmt.format(r["min"]), fmt.format(r["max"])
    return f"{lo} {unit}" if lo == hi else f"{lo} to {hi} {unit}"


def _vec(v: list[float] | None) -> str:
    return "not in the log" if v is None else "(" + ", ".join(f"{x:g}" for x in v) + ") m"


_Row = tuple[str, str]  # (label, text): one line of the readable summary


def _file_rows(d: dict[str, Any]) -> list[_Row]:
    """File, truncation, format and decoder, duration, clock rate."""
    rows: list[_Row] = []
    size = f" ({d['file_size']} bytes)" if d.get("file_size") is not None else ""
    rows.append(("File", f"{d['file']}{size}"))
    if d["truncated"]:
        at = d.get("truncated_at_byte")
        where = f" at byte {at}" if at is not None else ""
        rows.append(
            (
                "TRUNCATED",
                f"the file is cut off{where}: what is below is what was read before the cut",
            )
        )
    fw = d["firmware"] or "firmware not logged"
    extra = ", ".join(
        x for x in (d.get("vehicle_type"), d.get("frame") and f"frame {d['frame']}") if x
    )
    rows.append(("Format", f"{d['format']}, {fw}" + (f" ({extra})" if extra else "")))
    if d.get("decoder", "sinsnav") != "sinsnav":  # --reader, or the fallback (a warning says)
        rows.append(("Decoder", f"{d['decoder']}'s"))
    if d["duration_s"] is None:
        rows.append(("Duration", "no time-stamped data"))
    else:
        rows.append(
            (
                "Duration",
                f"{d['duration_s']:.1f} s ({d['start_s']:.1f} s to {d['end_s']:.1f} s on "
                "the log clock)",
            )
        )
    cr = d.get("clock_rate_vs_gps")
    if cr is not None:
        ok = "consistent" if abs(cr - 1.0) <= 1e-3 else "INCONSISTENT"
        rows.append(("Clock", f"{cr:.4f} GPS seconds per log second ({ok} with GPS time)"))
    return rows


def _imu_rows(imus: list[dict[str, Any]]) -> list[_Row]:
    """One line per IMU: samples, rates, kind, temperature."""
    if not imus:
        return [("IMU", "none logged")]
    rows: list[_Row] = []
    for i, m in enumerate(imus):
        rate = (
            "rate unknown"
            if m["rate_hz"] is None
            else (f"{m['rate_hz']:.1f} Hz median, {m['mean_rate_hz']:.1f} Hz mean")
        )
        temp = (
            "temperature not logged"
            if m["temperature_c"] is None
            else "temperature " + _rng(m["temperature_c"], "degC", "{:.1f}")
        )
        rows.append(
            (
                "IMU" if i == 0 else "",
                f"{m['name']} (instance {m['instance']}): {m['samples']} "
                f"samples, {rate}, {m['kind']}, {temp}",
            )
        )
    return rows


def _gnss_rows(gnss: list[dict[str, Any]]) -> list[_Row]:
    """Three lines per receiver: records and fix types; satellites and accuracies; height
    datum, velocity, yaw and GPS time."""
    if not gnss:
        return [("GNSS", "none logged")]
    rows: list[_Row] = []
    for i, g in enumerate(gnss):
        rate = "" if g["rate_hz"] is None else f", {g['rate_hz']:.1f} Hz median"
        fixes = ", ".join(f"{FIX_NAMES.get(int(k), k)} {n}" for k, n in g["fix_types"].items())
        rows.append(
            (
                "GNSS" if i == 0 else "",
                f"{g['name']} (instance {g['instance']}): {g['samples']} "
                f"records{rate}; fix types: {fixes}",
            )
        )
        sats = "satellites " + _rng(g["sats"], "", "{:.0f}").strip()
        acc = (
            f"HAcc {_rng(g['h_acc_m'], 'm')}, VAcc {_rng(g['v_acc_m'], 'm')}, "
            f"SAcc {_rng(g['s_acc_mps'], 'm/s')}"
        )
        rows.append(("", f"  {sats}; {acc} (over 3D fixes)"))
        und = (
            ""
            if g["undulation_m"] is None
            else f", geoid undulation {_rng(g['undulation_m'], 'm')}"
        )
        yaw = f", GNSS yaw {g['yaw_samples']} samples" if g["yaw_samples"] else ""
        gt = "GPS week/time of week logged" if g["gps_time"] else "no GPS time"
        rows.append(
            (
                "",
                f"  height above {g['height_datum'].upper()}{und}; velocity valid "
                f"{g['velocity_valid']}/{g['samples']}{yaw}; {gt}",
            )
        )
    return rows


def _gap_rows(gaps: list[dict[str, Any]]) -> list[_Row]:
    if not gaps:
        return [("Gaps", "none in IMU or GNSS")]
    return [
        (
            "Gaps" if i == 0 else "",
            f"{gp['series']}: {gp['duration_s']:.2f} s without samples "
            f"from {gp['start_s']:.2f} s to {gp['end_s']:.2f} s",
        )
        for i, gp in enumerate(gaps)
    ]


def _param_rows(nav: dict[str, Any]) -> list[_Row]:
    """The antenna and IMU positions, lever arm and GNSS delay the log's parameters give."""
    if not nav:
        return []
    antenna = f"antenna {nav.get('antenna_param') or ''} {_vec(nav.get('antenna_pos_m'))}"
    imu = f"IMU {nav.get('imu_param') or ''} {_vec(nav.get('imu_pos_m'))}"
    delay = nav.get("delay_s")
    rows: list[_Row] = [
        ("Params", antenna.replace("  ", " ")),
        ("", imu.replace("  ", " ")),
        ("", f"lever arm IMU -> antenna (body FRD) {_vec(nav.get('lever_arm_m'))}"),
        (
            "",
            "GNSS delay "
            + ("unknown" if delay is None else f"{delay:g} s")
            + f" ({nav.get('delay_source', '')})",
        ),
    ]
    if nav.get("sim_gps_lag_ms") is not None:
        rows.append(
            ("", f"simulator GPS lag SIM_GPS1_LAG_MS={nav['sim_gps_lag_ms']:g} ms (SITL log)")
        )
    return rows


def _other_rows(d: dict[str, Any]) -> list[_Row]:
    """The onboard estimate, the other sensors and the reader's warnings."""
    ob = d["onboard_estimate"]
    if ob["present"]:
        onboard = (
            f"attitude: {', '.join(ob['attitude']) or 'none'}; position: "
            f"{', '.join(ob['position']) or 'none'}"
        )
    else:
        onboard = "no onboard estimate logged"
    mags = ", ".join(f"{m['name']}" for m in d["magnetometers"]) or "none"
    baros = ", ".join(f"{b['name']}" for b in d["barometers"]) or "none"
    cam = f"{d['camera_events']} ({d['camera_record']})" if d["camera_events"] else "none"
    rows: list[_Row] = [
        ("Onboard", onboard),
        (
            "Other",
            f"magnetometers: {mags}; barometers: {baros}; camera events: {cam}; "
            f"{d['parameters']} parameters",
        ),
    ]
    rows += [("Warnings" if i == 0 else "", w) for i, w in enumerate(d["warnings"])]
    return rows


def format_info(d: dict[str, Any]) -> str:
    """The readable text of a :func:`log_info` summary."""
    rows = [
        *_file_rows(d),
        *_imu_rows(d["imus"]),
        *_gnss_rows(d["gnss"]),
        *_gap_rows(d["gaps"]),
        *_param_rows(d.get("nav_params") or {}),
        *_other_rows(d),
    ]
    return "\n".join(f"{label:<10}{text}" for label, text in rows)
