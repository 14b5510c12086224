"""Which IMU of a multi-IMU log to navigate with.

Each instance is scored on what can be seen without trusting it:

- **saturation in the data itself**: samples on a full-scale plateau (gyro 1000-4000 deg/s,
  accelerometer 8-32 g: the extreme of an axis within :data:`FS_MARGIN` of a standard range,
  reached more than once)
  and stuck samples (all three axes of gyro or accelerometer repeating exactly for
  :data:`STUCK_RUN` samples or more). A log's counters only count what the driver noticed
  (a 35 rad/s gyro plateau with a clipping count of 0 is in the issue).
- **the log's counters** where the reader provides them (``stream.meta["imu_counters"]``:
  ArduPilot's ``EG``/``EA`` error counts and ``VIBE`` clipping events).
- **agreement between instances**: after time alignment (means over :data:`AGREE_BIN_S`
  bins on the log clock, so that vibration and the instances' different filtering cancel),
  the RMS of the gyro and accelerometer differences to each other instance. With two
  instances this cannot say which one is wrong and is reported only; with three or more an
  instance that disagrees with all others (:data:`OUTLIER_FACTOR` times the others' median)
  is an outlier.
- **coverage**: an instance with under half the best sample rate, or under 90 % of the
  longest time span, is kept only as a fallback (PX4's 2 Hz ``vehicle_imu`` beside
  ``sensor_combined``).

The choice: among the usable instances, the fewest faults (saturated and stuck samples plus
logged clipping and error events), then not an outlier, then the log's own order (the reader's
default first). ``--imu N`` overrides it; the scores are still reported.

The innovation statistics of a quick forward run are not used yet: the data-only scores are
cheap (a few ms) and decide the cases seen so far.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..types import ImuData, LogStream

G = 9.80665
#: the full scales flight controllers configure their gyros (rad/s) and accelerometers
#: (m/s^2) to (ArduPilot and PX4 drivers: 2000 deg/s, 16 g; some 1000 deg/s, 8 g or 24-32 g).
#: Smaller ranges are not listed: ordinary flight reaches 250 deg/s and 4 g, and the logs
#: here show no plateau there.
GYRO_FS = tuple(np.radians([1000.0, 2000.0, 4000.0]).tolist())
ACCEL_FS = tuple(G * g for g in (8.0, 16.0, 24.0, 32.0))
#: a sample within this fraction of a full scale is taken as at it (logged values are
#: filtered: a clipped sensor logs a plateau slightly under its range)
FS_MARGIN = 0.03
#: a plateau: at least PLATEAU_N samples within PLATEAU_TOL of the axis' extreme
PLATEAU_N = 2
PLATEAU_TOL = 0.005
#: this many identical consecutive 3-axis samples are a stuck sensor
STUCK_RUN = 5
#: saturated samples are widened by this much on each side in the stretches (the filtered
#: output is wrong around a clip too)
SAT_PAD_S = 0.1
AGREE_BIN_S = 0.5
OUTLIER_FACTOR = 3.0


@dataclass
class ImuScore:
    """The scores of one instance (counts are samples or logged events)."""

    instance: int
    name: str
    rate_hz: float
    span_s: float
    gyro_at_range: int
    accel_at_range: int
    gyro_fs: float | None  # the full scale reached (rad/s), or None
    accel_fs: float | None  # (m/s^2)
    stuck: int
    counters: dict[str, int]
    agree_gyro_rad_s: float | None  # median over other instances of the binned RMS difference
    agree_accel_m_s2: float | None
    usable: bool = True
    outlier: bool = False
    mask: np.ndarray = field(default_factory=lambda: np.zeros(0, bool), repr=False)

    @property
    def faults(self) -> int:
        return self.gyro_at_range + self.accel_at_range + self.stuck + sum(self.counters.values())

    def problems(self) -> list[str]:
        out = []
        if self.gyro_at_range:
            out.append(
                f"{self.gyro_at_range} gyro samples at its "
                f"{np.degrees(self.gyro_fs or 0.0):.0f} deg/s range"
            )
        if self.accel_at_range:
            out.append(
                f"{self.accel_at_range} accelerometer samples at its "
                f"{(self.accel_fs or 0.0) / G:.0f} g range"
            )
        if self.stuck:
            out.append(f"{self.stuck} stuck samples")
        for k, v in self.counters.items():
            if v:
                out.append(f"{v} logged {k.replace('_', ' ')}")
        if self.outlier:
            out.append("disagrees with the other instances")
        if not self.usable:
            out.append(f"only {self.rate_hz:.1f} Hz over {self.span_s:.0f} s")
        return out

    def to_dict(self) -> dict[str, Any]:
        def r(v: Any, n: int) -> float | None:
            return None if v is None else round(float(v), n)

        return {
            "instance": self.instance,
            "name": self.name,
            "rate_hz": r(self.rate_hz, 3),
            "span_s": r(self.span_s, 3),
            "gyro_at_range": self.gyro_at_range,
            "gyro_range_deg_s": r(None if self.gyro_fs is None else np.degrees(self.gyro_fs), 1),
            "accel_at_range": self.accel_at_range,
            "accel_range_g": r(None if self.accel_fs is None else self.accel_fs / G, 1),
            "stuck": self.stuck,
            "counters": dict(self.counters),
            "agreement_gyro_rad_s": r(self.agree_gyro_rad_s, 5),
            "agreement_accel_m_s2": r(self.agree_accel_m_s2, 4),
            "usable": self.usable,
            "outlier": self.outlier,
            "faults": self.faults,
            "problems": self.problems(),
        }


@dataclass
class ImuChoice:
    """The instance to use, why, every instance's scores, and the chosen one's saturation
    stretches (log clock, s) and per-sample mask (aligned with its ``time_us``)."""

    instance: int
    reason: str
    by: str  # "option", "score", "only"
    scores: list[ImuScore]

    @property
    def chosen(self) -> ImuScore:
        return next(s for s in self.scores if s.instance == self.instance)

    def stretches(self, imu: ImuData) -> list[list[float]]:
        return mask_stretches(imu.time_us, self.chosen.mask)

    def saturation_ranges(self) -> np.ndarray | None:
        """(N, 2) per sample of the chosen instance: the gyro (rad/s) and accelerometer
        (m/s^2) range where the sample is in a saturation stretch, 0 elsewhere (the filter
        widens its process noise there, :func:`sinsnav.nav.filter.saturation_noise`); None
        without any. A range not reached (a stretch of stuck samples, or only the other
        sensor clipped) is taken as the common one (2000 deg/s, 16 g)."""
        s = self.chosen
        if not s.mask.any():
            return None
        out = np.zeros((s.mask.size, 2))
        out[s.mask, 0] = s.gyro_fs if s.gyro_fs is not None else GYRO_FS[1]
        out[s.mask, 1] = s.accel_fs if s.accel_fs is not None else ACCEL_FS[1]
        return out

    def to_dict(self, imu: ImuData) -> dict[str, Any]:
        st = self.stretches(imu)
        return {
            "instance": self.instance,
            "by": self.by,
            "reason": self.reason,
            "scores": [s.to_dict() for s in self.scores],
            "saturation_stretches_s": st,
            "saturation_s": round(sum(b - a for a, b in st), 3),
        }


def _at_range(x: np.ndarray, scales: tuple[float, ...]) -> tuple[np.ndarray, float | None]:
    """Per sample: any axis on a full-scale plateau. An axis (each sign apart) is clipped where
    its extreme is within FS_MARGIN of a standard range (either side) and repeats (PLATEAU_N
    samples within PLATEAU_TOL of it): a peak that merely comes near a range is a fast
    manoeuvre."""
    out = np.zeros(x.shape[0], bool)
    hit: float | None = None
    for v in (x, -x):
        for ax in range(x.shape[1]):
            col = v[:, ax]
            peak = float(col.max()) if col.size else 0.0
            # at a range, not beyond it (beyond: a sensor of a larger range)
            reached = [fs for fs in scales if abs(peak - fs) <= FS_MARGIN * fs]
            if not reached:
                continue
            if int(np.sum(col >= peak * (1.0 - PLATEAU_TOL))) < PLATEAU_N:
                continue
            fs = reached[0]
            out |= col >= (1.0 - FS_MARGIN) * fs
            hit = fs if hit is None else max(hit, fs)
    return out, hit


def _stuck(x: np.ndarray) -> np.ndarray:
    """Samples in runs of at least STUCK_RUN identical 3-axis values."""
    n = x.shape[0]
    out = np.zeros(n, bool)
    if n < STUCK_RUN:
        return out
    same = np.concatenate([[False], (np.diff(x, axis=0) == 0.0).all(axis=1)])
    # run starts where same goes False; run length of identical values
    start = np.flatnonzero(~same)
    ends = np.append(start[1:], n)
    for a, b in zip(start[ends - start >= STUCK_RUN], ends[ends - start >= STUCK_RUN], strict=True):
        out[a:b] = True
    return out


def _pad(time_us: np.ndarray, m: np.ndarray, pad_s: float) -> np.ndarray:
    if not m.any():
        return m
    t = time_us.astype(np.float64) * 1e-6
    ts = t[m]
    j = np.searchsorted(ts, t)
    lo = np.abs(t - ts[np.clip(j - 1, 0, ts.size - 1)])
    hi = np.abs(ts[np.clip(j, 0, ts.size - 1)] - t)
    return np.minimum(lo, hi) <= pad_s


def mask_stretches(time_us: np.ndarray, m: np.ndarray) -> list[list[float]]:
    """[start, end] (log clock, s) of each run of True in a per-sample mask."""
    if m.size == 0 or not m.any():
        return []
    d = np.diff(np.concatenate([[0], m.astype(np.int8), [0]]))
    a, b = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
    t = time_us * 1e-6
    return [[round(float(t[i]), 3), round(float(t[j]), 3)] for i, j in zip(a, b, strict=True)]


def _bins(imu: ImuData, t0: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bin index -> mean gyro and accel over AGREE_BIN_S bins (bins with samples only)."""
    k = np.floor((imu.time_us * 1e-6 - t0) / AGREE_BIN_S).astype(np.int64)
    uk, inv, cnt = np.unique(k, return_inverse=True, return_counts=True)
    g = np.stack([np.bincount(inv, imu.gyro[:, i]) for i in range(3)], axis=1) / cnt[:, None]
    a = np.stack([np.bincount(inv, imu.accel[:, i]) for i in range(3)], axis=1) / cnt[:, None]
    return uk, g, a


