"""The IMU's noise level learned from the log's GNSS innovations, where the config and the
command line do not give it.

Without a datasheet the filter starts from a preset (``autopilot`` by default), written wide
for real autopilot logs (vibration, filtered samples). On a quieter IMU that costs a lot: the
filter trusts the integration too little, so the velocity follows the receiver's noise and the
attitude its jitter (simulated MEMS flights: velocity RMS 2x, yaw 2-3x the datasheet run's).

What the log says about the IMU's noise is in how well the filter predicts the GNSS fixes: a
model that is too wide predicts them with sds larger than their scatter, one too tight with
sds smaller, and the Gaussian likelihood of the innovations, ``sum(log S + nu^2 / S)``, is
lowest in between (maximum-likelihood identification from the innovations). So the gyro's
and the accelerometer's noise keys (white noise, bias instability, turn-on bias, scaled
together per sensor; the correlation times kept) are scaled by factors on a grid of
half-decades below the prior, :data:`SCALES`, chosen by a coordinate search from the prior:
each step runs the filter forward (no smoother) with the neighbours of the best pair so far
and moves to the best, until none is better or :data:`MAX_RUNS` runs are spent. Every GNSS
innovation counts, accepted or not (leaving out those the gate refuses would reward a model
that refuses more), each term bounded at :data:`Z2_CAP` so that a glitch does not decide.

The likelihood cannot see what the GNSS does not observe (heading in a hover): alone it keeps
preferring tighter models there until the filter breaks, and a scale below the truth makes
the unobserved heading's sd too small (on the real logs: a SITL copter's yaw 5 deg further
off its onboard estimate, a PX4 hover's pitch 0.7 deg). So the search is bounded from below
by what the log measures: the white noise of its quietest rest stretch
(:mod:`sinsnav.analysis.sensor_model`, the config's ``learned`` figures), which motion only
adds to. No factor takes the gyro's angle random walk or the accelerometer's velocity random
walk below that, nor the gyro's turn-on bias sd below a third of the largest mean rate at
that rest (the gyro's offset then, which the prior must allow within 3 sd: white noise says
nothing about it, and a MEMS gyro quiet at rest can still be 0.5 deg/s off); a log without a
rest stretch of :data:`~sinsnav.analysis.sensor_model.MIN_REST_S` is not learned. The scales
never go above the prior (it is the wide end).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..config import ImuModel, SensorConfig
from .filter import InnovationTable
from .inputs import NavInputs
from .segments import Solved, solve_all

GYRO_KEYS = ("gyro_arw_deg_rt_h", "gyro_bias_sd_deg_h", "gyro_turn_on_sd_deg_h")
ACCEL_KEYS = ("accel_vrw_m_s_rt_h", "accel_bias_sd_mg", "accel_turn_on_sd_mg")
#: the factors tried on the prior's noise keys, half-decades down from it
SCALES = (1.0, 0.3, 0.1, 0.03, 0.01, 0.003)
MAX_RUNS = 8  # forward runs of the search, besides the first (at the prior)
SPAN_S = 300.0  # the search's runs cover at most this much of the log (s)
Z2_CAP = 25.0  # a normalised innovation's square counts at most this much
SOURCES = ("gnss_pos", "gnss_vel")
MIN_INNOVATIONS = 50  # fewer GNSS innovations: nothing learned
LEARNABLE = ("default", "preset")  # config sources whose keys may be learned (prefixes)
TURN_ON_SIGMAS = 3.0  # the gyro's offset at rest must lie within this many turn-on sds


@dataclass
class ImuNoise:
    """The factors chosen for the gyro and accelerometer noise keys, where they apply
    (``learned``: the keys scaled), and the search: (gyro, accel, score) of every run."""

    gyro: float = 1.0
    accel: float = 1.0
    keys: tuple[str, ...] = ()
    runs: list[tuple[float, float, float]] = field(default_factory=list)
    innovations: int = 0
    reason: str = ""

    def learned(self) -> bool:
        return bool(self.keys) and (self.gyro != 1.0 or self.accel != 1.0)

    def to_dict(self) -> dict[str, Any]:
        return {
            "gyro_scale": self.gyro,
            "accel_scale": self.accel,
            "keys": list(self.keys),
            "method": "maximum likelihood of the GNSS innovations on forward runs",
            "scales_tried": [
                {"gyro": g, "accel": a, "score": round(s, 5)} for g, a, s in self.runs
            ],
            "innovations": self.innovations,
            "reason": self.reason,
        }


def learnable_keys(cfg: SensorConfig) -> tuple[str, ...]:
    """The IMU noise keys no config, option or log parameter sets."""
    keys = GYRO_KEYS + ACCEL_KEYS
    return tuple(
        k for k in keys if str(cfg.sources.get(f"imu.{k}", "default")).startswith(LEARNABLE)
    )


def lowest_factors(cfg: SensorConfig) -> tuple[float, float] | None:
    """The smallest factors the gyro's and the accelerometer's noise may take: those that
    bring their angle / velocity random walk to what the log's quietest rest measured, and
    the gyro's turn-on sd to a third of its largest mean rate there (``cfg.learned``,
    :func:`sinsnav.analysis.sensor_model.learn`); None without a rest."""
    arw = cfg.learned.get("gyro_arw_deg_rt_h")
    vrw = cfg.learned.get("accel_vrw_m_s_rt_h")
    if arw is None or vrw is None:
        return None
    gyro = float(arw) / cfg.imu.gyro_arw_deg_rt_h
    rate = cfg.learned.get("gyro_rest_rate_deg_h")
    if rate:  # the offset at rest within TURN_ON_SIGMAS of the scaled turn-on sd
        offset = max(abs(float(r)) for r in rate)
        gyro = max(gyro, offset / (TURN_ON_SIGMAS * cfg.imu.gyro_turn_on_sd_deg_h))
    return gyro, float(vrw) / cfg.imu.accel_vrw_m_s_rt_h


def score(solved: Solved) -> tuple[float, int]:
    """The mean negative log-likelihood term ``log S + min(nu^2 / S, Z2_CAP)`` of every GNSS
    innovation of the run (per component), and their number."""
    sd_parts, z_parts = [], []
    for sg in solved.segments:
        table = sg.hist.innovations
        if isinstance(table, InnovationTable):  # what the filter's kernel gives
            sd, z = table.sd_and_normalised(SOURCES)
        else:  # rows of INNOVATION_COLUMNS
            rows = [r for r in table if r[1] in SOURCES]
            sd = np.array([r[4] for r in rows], float)
            z = np.array([r[5] for r in rows], float)
        sd_parts.append(sd)
        z_parts.append(z)
    sd = np.concatenate(sd_parts) if sd_parts else np.zeros(0)
    z = np.concatenate(z_parts) if z_parts else np.zeros(0)
    ok = np.isfinite(sd) & np.isfinite(z) & (sd > 0)
    n = int(ok.sum())
    if not n:
        return math.inf, 0
    return float(np.mean(2.0 * np.log(sd[ok]) + np.minimum(z[ok] ** 2, Z2_CAP))), n


def scaled(cfg: SensorConfig, gyro: float, accel: float, keys: tuple[str, ...]) -> SensorConfig:
    """``cfg`` with the noise ``keys`` of the gyro scaled by ``gyro``, the accelerometer's
    by ``accel`` (their sources ``learned``)."""
    imu = dataclasses.asdict(cfg.imu)
    sources = dict(cfg.sources)
    for k in keys:
        f = gyro if k in GYRO_KEYS else accel
        if f != 1.0:
            imu[k] = imu[k] * f
            sources[f"imu.{k}"] = "learned"
    return dataclasses.replace(cfg, imu=ImuModel(**imu), sources=sources)


def learn(
    inp: NavInputs, cfg: SensorConfig, filter_dt: float = 0.2
) -> tuple[ImuNoise, list[Solved]]:
    """The factors (see the module), from forward runs over the first :data:`SPAN_S`
    seconds of the log. Returns them and the runs made."""
    keys = learnable_keys(cfg)
    if not keys:
        return ImuNoise(reason="the config sets the IMU noise"), []
    lowest = lowest_factors(cfg)
    if lowest is None:
        if not cfg.learned:  # a configuration resolved without the log's data
            why = (
                "the configuration has no measurement of the IMU at rest (resolve it with "
                "sinsnav.pipeline.resolve_config)"
            )
        else:
            why = "no rest stretch measures the IMU's white noise: nothing bounds it from below"
        return ImuNoise(reason=why), []
    allowed = [[k for k, f in enumerate(SCALES) if f >= lowest[j] or k == 0] for j in range(2)]
    if allowed == [[0], [0]]:  # no run to make: the prior is already at the rest's floor
        why = "the log's rest is as noisy as the prior allows: no lower level to try"
        return ImuNoise(reason=why), []
    first = solve_all(inp, cfg, filter_dt, smooth=False, span_s=SPAN_S)
    base, n = score(first)
    made = [first]
    if n < MIN_INNOVATIONS:
        return ImuNoise(innovations=n, reason=f"{n} GNSS innovations: too few"), made
    scores: dict[tuple[int, int], float] = {(0, 0): base}

    def run(p: tuple[int, int]) -> float:
        if p not in scores:
            c = scaled(cfg, SCALES[p[0]], SCALES[p[1]], keys)
            made.append(
                solve_all(inp, c, filter_dt, start=first, smooth=False, from_smoothed=False)
            )
            scores[p] = score(made[-1])[0]
        return scores[p]

    def ok(p: tuple[int, int]) -> bool:
        return p[0] in allowed[0] and p[1] in allowed[1]

    best = (0, 0)
    # both sensors together first (an IMU's gyro and accelerometer are usually of one grade),
    # then each alone, one step at a time from the best so far
    while ok((best[0] + 1, best[1] + 1)) and len(made) <= MAX_RUNS:
        nxt = (best[0] + 1, best[1] + 1)
        if run(nxt) >= scores[best]:
            break
        best = nxt
    while len(made) <= MAX_RUNS:
        g, a = best
        steps = ((1, 0), (0, 1), (-1, 0), (0, -1))
        todo = [(g + dg, a + da) for dg, da in steps if ok((g + dg, a + da))]
        for p in [p for p in todo if p not in scores][: MAX_RUNS + 1 - len(made)]:
            run(p)
        nxt = min(scores, key=lambda p: scores[p])
        if nxt == best:
            break
        best = nxt
    runs = [(SCALES[g], SCALES[a], s) for (g, a), s in scores.items()]
    return ImuNoise(SCALES[best[0]], SCALES[best[1]], keys, runs, n), made
