"""``sinsnav process LOG... -o DIR``: smooth flight logs and write the corrected trajectory.

Thin: :mod:`sinsnav.batch` finds the logs, runs them (here, in worker processes or on Dask)
and writes ``batch.csv``; this module parses options and shows progress and results.
Every option the batch itself does not consume (``--config``, ``--preset``, ``--imu``,
``--rate``, ``--format``, ...) is passed through as the keyword argument of the same name of
:func:`sinsnav.pipeline.process_file`, a field of :class:`sinsnav.options.ProcessOptions`: a
new per-log option is one ``click.option`` here and one field there (and a line in
:func:`sinsnav.outputs.summary.run_options` if it changes outputs).
"""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path

import click

from . import options as opt
from .common import TERMINAL, StageProgress, StatusLine, fail, handle_errors, on_sigterm, say


class _BatchBar(StatusLine):
    """One progress line for a batch on stderr (only on a terminal, never with --quiet)."""

    def __init__(self, total: int, enabled: bool):
        super().__init__()
        self.total = total
        self.enabled = enabled and self.file.isatty()
        self.counts = {"ok": 0, "skipped": 0, "failed": 0}
        self.t0 = time.monotonic()

    def count(self, status: str) -> None:
        self.counts[status] = self.counts.get(status, 0) + 1

    def draw(self) -> None:
        if not self.enabled:
            return
        n = sum(self.counts.values())
        fill = int(25 * n / max(self.total, 1))
        el = int(time.monotonic() - self.t0)
        self.show(
            f"[{'#' * fill:25s}] {n}/{self.total} logs: {self.counts['ok']} ok, "
            f"{self.counts['skipped']} skipped, {self.counts['failed']} failed "
            f"{el // 3600}:{el // 60 % 60:02d}:{el % 60:02d}"
        )


