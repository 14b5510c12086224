"""Time scales: GPS time (week, time of week) from UTC with the leap seconds in force."""

from __future__ import annotations

from datetime import UTC, datetime

import numpy as np

GPS_EPOCH_UNIX_S = 315964800  # 1980-01-06T00:00:00Z
WEEK_S = 604800


def gps_minus_utc_s(utc_s: np.ndarray) -> np.ndarray:
    """Leap seconds GPS - UTC (s) in force at each UTC instant (Unix seconds)."""
    starts = np.array([s for s, _ in LEAP_SECONDS], np.int64)
    vals = np.array([0] + [v for _, v in LEAP_SECONDS], np.int64)
    return vals[np.searchsorted(starts, np.asarray(utc_s, np.int64), side="right")]


def utc_us_to_gps(utc_us: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(GPS week, time of week in ms) of UTC instants in Unix microseconds; -1 for
    stamps <= 0 or before the GPS epoch."""
    u = np.asarray(utc_us, np.int64)
    ok = u >= GPS_EPOCH_UNIX_S * 1_000_000
    gps_us = u - GPS_EPOCH_UNIX_S * 1_000_000 + gps_minus_utc_s(u // 1_000_000) * 1_000_000
    week = np.where(ok, gps_us // (WEEK_S * 1_000_000), -1)
    tow = np.where(ok, (gps_us % (WEEK_S * 1_000_000)) // 1000, -1)
    return week.astype(np.int64), tow.astype(np.int64)


# GPS - UTC (s) from the given UTC instant on (IERS Bulletin C; GPS epoch 1980-01-06 had 0).
LEAP_SECONDS: tuple[tuple[int, int], ...] = tuple(
    (int(datetime(y, m, 1, tzinfo=UTC).timestamp()), s)
    for y, m, s in (
        (1981, 7, 1), (1982, 7, 2), (1983, 7, 3), (1985, 7, 4), (1988, 1, 5), (1990, 1, 6),
        (1991, 1, 7), (1992, 7, 8), (1993, 7, 9), (1994, 7, 10), (1996, 1, 11), (1997, 7, 12),
        (1999, 1, 13), (2006, 1, 14), (2009, 1, 15), (2012, 7, 16), (2015, 7, 17),
        (2017, 1, 18),
    )
)  # fmt: skip