def _agreement(a: ImuData, b: ImuData, t0: float) -> tuple[float | None, float | None]:
    ka, ga, aa = _bins(a, t0)
    kb, gb, ab = _bins(b, t0)
    common, ia, ib = np.intersect1d(ka, kb, return_indices=True)
    if common.size < 4:
        return None, None
    rg = float(np.sqrt(np.mean(np.sum((ga[ia] - gb[ib]) ** 2, axis=1))))
    ra = float(np.sqrt(np.mean(np.sum((aa[ia] - ab[ib]) ** 2, axis=1))))
    return rg, ra


def score(stream: LogStream) -> list[ImuScore]:
    """Scores of every IMU instance of the stream, in the stream's order."""
    counters_all = (stream.meta or {}).get("imu_counters") or {}
    imus = stream.imus
    t0 = min(float(i.time_us[0]) * 1e-6 for i in imus if len(i)) if imus else 0.0
    out = []
    for imu in imus:
        n = len(imu)
        g_m, g_fs = _at_range(imu.gyro, GYRO_FS)
        a_m, a_fs = _at_range(imu.accel, ACCEL_FS)
        st = _stuck(imu.gyro) | _stuck(imu.accel)
        mask = _pad(imu.time_us, g_m | a_m | st, SAT_PAD_S)
        c = counters_all.get(imu.instance, counters_all.get(str(imu.instance), {}))
        span = float(imu.time_us[-1] - imu.time_us[0]) * 1e-6 if n > 1 else 0.0
        rate = imu.rate_hz if n > 1 else 0.0
        out.append(
            ImuScore(
                imu.instance,
                imu.name,
                float(rate),
                span,
                int(g_m.sum()),
                int(a_m.sum()),
                g_fs,
                a_fs,
                int(st.sum()),
                {k: int(v) for k, v in c.items()},
                None,
                None,
                mask=mask,
            )
        )
    best_rate = max((s.rate_hz for s in out if np.isfinite(s.rate_hz)), default=0.0)
    best_span = max((s.span_s for s in out), default=0.0)
    for s in out:
        s.usable = bool(
            np.isfinite(s.rate_hz) and s.rate_hz >= 0.5 * best_rate and s.span_s >= 0.9 * best_span
        )
    if len(imus) > 1:
        pair: dict[tuple[int, int], tuple[float | None, float | None]] = {}
        for i in range(len(imus)):
            for j in range(i + 1, len(imus)):
                pair[i, j] = pair[j, i] = _agreement(imus[i], imus[j], t0)
        for i, s in enumerate(out):
            gs = [g for j in range(len(imus)) if j != i and (g := pair[i, j][0]) is not None]
            acs = [a for j in range(len(imus)) if j != i and (a := pair[i, j][1]) is not None]
            s.agree_gyro_rad_s = float(np.median(gs)) if gs else None
            s.agree_accel_m_s2 = float(np.median(acs)) if acs else None
        if sum(s.usable for s in out) >= 3:
            for s in out:
                others = [o for o in out if o is not s and o.usable]
                if not s.usable:
                    continue
                for attr in ("agree_gyro_rad_s", "agree_accel_m_s2"):
                    v = getattr(s, attr)
                    ref = [getattr(o, attr) for o in others if getattr(o, attr) is not None]
                    if v is not None and ref and v > OUTLIER_FACTOR * float(np.median(ref)):
                        s.outlier = True
    return out


