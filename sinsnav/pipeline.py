"""Processing one log: named stages, each in the module of its kind, taking and giving typed
values (docs/ARCHITECTURE.md has the map):

    LogStream --nav.inputs.prepare--> NavInputs --nav.passes.solve--> Solved (segments.solve_all,
      once per pass)
      --nav.solution.join--> Joined (+ outputs.events.camera_at_triggers: CameraSolution)
      --outputs.summary.build--> ProcessResult --apply_network--> --outputs.write_run-->

The stages up to the smoothed segments, and what each lets go of, are in
:mod:`sinsnav.stages`. :func:`process_stream` is the library core (no files);
:func:`process_file` reads a log, processes it and writes the outputs (:mod:`sinsnav.outputs`).
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from . import config as _config
from . import stages
from .analysis import sensor_model
from .config import SensorConfig
from .files import BackgroundHash, safe_name
from .memory import release_freed_memory, return_free_pages
from .nav import passes as nav_passes
from .nav import solution
from .nav.filter import FilterHistory
from .nav.solution import Solution
from .nn.model import NNModel, load_model
from .options import DEFAULT_OPTIONS, ProcessOptions
from .outputs import events
from .outputs import summary as out_summary
from .outputs.events import CameraSolution
from .outputs.summary import run_options
from .stages import Progress, Solving
from .types import AttitudeRef, GnssData, ImuHealth, LogStream

if TYPE_CHECKING:
    from .nn.apply import NNApplication

FILTER_DT_S = 0.2  # the filter's epoch step where no measurement comes sooner


@dataclass
class ProcessResult:
    """A processed log: its smoothed and forward solutions, the IMU temperature and the GPS
    time (week, time of week s) at the output rows, the innovations (rows of
    :data:`sinsnav.nav.filter.INNOVATION_COLUMNS`), the summary, the filter histories."""

    smoothed: Solution
    forward: Solution
    temp_c: np.ndarray  # (K,) IMU temperature at output times (NaN where not logged)
    gps_time: tuple[np.ndarray, np.ndarray] | None  # (week, tow_s) at output times
    innovations: Sequence[tuple]
    summary: dict[str, Any]
    histories: list[FilterHistory] = field(default_factory=list)
    gnss_fixes: GnssData | None = None  # the receiver's raw fixes on the log clock (MCAP)
    nn: NNApplication | None = None  # the network's heading correction, with --nn
    camera: CameraSolution | None = None  # the camera at every trigger; None without any
    onboard_attitude: AttitudeRef | None = None  # the log's (first) onboard estimate, its clock
    imu_health: ImuHealth | None = None  # the log's IMU health records where read


def apply_network(res: ProcessResult, model: NNModel, label: str | None) -> ProcessResult:
    """The network's heading correction where the heading is unobservable (numpy only)."""
    from .nn.apply import apply_to_result

    res.nn = apply_to_result(model, res, label)
    res.summary["nn"] = res.nn.summary
    return res


def process_stream(
    stream: LogStream,
    cfg: SensorConfig,
    options: ProcessOptions = DEFAULT_OPTIONS,
    *,
    filter_dt: float = FILTER_DT_S,
    progress: Progress | None = None,
    nn_model: NNModel | None = None,
) -> ProcessResult:
    """Smooth one log's stream. Raises MissingDataError when it has no IMU or no GNSS fix.

    Of the ``options``, ``imu_instance``, ``rate_hz``, ``passes`` and ``vehicle`` apply here:
    ``passes``, forward filter and smoother this many times, each pass after the first from
    the previous one's smoothed start with the GNSS noise learned from its innovations
    (:mod:`sinsnav.nav.passes`); ``vehicle``, ``air``, ``ground`` (non-holonomic
    constraints, wheel odometry) or ``auto`` (from the log's type, its odometry, else the
    motion: :func:`sinsnav.nav.vehicle.detect`).

    ``nn_model``: also correct the heading with the paper's network where it is unobservable
    (:mod:`sinsnav.nn.apply`): ``result.nn`` and ``summary["nn"]``, which names the model by
    ``options.nn_model``."""
    solving = _solve(stream, cfg, options, filter_dt, progress)
    return _result(solving, nn_model, options)


def _solve(
    stream: LogStream,
    cfg: SensorConfig,
    options: ProcessOptions,
    filter_dt: float,
    progress: Progress | None,
) -> Solving:
    """:func:`process_stream`'s stages up to the smoothed segments (and the camera)."""
    return stages.solve(stages.prepare(stream, cfg, options), options, filter_dt, progress)


