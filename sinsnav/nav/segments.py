"""Segments: the continuous stretches of IMU data a log is solved in, one at a time.

A recording gap splits the flight (:func:`split`); a stretch is solved over the span its GNSS
fixes cover, or skipped with a reason (:func:`plan`). :func:`solve` aligns a span, runs the
forward filter and the smoother over it and records the free-running attitude;
:func:`solve_all` does so for every span, carrying the biases across the gaps; given the
:class:`Solved` of a previous pass, it solves the same spans again, each started from that
pass's smoothed start (:func:`restart`: position, velocity, attitude, biases and their
covariance) instead of a new alignment.

The forward filter records its nominal state at the output rows (:func:`output_times`) and
at the camera triggers, which ride along as extra output times (:func:`merge_output_times`)
and are split off again after the run (:func:`split_outputs`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..config import ImuModel, SensorConfig
from ..errors import MissingDataError
from ..geo import earth
from ..time import LogClock
from ..types import FloatArray
from . import aiding as aid
from .align import Alignment, BiasCarry, align_segment
from .error_model import PHI_COLS, PHI_ROWS
from .filter import (
    FilterHistory,
    ForwardCov,
    ImuArrays,
    PackedCov,
    apply_correction,
    run_forward,
)
from .inputs import NavInputs
from .linalg import unpack_sym
from .smoother import rts_backward_into
from .states import BA, BG, N_STATES
from .strapdown import free_attitude_at

GAP_SPLIT_S = 0.5  # IMU gaps longer than this split the flight into separately solved segments
MIN_SEGMENT_S = 10.0
MIN_SEGMENT_FIXES = 5


@dataclass(frozen=True)
class Window:
    """A stretch of IMU samples s0..s1 (between recording gaps) and the span i0..i1 of it
    that is solved (from its first GNSS fix to one second after its last)."""

    s0: int
    s1: int
    i0: int
    i1: int


@dataclass(frozen=True)
class Skipped:
    """A stretch not solved: its start and end on the log clock (s) and why."""

    start_s: float
    end_s: float
    reason: str

    def as_dict(self) -> dict[str, Any]:
        return {"start_s": self.start_s, "end_s": self.end_s, "reason": self.reason}


def split(t: FloatArray) -> list[tuple[int, int]]:
    """(first, last) sample of each stretch between gaps longer than :data:`GAP_SPLIT_S` (and
    five median intervals)."""
    if t.size < 2:
        return [(0, t.size - 1)]
    d = np.diff(t)
    thr = max(GAP_SPLIT_S, 5.0 * float(np.median(d)))
    cuts = np.flatnonzero(d > thr)
    starts = np.concatenate([[0], cuts + 1])
    ends = np.concatenate([cuts, [t.size - 1]])
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def plan(t: FloatArray, fix_t: FloatArray, clock: LogClock) -> tuple[list[Window], list[Skipped]]:
    """The windows to solve and the stretches skipped, for IMU times ``t`` and GNSS fix
    instants ``fix_t`` (both on the solve clock; durations are measured on it)."""
    windows: list[Window] = []
    skipped: list[Skipped] = []
    for s0, s1 in split(t):
        ts0, ts1 = float(t[s0]), float(t[s1])

        def skip(reason: str, _a: float = ts0, _b: float = ts1) -> None:
            skipped.append(Skipped(clock.log_s(_a), clock.log_s(_b), reason))

        in_seg = (fix_t >= ts0) & (fix_t <= ts1)
        n_fix = int(in_seg.sum())
        if ts1 - ts0 < MIN_SEGMENT_S:
            skip(f"too short: {ts1 - ts0:.1f} s, needs at least {MIN_SEGMENT_S:g} s")
            continue
        if n_fix < MIN_SEGMENT_FIXES:
            skip(f"too few GNSS fixes: {n_fix}, needs at least {MIN_SEGMENT_FIXES}")
            continue
        i0 = int(np.searchsorted(t, float(fix_t[in_seg][0])))
        i1 = min(s1, int(np.searchsorted(t, float(fix_t[in_seg][-1]) + 1.0)))
        if t[i1] - t[i0] < MIN_SEGMENT_S:
            skip(
                f"GNSS covers too little of it: {t[i1] - t[i0]:.1f} s, needs at least "
                f"{MIN_SEGMENT_S:g} s"
            )
            continue
        windows.append(Window(s0, s1, i0, i1))
    return windows, skipped


def output_times(t0: float, t1: float, rate_hz: float, clock: LogClock) -> FloatArray:
    """The output rows inside [t0, t1] (solve clock): k / rate_hz on the log clock."""
    tl0, tl1 = clock.to_log(np.array([t0, t1]))
    k0 = math.ceil(tl0 * rate_hz - 1e-9)
    k1 = math.floor(tl1 * rate_hz + 1e-9)
    out_t: FloatArray = clock.to_gps(np.arange(k0, k1 + 1) / rate_hz)
    return out_t[(out_t >= t0) & (out_t <= t1)]


@dataclass
class EventRows:
    """The forward filter's record at one segment's trigger instants.

    index : (k,) positions in the stream's :class:`~sinsnav.types.CameraEvents`.
    t : (k,) s, on the clock the solution is solved on.  nav : (k, 10) forward nominal.
    epoch, alpha : (k,) the filter epoch whose interval holds the instant, and the fraction.
    q_free : (k, 4) the free-running attitude (for the attitude-error signals).
    """

    index: np.ndarray
    t: np.ndarray
    nav: np.ndarray
    epoch: np.ndarray
    alpha: np.ndarray
    q_free: np.ndarray


def merge_output_times(
    out_t: np.ndarray, trig_t: np.ndarray, t0: float, t1: float
) -> tuple[np.ndarray, np.ndarray]:
    """The output times with the triggers inside [t0, t1] merged in, sorted (stable: an
    output row and a trigger at the same instant both stay), and for each merged row the
    trigger's position in the events (-1 for a regular output row; without a trigger
    inside, the output times as they are and a read-only -1 for every row, no array of them:
    4 h at 50 Hz, 6 MB held through the filter)."""
    idx = np.flatnonzero((trig_t >= t0) & (trig_t <= t1))
    if not idx.size:
        return out_t, np.broadcast_to(np.int64(-1), out_t.shape)
    merged = np.concatenate([out_t, trig_t[idx]])
    src = np.concatenate([np.full(out_t.size, -1, np.int64), idx.astype(np.int64)])
    order = np.argsort(merged, kind="stable")
    return merged[order], src[order]


def split_outputs(
    hist: FilterHistory, q_free: np.ndarray, src: np.ndarray
) -> tuple[FilterHistory, np.ndarray, EventRows | None]:
    """Undo :func:`merge_output_times` on a forward history: (the history with only the
    regular output rows, their q_free, the :class:`EventRows` or None)."""
    m = src >= 0
    if not m.any():
        return hist, q_free, None
    rows = EventRows(
        src[m], hist.out_t[m], hist.out_nav[m], hist.out_epoch[m], hist.out_alpha[m], q_free[m]
    )
    keep = ~m
    hist = dataclasses.replace(
        hist,
        out_t=hist.out_t[keep],
        out_nav=hist.out_nav[keep],
        out_epoch=hist.out_epoch[keep],
        out_alpha=hist.out_alpha[keep],
    )
    return hist, q_free[keep], rows


@dataclass
class SegmentSolution:
    """Everything solved for one window: its alignment and sources, the forward history
    (output rows only), the smoothed errors ``xs`` (E, 15) and covariances ``ps`` (packed)
    at the filter epochs, the free-running attitude ``q_free`` (K, 4) at the output rows, the
    forward record at the window's camera triggers, and the seconds spent per stage."""

    window: Window
    alignment: Alignment
    sources: list[Any]
    hist: FilterHistory
    xs: np.ndarray
    ps: PackedCov
    q_free: np.ndarray
    cam: EventRows | None = None
    seconds: dict[str, float] = field(default_factory=dict)
    # what the output rows need of ps, once ps is let go (see without_smoothed_cov)
    ps_rows: ForwardCov | None = None

    def smoothed_cov(self) -> ForwardCov:
        """The diagonals and attitude blocks of the smoothed covariances (the output rows')."""
        return self.ps_rows if self.ps_rows is not None else ForwardCov.both(self.ps)

    def without_smoothed_cov(self) -> SegmentSolution:
        """This segment for composing its rows only: ``ps`` emptied to no epoch, what the
        rows need of it kept (``ps_rows``; 4 h at 400 Hz: 83 -> 17 MB). It cannot start
        another pass or another segment then (:func:`restart`, :meth:`carry`)."""
        ps = PackedCov(self.ps.packed[:0].copy(), self.ps.first)
        return dataclasses.replace(self, ps=ps, ps_rows=self.smoothed_cov())

    def carry(self) -> BiasCarry:
        """The smoothed biases at the end, for the next segment across a recording gap."""
        h, xs = self.hist, self.xs
        return (
            float(h.epoch_t[-1]),
            h.ba[-1] + xs[-1, BA],
            h.bg[-1] + xs[-1, BG],
            self.ps.full(-1)[9:15, 9:15].copy(),
        )


