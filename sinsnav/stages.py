"""The typed stages of :func:`sinsnav.pipeline.process_stream` up to the smoothed segments,
each testable alone, and each letting go of what the next does not need (a 4-hour log's
samples are most of the memory of a run):

    LogStream --prepare--> Prepared (the chosen IMU's arrays, what the outputs copy from the
      log) --solve--> Solving (the passes' segments, the camera at its triggers)
      --Solving.without_samples--> (no IMU sample, no smoothed covariance not written)
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .analysis import imu_choice
from .config import SensorConfig
from .nav import inputs, solution
from .nav import passes as nav_passes
from .options import ProcessOptions
from .outputs import events
from .outputs.events import CameraSolution
from .time import gps_offset_s
from .types import AttitudeRef, GnssData, ImuHealth, LogStream

Progress = Callable[[str, float], None]  # (stage, fraction done)


@dataclass
class Prepared:
    """A log's inputs, their streams holding no IMU sample (the chosen IMU's arrays kept:
    :func:`sinsnav.nav.inputs.without_log_samples`), with what the later stages take from
    the log's own samples: the temperature at the output rows, the IMU choice, the receiver's
    fixes, the onboard attitude and IMU health the outputs copy."""

    cfg: SensorConfig
    inputs: inputs.NavInputs
    temperature: solution.OutputTemperature
    imu_choice: dict[str, Any]
    gnss_fixes: GnssData | None
    logged: tuple[AttitudeRef | None, ImuHealth | None]  # what the outputs copy from the log
    prepare_s: float  # seconds spent preparing the inputs


@dataclass
class Solving:
    """A log solved, with what the later stages take from its IMU samples (camera, output
    temperature, IMU choice), so that :meth:`without_samples` can let them go."""

    cfg: SensorConfig
    solve: nav_passes.Passes
    camera: CameraSolution | None
    temp_c: np.ndarray
    imu_choice: dict[str, Any]
    gnss_fixes: GnssData | None
    logged: tuple[AttitudeRef | None, ImuHealth | None]
    prepare_s: float
    solved_at: float  # time.perf_counter() once the segments were solved
    # the hash of the configuration as resolved before anything was learned from the data
    # (what sinsnav.pipeline.file_config gives: batch resumption compares it)
    config_sha256: str = ""

    def without_samples(self) -> Solving:
        """This, its inputs holding no IMU sample (:func:`sinsnav.nav.inputs.without_samples`)
        and its segments no smoothed covariance but what the output rows need of it
        (:meth:`sinsnav.nav.segments.SegmentSolution.without_smoothed_cov`)."""
        inp = inputs.without_samples(self.solve.inputs)
        old = self.solve.solved
        segs = [sg.without_smoothed_cov() for sg in old.segments]
        solved = dataclasses.replace(old, segments=segs)
        return dataclasses.replace(
            self, solve=dataclasses.replace(self.solve, inputs=inp, solved=solved)
        )


def prepare(stream: LogStream, cfg: SensorConfig, options: ProcessOptions) -> Prepared:
    """The inputs of the solve (none holds ``stream``): the best-scored IMU unless ``--imu``,
    its saturation ranges, the aiding (:func:`sinsnav.nav.inputs.prepare`)."""
    t0 = time.perf_counter()
    pick = imu_choice.choose(stream, options.imu_instance)
    sat = pick.saturation_ranges()
    inp = inputs.prepare(stream, cfg, pick.instance, options.rate_hz, sat, options.vehicle)
    temperature = solution.OutputTemperature.of(inp)
    choice = pick.to_dict(inp.imu_log)
    inp = inputs.without_log_samples(inp)
    logged = (stream.attitude_ref[0] if stream.attitude_ref else None, stream.imu_health)
    dt = time.perf_counter() - t0
    return Prepared(cfg, inp, temperature, choice, stream.primary_gnss(), logged, dt)


def solve(
    prep: Prepared, options: ProcessOptions, filter_dt: float, progress: Progress | None
) -> Solving:
    """The passes over the prepared inputs (:func:`sinsnav.nav.passes.solve`), the camera at
    its triggers and the IMU temperature at the output rows."""
    solve = nav_passes.solve(
        prep.inputs, prep.cfg, filter_dt, progress, options.passes, options.learn_imu
    )
    cfg = solve.cfg or prep.cfg  # with the IMU noise learned, where it was
    inp, solved = solve.inputs, solve.solved
    t2 = time.perf_counter()
    off = gps_offset_s(inp.aiding.gnss, inp.aiding.delay_s)
    camera = events.camera_at_triggers(inp, solved, cfg.camera, off)
    temp_c = prep.temperature.at(solved)
    choice, fixes, logged = prep.imu_choice, prep.gnss_fixes, prep.logged
    return Solving(
        cfg, solve, camera, temp_c, choice, fixes, logged, prep.prepare_s, t2, prep.cfg.hash()
    )
