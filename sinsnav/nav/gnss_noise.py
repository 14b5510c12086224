"""The GNSS noise learned from the log: one scale per component of the receiver's position
(N, E, D) and velocity (N, E, D) sds, found before the pass that gives the solution.

Receivers' accuracy fields are rarely right: u-blox hAcc is conservative (the real logs of
../shared/logs show normalised position innovations of 0.07-0.6 on it), and a config's or
the defaults' sds are guesses. The scale is found by innovation covariance matching on
forward-only runs of the filter (:func:`match`): the scale s of a component is the one for
which the filter run with ``s * sd`` sees innovations as large as it predicts, mean(nu^2 /
S) = 1 with S = H P H' + s^2 R. One run cannot give it: the innovations and H P H' of a
filter whose R is too large are themselves shrunk (a pessimistic R makes P pessimistic), so
``mean(nu^2) - H P H'`` under-estimates R, on the real logs even below zero. The fixed
point is found in log-log steps instead, each a forward run from the same alignment: first
``s * rms(nu / sqrt(S))``, then the secant through the last two runs (the slope of
log NIS against log s, -1 where R dominates S, flatter where the IMU's H P H' does), until
the scales move by less than :data:`MATCH_TOL`, at most :data:`MATCH_RUNS` runs, bounded
to :data:`SCALE_BOUNDS`. The accepted innovations only (the gate keeps glitches out).

What this cannot separate: a pessimistic IMU model makes H P H' too large too, and the
matching then lowers R in its place (on the ``paper`` flights without a config the velocity
scale is 0.78-0.83 on a truthful receiver; README, Passes).

Where the config file or the command line sets the receiver noise (``[gnss] pos_sd_m``,
``vel_sd_m_s``), that source is not learned (source ``config``, scale 1).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config import SensorConfig
from .aiding import Aiding
from .filter import InnovationColumns
from .inputs import NavInputs
from .measurements import POS_SD_FLOOR_M, VEL_SD_FLOOR_MPS, GnssPosition, GnssVelocity
from .segments import Solved, solve_all

# Real receivers (u-blox hAcc) overstate their position noise 5-20 times on the real logs of
# ../shared/logs (their 5 Hz innovations are centimetres, hAcc says 0.5-2 m). Learned down to
# that (scale 0.02, sds to 1 cm) the NIS is 0.9-1.1 there, but the gate then refuses 12-19 %
# of the fixes with 4-6 resets (the receivers' errors are time-correlated; the filter's model
# is white): the bounds and the receivers' floors stay. The upper bound keeps a glitching
# stretch from washing out R.
SCALE_BOUNDS = (0.1, 3.0)
LEARNED_POS_SD_FLOOR_M = POS_SD_FLOOR_M
LEARNED_VEL_SD_FLOOR_MPS = VEL_SD_FLOOR_MPS
MIN_INNOVATIONS = 20  # fewer accepted innovations of a component: not learned (scale 1)
MATCH_RUNS = 4  # forward runs at most, the receiver's own sds included
MATCH_TOL = 0.05  # stop when no scale moves by more than this (relative)
SLOPE_BOUNDS = (-1.5, -0.25)  # of log NIS against log s, for the secant step
STEP_MAX = 5.0  # no run moves a scale by more than this factor
COMPONENTS = {"gnss_pos": ("pn", "pe", "pd"), "gnss_vel": ("vn", "ve", "vd")}
CONFIG_KEY = {"gnss_pos": "gnss.pos_sd_m", "gnss_vel": "gnss.vel_sd_m_s"}
EXPLICIT = ("option", "config")  # config sources that set the receiver noise on purpose


@dataclass
class GnssNoise:
    """Per component (pn, pe, pd, vn, ve, vd): the scale used on the receiver's sds, the raw
    estimate (before the bounds), the RMS of the accepted normalised innovations on the
    receiver's own sds and their number (as the summary's ``nis_rms`` counts them; the
    matching counts the steady fixes the gate refused too, see :func:`nis_rms`), and where
    the scale used comes from (``learned``, ``config`` or ``default``); ``runs``: the forward
    runs the matching took."""

    scale: dict[str, float]
    raw: dict[str, float | None]
    nis_rms: dict[str, float | None]
    n: dict[str, int]
    source: dict[str, str]
    runs: int = 0

    def factors(self, name: str) -> np.ndarray:
        return np.array([self.scale[c] for c in COMPONENTS[name]])

    def learned(self) -> bool:
        return any(v == "learned" for v in self.source.values())

    def to_dict(self) -> dict[str, Any]:
        def r4(d: dict[str, float | None]) -> dict[str, float | None]:
            return {k: (None if v is None else round(v, 4)) for k, v in d.items()}

        return {
            "scale": {k: round(v, 4) for k, v in self.scale.items()},
            "raw_scale": r4(self.raw),
            "raw_nis_rms": r4(self.nis_rms),
            "innovations": self.n,
            "source": self.source,
            "bounds": list(SCALE_BOUNDS),
            "method": "innovation covariance matching on forward runs",
            "runs": self.runs,
        }


def nis_rms(
    solved: Solved, steady: np.ndarray | None = None
) -> dict[str, tuple[float | None, int]]:
    """Per GNSS component: (RMS of the accepted normalised innovations or None below
    :data:`MIN_INNOVATIONS`, their number), over every segment. With ``steady`` (the times of
    the position fixes whose step from the previous one agrees with the receiver's
    velocities, :attr:`GnssPosition.consistent`), the rejected innovations at those times
    count too: a gate that refuses a steady receiver's fixes says its noise is set too low,
    and leaving them out would let the matching tighten R further (on the real logs, to 12-19
    % of fixes rejected and 4 resets); the fixes that jump stay out."""
    cols = [InnovationColumns.of(sg.hist.innovations) for sg in solved.segments]
    out: dict[str, tuple[float | None, int]] = {}
    for name, comps in COMPONENTS.items():
        for c in comps:
            parts = []
            for col in cols:
                sel = col.of_component(c, name)
                use = col.accepted[sel]
                if steady is not None:
                    use = use | np.isin(col.time[sel], steady)
                parts.append(col.normalised[sel][use])
            z = np.concatenate(parts) if parts else np.zeros(0)
            z = z[np.isfinite(z)]
            out[c] = (float(np.sqrt(np.mean(z**2))) if z.size >= MIN_INNOVATIONS else None, z.size)
    return out


def _next_scale(points: list[tuple[float, float]]) -> float:
    """The next scale from the (scale, NIS RMS) of the runs so far: a multiplicative step
    from one, the log-log secant through the last two (slope and step bounded) from more."""
    s1, n1 = points[-1]
    if len(points) < 2 or abs(math.log(s1 / points[-2][0])) < 1e-6:
        return s1 * n1
    s0, n0 = points[-2]
    slope = (math.log(n1) - math.log(n0)) / (math.log(s1) - math.log(s0))
    slope = min(max(slope, SLOPE_BOUNDS[0]), SLOPE_BOUNDS[1])
    step = min(max(-math.log(n1) / slope, -math.log(STEP_MAX)), math.log(STEP_MAX))
    return s1 * math.exp(step)


def match(
    inp: NavInputs, cfg: SensorConfig, first: Solved, filter_dt: float = 0.2
) -> tuple[GnssNoise, list[Solved]]:
    """The GNSS noise scales by innovation covariance matching (see the module), from
    ``first``: a forward run on the receiver's own sds (``solve_all(..., smooth=False)``).
    Returns the noise and the further forward runs made."""
    comps = [c for cs in COMPONENTS.values() for c in cs]
    explicit = {
        c: cfg.sources.get(CONFIG_KEY[name]) in EXPLICIT
        for name, cs in COMPONENTS.items()
        for c in cs
    }
    p = inp.aiding.position
    steady = p.times[p.consistent]
    nis0 = nis_rms(first, steady)
    reported = nis_rms(first)  # as the summary's nis_rms counts: accepted only
    learn = [c for c in comps if not explicit[c] and nis0[c][0] not in (None, 0.0)]
    points: dict[str, list[tuple[float, float]]] = {c: [(1.0, nis0[c][0] or 1.0)] for c in learn}
    scale = {c: 1.0 for c in comps}
    raw: dict[str, float | None] = {c: None for c in comps}
    made: list[Solved] = []
    runs = 1
    while learn:
        est = {c: _next_scale(points[c]) for c in learn}
        raw.update(est)
        new = {c: float(np.clip(est[c], *SCALE_BOUNDS)) for c in learn}
        moved = max(abs(new[c] / scale[c] - 1.0) for c in learn)
        scale.update(new)
        if moved < MATCH_TOL or runs >= MATCH_RUNS:
            break
        noise = GnssNoise(scale, raw, {}, {}, {})
        nxt = apply(inp, inp.aiding, noise)
        made.append(solve_all(nxt, cfg, filter_dt, start=first, smooth=False, from_smoothed=False))
        runs += 1
        nis = nis_rms(made[-1], steady)
        for c in learn:
            v = nis[c][0]
            if v is not None and v > 0:
                points[c].append((scale[c], v))
    source = {c: "config" if explicit[c] else "learned" if c in learn else "default" for c in comps}
    return (
        GnssNoise(
            scale,
            raw,
            {c: reported[c][0] for c in comps},
            {c: reported[c][1] for c in comps},
            source,
            runs,
        ),
        made,
    )


def apply(inp: NavInputs, base: Aiding, noise: GnssNoise) -> NavInputs:
    """The inputs with the GNSS sds of ``base`` (the receiver's) scaled by ``noise``: where a
    component's scale is learned, no lower than the learned floors; elsewhere as they were
    (with the receivers' floors)."""
    p, v = base.position, base.velocity
    fp, fv = noise.factors("gnss_pos"), noise.factors("gnss_vel")

    def scaled(sd: np.ndarray, f: np.ndarray, floor: float) -> np.ndarray:
        out: np.ndarray = np.where(f != 1.0, np.maximum(sd * f, floor), sd)
        return out

    def sd_p(sd: np.ndarray) -> np.ndarray:
        return scaled(sd, fp, LEARNED_POS_SD_FLOOR_M)

    def sd_v(sd: np.ndarray) -> np.ndarray:
        return scaled(sd, fv, LEARNED_VEL_SD_FLOOR_MPS)

    pos = GnssPosition(p.times, p.lat, p.lon, p.h, sd_p(p.sd), p.lever, p.consistent, p.jumped)
    vel = GnssVelocity(v.times, v.vel, sd_v(v.sd), v.lever)
    aiding = dataclasses.replace(
        base, pos_sd=sd_p(base.pos_sd), vel_sd=sd_v(base.vel_sd), position=pos, velocity=vel
    )
    return dataclasses.replace(inp, aiding=aiding)