NAV_RATE_BLOCK = 65536  # IMU samples per block of the free-running attitude's rates


def _nav_rate(ts: np.ndarray, hist: FilterHistory) -> np.ndarray:
    """The navigation frame's rate (Earth rate + transport rate, NED) at the times ``ts``."""
    et = hist.epoch_t
    lat = np.interp(ts, et, hist.nav[:, 0])
    h = np.interp(ts, et, hist.nav[:, 2])
    vel = np.stack([np.interp(ts, et, hist.nav[:, 3 + k]) for k in range(3)], -1)
    w: np.ndarray = earth.earth_rate_n(lat) + earth.transport_rate_n(lat, h, vel)
    return w


def free_attitude(
    imu: ImuArrays, i0: int, i1: int, q0: np.ndarray, hist: FilterHistory, out_t: np.ndarray
) -> np.ndarray:
    """The free-running attitude (:func:`~sinsnav.nav.strapdown.free_attitude_at`) from q0
    at sample i0 to i1, at the output times (K, 4), with the navigation frame's rate taken
    from the forward history a block of :data:`NAV_RATE_BLOCK` samples at a time (the rates
    of every sample at once: 4 h at 400 Hz, 138 MB)."""
    t = imu.t
    out, q, k = np.empty((out_t.size, 4)), np.array(q0, dtype=float), 0
    prev = np.zeros((0, 3))
    for a in range(i0, i1 + 1, NAV_RATE_BLOCK):
        w = _nav_rate(t[a : min(i1 + 1, a + NAV_RATE_BLOCK)], hist)
        # each span after the first starts at the last one's end: its rate leads the block's
        s0 = a - prev.shape[0]
        w_in = np.concatenate([prev, w]) if prev.size else w
        k = free_attitude_at(
            t, imu.gyro, imu.average, s0, a + w.shape[0] - 1, q, w_in, out_t, out, k
        )
        prev = w[-1:]
    out[k:] = q
    return out


