"""Where a solution leaves GNSS fixes that are consistent with each other (the acceptance criterion:
no stretch longer than 3 s where the smoothed track is more than 5 sigma from such fixes).

A fix counts when its step from the previous fix agrees with the receiver's own velocities (or
a smooth track), :func:`sinsnav.nav.aiding.consistent_fixes`, on the clock the log is solved
on; glitching fixes (jumps) are left out. Its distance to the track is normalised per NED
component by the track's sd and the sd the fix is trusted with, combined.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import SensorConfig
from ..nav.aiding import STEP_GAP_S, consistent_fixes, gnss_sigmas
from ..nav.solution import Solution
from ..time import LogClock
from ..types import LogStream

SIGMA_LIMIT = 5.0


@dataclass
class OffTrack:
    """Stretches [start, end] (log clock, s) of consecutive consistent fixes (no inconsistent
    one between them) more than
    ``limit`` sigma from the track, each with its largest normalised distance (sigma) and
    its largest distance (m); ``fixes`` is how many consistent fixes were compared."""

    limit: float
    stretches: list[tuple[float, float, float, float]]
    fixes: int

    @property
    def longest_s(self) -> float:
        return max((b - a for a, b, _, _ in self.stretches), default=0.0)


def off_track(
    stream: LogStream, sol: Solution, cfg: SensorConfig, limit: float = SIGMA_LIMIT
) -> OffTrack:
    """The stretches where ``sol`` (on the log clock) is more than ``limit`` sigma from the
    consistent fixes of the stream's primary receiver."""
    g = stream.primary_gnss()
    rate = LogClock.of(stream, 0).rate
    pos_sd, vel_sd, _ = gnss_sigmas(g, cfg)
    fix = g.has_fix
    t_log = g.t[fix] - cfg.gnss.delay_s / rate
    lat, lon = np.radians(g.lat_deg[fix]), np.radians(g.lon_deg[fix])
    vv = (fix & g.vel_valid)[fix]
    ok = consistent_fixes(t_log * rate, lat, lon, g.height_m[fix], g.vel_ned[fix], vv, vel_sd[fix])
    ts = sol.t
    inside = (t_log >= ts[0]) & (t_log <= ts[-1])
    k = np.clip(np.searchsorted(ts, t_log), 1, max(ts.size - 1, 1))
    near = np.minimum(np.abs(ts[k - 1] - t_log), np.abs(ts[np.minimum(k, ts.size - 1)] - t_log))
    # a run of consecutive consistent fixes: an inconsistent one ends it
    run = np.cumsum(~ok)
    ok &= inside & (near <= 0.5)
    t_ok = t_log[ok]
    run = run[ok]
    lat0 = np.radians(np.interp(t_ok, ts, sol.lat_deg))
    lon0 = np.radians(np.interp(t_ok, ts, sol.lon_deg))
    h0 = np.interp(t_ok, ts, sol.alt_m)
    r = 6.371e6
    d = np.column_stack(
        [(lat0 - lat[ok]) * r, (lon0 - lon[ok]) * r * np.cos(lat0), -(h0 - g.height_m[fix][ok])]
    )
    sd_t = np.column_stack([np.interp(t_ok, ts, sol.sd_pos[:, c]) for c in range(3)])
    z = np.abs(d) / np.sqrt(sd_t**2 + pos_sd[fix][ok] ** 2)
    zmax = z.max(axis=1) if z.size else np.zeros(0)
    dist = np.linalg.norm(d, axis=1)
    out: list[tuple[float, float, float, float]] = []
    start = -1
    for j in range(t_ok.size + 1):
        bad = j < t_ok.size and zmax[j] > limit
        gap = (
            j < t_ok.size
            and start >= 0
            and (t_ok[j] - t_ok[j - 1] > STEP_GAP_S or run[j] != run[j - 1])
        )
        if start >= 0 and (not bad or gap):
            a, b = start, j - 1
            out.append(
                (
                    float(t_ok[a]),
                    float(t_ok[b]),
                    float(zmax[a : b + 1].max()),
                    float(dist[a : b + 1].max()),
                )
            )
            start = -1
        if bad and start < 0:
            start = j
    return OffTrack(limit, out, int(t_ok.size))
