"""Solving a log in passes. Before the first, the GNSS position fixes are thinned to the
correlation time of their errors where their innovations say they are correlated
(:func:`sinsnav.nav.gnss_corr.learn`: from the first run, forward runs from the same
alignment); a log whose innovations are white keeps its first run as the solution. With more
than one, before the first the GNSS noise is learned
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

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..config import SensorConfig
from ..errors import ConfigError
from . import gnss_corr, gnss_noise, imu_noise, segments
from .gnss_corr import GnssCorrelation
from .gnss_noise import GnssNoise
from .imu_noise import ImuNoise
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
LEARN_IMU_DEFAULT = True


@dataclass
class Passes:
    """The last pass's inputs (GNSS position fixes thinned, sds scaled) and solution, the
    noise it used (None where none was learned: the config sets it, or too few fixes), per
    pass the seconds spent forward and smoothing (the forward runs of the noise matching and
    of the correlation count in the first), and the GNSS position errors' correlation."""

    inputs: NavInputs
    solved: Solved
    noise: GnssNoise | None
    seconds: list[dict[str, float]] = field(default_factory=list)
    correlation: GnssCorrelation | None = None
    cfg: SensorConfig | None = None  # the configuration solved with (IMU noise learned)
    imu_noise: ImuNoise | None = None  # the IMU noise search, where it ran

    def total_seconds(self) -> dict[str, float]:
        """The seconds forward and smoothing, summed over the passes."""
        return {k: sum(s[k] for s in self.seconds) for k in ("forward", "smooth")}

    def summary(self) -> dict[str, Any]:
        """The summary's record of the passes: how many, and what was learned for the last."""
        out: dict[str, Any] = {"passes": len(self.seconds)}
        if self.noise is not None:
            out["gnss_noise_scale"] = self.noise.to_dict()
        if self.correlation is not None:
            out["gnss_correlation"] = self.correlation.to_dict()
        if self.imu_noise is not None:
            out["imu_noise_scale"] = self.imu_noise.to_dict()
        return out


def check_passes(passes: int, source: str = "") -> int:
    """``passes`` as an int in 1..PASSES_MAX, or a ConfigError naming it."""
    if isinstance(passes, bool) or not isinstance(passes, int) or not (1 <= passes <= PASSES_MAX):
        raise ConfigError(
            f"passes must be an integer from 1 to {PASSES_MAX}, got {passes!r}", source or None
        )
    return passes


def _seconds(*solved: Solved, runs: Sequence[dict[str, float]] = ()) -> dict[str, float]:
    """The seconds forward and smoothing of ``solved``, and of ``runs`` (the IMU noise
    search's, by their seconds alone)."""
    parts = [s.seconds() for s in solved] + list(runs)
    return {k: sum(p[k] for p in parts) for k in ("forward", "smooth")}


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
    learn_imu: bool = LEARN_IMU_DEFAULT,
) -> Passes:
    """``passes`` passes over the log, the first with the GNSS position fixes thinned to
    their correlation time and, with more than one, the GNSS noise learned (see the
    module); with ``learn_imu``, before all that the IMU noise the config does not set
    learned from the GNSS innovations (:func:`sinsnav.nav.imu_noise.learn`)."""
    check_passes(passes, inp.log.source)
    imu = None
    learn_runs: list[dict[str, float]] = []  # the IMU noise search's runs, by their seconds
    if learn_imu:
        imu, learn_runs = imu_noise.learn(inp, cfg, filter_dt, progress)
        cfg = imu_noise.scaled(cfg, imu.factors, imu.keys, imu.overrides)
    learn_noise = passes > 1 and _learns(cfg)
    # one pass: the first run is the solution where the errors are white (no extra cost)
    first = segments.solve_all(inp, cfg, filter_dt, progress, smooth=not learn_noise)
    corr, inp, fwd = gnss_corr.learn(inp, cfg, first, filter_dt)
    made = [first] + ([fwd] if fwd is not None else [])  # for their seconds
    noise = None
    if learn_noise:
        if corr.thinned() and fwd is None:
            fwd = segments.solve_all(
                inp, cfg, filter_dt, start=first, smooth=False, from_smoothed=False
            )
            made.append(fwd)
        noise, runs = gnss_noise.match(inp, cfg, fwd or first, filter_dt)
        made += runs
        inp = gnss_noise.apply(inp, inp.aiding, noise)
        noise = noise if noise.learned() else None
    solved = first
    if learn_noise or corr.thinned():
        solved = segments.solve_all(inp, cfg, filter_dt, progress, first, from_smoothed=False)
        made.append(solved)
    out = Passes(inp, solved, noise, [_seconds(*made, runs=learn_runs)], corr, cfg, imu)
    for _ in range(passes - 1):
        solved = segments.solve_all(inp, cfg, filter_dt, progress, start=out.solved)
        out = Passes(inp, solved, noise, [*out.seconds, _seconds(solved)], corr, cfg, imu)
    return out
