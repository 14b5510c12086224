"""Time-correlated GNSS position errors: how long the receiver's position errors stay, learned
from the filter's own innovations, and the position fixes thinned to about one per that time
where that is safe.

A receiver's position error is mostly slow (multipath, atmosphere, the satellites in view:
tens of seconds), while the filter models it as white. Fed every fix as independent, the
filter averages away a slow error that does not average: its position, velocity and attitude
are more confident than they are (the simulated ``gnss-correlated`` flight, 0.5 m white plus
1.4 m Gauss-Markov over 120 s: the true position error inside 1 sd in 6 % of epochs, the
velocity in 37 %).

The treatment is the standard approximation, not error states: the integrated
autocorrelation of the accepted normalised position innovations of the first run
(:func:`integrated_autocorr`, in fixes; 1 for a white sequence) says how many consecutive
fixes carry one fix's worth of independent information; the position fixes are thinned to
one per that many (:func:`thin`), in forward runs from the same alignment until the thinned
sequence's innovations are white (under :data:`WHITE_IAC`), at most :data:`CORR_RUNS` runs,
the interval bounded to :data:`INTERVAL_MAX_S`. Thinning keeps each kept fix's noise as the
receiver (or the learned scale) says, so the innovations stay consistent with their
predicted sd, and the gate and the re-anchoring see each fix with its own sd (inflating the
sd instead widens the gate by the same factor and lets glitches through; it also measured
worse on the simulated flight: NIS 0.12, position inside 1 sd 23 % against 28 %).

Thinning drops the fixes' short-term information, so it is done only where something white
holds the velocity between the kept fixes: the receiver's velocities, where their own
innovations are white (:func:`velocity_holder`), and only where the position innovations are
not far smaller than predicted (:func:`pessimistic`: then their correlation is the filter's
lag). A log whose innovations are white, or that fails either condition, keeps every fix and
its first run is its solution: it loses nothing. ``summary.json`` reports what was found
either way (``gnss_correlation``).

Why not error states (a Gauss-Markov position error per axis, the textbook treatment): the
15-state model is what the compiled filter, the smoother, the network's inputs and the
paper's mapping are written for.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config import SensorConfig
from . import gnss_noise
from .filter import InnovationColumns
from .inputs import NavInputs
from .measurements import GnssPosition
from .segments import Solved, solve_all

WHITE_IAC = 2.0  # innovations whose integrated autocorrelation is under this: white
PESSIMISTIC_NIS = 0.3  # position innovations' NIS rms under this: R far too large (see below)
INTERVAL_MAX_S = 30.0  # fixes are kept at least this often
CORR_RUNS = 3  # forward runs at most, the first (on every fix) included
MIN_INNOVATIONS = 50  # fewer accepted innovations of a component: not estimated
MAX_LAG_FRACTION = 0.25  # of the sequence: the longest lag summed
COMPONENTS = ("pn", "pe", "pd")
VEL_COMPONENTS = ("vn", "ve", "vd")


def integrated_autocorr(seqs: list[np.ndarray]) -> float | None:
    """The integrated autocorrelation time, in samples, of one or more sequences of the same
    process (each its mean removed, their autocovariances pooled): ``1 + 2 sum rho_k``, summed
    with Geyer's initial positive sequence (pairs ``rho_2m + rho_2m+1`` while positive, and no
    further than :data:`MAX_LAG_FRACTION` of the longest sequence). 1 for white noise; None
    for fewer than :data:`MIN_INNOVATIONS` samples."""
    seqs = [np.asarray(s, float) for s in seqs if np.asarray(s).size >= 4]
    n = sum(s.size for s in seqs)
    if n < MIN_INNOVATIONS:
        return None
    max_lag = max(2, int(MAX_LAG_FRACTION * max(s.size for s in seqs)))
    acov = np.zeros(max_lag + 1)
    for s in seqs:
        x = s - s.mean()
        m = 1 << int(np.ceil(np.log2(2 * x.size)))
        f = np.fft.rfft(x, m)
        c = np.fft.irfft(f * np.conj(f), m)[: min(max_lag + 1, x.size)]
        acov[: c.size] += c
    if acov[0] <= 0:
        return None
    rho = acov / acov[0]
    tau = -1.0
    for m in range(0, max_lag - 1, 2):
        pair = rho[m] + rho[m + 1]
        if pair <= 0:
            break
        tau += 2.0 * pair
    return float(max(tau, 1.0))


def innovation_iac(
    solved: Solved, source: str = "gnss_pos", comps: tuple[str, ...] = COMPONENTS
) -> dict[str, float | None]:
    """Per component of ``source``: the integrated autocorrelation (in events) of the
    accepted normalised innovations of a run, each segment a sequence."""
    cols = [InnovationColumns.of(sg.hist.innovations) for sg in solved.segments]
    out: dict[str, float | None] = {}
    for c in comps:
        seqs = []
        for col in cols:
            z = col.normalised[col.of_component(c, source) & col.accepted]
            seqs.append(z[np.isfinite(z)])
        out[c] = integrated_autocorr(seqs)
    return out


def velocity_holder(inp: NavInputs, first: Solved) -> tuple[str | None, dict[str, float | None]]:
    """(what holds the velocity between thinned fixes, or None; the GNSS velocity
    innovations' integrated autocorrelation): the receiver's velocities where their
    innovations are white (every component known and under :data:`WHITE_IAC`), else nothing.

    Not the inertial solution alone, nor velocities whose own errors are correlated: on the
    real logs of ../shared/logs whose velocity innovations are correlated (IAC 2-37), fixes
    thinned to 10 s let the track drift (Loiter_RTL: 2 resets, 11 m from its consistent fixes
    at 64 sigma for 5.4 s) and move the attitude (the dual-IMU log's pitch 1.5 -> 2.35 deg
    off ATT). Not a ground vehicle's constraints either: on the Husky bag (no GNSS velocity)
    thinning to 2-10 s brings the yaw closer to the GNSS course (median 5.55 -> 4.1-4.4 deg)
    but the track across 20-s GNSS gaps in turns gets worse than a straight line
    (tests/test_husky_gaps.py: 1.88 -> 2.6-2.7 m against 2.22 m at 305 s)."""
    if not inp.aiding.has_velocity:
        return None, {}
    iac = innovation_iac(first, "gnss_vel", VEL_COMPONENTS)
    white = all(v is not None and v < WHITE_IAC for v in iac.values())
    return ("GNSS velocity (white innovations)" if white else None), iac


def pessimistic(first: Solved) -> bool:
    """Whether the position innovations of ``first`` are far smaller than their predicted sd
    (a component's NIS rms under :data:`PESSIMISTIC_NIS`): the filter then weighs the fixes
    little and follows them slowly, so its innovations carry its own slow drift, and their
    correlation says nothing about the receiver's (the RTK hover of ../shared/logs: NIS rms
    0.07-0.18, IAC 21-50 at 5 Hz)."""
    nis = gnss_noise.nis_rms(first)
    return any((nis[c][0] or 0.0) < PESSIMISTIC_NIS for c in COMPONENTS)


@dataclass
class GnssCorrelation:
    """What was learned: per forward run, the integrated autocorrelation of each position
    component's innovations (in the fixes of that run) and the interval its fixes were kept
    at (0: every fix); the interval the first run's innovations ask for (s, bounded) and the
    one used for the solution (0 where no fix was dropped), the receiver's median fix
    interval, the fixes kept of all, what holds the velocity between kept fixes (None:
    nothing white, so every fix is kept) and the GNSS velocity innovations' integrated
    autocorrelation."""

    iac: list[dict[str, float | None]]
    intervals: list[float]
    wanted_s: float
    interval_s: float
    fix_dt_s: float
    kept: int
    fixes: int
    held_by: str | None
    vel_iac: dict[str, float | None]
    lagging: bool  # the position innovations are pessimistic (:func:`pessimistic`)

    def thinned(self) -> bool:
        return self.kept < self.fixes

    def source(self) -> str:
        if self.thinned():
            return "learned"
        if self.wanted_s > 0.0 and self.held_by is None:
            return "every fix kept: nothing white holds the velocity between thinned fixes"
        if self.wanted_s > 0.0 and self.lagging:
            return "every fix kept: the position innovations are pessimistic (filter lag)"
        return "every fix kept: the innovations are white"

    def to_dict(self) -> dict[str, Any]:
        def r3(d: dict[str, float | None]) -> dict[str, float | None]:
            return {k: (None if v is None else round(v, 3)) for k, v in d.items()}

        return {
            "innovation_iac": [r3(d) for d in self.iac],
            "run_intervals_s": [round(v, 3) for v in self.intervals],
            "wanted_interval_s": round(self.wanted_s, 3),
            "interval_s": round(self.interval_s, 3),
            "fix_interval_s": round(self.fix_dt_s, 3),
            "fixes_kept": self.kept,
            "fixes": self.fixes,
            "source": self.source(),
            "velocity_held_by": self.held_by,
            "velocity_innovation_iac": r3(self.vel_iac),
            "method": (
                "integrated autocorrelation of the accepted normalised position innovations "
                "of forward runs; position fixes thinned to one per correlation time"
            ),
            "white_below": WHITE_IAC,
            "interval_max_s": INTERVAL_MAX_S,
            "runs": len(self.iac),
        }


def thin(p: GnssPosition, interval_s: float) -> GnssPosition:
    """The fixes of ``p`` at least ``interval_s`` apart (each kept one the first at least that
    long after the previous kept one; every fix where interval_s is 0). A fix that jumped
    (:attr:`GnssPosition.jumped`) stays, flagged, so that the filter rejects it and the
    outputs and counts show it as with every fix; where it was the one due, the next fix that
    did not jump stands in for it, and the rest of the schedule is as without it. A kept
    fix is consistent (:attr:`GnssPosition.consistent`) only where every step since the
    previous kept one was: a jump among the dropped fixes still breaks the chain the
    re-anchoring needs."""
    if interval_s <= 0.0 or p.times.size < 2:
        return p
    keep = p.jumped.copy()
    last = -np.inf
    stand_in = False  # the fix due jumped: the next one that did not stands for it
    for i, t in enumerate(p.times):  # one per fix (not per IMU sample)
        if t - last >= interval_s:
            last = t  # the schedule as without the jump: one fix stands in, nothing shifts
            stand_in = bool(p.jumped[i])
            keep[i] = True
        elif stand_in and not p.jumped[i]:
            keep[i] = True
            stand_in = False
    idx = np.flatnonzero(keep)
    # consistent since the previous kept fix: no failed step in (prev, idx]
    bad = np.concatenate([[0], np.cumsum(~p.consistent)])
    prev = np.concatenate([[-1], idx[:-1]])
    steady = (bad[idx + 1] - bad[prev + 1] == 0) & p.consistent[idx]
    return GnssPosition(
        p.times[idx], p.lat[idx], p.lon[idx], p.h[idx], p.sd[idx], p.lever, steady, p.jumped[idx]
    )


def apply(inp: NavInputs, base: GnssPosition, interval_s: float) -> NavInputs:
    """The inputs with the position fixes of ``base`` thinned to ``interval_s``."""
    aiding = dataclasses.replace(inp.aiding, position=thin(base, interval_s))
    return dataclasses.replace(inp, aiding=aiding)


def _interval(iac: dict[str, float | None], dt: float) -> float:
    """The interval (s) one fix in ``dt`` of correlated innovations is worth: the largest
    component's integrated autocorrelation times dt (0 where all are white or unknown)."""
    known = [v for v in iac.values() if v is not None]
    if not known or max(known) < WHITE_IAC:
        return 0.0
    return max(known) * dt


def learn(
    inp: NavInputs, cfg: SensorConfig, first: Solved, filter_dt: float = 0.2
) -> tuple[GnssCorrelation, NavInputs, Solved | None]:
    """The correlation of the GNSS position errors from ``first`` (a run on every fix; see
    the module): (what was found, the inputs with the fixes thinned, a forward run on those
    inputs where one was made, else None). Fixes are thinned only where something white
    holds the velocity between them (:func:`velocity_holder`)."""
    base = inp.aiding.position
    dt = float(np.median(np.diff(base.times))) if base.times.size > 1 else 0.0
    iacs, intervals = [innovation_iac(first)], [0.0]
    held_by, vel_iac = velocity_holder(inp, first)
    wanted = min(_interval(iacs[0], dt), INTERVAL_MAX_S)
    lagging = pessimistic(first)
    interval = wanted if held_by is not None and not lagging else 0.0
    last: Solved | None = None
    out = inp
    while interval > 0.0:
        out = apply(inp, base, interval)
        if len(iacs) >= CORR_RUNS or out.aiding.position.times.size < MIN_INNOVATIONS:
            last = None  # no further run (or too few fixes left to tell)
            break
        last = solve_all(out, cfg, filter_dt, start=first, smooth=False, from_smoothed=False)
        iacs.append(innovation_iac(last))
        intervals.append(interval)
        kept_dt = float(np.median(np.diff(out.aiding.position.times)))
        step = _interval(iacs[-1], kept_dt)
        if step <= 0.0 or interval >= INTERVAL_MAX_S:
            break
        interval = min(max(step, interval), INTERVAL_MAX_S)
    n = base.times.size
    kept = out.aiding.position.times.size
    corr = GnssCorrelation(
        iacs, intervals, wanted, interval, dt, kept, n, held_by, vel_iac, lagging
    )
    return corr, out, last