def solve(
    window: Window,
    alignment: Alignment,
    sources: list[Any],
    imu: ImuArrays,
    imu_model: ImuModel,
    rate_hz: float,
    clock: LogClock,
    cam_t: FloatArray,
    filter_dt: float,
    source_path: str = "",
    progress: Callable[[float], None] | None = None,
    hold: np.ndarray | None = None,
    smooth: bool = True,
) -> SegmentSolution:
    """Forward filter and smoother over a window, with output rows at ``rate_hz`` on the log
    clock and the camera triggers ``cam_t`` (solve clock) recorded exactly. hold : (N,) the
    samples at rest on the ground (F at a fixed attitude there), or None. ``smooth`` False:
    the forward filter only (for its innovations; ``xs`` zero, ``ps`` the forward
    covariance, no free-running attitude)."""
    t = imu.t
    i0, i1 = window.i0, window.i1
    out_t = output_times(t[i0], t[i1], rate_hz, clock)
    # The triggers ride along as extra output times, so that the strapdown kernel records the
    # nominal at each exact trigger instant (full IMU rate); cam_src >= 0 marks them.
    out_t, cam_src = merge_output_times(out_t, cam_t, t[i0], t[i1])
    tf = time.perf_counter()
    hist = run_forward(
        imu,
        i0,
        i1,
        alignment.nav0,
        alignment.p0,
        alignment.ba0,
        alignment.bg0,
        imu_model,
        sources,
        out_t,
        filter_dt,
        source_path,
        progress,
        hold,
    )
    ts = time.perf_counter()
    if not smooth:
        xs, ps = np.zeros((hist.epoch_t.size, hist.dx.shape[1])), PackedCov.of(hist.p_post)
        hist = hist.without_smoother_terms()
        hist, q_free, cam_rows = split_outputs(hist, np.zeros((out_t.size, 4)), cam_src)
        seconds = {"forward": ts - tf, "smooth": 0.0}
        return SegmentSolution(window, alignment, sources, hist, xs, ps, q_free, cam_rows, seconds)
    # the forward rows' covariance parts: the posterior's first, as the smoother overwrites
    # p_post with ps; the prior's after it (4 h at 400 Hz: 17 MB less held through the pass)
    post = PackedCov.of(hist.p_post)
    post_parts = post.parts()
    pre = PackedCov.of(hist.p_prior)
    xs, packed = rts_backward_into(
        hist.phi, PHI_ROWS, PHI_COLS, pre.packed, post.packed, post.first, hist.dx, post.packed
    )
    # the transitions (4 h at 400 Hz: 73 MB) go before the priors' parts are taken, the
    # priors (83 MB) after, both before the free-running attitude
    hist = dataclasses.replace(hist, phi=hist.phi[:0].copy())
    fwd_cov = ForwardCov(*post_parts, *pre.parts())
    del pre
    # epoch 0's smoothed covariance is symmetric (made so), unless it is the only epoch
    first = post.first if len(post) == 1 else unpack_sym(packed[0], N_STATES)
    ps = PackedCov(packed, first)
    hist = dataclasses.replace(hist, p_post=ps, fwd_cov=fwd_cov).without_smoother_terms()
    # free-running attitude (no corrections, raw gyro) for the attitude-error signals
    q_free = free_attitude(imu, i0, i1, alignment.nav0[6:10], hist, out_t)
    seconds = {"forward": ts - tf, "smooth": time.perf_counter() - ts}
    hist, q_free, cam_rows = split_outputs(hist, q_free, cam_src)
    return SegmentSolution(window, alignment, sources, hist, xs, ps, q_free, cam_rows, seconds)


