"""The IMU's noise level learned from the log's GNSS innovations, where the config and the
command line do not give it.

Without a datasheet the filter starts from a preset (``autopilot`` by default), written wide
for real autopilot logs (vibration, filtered samples). On a quieter IMU that costs a lot: the
filter trusts the integration too little, so the velocity follows the receiver's noise and the
attitude its jitter (simulated MEMS flights: velocity RMS 2x, yaw 2-3x the datasheet run's).

What the log says about the IMU's noise is in how well the filter predicts the GNSS fixes: a
model that is too wide predicts them with sds larger than their scatter, one too tight with
sds smaller, and the Gaussian likelihood of the innovations, ``sum(log S + nu^2 / S)``, is
lowest in between (maximum-likelihood identification from the innovations). So four groups of
noise keys (:data:`GROUPS`: each sensor's white noise, and its bias instability with its
turn-on bias; the correlation times kept) are scaled by factors on a grid of half-decades below
the prior, :data:`SCALES`, with each group's floor (below) as its last point, chosen by a
coordinate search from the prior: all groups a step down together while that is better, then
each group's two neighbours scored and a walk along the best of them, until none is better or
:data:`MAX_RUNS` runs are spent; two runs at a time where there are two cores (the forward
kernel releases the GIL).
Each step is a forward run (no smoother) over the log's opening (:func:`span_s`), aligned with
its own model (the start covariance of the biases is the candidate's, as in the solution it
would give), on the IMU averaged down to :data:`SEARCH_RATE_HZ` (:func:`search_inputs`; a
candidate scores the same within 1e-5 on a 200 Hz flight). The white noise and the biases
have factors of their own because grades differ in different ratios: against the preset a
tactical gyro's white noise is 100x lower and its turn-on bias 2000x (one factor per sensor
left the simulated tactical flights' velocity 23-25 % and attitude 40-250 % off their
datasheet runs'). Every
GNSS innovation counts, accepted or not (leaving out those the gate refuses would reward a
model that refuses more), each term bounded at :data:`Z2_CAP` so that a glitch does not
decide.

The likelihood cannot see what the GNSS does not observe (heading in a hover): alone it keeps
preferring tighter models there until the filter breaks, and a scale below the truth makes
the unobserved heading's sd too small (on the real logs: a SITL copter's yaw 5 deg further
off its onboard estimate, a PX4 hover's pitch 0.7 deg). So the search is bounded from below
by what the log measures at its quietest rest stretch (:mod:`sinsnav.analysis.sensor_model`,
the config's ``learned`` figures; :func:`lowest_factors`): no white noise below the rest's,
which motion only adds to; no gyro bias sd (turn-on and instability together) below the
maximum-likelihood figure of the gyro's offset at that rest, per axis its norm less the
Earth's rate over sqrt(3) (white noise says nothing about the offset, and a MEMS gyro quiet at
rest can still be 0.5 deg/s off; a tactical gyro's offset is the Earth's rate); no accelerometer
bias below the accelerometer's white-noise floor (nothing at rest tells its bias from the
tilt). A log without a rest stretch of :data:`~sinsnav.analysis.sensor_model.MIN_REST_S` is
not learned. The scales never go above the prior (it is the wide end).

One key is set from the data instead of searched: the accelerometer's turn-on bias. Grades
differ there too (the `mems` datasheet has it at 0.4 of the preset and the bias instability
at 0.1), and a turn-on sd under the bias the flight has costs tilt: the error goes into roll
and pitch. Searched in one group with the instability, it also biased the instability's
factor: a tight instability came with a turn-on too tight for the flight's bias, so the
likelihood picked a wide one. Being one draw per power-up, what its sd must cover is this
flight's bias, which a forward run estimates by the end of its span: its square plus its
variance, averaged over the axes, is the expectation-maximisation update of that variance
(:func:`turn_on_factor`, at least the accelerometer's floor, at most the prior). It is set
from the prior's run before the search (the prior is scored again with it, every candidate
has it), and once more from the best run after. On ten simulated flights (six seeds of
`mems`, four of `paper`), run without a config, that put seven instead of three within
15 % of their datasheet runs' velocity and 25 % of their attitude (five with the turn-on set
only after the search), the worst attitude axis of a `mems` flight +63 % over its datasheet
run's instead of +151 %.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..config import ImuModel, SensorConfig
from ..geo.earth import OMEGA_IE
from ..jit import available_cores
from .filter import ImuArrays, InnovationTable
from .inputs import NavInputs
from .segments import MIN_SEGMENT_S, Solved, solve_all
from .states import BA

GYRO_KEYS = ("gyro_arw_deg_rt_h", "gyro_bias_sd_deg_h", "gyro_turn_on_sd_deg_h")
ACCEL_KEYS = ("accel_vrw_m_s_rt_h", "accel_bias_sd_mg", "accel_turn_on_sd_mg")
#: the four factors searched, and the noise keys each scales: a sensor's white noise apart
#: from its biases (their levels differ by grade in different ratios: a tactical gyro is 100x
#: quieter than the preset in white noise and 2000x in turn-on bias)
GROUPS: dict[str, tuple[str, ...]] = {
    "gyro_white": GYRO_KEYS[:1],
    "gyro_bias": GYRO_KEYS[1:],
    "accel_white": ACCEL_KEYS[:1],
    "accel_bias": ACCEL_KEYS[1:],
}
#: the factors tried on the prior's noise keys, half-decades down from it (each group's floor
#: from the rest, :func:`lowest_factors`, is tried too)
SCALES = (1.0, 0.3, 0.1, 0.03, 0.01, 0.003, 0.001)
CLEARLY = 1.5  # factors closer than this ratio are not worth a run of their own
MAX_RUNS = 24  # forward runs of the search, besides the first (at the prior)
MOTION_S = 120.0  # the search's runs cover the log's opening rest and this much after it (s)
SPAN_MAX_S = 600.0  # and at most this much of the log (s)
#: the runs' IMU rate: a faster IMU is averaged down to it for the search (the noise keys are
#: densities, the same at any rate; a 400 Hz log's runs cost a quarter)
SEARCH_RATE_HZ = 100.0
Z2_CAP = 25.0  # a normalised innovation's square counts at most this much
SOURCES = ("gnss_pos", "gnss_vel")
MIN_INNOVATIONS = 50  # fewer GNSS innovations: nothing learned
LEARNABLE = ("default", "preset")  # config sources whose keys may be learned (prefixes)
EARTH_RATE_DEG_H = math.degrees(OMEGA_IE) * 3600.0  # in the gyro's offset at rest
TURN_ON_KEY = "accel_turn_on_sd_mg"  # the key set from the best run's bias estimate

Factors = dict[str, float]
PRIOR: Factors = dict.fromkeys(GROUPS, 1.0)


@dataclass
class ImuNoise:
    """The factors chosen for each group of noise keys (:data:`GROUPS`), where they apply
    (``learned``: the keys scaled), the floors from the rest, and the search: (factors,
    score) of every run."""

    factors: Factors = field(default_factory=lambda: dict(PRIOR))
    keys: tuple[str, ...] = ()
    runs: list[tuple[Factors, float]] = field(default_factory=list)
    innovations: int = 0
    reason: str = ""
    floors: Factors = field(default_factory=dict)
    span_s: float = 0.0  # the log's opening the runs covered
    # keys given a factor of their own after the search (:func:`turn_on_factor`)
    overrides: Factors = field(default_factory=dict)
    turn_on_mg: float | None = None  # the accelerometer bias the best run estimated (rms)

    def learned(self) -> bool:
        return bool(self.keys) and any(
            f != 1.0 for f in (*self.factors.values(), *self.overrides.values())
        )

    def to_dict(self) -> dict[str, Any]:
        f = self.factors
        return {
            "gyro_scale": f["gyro_white"],  # the white noise's factor (angle random walk)
            "gyro_bias_scale": f["gyro_bias"],  # bias instability and turn-on bias
            "accel_scale": f["accel_white"],  # velocity random walk
            "accel_bias_scale": f["accel_bias"],
            # the turn-on bias's own factor, from the best run's bias estimate
            "accel_turn_on_scale": self.overrides.get(TURN_ON_KEY, f["accel_bias"]),
            "accel_turn_on_estimate_mg": (
                None if self.turn_on_mg is None else round(self.turn_on_mg, 3)
            ),
            "keys": list(self.keys),
            "groups": {g: list(k) for g, k in GROUPS.items()},
            "floors": {g: round(v, 5) for g, v in self.floors.items()},
            "method": "maximum likelihood of the GNSS innovations on forward runs",
            "span_s": round(self.span_s, 1),
            "scales_tried": [
                {
                    "gyro": r["gyro_white"],
                    "gyro_bias": r["gyro_bias"],
                    "accel": r["accel_white"],
                    "accel_bias": r["accel_bias"],
                    "score": round(sc, 5),
                }
                for r, sc in self.runs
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


def lowest_factors(cfg: SensorConfig) -> Factors | None:
    """The smallest factor each group may take (``cfg.learned``,
    :func:`sinsnav.analysis.sensor_model.learn`); None without a rest:

    - the white noise: what the log's quietest rest measured (motion only adds to it);
    - the gyro's biases: their sd no lower than the maximum-likelihood sd per axis of the
      gyro's offset at that rest (its mean rate: the norm less the Earth's rate, over
      sqrt(3)), which white noise says nothing about; no lower than the grid where the
      offset is the Earth's rate alone;
    - the accelerometer's biases: the accelerometer's white-noise floor. At rest its bias
      cannot be told from the tilt, so nothing measures it; the white noise says the
      sensor's grade, and no grade has biases quieter against the preset than its noise.
    """
    arw = cfg.learned.get("gyro_arw_deg_rt_h")
    vrw = cfg.learned.get("accel_vrw_m_s_rt_h")
    if arw is None or vrw is None:
        return None
    gyro_white = min(1.0, float(arw) / cfg.imu.gyro_arw_deg_rt_h)
    accel_white = min(1.0, float(vrw) / cfg.imu.accel_vrw_m_s_rt_h)
    rate = cfg.learned.get("gyro_rest_rate_deg_h")
    if rate:  # the gyro's offset at rest, less the Earth's rate it includes
        offset = max(math.hypot(*(float(r) for r in rate)) - EARTH_RATE_DEG_H, 0.0)
        prior = math.hypot(cfg.imu.gyro_turn_on_sd_deg_h, cfg.imu.gyro_bias_sd_deg_h)
        gyro_bias = min(1.0, max(offset / math.sqrt(3.0) / prior, SCALES[-1]))
    else:
        gyro_bias = gyro_white
    return {
        "gyro_white": gyro_white,
        "gyro_bias": gyro_bias,
        "accel_white": accel_white,
        "accel_bias": accel_white,
    }


def grid(lowest: float) -> tuple[float, ...]:
    """The factors a group may take, from the prior down: :data:`SCALES` clearly above its
    floor (by more than half a half-decade, :data:`CLEARLY`), then the floor itself (rounded
    up to 3 digits: never below what the rest measured). A floor that close to the prior
    leaves the prior alone: a run would try a model the likelihood could not tell from it
    (log 0036's rest is 0.83-0.93 of the preset's noise)."""
    if lowest * CLEARLY >= 1.0:
        return (1.0,)
    unit = 10.0 ** (math.floor(math.log10(lowest)) - 2)
    floor = math.ceil(round(lowest / unit, 6)) * unit
    floor = float(f"{floor:.3g}")
    return (1.0, *(f for f in SCALES[1:] if f > CLEARLY * floor), floor)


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


def span_s(inp: NavInputs) -> float:
    """How much of the log the search's runs cover (s): the rest the log starts with (the
    alignment's), then :data:`MOTION_S` of what follows, where the GNSS innovations say how
    well the model predicts motion; at most :data:`SPAN_MAX_S`. A fixed span would cover
    only the ground on a log that waits minutes there, and the likelihood of fixes at rest
    says nothing of the vibration in flight."""
    t, rest = inp.imu.t, inp.rest
    if t.size == 0:
        return MOTION_S
    moving = np.flatnonzero(~rest)
    opening = float(t[moving[0]] - t[0]) if moving.size else float(t[-1] - t[0])
    return min(opening + MOTION_S, SPAN_MAX_S)


def search_inputs(inp: NavInputs, span: float) -> NavInputs:
    """What the search's runs solve: ``inp``'s IMU cut after the span (counted from the
    first GNSS fix, as the runs' windows are, with a margin) and, where it is faster than
    :data:`SEARCH_RATE_HZ`, averaged over blocks of whole samples down to about that rate
    (interval averages ending at each block's last sample; a block is at rest where all its
    samples are, saturated as much as its worst sample). The aiding stays as it is: its
    measurements are stamped in time, not in samples."""
    imu, rest = inp.imu, inp.rest
    fixes = inp.aiding.position.times
    t0 = float(fixes[0]) if fixes.size else float(imu.t[0]) if imu.t.size else 0.0
    cut = int(np.searchsorted(imu.t, t0 + span + 2 * MIN_SEGMENT_S))
    k = max(1, int(inp.imu_rate_hz // SEARCH_RATE_HZ))
    n = cut - cut % k
    if n < 2 * k:
        return inp
    if k == 1 and n == imu.t.size:
        return inp

    def blocks(a: np.ndarray) -> np.ndarray:
        return a[:n].reshape(n // k, k, *a.shape[1:])

    sat = None if imu.sat_range is None else blocks(imu.sat_range).max(axis=1)
    short = ImuArrays(
        t=imu.t[k - 1 : n : k].copy(),
        gyro=np.ascontiguousarray(blocks(imu.gyro).mean(axis=1)),
        accel=np.ascontiguousarray(blocks(imu.accel).mean(axis=1)),
        average=imu.average or k > 1,
        sat_range=sat,
    )
    still: np.ndarray = np.asarray(blocks(rest).all(axis=1), dtype=bool)
    return dataclasses.replace(inp, imu=short, imu_rate_hz=inp.imu_rate_hz / k, rest=still)


def scaled(
    cfg: SensorConfig,
    factors: Factors,
    keys: tuple[str, ...],
    overrides: Factors | None = None,
) -> SensorConfig:
    """``cfg`` with the noise ``keys`` of each group of :data:`GROUPS` scaled by its factor
    (their sources ``learned``); a group absent from ``factors`` is kept. ``overrides``: a
    factor on the prior for single keys, in place of their group's."""
    imu = dataclasses.asdict(cfg.imu)
    sources = dict(cfg.sources)
    per_key = {k: f for g, f in factors.items() for k in GROUPS[g]}
    per_key.update(overrides or {})
    for k, f in per_key.items():
        if k in keys and f != 1.0:
            imu[k] = imu[k] * f
            sources[f"imu.{k}"] = "learned"
    return dataclasses.replace(cfg, imu=ImuModel(**imu), sources=sources)


def bias_at_end(solved: Solved) -> tuple[np.ndarray, np.ndarray]:
    """The accelerometer bias a forward run estimated by its end (m/s^2, (3,)) and the
    variance of that estimate ((3,), the posterior's diagonal)."""
    sg = solved.segments[-1]
    return sg.hist.ba[-1].copy(), np.asarray(sg.hist.forward_cov().post_diag[-1][BA])


def turn_on_factor(
    bias: np.ndarray, var: np.ndarray, prior: float, lowest: float
) -> tuple[float, float]:
    """The accelerometer's turn-on bias factor, and the rms bias behind it as a multiple of
    ``prior`` (the prior's turn-on sd, m/s^2).

    The turn-on bias is one draw per power-up, so what its sd must cover is this flight's
    bias. A run's estimate of it by the end of its span (``bias``, m/s^2), squared, plus its
    variance (``var``), averaged over the axes, is the expectation-maximisation update of
    that prior variance (an axis the motion did not observe keeps about the prior's variance,
    and adds that). The factor is at least ``lowest`` (the accelerometer's floor from the
    rest) and at most 1 (the prior)."""
    ratio = float(np.sqrt(np.mean(np.square(bias) + var))) / prior
    return min(1.0, max(ratio, lowest)), ratio


def learn(
    inp: NavInputs,
    cfg: SensorConfig,
    filter_dt: float = 0.2,
    progress: Callable[[str, float], None] | None = None,
) -> tuple[ImuNoise, list[dict[str, float]]]:
    """The factors (see the module), from forward runs over the log's opening
    (:func:`span_s`). Returns them and each run's seconds (``Solved.seconds``: the runs
    themselves are let go once scored; on a 4-hour log 24 of them held 62 MB).
    ``progress("learn", fraction)`` after each batch of runs (the fraction of
    :data:`MAX_RUNS` made)."""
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
    names = tuple(GROUPS)
    # a group none of whose keys is learnable stays at the prior
    grids = [grid(lowest[g]) if set(GROUPS[g]) & set(keys) else (1.0,) for g in names]
    floors = {g: grids[j][-1] for j, g in enumerate(names)}
    if all(len(gr) == 1 for gr in grids):  # no run to make: the prior is the rest's floor
        why = (
            f"the log's rest is within a factor {CLEARLY:g} of the prior's noise: no lower "
            "level worth a run"
        )
        return ImuNoise(reason=why, floors=floors), []
    span = span_s(inp)
    inp = search_inputs(inp, span)
    first = solve_all(inp, cfg, filter_dt, smooth=False, span_s=span)
    base, n = score(first)
    made = [first.seconds()]
    if n < MIN_INNOVATIONS:
        why = f"{n} GNSS innovations in the first {span:.0f} s: too few"
        return ImuNoise(innovations=n, reason=why, floors=floors, span_s=span), made
    # the turn-on bias set from the data first (see the module), for every candidate
    prior_to = cfg.imu.accel_turn_on_sd  # m/s^2
    low_to = floors["accel_bias"]
    fixed: Factors = {}
    if TURN_ON_KEY in keys:
        fixed = {TURN_ON_KEY: turn_on_factor(*bias_at_end(first), prior_to, low_to)[0]}
    search = _Search(inp, cfg, keys, grids, filter_dt, span, made, base, progress, fixed)
    if fixed.get(TURN_ON_KEY, 1.0) != 1.0:  # the prior point again, with it
        search.rescore_start()
    else:
        search.ends[search.start] = bias_at_end(first)
    best = search.run()
    runs = [(search.factors(p), sc) for p, sc in search.scores.items()]
    out = ImuNoise(search.factors(best), keys, runs, n, floors=floors, span_s=span)
    if fixed:  # and again from the best run's estimate
        f, ratio = turn_on_factor(*search.ends[best], prior_to, low_to)
        out.overrides = {TURN_ON_KEY: f}
        out.turn_on_mg = ratio * cfg.imu.accel_turn_on_sd_mg
    return out, made


Point = tuple[int, ...]  # an index into each group's grid


class _Search:
    """The coordinate search of :func:`learn` over the groups' grids, from the prior (the
    point of zeros, scored ``base`` by the first run in ``made``); every run's seconds are
    appended to ``made``."""

    def __init__(
        self,
        inp: NavInputs,
        cfg: SensorConfig,
        keys: tuple[str, ...],
        grids: list[tuple[float, ...]],
        filter_dt: float,
        span: float,
        made: list[dict[str, float]],
        base: float,
        progress: Callable[[str, float], None] | None = None,
        fixed: Factors | None = None,
    ) -> None:
        self.inp, self.cfg, self.keys, self.grids = inp, cfg, keys, grids
        self.filter_dt, self.span, self.made = filter_dt, span, made
        self.progress = progress
        self.fixed = dict(fixed or {})  # keys' own factors, the same for every candidate
        self.start: Point = (0,) * len(grids)
        self.scores: dict[Point, float] = {self.start: base}
        # each run's accelerometer bias at its end, and its variance (bias_at_end)
        self.ends: dict[Point, tuple[np.ndarray, np.ndarray]] = {}
        self.pool: ThreadPoolExecutor | None = None

    def factors(self, p: Point) -> Factors:
        return {g: self.grids[j][p[j]] for j, g in enumerate(GROUPS)}

    def spare(self) -> int:
        """Runs left in the budget."""
        return max(MAX_RUNS + 1 - len(self.made), 0)

    def solve_point(self, p: Point) -> Solved:
        # each candidate aligned with its own model: the start covariance's biases are the
        # candidate's, as in the solution it would give
        c = scaled(self.cfg, self.factors(p), self.keys, self.fixed)
        return solve_all(self.inp, c, self.filter_dt, smooth=False, span_s=self.span)

    def rescore_start(self) -> None:
        """Score the prior point again with the fixed factors (its first run had none)."""
        sol = self.solve_point(self.start)
        self.made.append(sol.seconds())
        self.scores[self.start] = score(sol)[0]
        self.ends[self.start] = bias_at_end(sol)

    def batch(self, points: list[Point | None]) -> None:
        """Score the points not scored yet, two at a time where there are two cores (the
        forward kernel releases the GIL)."""
        todo = [p for p in dict.fromkeys(points) if p is not None and p not in self.scores]
        todo = todo[: self.spare()]
        if self.pool is not None and len(todo) > 1:
            sols = list(self.pool.map(self.solve_point, todo))
        else:
            sols = [self.solve_point(p) for p in todo]
        for p, sol in zip(todo, sols, strict=True):
            self.made.append(sol.seconds())
            self.scores[p] = score(sol)[0]
            self.ends[p] = bias_at_end(sol)
        if self.progress is not None:
            self.progress("learn", min(1.0, len(self.made) / (MAX_RUNS + 1)))

    def step(self, p: Point, j: int | None, d: int) -> Point | None:
        """``p`` moved by ``d`` along group ``j`` (None: every group that can move)."""
        q = tuple(
            min(max(i + (d if j is None or j == k else 0), 0), len(self.grids[k]) - 1)
            for k, i in enumerate(p)
        )
        return q if q != p else None

    def better(self, p: Point | None, than: Point) -> bool:
        return p is not None and p in self.scores and self.scores[p] < self.scores[than]

    def walk(self, best: Point, j: int | None, d: int) -> Point:
        """From ``best``, steps of ``d`` along group ``j`` (None: all groups together) while
        they score better, two steps scored at once."""
        while self.spare():
            a = self.step(best, j, d)
            if a is None:
                break
            b = self.step(a, j, d)
            self.batch([a, b])
            if not self.better(a, best):
                break
            best = a
            if b is None or not self.better(b, a):
                break
            best = b
        return best

    def run(self) -> Point:
        """Every group down together first (an IMU's keys are usually of one grade); then
        each group's two neighbours scored, and a walk along the best of them, until none is
        better. Returns the best point."""
        with ThreadPoolExecutor(2) if available_cores() > 1 else contextlib.nullcontext() as pool:
            self.pool = pool
            best = self.walk(self.start, None, 1)
            moves = [(j, d) for j in range(len(self.grids)) for d in (1, -1)]
            while self.spare():
                self.batch([self.step(best, j, d) for j, d in moves])
                ways = [
                    (self.scores[q], j, d)
                    for j, d in moves
                    if (q := self.step(best, j, d)) is not None and self.better(q, best)
                ]
                if not ways:
                    break
                _, j, d = min(ways)
                best = self.walk(best, j, d)
            self.pool = None
        return best
