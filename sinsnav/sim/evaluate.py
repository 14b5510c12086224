"""Errors of a navigation solution against a simulated flight's truth (for tests and
benchmarks: the same definition everywhere)."""

from __future__ import annotations

import numpy as np

from ..geo import earth


def solution_errors(sol, truth) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Errors of a :class:`sinsnav.nav.solution.Solution` against a :class:`Truth`, at the
    solution's times (truth interpolated): position (K, 3) m NED, velocity (K, 3) m/s NED,
    attitude (K, 3) deg (roll, pitch, yaw; wrapped to [-180, 180))."""
    tt = truth.time_us * 1e-6
    lat = np.interp(sol.t, tt, truth.lat_deg)
    lon = np.interp(sol.t, tt, truth.lon_deg)
    alt = np.interp(sol.t, tt, truth.alt_m)
    rm, rn = earth.radii(np.radians(lat))
    e_pos = np.stack(
        [
            np.radians(sol.lat_deg - lat) * (rm + alt),
            np.radians(sol.lon_deg - lon) * (rn + alt) * np.cos(np.radians(lat)),
            -(sol.alt_m - alt),
        ],
        1,
    )
    e_vel = sol.vel - np.stack([np.interp(sol.t, tt, truth.vel_ned[:, k]) for k in range(3)], 1)
    e_att = np.stack(
        [
            (sol.rpy_deg[:, k] - np.degrees(np.interp(sol.t, tt, np.unwrap(np.radians(a)))) + 180.0)
            % 360.0
            - 180.0
            for k, a in enumerate((truth.roll_deg, truth.pitch_deg, truth.yaw_deg))
        ],
        1,
    )
    return e_pos, e_vel, e_att
