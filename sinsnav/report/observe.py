"""The observability timeline of a processed flight, for the report.

Uses :func:`sinsnav.analysis.observability.heading_observability` (the paper's model per
window, with the degree of observability of the heading from a normalised Gramian) on the smoothed
trajectory. Where that analysis cannot run (too short a flight, or the module missing), a
simple criterion stands in and says so: a window is heading-unobservable when its horizontal
acceleration (from the smoothed velocity) does not change by ``MIN_CHANGE_MPS2`` between
5 s sub-segment means of it and the window before.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..analysis.observability import MIN_CHANGE_MPS2, SEGMENT_S, WINDOW_S
from ..errors import SinsnavError
from .data import FlightOutputs


def _taus(summary: dict[str, Any]) -> tuple[float, float]:
    """(tau_a, tau_w) of the sensor model the flight was processed with."""
    from ..config import DEFAULTS

    imu = {**DEFAULTS["imu"], **summary.get("config", {}).get("imu", {})}
    return float(imu["accel_bias_tau_s"]), float(imu["gyro_bias_tau_s"])


def _fallback(t: np.ndarray, vel: np.ndarray) -> dict[str, Any]:
    acc = np.gradient(vel[:, :2], t, axis=0)
    n_win = int((t[-1] - t[0]) // WINDOW_S) + 1
    nb = round(WINDOW_S / SEGMENT_S)
    idx = np.minimum(((t - t[0]) / SEGMENT_S).astype(int), n_win * nb - 1)
    cnt = np.bincount(idx, minlength=n_win * nb).astype(float)
    means = np.stack([np.bincount(idx, acc[:, j], minlength=n_win * nb) for j in range(2)], 1)
    with np.errstate(invalid="ignore"):
        means = (means / cnt[:, None]).reshape(n_win, nb, 2)
    change = np.zeros(n_win)
    for k in range(n_win):
        m = means[max(0, k - 1) : k + 1].reshape(-1, 2)
        m = m[np.isfinite(m).all(axis=1)]
        if len(m) > 1:
            change[k] = float(np.max(np.linalg.norm(m[:, None] - m[None], axis=-1)))
    t0 = t[0] + WINDOW_S * np.arange(n_win)
    return {
        "t_start": t0,
        "t_end": t0 + WINDOW_S,
        "unobservable": change < MIN_CHANGE_MPS2,
        "fh_change": change,
        "rank": None,
        "heading_degree": None,
        "heading_sd_deg": None,
        "method": (
            f"simple criterion (horizontal acceleration change < {MIN_CHANGE_MPS2} "
            f"m/s^2 between {SEGMENT_S:g} s means, {WINDOW_S:g} s windows)"
        ),
    }


def flight_timeline(out: FlightOutputs) -> tuple[dict[str, Any] | None, str]:
    """(timeline, note). The timeline has per window ``t_start, t_end, unobservable,
    fh_change`` and, from the full model, ``rank, heading_degree, heading_sd_deg`` (None with
    the fallback), plus ``t_last`` and ``method``. None if not even the fallback can run."""
    tr = out.trajectory
    t = tr["time_s"]
    vel = np.stack([tr["vn_mps"], tr["ve_mps"], tr["vd_mps"]], 1)
    note = ""
    res = None
    if t.size >= 3 and np.isfinite(vel).all():
        try:
            from ..analysis.observability import heading_observability, trajectory_specific_force

            tt, f_n, mat_nb = trajectory_specific_force(tr)
            tau_a, tau_w = _taus(out.summary)
            w = heading_observability(tt, f_n, mat_nb, WINDOW_S, tau_a=tau_a, tau_w=tau_w)
            p = w.params
            res = {
                "t_start": w.t_start,
                "t_end": w.t_end,
                "unobservable": w.unobservable,
                "fh_change": w.fh_change,
                "rank": w.rank,
                "heading_degree": w.heading_degree,
                "heading_sd_deg": w.heading_sd_deg,
                "method": (
                    f"{p.get('model', 'paper model')}; {WINDOW_S:g} s windows, each "
                    "with the one before; heading degree of observability from the "
                    "normalised Gramian (sinsnav.analysis.observability)"
                ),
            }
        except (ImportError, SinsnavError, ValueError) as err:
            note = (
                f"the observability analysis could not run ({err}); the timeline uses a "
                "simple criterion instead"
            )
    if res is None:
        if t.size < 3 or not np.isfinite(vel).all():
            return None, "the trajectory is too short or not finite for an observability timeline"
        res = _fallback(t, vel)
    res["t_last"] = float(t[-1])
    return res, note
