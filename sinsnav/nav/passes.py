"""Solving a log in passes. With more than one, before the first the GNSS noise is learned
from the log where the config does not set it (:func:`sinsnav.nav.gnss_noise.match`: each
segment aligned once, forward-only runs of the filter until its innovations match what it
predicts); the first pass then filters forward and smooths each segment from the same alignment
(:func:`sinsnav.nav.segments.solve_all`) with the learned noise. Each further pass solves
the same segments again with that noise, started from the previous pass's smoothed start
(position, velocity, attitude, biases where it observed them).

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

# One pass, and the receiver's own noise, by default: measured on the real logs, the learned
# noise (tighter: scales 0.1-0.5 on u-blox hAcc) moves what the GNSS does not observe. The PX4
# hover's heading goes 2.4 -> 6.6 deg off vehicle_attitude (even with the scales bounded to
# 0.3-1.5), the dual-IMU log's pitch 1.5 -> 2.7 deg off ATT (its velocity scale is 2.1), and
# the hover's track leaves its now small sigmas (tests/test_process_real.py,
# test_recovery_real.py). ``--passes 2`` learns the noise and runs a second pass.
PASSES_DEFAULT = 1
PASSES_MAX = 5


@dataclass
class Passes:
    """The last pass's inputs (GNSS sds scaled) and solution, the noise it used (None where
    none was learned: the config sets it, or too few fixes), and per pass the seconds spent
    forward and smoothing (the noise matching's forward runs count in the first)."""

    inputs: NavInputs
    solved: Solved
    noise: GnssNoise | None
    seconds: list[dict[str, float]] = field(default_factory=list)

    def total_seconds(self) -> dict[str, float]:
        """The seconds forward and smoothing, summed over the passes."""
        return {k: sum(s[k] for s in self.seconds) for k in ("forward", "smooth")}


def check_passes(passes: int, source: str = "") -> int:
    """``passes`` as an int in 1..PASSES_MAX, or a ConfigError naming it."""
    if isinstance(passes, bool) or not isinstance(passes, int) or not (1 <= passes <= PASSES_MAX):
        raise ConfigError(
            f"passes must be an integer from 1 to {PASSES_MAX}, got {passes!r}", source or None
        )
    return passes


def _seconds(*solved: Solved) -> dict[str, float]:
    return {
        k: sum(sg.seconds[k] for s in solved for sg in s.segments) for k in ("forward", "smooth")
    }


def _learns(cfg: SensorConfig) -> bool:
    """Whether any GNSS noise is left to learn (the config does not set both)."""
    keys = gnss_noise.CONFIG_KEY.values()
    return any(cfg.sources.get(k) not in gnss_noise.EXPLICIT for k in keys)


def solve(
    inp: NavInputs,
    cfg: SensorConfig,
    filter_dt: float = 0.2,
    progress: Callable[[str, float], None] | None = None,
    passes: int = PASSES_DEFAULT,
) -> Passes:
    """``passes`` passes over the log, the first with the GNSS noise learned (see the
    module)."""
    check_passes(passes, inp.log.source)
    noise = None
    if passes > 1 and _learns(cfg):
        first = segments.solve_all(inp, cfg, filter_dt, progress, smooth=False)
        noise, runs = gnss_noise.match(inp, cfg, first, filter_dt)
        inp = gnss_noise.apply(inp, inp.aiding, noise)
        solved = segments.solve_all(inp, cfg, filter_dt, progress, first, from_smoothed=False)
        used = _seconds(first, *runs, solved)
        noise = noise if noise.learned() else None
    else:
        solved = segments.solve_all(inp, cfg, filter_dt, progress)
        used = _seconds(solved)
    out = Passes(inp, solved, noise, [used])
    for _ in range(passes - 1):
        solved = segments.solve_all(inp, cfg, filter_dt, progress, start=out.solved)
        out = Passes(inp, solved, noise, [*out.seconds, _seconds(solved)])
    return out
