"""Time scales and clocks: GPS time (week, time of week) from UTC with the leap seconds in
force; the log clock against GPS time, and every stamp of a stream moved onto GPS time."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

if TYPE_CHECKING:
    from .types import GnssData, LogStream

GPS_EPOCH_UNIX_S = 315964800  # 1980-01-06T00:00:00Z
WEEK_S = 604800
# Relative clock-rate error above which a log is solved on GPS time: far above crystal error
# (1e-4), far below the 8 % of the boards whose boot clock is broken.
CLOCK_CORRECT_MIN = 0.002

T = TypeVar("T")


@dataclass(frozen=True)
class LogClock:
    """The log clock against GPS time: ``t_gps = ref + (t_log - ref) * rate`` in seconds, the
    two clocks sharing the instant ``ref`` (the chosen IMU's first sample).

    A log clock that runs off GPS time would scale every integrated angle and velocity, so
    such a log is solved on GPS seconds and reported on the log clock.

    rate : GPS seconds per log-clock second; 1.0 where the log clock is used as it is.
    ref_us : the shared instant, log-clock microseconds.
    """

    rate: float = 1.0
    ref_us: int = 0

    @classmethod
    def of(cls, stream: LogStream, ref_us: int) -> LogClock:
        """The clock the reader measured (``meta["clock_rate_vs_gps"]``), used only where it is
        off by more than :data:`CLOCK_CORRECT_MIN`."""
        rate = float(stream.meta.get("clock_rate_vs_gps") or 1.0)
        if not math.isfinite(rate) or abs(rate - 1.0) < CLOCK_CORRECT_MIN:
            rate = 1.0
        return cls(rate, int(ref_us))

    @property
    def corrected(self) -> bool:
        """True where the solution is solved on GPS time, not on the log clock."""
        return self.rate != 1.0

    def to_gps(self, t_log: Any) -> Any:
        """Log-clock seconds to GPS seconds (same origin)."""
        r = self.ref_us * 1e-6
        return r + (t_log - r) * self.rate

    def to_log(self, t_gps: Any) -> Any:
        """GPS seconds (same origin) back to log-clock seconds."""
        r = self.ref_us * 1e-6
        return r + (t_gps - r) / self.rate

    def log_s(self, t: float) -> float:
        """A time of the solution (solve clock) as the outputs give it: on the log clock (to the
        microsecond, the log's resolution, where it is converted)."""
        return round(float(self.to_log(t)), 6) if self.corrected else float(t)

    def solve_s(self, time_us: int) -> float:
        """A log-clock stamp (us) on the clock the solution is solved on (s)."""
        t = float(time_us) * 1e-6
        return float(self.to_gps(t)) if self.corrected else t

    def rows_to_log(self, rows: list[tuple]) -> list[tuple]:
        """Rows whose first item is a time of the solution, with that time on the log clock."""
        if not self.corrected or not rows:
            return rows
        tl = self.to_log(np.array([r[0] for r in rows]))
        return [(float(x), *r[1:]) for x, r in zip(tl, rows, strict=True)]

    def stamps_to_gps(self, time_us: Any) -> Any:
        """Log-clock microsecond stamps (an int64 array or an int) on GPS time, rounded."""
        tu = np.asarray(time_us, np.float64)
        new = np.round(self.ref_us + (tu - self.ref_us) * self.rate).astype(np.int64)
        return new if isinstance(time_us, np.ndarray) else int(new)


def rescale_stamps(obj: T, clock: LogClock) -> T:
    """A copy of ``obj`` with every log-clock stamp on GPS time (:meth:`LogClock.stamps_to_gps`).

    ``obj`` is a :class:`~sinsnav.types.LogStream` (or any dataclass, or a tuple of them): every
    field whose name ends in ``_us`` (the series' ``time_us``, a gap's ``start_us`` and
    ``end_us``) is moved, in every dataclass reachable through the fields and tuples of fields,
    so a new series or a new stamp field is moved without being named here. Values in ``meta``
    dicts are not stamps by this rule and stay as they are. Returns ``obj`` itself where
    nothing changes (the clock is not corrected, or there is no stamp).
    """
    if not clock.corrected:
        return obj
    return _rescale(obj, clock)


def _rescale(obj: Any, clock: LogClock) -> Any:
    if isinstance(obj, tuple):
        new = tuple(_rescale(x, clock) for x in obj)
        return obj if all(a is b for a, b in zip(new, obj, strict=True)) else new
    if not dataclasses.is_dataclass(obj) or isinstance(obj, type):
        return obj
    changes: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if f.name.endswith("_us") and v is not None:
            changes[f.name] = clock.stamps_to_gps(v)
        elif isinstance(v, tuple) or dataclasses.is_dataclass(v):
            moved = _rescale(v, clock)
            if moved is not v:
                changes[f.name] = moved
    return dataclasses.replace(obj, **changes) if changes else obj


def gps_offset_s(gnss: GnssData, delay_s: float) -> float | None:
    """GPS seconds since the GPS epoch minus the clock of ``gnss.t`` (the median over the fixes
    that carry GPS week and time of week, each taken at its measurement instant, ``delay_s``
    before its stamp); None with fewer than two such fixes."""
    ok = (gnss.gps_week >= 0) & (gnss.gps_tow_ms >= 0) & gnss.has_fix
    if ok.sum() < 2:
        return None
    gps_s = gnss.gps_week[ok] * 604800.0 + gnss.gps_tow_ms[ok] * 1e-3
    return float(np.median(gps_s - (gnss.t[ok] - delay_s)))


def week_tow(gps_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(GPS week, time of week s) of GPS seconds since the GPS epoch."""
    week = np.floor(gps_s / 604800.0)
    return week.astype(np.int64), gps_s - week * 604800.0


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