# A smoothed bias this many times its configured stationary sd (Gauss-Markov sd and turn-on
# together) is not an estimate but a model failure (the prior gives it odds below 1e-6).
MODEL_FAILURE_SIGMAS = 5.0
_BIAS_STATES = (("bax", "bay", "baz"), ("bgx", "bgy", "bgz"))


def model_failures(
    segments: list[SegmentSolution], imu_model: ImuModel, clock: LogClock
) -> list[dict[str, Any]]:
    """The bias states whose smoothed estimate leaves its configured bound (the stationary
    sd times :data:`MODEL_FAILURE_SIGMAS`), one entry per segment and state at its largest
    excursion: state, value, bound, unit, time (log clock), segment."""
    out: list[dict[str, Any]] = []
    ba_sd = math.hypot(imu_model.accel_bias_sd_mg, imu_model.accel_turn_on_sd_mg)
    bg_sd = math.hypot(imu_model.gyro_bias_sd_deg_h, imu_model.gyro_turn_on_sd_deg_h)
    for k, sg in enumerate(segments):
        h, xs = sg.hist, sg.xs
        est = ((h.ba + xs[:, BA]) / 9.80665e-3, np.degrees(h.bg + xs[:, BG]) * 3600.0)
        for names, val, sd, unit in zip(
            _BIAS_STATES, est, (ba_sd, bg_sd), ("mg", "deg/h"), strict=True
        ):
            bound = MODEL_FAILURE_SIGMAS * sd
            for c, name in enumerate(names):
                j = int(np.argmax(np.abs(val[:, c])))
                if abs(val[j, c]) > bound:
                    out.append(
                        {
                            "state": name,
                            "value": round(float(val[j, c]), 3),
                            "bound": round(bound, 3),
                            "unit": unit,
                            "time_s": clock.log_s(float(h.epoch_t[j])),
                            "segment": k,
                        }
                    )
    return out


@dataclass
class Solved:
    """Every window solved, the stretches skipped, and the alignments' notes."""

    segments: list[SegmentSolution]
    skipped: list[Skipped]
    notes: list[str]

    def seconds(self) -> dict[str, float]:
        """The seconds spent forward and smoothing, summed over the windows."""
        return {
            k: sum(sg.seconds.get(k, 0.0) for sg in self.segments) for k in ("forward", "smooth")
        }


# The smoothed start covariance holds the information of every measurement of the pass;
# starting the next pass from it counts them twice: pooled over 5 seeds of paper and mems,
# yaw was inside 3 sd in only 95.6 % of epochs (tests/nav/test_estimator.py wants 98 %).
# Hence the alignment's covariance, with the smoothed state where the pass observed it: a
# state whose smoothed variance at the start fell below this fraction of the alignment's.
# One it did not observe (the heading of a hover) keeps the alignment's value: moved by
# weak information and counted again, the Ascend hover's yaw went from 2.4 to 8.1 deg off
# the onboard estimate.
RESTART_OBSERVED_VAR_RATIO = 0.25