# The scores of the streams scored and still alive: process_file chooses twice over the same
# stream (the sensor model learns from the chosen IMU, then the pipeline solves with it), and
# scoring passes over every sample of every instance (an hour at 400 Hz: about 0.3 s).
_SCORED: weakref.WeakKeyDictionary[LogStream, list[ImuScore]] = weakref.WeakKeyDictionary()


def _scores(stream: LogStream) -> list[ImuScore]:
    """:func:`score` of ``stream``, once per stream object (streams are frozen)."""
    if stream not in _SCORED:
        _SCORED[stream] = score(stream)
    return list(_SCORED[stream])


def choose(stream: LogStream, instance: int | None = None) -> ImuChoice:
    """The IMU to navigate with: ``instance`` if given (``--imu N``; an instance the log lacks
    raises MissingDataError naming those it has), else the best scored (module docstring)."""
    if instance is not None:
        stream.imu(instance)  # the error names the instances the log has
    else:
        stream.imu()  # no IMU at all: MissingDataError
    scores = _scores(stream)
    if instance is not None:
        return ImuChoice(
            instance,
            f"IMU instance {instance} chosen on the command line (--imu)",
            "option",
            scores,
        )
    if len(scores) == 1:
        s = scores[0]
        why = "the only IMU in the log"
        if s.problems():
            why += " (" + "; ".join(s.problems()) + ")"
        return ImuChoice(s.instance, why, "only", scores)
    order = {s.instance: i for i, s in enumerate(scores)}
    ranked = sorted(scores, key=lambda s: (not s.usable, s.faults, s.outlier, order[s.instance]))
    best, default = ranked[0], scores[0]
    if best is default:
        probs = [f"{o.name}: " + "; ".join(o.problems()) for o in scores[1:] if o.problems()]
        why = (
            f"{best.name} (the log's first IMU): no saturation, stuck samples or logged faults"
            if not best.problems()
            else f"{best.name} (the log's first IMU), the fewest faults: "
            + "; ".join(best.problems())
        )
        if probs:
            why += "; the others: " + "; ".join(probs)
        elif best.faults == 0:
            why += " (nor the others: the log's order kept)"
    else:
        why = (
            f"{best.name} instead of the log's first IMU {default.name}, which has "
            + ("; ".join(default.problems()) or "more faults")
            + (
                f"; {best.name} has " + "; ".join(best.problems())
                if best.problems()
                else f"; {best.name} has none"
            )
        )
    return ImuChoice(best.instance, why, "score", scores)
