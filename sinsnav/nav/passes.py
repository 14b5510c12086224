"""Solving a log in passes: the first pass aligns each segment, filters
forward and smooths (:func:`sinsnav.nav.segments.solve_all`); each further pass solves the
same segments again, started from the previous pass's smoothed start (position, velocity,
attitude, biases and their covariance), with the GNSS noise learned from the previous pass's
innovations (:mod:`sinsnav.nav.gnss_noise`).

A start far from the truth (a heading from a yaw bank, a tilt disturbed by an accelerometer
bias) is linearised badly by the forward filter of the first pass; the second starts where
the smoother says the flight began.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from ..config import SensorConfig
from ..errors import ConfigError
from . import gnss_noise, segments
from .gnss_noise import GnssNoise
from .inputs import NavInputs
from .segments import Solved

# One pass by default for now: measured on the simulated flights and the real logs, a second
# pass with the learned GNSS noise makes roll worse without a config (mems:2 3.75' -> 5.63')
# and moves the PX4 hover's unobserved heading (yaw against vehicle_attitude 2.4 -> 5.7 deg),
# while it gains nothing measurable with a config (README, Passes). ``--passes 2`` runs it.
PASSES_DEFAULT = 1
PASSES_MAX = 5


@dataclass
class Passes:
    """The last pass's inputs (GNSS sds scaled) and solution, the noise it used (None with one
    pass), and per pass the seconds spent forward and smoothing."""

    inputs: NavInputs
    solved: Solved
    noise: GnssNoise | None
    seconds: list[dict[str, float]] = field(default_factory=list)


def check_passes(passes: int, source: str = "") -> int:
    """``passes`` as an int in 1..PASSES_MAX, or a ConfigError naming it."""
    if isinstance(passes, bool) or not isinstance(passes, int) or not (1 <= passes <= PASSES_MAX):
        raise ConfigError(
            f"passes must be an integer from 1 to {PASSES_MAX}, got {passes!r}", source or None
        )
    return passes


def _seconds(solved: Solved) -> dict[str, float]:
    return {k: sum(sg.seconds[k] for sg in solved.segments) for k in ("forward", "smooth")}


def solve(
    inp: NavInputs,
    cfg: SensorConfig,
    filter_dt: float = 0.2,
    progress: Callable[[str, float], None] | None = None,
    passes: int = PASSES_DEFAULT,
) -> Passes:
    """``passes`` passes over the log (1: the plain forward filter and smoother)."""
    check_passes(passes, inp.log.source)
    solved = segments.solve_all(inp, cfg, filter_dt, progress)
    out = Passes(inp, solved, None, [_seconds(solved)])
    base = inp.aiding
    for _ in range(passes - 1):
        learned = gnss_noise.learn(out.solved, inp.imu.gyro, cfg.sources)
        noise = learned if out.noise is None else learned.compose(out.noise)
        nxt = gnss_noise.apply(inp, base, noise)
        solved = segments.solve_all(nxt, cfg, filter_dt, progress, start=out.solved)
        out = Passes(nxt, solved, noise, [*out.seconds, _seconds(solved)])
    return out