def _result(s: Solving, nn_model: NNModel | None, options: ProcessOptions) -> ProcessResult:
    """:func:`process_stream`'s stages after :func:`_solve`: join, summary."""
    cfg, solve, inp, solved = s.cfg, s.solve, s.solve.inputs, s.solve.solved
    joined = solution.join(inp, solved, s.temp_c)
    compose_s = time.perf_counter() - s.solved_at
    timing = {"prepare": s.prepare_s, **solve.total_seconds(), "compose": compose_s}
    summary = out_summary.build(inp, solved, joined, cfg, timing)
    summary.update(solve.summary(), imu_choice=s.imu_choice, sensor_model_learned=cfg.learned)
    summary["config_sha256"] = s.config_sha256 or summary["config_sha256"]
    if s.camera is not None:
        summary["camera"] = events.summary(s.camera)
    summary.update(out_summary.logged(*s.logged))
    res = ProcessResult(
        joined.smoothed,
        joined.forward,
        joined.temp_c,
        joined.gps_time,
        joined.innovations,
        summary,
        [sg.hist for sg in solved.segments],
        gnss_fixes=s.gnss_fixes,
        camera=s.camera,
        onboard_attitude=s.logged[0],
        imu_health=s.logged[1],
    )
    return res if nn_model is None else apply_network(res, nn_model, options.nn_label)


def resolve_config(
    stream: LogStream, options: ProcessOptions = DEFAULT_OPTIONS, overrides: dict | None = None
) -> SensorConfig:
    """The configuration of a log under ``options`` (its ``config_file`` and ``preset``:
    :func:`sinsnav.config.resolve_config`), with the sensor model learned from the data of
    the IMU it will be solved with (``imu_instance``) and ``overrides`` (config tables)."""
    learned = sensor_model.learn(stream, options.preset, options.imu_instance)
    return _config.resolve_config(stream, options.config_file, options.preset, overrides, learned)


def file_config(path: str | Path, options: ProcessOptions = DEFAULT_OPTIONS) -> SensorConfig:
    """The configuration :func:`process_file` would use for the log at ``path``, without
    processing it: reads the log (with the same reader options) for its parameters; its
    warnings are dropped here, processing reports them. ``file_config(...).hash()`` is the
    summary's ``config_sha256``."""
    from .readers import read_log

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        stream = read_log(path, reader=options.reader, **options.read_options())
    return resolve_config(stream, options)


def process_file(
    path: str | Path,
    out_dir: str | Path,
    config_file: str | Path | None = None,
    *,
    progress: Progress | None = None,
    name: str | None = None,
    **options: Any,
) -> dict[str, Any]:
    """Read, process and write one log; returns its summary. ``config_file`` and the keyword
    ``options`` are the fields of :class:`sinsnav.options.ProcessOptions`: ``imu_topic`` /
    ``gnss_topic``, a ROS bag's topics; ``reader``, a DataFlash log's decoder
    (:func:`sinsnav.readers.read_log`); ``nn_model``, a model file of ``train-nn`` or a
    built-in name (``paper-table1``); ``images``, the flight's photos, matched to the triggers
    by ``match`` (``order`` or ``exif``; :mod:`sinsnav.outputs.events`); ``passes``,
    ``vehicle``: :func:`process_stream`. ``progress(stage, fraction)``: as the stages go."""
    from . import outputs
    from .readers import read_log

    t0 = time.perf_counter()
    opts = ProcessOptions(config_file=config_file, **options)
    say: Progress = progress or (lambda _stage, _fraction: None)
    release_freed_memory()
    model = None if opts.nn_model is None else load_model(opts.nn_model)  # a bad one fails first
    nav_passes.check_passes(opts.passes)
    say("read", 0.0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        stream = read_log(path, reader=opts.reader, **opts.read_options())
    for w in caught:
        warnings.warn(str(w.message), stacklevel=2)
    t_read = time.perf_counter() - t0
    say("read", 1.0)
    # hashed on the second core while it is solved (after the read: a file the reader
    # refuses, such as a FIFO, is never opened here)
    sha256 = BackgroundHash(path)
    prep = stages.prepare(stream, resolve_config(stream, opts), opts)
    # the decoded log (every IMU instance at full rate): the solve needs only the chosen IMU's
    # arrays (its time stamps and temperatures go before the forward pass)
    del stream
    solving = stages.solve(prep, opts, FILTER_DT_S, progress)
    del prep
    solving = solving.without_samples()
    res = _result(solving, model, opts)
    del solving  # the smoothed covariances and the segments' sources: not written
    res.histories = []  # nor the filter histories (4 h at 400 Hz: 130 MB kept through writing)
    if opts.images is not None:
        res.camera = events.attach_images(res.camera, path, opts.images, opts.match)
        if res.camera is not None:
            res.summary["camera"] = events.summary(res.camera)
    res.summary["input"]["sha256"] = sha256.result()
    res.summary["options"] = run_options(opts)
    res.summary["timing_s"] = {"read": round(t_read, 4), **res.summary["timing_s"]}
    stem = safe_name(name or (Path(path).stem if Path(path).is_file() else Path(path).name))
    return_free_pages()  # what the stages before freed, before the writing's buffers
    say("write", 0.0)
    outputs.write_run(res, Path(out_dir), stem, opts.formats, t0)
    say("write", 1.0)
    return res.summary
