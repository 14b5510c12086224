"""Where the heading came from, as rows of the report's key numbers: the vehicle (air or
ground, the IMU mount, odometry, the magnetometer) and, per segment, the start heading's
source and what observed it afterwards. Heading is the state a user is most often misled
about, so the report says its provenance in words rather than leaving it to the summary."""

from __future__ import annotations

from typing import Any


def _mag_text(mag: dict[str, Any]) -> str:
    if not mag:
        return "magnetometer: not read"
    if "reason" in mag:
        return f"magnetometer: not used ({mag['reason']})"
    if not mag.get("use", True):
        return "magnetometer: off ([mag] use = false)"
    text = (
        f"magnetometer {mag.get('name', '?')}: {mag.get('model', '?')} declination "
        f"{mag.get('declination_deg', float('nan')):.2f} deg, heading sd "
        f"{mag.get('heading_sd_deg', float('nan')):g} deg"
    )
    if mag.get("norm_rejected"):
        text += (
            f", {mag['norm_rejected']} of {mag.get('samples', '?')} samples refused "
            "(field norm or inclination off the model)"
        )
    return text


def vehicle_row(summary: dict[str, Any]) -> tuple[str, str] | None:
    """The vehicle row: its type and where that came from, the ground vehicle's IMU mount and
    odometry, and the magnetometer; None for a summary without the block."""
    veh = summary.get("vehicle")
    if not isinstance(veh, dict):
        return None
    parts = [f"{veh.get('type', '?')} (from {veh.get('type_from', '?')})"]
    mount = veh.get("mount_rpy_deg")
    if mount is not None:
        coh = veh.get("mount_coherence")
        parts.append(
            "IMU mount roll/pitch/yaw "
            + " / ".join(f"{x:.1f}" for x in mount)
            + f" deg {veh.get('mount_from', '')}"
            + (f" (coherence {coh:.2f})" if coh is not None else "")
        )
    elif isinstance(veh.get("mount"), str):  # a ground vehicle whose mount is not known
        parts.append(f"IMU mount {veh['mount']}")
    if veh.get("odometry"):
        parts.append(f"odometry {veh['odometry']}")
    parts.append(_mag_text(veh.get("mag") or {}))
    return "vehicle", "; ".join(parts)


def _aids_text(seg: dict[str, Any]) -> str:
    aids = seg.get("heading_aided_by") or {}
    if aids:
        return "then observed by " + ", ".join(f"{k} ({n} updates)" for k, n in aids.items())
    return "then observed only by horizontal acceleration (nothing aids it at rest or in a hover)"


def _gsf_text(gsf: dict[str, Any]) -> str:
    state = "converged" if gsf.get("converged") else "did not converge"
    sd = gsf.get("min_sd_deg")
    return f"Gaussian-sum yaw estimator ({gsf.get('models', '?')} models) {state}" + (
        f" (best sd {sd:.1f} deg)" if isinstance(sd, (int, float)) else ""
    )


def segment_rows(summary: dict[str, Any]) -> list[tuple[str, str]]:
    """One row per segment: its span, the tilt's and the start heading's source with its sd,
    the Gaussian-sum yaw estimator's outcome where it ran, and the heading aids after the start."""
    rows = []
    for k, seg in enumerate(summary.get("segments", [])):
        text = (
            f"{seg['start_s']:.1f}-{seg['end_s']:.1f} s; tilt from {seg['tilt_from']}; "
            f"heading from {seg['heading_from']} (sd {seg['heading_sd_deg']:g} deg)"
        )
        if isinstance(seg.get("gsf"), dict):
            text += "; " + _gsf_text(seg["gsf"])
        text += "; " + _aids_text(seg)
        rows.append((f"segment {k + 1} alignment", text))
    return rows