def restart(sg: SegmentSolution) -> Alignment:
    """A segment's alignment for another pass: its start state corrected by the smoothed
    error at its first epoch, in the states the pass observed (see
    :data:`RESTART_OBSERVED_VAR_RATIO`); the covariance stays the alignment's."""
    h, al = sg.hist, sg.alignment
    nav, ba, bg = h.nav[0].copy(), h.ba[0].copy(), h.bg[0].copy()
    observed = np.diag(sg.ps.full(0)) < RESTART_OBSERVED_VAR_RATIO * np.diag(al.p0)
    apply_correction(nav, ba, bg, np.where(observed, sg.xs[0], 0.0))
    return dataclasses.replace(al, nav0=nav, p0=al.p0.copy(), ba0=ba, bg0=bg)


def _first_seconds(windows: list[Window], t: FloatArray, span_s: float) -> list[Window]:
    """The windows cut to their first ``span_s`` seconds in all (at least one window, cut
    no shorter than :data:`MIN_SEGMENT_S`)."""
    out: list[Window] = []
    left = span_s
    for w in windows:
        if out and left < MIN_SEGMENT_S:
            break
        i1 = min(w.i1, int(np.searchsorted(t, t[w.i0] + max(left, MIN_SEGMENT_S))))
        out.append(Window(w.s0, min(w.s1, i1), w.i0, i1))
        left -= float(t[i1] - t[w.i0])
    return out


def solve_all(
    inp: NavInputs,
    cfg: SensorConfig,
    filter_dt: float = 0.2,
    progress: Callable[[str, float], None] | None = None,
    start: Solved | None = None,
    smooth: bool = True,
    from_smoothed: bool = True,
    span_s: float | None = None,
) -> Solved:
    """Each window of the log aligned, filtered forward and smoothed, the biases carried
    across recording gaps; with ``start`` (a previous pass), its windows again, each from
    its smoothed start (:func:`restart`), or with ``from_smoothed`` False from its alignment
    as there. ``smooth`` False: forward only (see :func:`solve`). ``span_s``: only the first
    this many seconds of solved log, the windows cut there (runs that learn from a part of
    the log). Raises MissingDataError where no window can be solved."""
    t = inp.imu.t
    if start is None:
        windows, skipped = plan(t, inp.aiding.position.times, inp.clock)
        if span_s is not None:
            windows = _first_seconds(windows, t, span_s)
        notes: list[str] = []
    else:
        windows = [sg.window for sg in start.segments]
        skipped, notes = start.skipped, list(start.notes)
    solved: list[SegmentSolution] = []
    for k, w in enumerate(windows):
        if start is None:
            carry = solved[-1].carry() if solved else None
            al = align_segment(
                inp.imu,
                inp.imu_rate_hz,
                w.i0,
                w.i1,
                inp.rest,
                inp.aiding,
                inp.stream.attitude_ref,
                inp.heading_resets,
                inp.stream.mags,
                cfg.imu,
                filter_dt,
                carry,
            )
            notes += al.notes
        else:
            al = restart(start.segments[k]) if from_smoothed else start.segments[k].alignment
        zupt = aid.ground_zupt(t, inp.rest, w.i0, w.i1, inp.aiding.has_velocity)
        zr = aid.ground_zero_rate(t, inp.imu.gyro, inp.rest, w.i0, w.i1, cfg.imu.gyro_psd)
        sources = inp.aiding.sources() + [s for s in (zupt, zr) if s is not None]
        hold = aid.ground_rest(t, inp.rest, w.i0, w.i1)

        def prog(f: float, _w: Window = w) -> None:
            if progress:
                progress("forward", (_w.s0 + f * (_w.i1 - _w.i0)) / max(t.size, 1))

        solved.append(
            solve(
                w,
                al,
                sources,
                inp.imu,
                cfg.imu,
                inp.rate_hz,
                inp.clock,
                inp.cam_t,
                filter_dt,
                inp.log.source,
                prog,
                hold,
                smooth,
            )
        )
    if not solved:
        reasons = (
            "; ".join(f"{s.start_s:.1f}-{s.end_s:.1f} s: {s.reason}" for s in skipped) or "no data"
        )
        raise MissingDataError(f"nothing to process ({reasons})", inp.log.source)
    return Solved(solved, skipped, notes)