def _fmt(v: float | None, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def _report(rec, quiet: bool, single: bool) -> None:
    """The line for one finished log (failures also with --quiet)."""
    if not quiet:
        for w in rec.warnings:
            say(f"sinsnav: warning: {rec.log}: {w}")
    if rec.status == "failed":
        say(
            f"sinsnav: error: {rec.log}: {rec.reason}"
            if single
            else f"{rec.log}: failed: {rec.reason}"
        )
        if rec.traceback:
            for line in rec.traceback.rstrip().splitlines():
                say(line)
    elif quiet:
        return
    elif rec.status == "skipped":
        say(f"{rec.log}: skipped ({rec.reason})")
    else:
        say(
            f"{rec.log}: ok, {_fmt(rec.duration_s, '.0f')} s solved with {rec.imu} + "
            f"{rec.gnss}, {rec.gnss_epochs} GNSS epochs ({rec.rejected_epochs} rejected), "
            f"NIS rms pos {_fmt(rec.nis_rms_pos, '.2f')} vel {_fmt(rec.nis_rms_vel, '.2f')}; "
            f"{rec.time_s:.1f} s"
        )


@opt.command("process", short_help="Smooth logs and write the corrected trajectory.")
@click.argument("logs", nargs=-1, required=True)
@opt.output_folder("Output folder (created if missing).")
@opt.config()
@opt.preset()
@opt.imu()
@click.option(
    "--rate",
    "rate_hz",
    type=click.FloatRange(min=0, min_open=True),
    default=None,
    help="Output rate in Hz (default: min(50, IMU rate)).",
)
@click.option(
    "--format",
    "formats",
    multiple=True,
    type=click.Choice(["csv", "mcap"]),
    default=("csv",),
    show_default=True,
    help="Output format (repeatable): csv, and/or mcap (NAME.mcap for Foxglove).",
)
@opt.imu_topic()
@opt.gnss_topic()
@opt.reader()
@click.option(
    "--nn",
    "nn_model",
    metavar="MODEL",
    default=None,
    callback=opt.check_model,
    help="Correct the heading with the paper's network where it is unobservable: a "
    "model file of 'sinsnav train-nn', or paper-table1 (the paper's weights, a "
    "demonstration). Adds yaw_nn_deg, nn_applied to NAME.trajectory.csv, "
    "dphi_y_body_arcmin, dphi_z_nn_arcmin, nn_applied to NAME.states.csv and "
    'an "nn" block to the summary.',
)
@click.option(
    "--images",
    type=click.Path(exists=True, file_okay=False, resolve_path=True, path_type=Path),
    default=None,
    metavar="DIR",
    help="A folder of the flight's photos (one log only): their file names go "
    "into NAME.geotags.csv and NAME.events.csv, paired with the camera "
    "triggers by --match; also writes NAME.geo.txt (OpenDroneMap).",
)
@click.option(
    "--match",
    type=click.Choice(["order", "exif"]),
    default="order",
    show_default=True,
    help="Pair photos with triggers: order (the k-th photo by name is the k-th "
    "trigger) or exif (by EXIF capture time, the camera clock's offset "
    "estimated; see sinsnav/events.py).",
)
@click.option(
    "--passes",
    type=click.IntRange(min=1, max=5),
    default=1,
    show_default=True,
    help="Forward filter and smoother this many times: each pass after the first "
    "starts from the previous pass's smoothed start state and "
    "uses the GNSS noise learned from its innovations (the summary's "
    "gnss_noise_scale).",
)
@click.option(
    "--learn-imu/--no-learn-imu",
    "learn_imu",
    default=True,  # sinsnav.nav.passes.LEARN_IMU_DEFAULT (tested equal)
    show_default=True,
    help="Learn the IMU's noise level (the gyro's and the accelerometer's white noise and "
    "biases, each a factor on the config's or preset's noise keys) from the GNSS "
    "innovations of forward runs, where the config does not set it, never below what the "
    "log's rest measures (a log without one is not learned; the summary's "
    "imu_noise_scale). --no-learn-imu: the config's or preset's noise as it is.",
)
@click.option(
    "--vehicle",
    type=click.Choice(["auto", "air", "ground"]),
    default="auto",
    show_default=True,
    help="ground: a wheeled vehicle (no sideways or vertical velocity in its frame, the "
    "wheel odometry's speed where the log has it); air: none of that; auto: from the "
    "log's vehicle type, its odometry, else the motion (the summary's vehicle block).",
)
@click.option(
    "-j",
    "--jobs",
    type=click.IntRange(min=1),
    help="Logs processed at once, each in its own process (default: the cores available).",
)
@click.option(
    "--dask",
    "dask_address",
    metavar="ADDRESS",
    default=None,
    help="Send the logs to this running dask.distributed scheduler "
    "(tcp://host:8786) instead; needs the 'dask' extra.",
)
@click.option(
    "--timeout",
    "timeout_s",
    type=click.FloatRange(min=0),
    default=None,
    metavar="S",
    help="Stop a log still running after S seconds and record it as failed "
    "(default: none for one log, 3600 s per log in a batch; 0: no "
    "limit). Not applied on --dask.",
)
@click.option(
    "--force",
    is_flag=True,
    help="Reprocess logs whose outputs are up to date (default: skip them).",
)
@opt.quiet()
@handle_errors
def command(logs, out_dir, jobs, dask_address, timeout_s, force, quiet, **process_options):
    """Smooth each LOG (forward Kalman filter + RTS smoother) and write, per log,
    NAME.trajectory.csv, NAME.forward.csv, NAME.states.csv, NAME.innovations.csv and
    NAME.summary.json (written last) into the output folder; for a log with camera
    triggers also NAME.events.csv (the camera's smoothed position and attitude at every
    trigger) and NAME.geotags.csv (the same for photogrammetry tools).

    \b
    A LOG is a log file, a folder (searched recursively for known log suffixes; a ROS 2 bag
    folder counts as one log) or a quoted glob pattern (logs/**/*.BIN). Outputs mirror the
    logs' folders relative to the folder (or the pattern's fixed part) given:
    logs/drone1/00000001.BIN -> DIR/drone1/00000001.*; a log named directly writes
    DIR/NAME.*. When two logs named directly share a name, the outputs mirror their folders
    relative to their deepest common folder. A batch (several logs, a folder or a pattern)
    also writes DIR/batch.csv, one row per log.

    \b
    A log whose outputs were made from the same log, config, options and sinsnav version is
    skipped (--force to redo it), so an interrupted batch finishes when run again. A log that
    fails is reported and the others go on. Exit status: 0 all ok or skipped, 1 some failed,
    2 usage error, 130 interrupted.
    """
    from sinsnav import batch
    from sinsnav.files import terminal_safe

    on_sigterm()
    if jobs is not None and dask_address:
        raise click.UsageError(
            "give -j or --dask, not both (Dask workers set their own parallelism)"
        )
    try:
        with warnings.catch_warnings():
            if quiet:  # "a folder without logs" is not an error
                warnings.simplefilter("ignore")
            plan = batch.plan(logs, out_dir)
    except batch.BatchInputError as err:
        raise click.UsageError(terminal_safe(str(err))) from None
    if process_options.get("images") and len(plan.jobs) > 1:
        raise click.UsageError("--images names the photos of one flight: give one log")
    single = len(plan.jobs) == 1 and not dask_address
    if single and not timeout_s:  # this process runs the log: a cold cache on two cores
        from sinsnav import jit

        jit.compile_in_helper("sinsnav.nav.first_run")
    prog = StageProgress(terminal_safe(plan.jobs[0].display), not quiet) if single else None
    bar = _BatchBar(len(plan.jobs), not quiet and not single)

    def on_record(rec) -> None:
        TERMINAL.clear()  # the progress line goes before the log's own line
        _report(rec, quiet, not plan.batch)
        bar.count(rec.status)
        bar.draw()

    def on_notice(text: str) -> None:
        from sinsnav import jit

        if text == jit.COMPILE_MESSAGE:  # a worker compiles: said once, as for this process
            jit.compiling_elsewhere()
        else:
            TERMINAL.note(text, once=True)

    bar.draw()
    stopped = None
    try:
        if timeout_s is None and plan.batch:
            timeout_s = batch.DEFAULT_BATCH_TIMEOUT_S
        records = batch.run(
            plan,
            process_options,
            workers=jobs,
            dask=dask_address,
            force=force,
            on_record=on_record,
            progress=prog,
            timeout=timeout_s or None,
            on_notice=on_notice,
        )
    except batch.BatchInterrupted as exc:
        stopped = exc
    finally:
        TERMINAL.clear()
    if stopped is not None:
        fail(
            "interrupted"
            if stopped.total == 1
            else f"interrupted: {len(stopped.records)} of {stopped.total} logs finished; run the "
            "same command again to process the rest",
            130,
        )
    failed = sum(r.status == "failed" for r in records)
    if plan.batch and not quiet:
        skipped = sum(r.status == "skipped" for r in records)
        n = len(records)
        say(
            f"{n} log{'s' * (n != 1)}: {n - failed - skipped} ok, {skipped} "
            f"skipped, {failed} failed; {Path(plan.out_dir, 'batch.csv')}"
        )
    if failed:
        sys.exit(1)
