"""Batch processing: many logs in one run, in parallel processes or on a Dask cluster.

The pieces, in the order a run uses them:

* :func:`plan` turns the inputs (files, folders scanned recursively for known suffixes, glob
  patterns) into :class:`Job` s, each with its output folder and name, mirroring the inputs'
  folders so that logs with the same file name (ArduPilot calls every log ``00000001.BIN``)
  never overwrite each other.
* :func:`process_one` processes one log and never raises for a bad log: it returns a
  :class:`LogRecord` (ok / failed / skipped, with a one-line reason). It skips a log whose
  outputs are up to date (same log content, config, options and sinsnav version). Every
  execution path (in-process, local worker processes, Dask workers) calls it.
* :func:`run` executes a plan: one log in this process; several in ``workers`` spawned
  processes (a worker that dies takes only its own log with it); or, given ``dask``, as tasks
  on a running ``dask.distributed`` scheduler. A batch ends with ``DIR/batch.csv``
  (:func:`write_batch_csv`), one row per log (:data:`BATCH_COLUMNS`).

Completeness on disk: :func:`sinsnav.pipeline.process_file` writes every output atomically and
the summary JSON last, and :func:`process_one` deletes a stale summary before reprocessing, so
a summary JSON marks a complete output set (listed in its ``outputs``) and says what made it.
"""

from __future__ import annotations

import contextlib
import csv
import glob
import io
import json
import math
import os
import re
import signal
import sys
import time
import traceback
import warnings
from collections import deque
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from . import __version__
from .errors import SinsnavError

# A folder holding this file is a ROS 2 bag: one log, never scanned inside.
BAG_MARKER = "metadata.yaml"

BATCH_COLUMNS = (
    "log", "status", "duration_s", "imu", "gnss", "gnss_epochs", "rejected_epochs",
    "nis_rms_pos", "nis_rms_vel", "time_s", "output", "reason",
)  # fmt: skip

OK, FAILED, SKIPPED = "ok", "failed", "skipped"

POS_COMPONENTS = ("pn", "pe", "pd")
VEL_COMPONENTS = ("vn", "ve", "vd")

_GLOB_MAGIC = re.compile(r"[*?[]")


class BatchInputError(SinsnavError):
    """The inputs of a batch are unusable as given (no such file, nothing found, two logs that
    would write the same outputs): a usage error, reported before anything is processed."""


class BatchInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`run`; ``records`` holds the logs that finished (in plan order)."""

    def __init__(self, records: list[LogRecord], total: int):
        super().__init__(f"{len(records)} of {total} logs finished")
        self.records = records
        self.total = total


@dataclass(frozen=True)
class Job:
    """One log to process.

    path : absolute path of the log (a file, or a ROS 2 bag folder).
    display : the path as the user named it (the command-line argument, or a folder argument
        joined with the log's path inside it); used in messages and ``batch.csv``.
    out_dir : absolute output folder; the outputs are ``out_dir/<stem>.*``.
    output : the outputs' prefix relative to the batch's output folder (``drone1/00000001``).
    """

    path: str
    display: str
    out_dir: str
    stem: str
    output: str
    root: str = ""  # the batch's output folder: out_dir must resolve inside it (symlinks too)


@dataclass(frozen=True)
class Plan:
    """The jobs of a run, in a stable order (sorted by input path within each argument).

    ``batch`` is true when the run is a batch (more than one log, or a folder or a glob was
    given): a batch writes ``batch.csv``; a single bare log writes only its own outputs.
    """

    jobs: tuple[Job, ...]
    out_dir: str
    batch: bool


@dataclass
class LogRecord:
    """The outcome of one log: a row of ``batch.csv`` (the fields up to ``reason``)."""

    log: str
    status: str  # ok / failed / skipped
    duration_s: float | None = None  # length of the solved trajectory (sum of its segments)
    imu: str = ""
    gnss: str = ""
    gnss_epochs: int | None = None
    rejected_epochs: int | None = None
    nis_rms_pos: float | None = None  # max over N, E, D of the RMS normalised innovation
    nis_rms_vel: float | None = None  # same for the GNSS velocity components
    time_s: float = 0.0  # wall time spent on this log in this run
    output: str = ""
    reason: str = ""
    # not in batch.csv:
    warnings: list[str] = field(default_factory=list)
    traceback: str | None = None  # for an unexpected exception (a bug)


# --------------------------------------------------------------------------------------------
# Planning: inputs -> jobs
# --------------------------------------------------------------------------------------------


def default_workers() -> int:
    """The cores this process may run on."""
    from .jit import available_cores

    return available_cores()


def _known_suffixes() -> tuple[str, ...]:
    from .readers import KNOWN_SUFFIXES

    return KNOWN_SUFFIXES


def _is_bag(p: Path) -> bool:
    return p.is_dir() and (p / BAG_MARKER).is_file()


def _stem(p: Path) -> str:
    return p.name if p.is_dir() else p.stem


def _target(log: Path, base: Path) -> Path:
    """The outputs' prefix relative to the output folder: the log's folder relative to
    ``base`` (nothing where it does not lie under it: a pattern with ``..``, ``.`` inside a
    bag folder), then its name, each part a safe file name (:func:`files.safe_name`)."""
    from .files import safe_name

    try:
        rel = log.parent.relative_to(base)
    except ValueError:
        rel = Path()
    return Path(*[safe_name(x) for x in rel.parts], safe_name(_stem(log)))


def _scan(top: Path, skip: str) -> list[Path]:
    """Logs under a folder: files with a known suffix and ROS 2 bag folders, recursively, in
    sorted order; hidden entries and the output folder ``skip`` (a real path) left out."""
    if _is_bag(top):
        return [top]
    suffixes = _known_suffixes()
    found: list[Path] = []
    for root, dirs, files in os.walk(top):
        rp = Path(root)
        keep = []
        for d in sorted(dirs):
            if d.startswith(".") or os.path.realpath(rp / d) == skip:
                continue
            if _is_bag(rp / d):
                found.append(rp / d)
            else:
                keep.append(d)
        dirs[:] = keep
        found.extend(
            rp / f for f in files if not f.startswith(".") and Path(f).suffix.lower() in suffixes
        )
    return sorted(found)


def _glob_base(pattern: str) -> Path:
    """The folder part of a pattern before its first wildcard: ``logs/*/a.bin`` -> ``logs``."""
    parts = Path(pattern).parts
    base: list[str] = []
    for part in parts[:-1]:
        if _GLOB_MAGIC.search(part):
            break
        base.append(part)
    return Path(*base) if base else Path(".")


def plan(inputs: Sequence[str | os.PathLike[str]], out_dir: str | os.PathLike[str]) -> Plan:
    """Find the logs named by ``inputs`` and where each one's outputs go.

    An input is a log file (any name: the readers sniff the content), a folder (scanned
    recursively for files with a known suffix, :data:`sinsnav.readers.KNOWN_SUFFIXES`, and ROS
    2 bag folders, which count as one log each), or a glob pattern (``*``, ``?``, ``[...]``,
    ``**``), expanded here for shells that do not; its matches are taken as given, like the
    shell's. Outputs go to ``out_dir/<folder>/<stem>.*``, ``<folder>`` being the log's folder
    relative to the folder argument (or the pattern's folder part before its first wildcard);
    a bare log argument writes ``out_dir/<stem>.*``.

    When two different logs would still get the same outputs (``a/00000001.BIN`` and
    ``b/00000001.BIN`` given as files), every log's outputs mirror its folder relative to the
    deepest folder common to all the inputs instead (``out_dir/a/00000001.*``, ...). A log
    named twice is processed once. Raises :class:`BatchInputError` for an input that does not
    exist or matches nothing, when no log is found at all, or when two logs cannot be told
    apart even so (same folder and stem: ``x.bin`` and ``x.BIN``).
    """
    out_abs = os.path.abspath(out_dir)
    out_real = os.path.realpath(out_abs)
    entries: list[tuple[Path, Path, str]] = []  # (log, base folder, display), all but display abs
    batch = False
    for arg in inputs:
        s = os.fspath(arg)
        p = Path(s)
        if p.exists():
            if p.is_dir() and not _is_bag(p):
                batch = True
                logs = _scan(p, out_real)
                if not logs:
                    warnings.warn(
                        f"{s}: no logs found in this folder (looked for "
                        f"{', '.join(_known_suffixes())} and ROS 2 bag folders)",
                        stacklevel=2,
                    )
                entries += [(lg, p, str(lg)) for lg in logs]
            else:
                entries.append((p, p.parent, s))
        elif _GLOB_MAGIC.search(s):
            batch = True
            base = _glob_base(s)
            matches = sorted(glob.glob(s, recursive=True))
            if not matches:
                raise BatchInputError("no such file or folder, and no match for this pattern", s)
            for m in matches:
                mp = Path(m)
                if mp.is_dir() and not _is_bag(mp):
                    entries += [(lg, base, str(lg)) for lg in _scan(mp, out_real)]
                else:
                    entries.append((mp, base, m))
        else:
            raise BatchInputError("no such file or folder", s)
    seen: set[str] = set()
    unique: list[tuple[Path, Path, str]] = []
    for log, base, disp in entries:
        key = os.path.realpath(log)
        if key not in seen:
            seen.add(key)
            unique.append((Path(os.path.abspath(log)), Path(os.path.abspath(base)), disp))
    if not unique:
        raise BatchInputError("no logs found in " + ", ".join(os.fspath(a) for a in inputs))

    def targets(bases: list[Path]) -> list[Path]:
        return [_target(log, b) for (log, _, _), b in zip(unique, bases, strict=False)]

    rel = targets([b for _, b, _ in unique])
    if _collisions(rel):
        common = Path(
            os.path.commonpath(
                [str(b) for _, b, _ in unique] + [str(log.parent) for log, _, _ in unique]
            )
        )
        rel = targets([common] * len(unique))
        clash = _collisions(rel)
        if clash:
            i, j = clash[0]
            raise BatchInputError(
                f"{unique[i][2]} and {unique[j][2]} would both write "
                f"{Path(out_abs, rel[i])}.*: rename one, or process them in separate runs"
            )
    jobs = tuple(
        Job(str(log), disp, str(Path(out_abs, r).parent), r.name, r.as_posix(), out_abs)
        for (log, _, disp), r in zip(unique, rel, strict=False)
    )
    return Plan(jobs, out_abs, batch or len(jobs) > 1)


def _collisions(rel: list[Path]) -> list[tuple[int, int]]:
    # case-folded, so that the layout also holds on case-insensitive file systems
    first: dict[str, int] = {}
    out = []
    for i, r in enumerate(rel):
        k = r.as_posix().casefold()
        if k in first:
            out.append((first[k], i))
        else:
            first[k] = i
    return out


# --------------------------------------------------------------------------------------------
# One log
# --------------------------------------------------------------------------------------------


def normalise_options(options: Mapping[str, Any]) -> dict[str, Any]:
    """``process_file`` keyword arguments with paths made absolute (workers may run in another
    folder, or on another machine with the same paths): ``config_file``, and every value that
    is a path object (a string may be a name, such as a built-in network model's)."""
    out = {k: os.path.abspath(v) if isinstance(v, os.PathLike) else v for k, v in options.items()}
    if out.get("config_file"):
        out["config_file"] = os.path.abspath(out["config_file"])
    nn = out.get("nn_model")
    if isinstance(nn, str) and nn and os.path.exists(nn):  # a model file, not a built-in name
        out["nn_model"] = os.path.abspath(nn)
    if "formats" in out:
        out["formats"] = tuple(out["formats"])
    return out


def _summary_path(job: Job) -> Path:
    return Path(job.out_dir, f"{job.stem}.summary.json")


def up_to_date(job: Job, options: Mapping[str, Any]) -> dict[str, Any] | None:
    """The log's existing summary if its outputs are complete and were made from the same log
    content, config, options and sinsnav version; else None.

    The cheap comparisons come first; only when they all hold is the log read to resolve its
    config (the config depends on the log's parameters) and compare ``config_sha256``.
    """
    from .files import file_sha256
    from .options import ProcessOptions
    from .pipeline import file_config, run_options

    try:
        summary = json.loads(_summary_path(job).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(summary, dict):
        return None

    opts = ProcessOptions(**options)
    recorded = run_options(opts)
    outputs = summary.get("outputs")
    if (
        summary.get("sinsnav_version") != __version__
        or summary.get("options") != recorded
        or not isinstance(outputs, list)
        or not _outputs_intact(job, outputs, summary.get("output_sha256"))
        or summary.get("input", {}).get("sha256") != file_sha256(job.path)
    ):
        return None
    try:
        cfg = file_config(job.path, opts)
    except SinsnavError:
        return None  # not decidable here: processing reports the error properly
    return summary if summary.get("config_sha256") == cfg.hash() else None


def _outputs_intact(job: Job, outputs: list[Any], hashes: Any) -> bool:
    """Every output the summary lists exists and has the SHA-256 the summary recorded (a run
    killed half way through rewriting an output set leaves files of two runs side by side)."""
    from .files import file_sha256

    if not isinstance(hashes, dict):
        return False
    summary_name = _summary_path(job).name
    for n in outputs:
        p = Path(job.out_dir, str(n))
        if str(n) == summary_name:
            if not p.is_file():
                return False
            continue
        if not p.is_file() or hashes.get(str(n)) != file_sha256(p):
            return False
    return True


def _remove_leftovers(job: Job) -> None:
    """Remove a stale summary (so that a half-rewritten output set is never marked complete)
    and the temporary files a killed run left behind (:func:`files.leftover_pattern`). Only
    while holding the prefix's lock: a concurrent run's files are never touched."""
    from .files import remove_leftovers

    try:
        _summary_path(job).unlink()
    except FileNotFoundError:
        pass
    except OSError as err:
        raise SinsnavError(
            f"cannot remove the old summary: {err.strerror}", _summary_path(job)
        ) from err
    remove_leftovers(job.out_dir, job.stem)


def _check_out_dir(job: Job) -> None:
    """The job's output folder lies inside the batch's (resolved: a mirrored folder that is
    a symlink to elsewhere is refused)."""
    from .files import is_inside

    if job.root and not is_inside(job.root, job.out_dir):
        raise SinsnavError(
            f"the output folder {job.out_dir} lies outside {job.root} "
            f"(it resolves to {os.path.realpath(job.out_dir)}): refused"
        )


def _from_summary(rec: LogRecord, summary: Mapping[str, Any]) -> None:
    segs = summary.get("segments") or []
    rec.duration_s = round(sum(s["end_s"] - s["start_s"] for s in segs), 3)
    imu = summary.get("imu") or {}
    gnss = summary.get("gnss") or {}
    rec.imu = _series(imu)
    rec.gnss = _series(gnss)
    ep = summary.get("epochs") or {}
    rec.gnss_epochs = ep.get("gnss_position")
    rec.rejected_epochs = ep.get("rejected")
    nis = summary.get("nis_rms") or {}

    def worst(comps: tuple[str, ...]) -> float | None:
        v = [nis[c] for c in comps if nis.get(c) is not None]
        return round(max(v), 4) if v else None

    rec.nis_rms_pos = worst(POS_COMPONENTS)
    rec.nis_rms_vel = worst(VEL_COMPONENTS)


def _series(d: Mapping[str, Any]) -> str:
    """``IMU[0]``: the sensor's series name and instance (as ``--imu`` numbers it)."""
    name = str(d.get("name", ""))
    inst = d.get("instance")
    return name if inst is None or name.endswith("]") else f"{name}[{inst}]"


def _reason(err: SinsnavError, job: Job) -> str:
    # the record names the log already: drop the path prefix when it is the log's own
    if err.path and os.path.abspath(err.path) == job.path:
        return err.detail
    return str(err)


def _one_line(text: str) -> str:
    return " ".join(text.split())


def process_one(
    job: Job,
    options: Mapping[str, Any] | None = None,
    force: bool = False,
    progress: Callable[[str, float], None] | None = None,
) -> LogRecord:
    """Process one log (or skip it when up to date, unless ``force``) and return its record.

    Never raises for anything a log can cause: a :class:`SinsnavError` becomes a failed record
    with its message; any other exception a failed record with its type and message, marked as
    a bug, and its traceback in ``record.traceback``. Only KeyboardInterrupt (and SystemExit)
    propagate. Warnings are collected in ``record.warnings``, not shown.

    options : keyword arguments of :func:`sinsnav.pipeline.process_file` (``config_file``,
        ``preset``, ``imu_instance``, ``rate_hz``, ``formats``, ...).
    """
    from .files import PrefixLock
    from .pipeline import process_file

    opts = normalise_options(options or {})
    rec = LogRecord(job.display, FAILED, output=job.output)
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            _check_out_dir(job)
            with PrefixLock(job.out_dir, job.stem):
                summary = None if force else up_to_date(job, opts)
                if summary is not None:
                    rec.status, rec.reason = SKIPPED, "outputs up to date"
                else:
                    _remove_leftovers(job)
                    summary = process_file(
                        job.path, job.out_dir, progress=progress, name=job.stem, **opts
                    )
                    rec.status = OK
            _from_summary(rec, summary)
        except SinsnavError as err:
            rec.reason = _one_line(_reason(err, job))
        except MemoryError:
            rec.reason = "out of memory while processing this log" + (
                " (run fewer logs at once: -j)" if _several_at_once else ""
            )
        except Exception as err:
            rec.reason = _one_line(
                f"unexpected {type(err).__name__}: {err} "
                "(a bug in sinsnav: please report it with this log)"
            )
            rec.traceback = traceback.format_exc()
    prefix = f"{job.path}: "  # the library's messages name the file: the record does
    rec.warnings = [_one_line(str(w.message).removeprefix(prefix)) for w in caught]
    rec.time_s = round(time.perf_counter() - t0, 3)
    return rec


# --------------------------------------------------------------------------------------------
# Running a plan
# --------------------------------------------------------------------------------------------


DEFAULT_BATCH_TIMEOUT_S = 3600.0  # per log in a batch; a 1-hour 400 Hz log takes ~12 s

# True in a worker process of a batch that runs several logs at once (for the hint on
# running out of memory)
_several_at_once = False


def run(
    the_plan: Plan,
    options: Mapping[str, Any] | None = None,
    *,
    workers: int | None = None,
    dask: str | None = None,
    force: bool = False,
    on_record: Callable[[LogRecord], None] | None = None,
    progress: Callable[[str, float], None] | None = None,
    timeout: float | None = None,
    on_notice: Callable[[str], None] | None = None,
) -> list[LogRecord]:
    """Process every job of the plan; returns the records in plan order, and writes
    ``batch.csv`` into the plan's output folder when the plan is a batch.

    One job runs in this process (with the per-log ``progress`` callback). Several run in
    ``workers`` (default: :func:`default_workers`) spawned processes, or, with ``dask`` (a
    scheduler address such as ``tcp://host:8786``), as tasks of that scheduler (then even a
    single job). ``on_record`` is called here, in completion order, as each log finishes;
    ``on_notice(text)`` with what local workers have to say that is not a record (that they
    are compiling the numerical kernels).
    Ctrl-C stops the workers (the logs in progress are abandoned: their outputs are atomic,
    their summary absent), writes ``batch.csv`` with the logs that finished and raises
    :class:`BatchInterrupted`.

    options : keyword arguments of :func:`sinsnav.pipeline.process_file`.
    timeout : seconds a log may take (None or 0: no limit; ignored on Dask, whose workers
        have their own limits). A log past it is stopped (its worker process killed) and
        recorded as failed. A single log with a timeout runs in a worker process too.
    """
    opts = normalise_options(options or {})
    jobs = list(the_plan.jobs)
    done: dict[int, LogRecord] = {}

    def finish(i: int, rec: LogRecord) -> None:
        done[i] = rec
        if on_record:
            on_record(rec)

    csv_path = Path(the_plan.out_dir, "batch.csv")
    try:
        if dask:
            _run_dask(_Batch(jobs, opts, force, finish), dask)
        elif len(jobs) == 1 and not timeout:
            finish(0, process_one(jobs[0], opts, force, progress))
        else:
            batch = _Batch(jobs, opts, force, finish)
            _run_local(batch, workers or default_workers(), timeout or None, on_notice)
    except KeyboardInterrupt:
        records = [done[i] for i in sorted(done)]
        if the_plan.batch:
            write_batch_csv(records, csv_path)
        raise BatchInterrupted(records, len(jobs)) from None
    records = [done[i] for i in range(len(jobs))]
    if the_plan.batch:
        write_batch_csv(records, csv_path)
    return records


# ----- local worker processes -----
#
# One pipe per worker rather than a shared queue: a worker killed while holding a shared
# queue's lock would hang the others, and with a pipe each the parent knows which log a dead
# worker had (multiprocessing.Pool loses that task; ProcessPoolExecutor fails every pending
# one).


def _interrupt_once(signum: int, frame: Any) -> None:
    # Ctrl-C reaches the workers from the terminal and again from the parent: the second must
    # not interrupt the clean-up of the first (atomic_write removing its temporary file)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    raise KeyboardInterrupt


_EXIT_INTERRUPTED = 130


def _terminated(signum: int, frame: Any) -> None:
    # SIGTERM (a timeout, the parent's clean-up): unwind, so that the lock and temporary
    # files go (a worker stuck in compiled code is killed after a grace period instead)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    raise SystemExit(128 + signal.SIGTERM)


NOTICE = "notice"  # a worker's message to the parent that is not a record: (NOTICE, text)


def _worker_main(conn: Any, several: int = 1) -> None:
    """A worker process of a batch; ``several``: how many workers run at once (each plans its
    own threads by its share of the cores: :func:`sinsnav.jit.share_cores`)."""
    global _several_at_once
    _several_at_once = several > 1
    from .jit import COMPILE_MESSAGE, available_cores, on_compile, share_cores

    if several > 1:
        share_cores(available_cores() // several)
    # a parent started with SIGINT ignored (a background job) passes that on: keep it
    if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
        signal.signal(signal.SIGINT, _interrupt_once)
    signal.signal(signal.SIGTERM, _terminated)
    # a cold numba cache: the worker compiles, the parent says so (once)
    on_compile(lambda: conn.send((NOTICE, COMPILE_MESSAGE)))
    try:
        while True:
            task = conn.recv()
            if task is None:
                return
            index, job, options, force = task
            conn.send((index, process_one(job, options, force)))
    except KeyboardInterrupt:
        sys.exit(_EXIT_INTERRUPTED)
    except (EOFError, OSError):  # the parent has gone
        return


@dataclass
class _Slot:
    proc: Any
    conn: Any
    task: tuple[int, Job] | None = None
    started: float = 0.0  # time.monotonic() when the task was sent
    started_wall: float = 0.0  # time.time() then (to compare with file times)


def _written_since(job: Job, since: float) -> dict[str, Any] | None:
    """The job's summary where this task wrote it (its file time at or after ``since``,
    ``time.time()``): the output set it marks is complete. None otherwise (an older run's
    summary is removed before a log is processed, but a worker can die before that)."""
    path = _summary_path(job)
    try:
        if path.stat().st_mtime < since:
            return None
        summary = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return summary if isinstance(summary, dict) else None


def _clean_after(job: Job, pid: int | None) -> None:
    """What a worker killed under a log leaves: its lock (held by that dead process) and its
    temporary files; the summary was removed before processing began."""
    from .files import PrefixLock, remove_leftovers

    lock = PrefixLock(job.out_dir, job.stem)
    holder = lock._holder()
    if holder is not None and pid is not None and holder[0] == pid:
        try:
            lock.path.unlink()
        except OSError:
            return
        remove_leftovers(job.out_dir, job.stem)


def _death(exitcode: int | None) -> str:
    if exitcode == _EXIT_INTERRUPTED:
        return "it was interrupted (SIGINT)"
    if exitcode is not None and exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = f"signal {-exitcode}"
        return f"killed by {name}: killed, out of memory or crashed"
    return f"exit status {exitcode}: crashed"


@dataclass
class _Batch:
    """What both runners are given: the jobs, :func:`process_one`'s options and ``force``,
    and ``finish(index, record)`` for each log done."""

    jobs: list[Job]
    options: dict[str, Any]
    force: bool
    finish: Callable[[int, LogRecord], None]


def _run_local(
    batch: _Batch,
    workers: int,
    timeout: float | None = None,
    on_notice: Callable[[str], None] | None = None,
) -> None:
    _LocalWorkers(batch, workers, timeout, on_notice).run()


class _LocalWorkers:
    """Spawned worker processes, one pipe and one log at a time each; a worker that dies or
    runs past ``timeout`` fails its log and a fresh one takes the next."""

    def __init__(
        self,
        batch: _Batch,
        workers: int,
        timeout: float | None,
        on_notice: Callable[[str], None] | None,
    ) -> None:
        import multiprocessing as mp

        self.batch, self.timeout, self.on_notice = batch, timeout, on_notice
        self.n_start = min(workers, len(batch.jobs))
        self.ctx = mp.get_context("spawn")  # no fork of a parent that may hold threads or locks
        self.pending = deque(enumerate(batch.jobs))
        self.slots: list[_Slot] = []
        self.several = self.n_start  # workers at once

    def feed(self, slot: _Slot) -> None:
        slot.task = self.pending.popleft() if self.pending else None
        slot.started, slot.started_wall = time.monotonic(), time.time()
        b = self.batch
        with contextlib.suppress(OSError):  # dead already: its sentinel says so
            slot.conn.send(None if slot.task is None else (*slot.task, b.options, b.force))

    def start(self) -> None:
        here, there = self.ctx.Pipe()
        proc = self.ctx.Process(
            target=_worker_main, args=(there, self.several), name="sinsnav-worker", daemon=True
        )
        proc.start()
        there.close()
        slot = _Slot(proc, here)
        self.slots.append(slot)
        self.feed(slot)

    def died(self, slot: _Slot, reason: str | None = None) -> None:
        slot.proc.join(1)
        assert slot.task is not None
        i, job = slot.task
        _clean_after(job, slot.proc.pid)
        summary = _written_since(job, slot.started_wall)
        if summary is not None:  # it finished its log (the set is complete) but sent nothing
            rec = LogRecord(job.display, OK, output=job.output)
            _from_summary(rec, summary)
            rec.time_s = round(time.monotonic() - slot.started, 3)
            self.batch.finish(i, rec)
            self._retire(slot)
            return
        reason = reason or (
            f"the worker process died while processing this log ({_death(slot.proc.exitcode)})"
        )
        self.batch.finish(i, LogRecord(job.display, FAILED, output=job.output, reason=reason))
        self._retire(slot)

    def overdue(self, now: float) -> None:
        """Stop every worker past the timeout, all at once (each one's grace period runs while
        the others' do: stopped one after the other, a later one would run on for the earlier
        ones' grace and finish its log). A worker whose record came in before it stopped
        finished its log: that record stands (its outputs are complete); the others' logs
        fail as timed out."""
        late = [
            s
            for s in self.slots
            if s.task is not None and self.timeout and now - s.started > self.timeout
        ]
        _stop(*(s.proc for s in late))
        for s in late:
            got = self._delivered(s)
            if got is None:
                self.died(
                    s, f"timed out: still running after {self.timeout:g} s (--timeout); stopped"
                )
            else:
                self.batch.finish(*got)
                self._retire(s)

    def _delivered(self, s: _Slot) -> tuple[int, LogRecord] | None:
        """The record a stopped worker sent for its log before it stopped (notices passed on),
        or None."""
        with contextlib.suppress(EOFError, OSError):
            while s.conn.poll():
                got = s.conn.recv()
                if got[0] == NOTICE:
                    if self.on_notice:
                        self.on_notice(got[1])
                elif s.task is not None and got[0] == s.task[0]:
                    return got
        return None

    def _retire(self, slot: _Slot) -> None:
        """A stopped worker's slot goes; a fresh worker takes the next log."""
        slot.task = None
        slot.conn.close()
        self.slots.remove(slot)
        if self.pending:
            self.start()

    def receive(self, s: _Slot) -> None:
        """What a ready worker sent: a record (then its next log), a notice, or its death."""
        try:
            got = s.conn.recv() if s.conn.poll() else None
        except (EOFError, OSError):
            got = None
        if got is None:
            if not s.proc.is_alive():
                self.died(s)
            return
        if got[0] == NOTICE:
            if self.on_notice:
                self.on_notice(got[1])
            return
        self.batch.finish(*got)
        self.feed(s)

    def loop(self) -> None:
        from multiprocessing.connection import wait

        for _ in range(self.n_start):
            self.start()
        while True:
            busy = [s for s in self.slots if s.task is not None]
            if not busy:
                break
            wait_s = None
            if self.timeout:
                first_due = min(s.started + self.timeout for s in busy)
                wait_s = max(0.05, first_due - time.monotonic())
            ready = wait([s.conn for s in busy] + [s.proc.sentinel for s in busy], wait_s)
            if not ready:
                self.overdue(time.monotonic())
                continue
            for s in busy:
                if s.conn in ready or s.proc.sentinel in ready:
                    self.receive(s)

    def run(self) -> None:
        try:
            self.loop()
        except BaseException:
            # Ctrl-C (or an error here): interrupt the workers, let them clean up, then make sure
            for s in self.slots:
                if s.proc.is_alive():
                    with contextlib.suppress(OSError):
                        os.kill(s.proc.pid, signal.SIGINT)
            _reap(self.slots, 10.0)
            raise
        _reap(self.slots, 10.0)


def _stop(*procs: Any, grace: float = 3.0) -> None:
    """SIGTERM to each (a worker unwinds, removing its lock and temporary files), then, after
    one grace period for them all, SIGKILL for any stuck in compiled code."""
    alive = [p for p in procs if p.is_alive()]
    for p in alive:
        p.terminate()
    end = time.monotonic() + grace
    for p in alive:
        p.join(max(0.0, end - time.monotonic()))
    for p in alive:
        if p.is_alive():
            p.kill()
            p.join()


def _reap(slots: Iterable[_Slot], timeout: float) -> None:
    end = time.monotonic() + timeout
    for s in slots:
        s.proc.join(max(0.0, end - time.monotonic()))
        if s.proc.is_alive():
            s.proc.terminate()
            s.proc.join(2)
        if s.proc.is_alive():
            s.proc.kill()
            s.proc.join()
        s.conn.close()


# ----- Dask -----


def _worker_version() -> str:
    return __version__


def _run_dask(batch: _Batch, address: str) -> None:
    jobs, finish = batch.jobs, batch.finish
    try:
        from distributed import Client, as_completed
    except ImportError as err:
        raise SinsnavError("--dask needs dask.distributed: pip install 'sinsnav[dask]'") from err
    try:
        client = Client(address)  # connect timeout: dask's distributed.comm.timeouts.connect
    except (OSError, TimeoutError, ValueError) as err:
        raise SinsnavError(
            f"cannot connect to the Dask scheduler at {address}: "
            f"{_one_line(str(err)) or type(err).__name__}"
        ) from err
    with client:
        try:
            client.wait_for_workers(1, timeout=60)
        except TimeoutError as err:
            raise SinsnavError(
                f"no Dask workers joined the scheduler at {address} within 60 s"
            ) from err
        try:
            versions = client.run(_worker_version)
        except Exception as err:
            raise SinsnavError(
                f"the Dask workers cannot run sinsnav ({type(err).__name__}: "
                f"{_one_line(str(err))}): install sinsnav {__version__} on "
                "every worker"
            ) from err
        other = {w: v for w, v in versions.items() if v != __version__}
        if other:
            w, v = next(iter(other.items()))
            raise SinsnavError(
                f"{len(other)} Dask worker(s) run another sinsnav version "
                f"({w}: {v}; here: {__version__}): install the same version "
                "on every worker"
            )
        futures = client.map(
            process_one,
            jobs,
            options=batch.options,
            force=batch.force,
            pure=False,
            key=[f"sinsnav-process-{i}-{os.getpid()}-{time.time_ns()}" for i in range(len(jobs))],
        )
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            for fut in as_completed(futures):
                i = index[fut.key]
                if fut.status == "finished":
                    rec = fut.result()
                else:  # the task itself failed: a worker died under it (KilledWorker), ...
                    exc = fut.exception()
                    rec = LogRecord(
                        jobs[i].display,
                        FAILED,
                        output=jobs[i].output,
                        reason=(
                            f"the Dask task failed: {type(exc).__name__}: {_one_line(str(exc))}"
                        ),
                    )
                fut.release()
                finish(i, rec)
        except BaseException:
            client.cancel(futures)
            raise


# --------------------------------------------------------------------------------------------
# The batch summary
# --------------------------------------------------------------------------------------------


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return "" if not math.isfinite(v) else f"{v:.6g}"
    return str(v)


def write_batch_csv(records: Iterable[LogRecord], path: str | os.PathLike[str]) -> Path:
    """``batch.csv`` (atomic): :data:`BATCH_COLUMNS`, one row per log; empty cells where a
    value does not apply (a failed log has no epochs)."""
    from .files import PrefixLock, atomic_write, remove_leftovers

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(BATCH_COLUMNS)
    for r in records:
        d = asdict(r)
        w.writerow([_cell(d[c]) for c in BATCH_COLUMNS])
    p = Path(path)
    name = p.name
    # two batches on one folder take turns (the write takes a moment); a killed one's
    # temporary file goes
    with PrefixLock(p.parent, name).acquire(wait_s=30.0):
        remove_leftovers(p.parent, name)
        atomic_write(p, buf.getvalue())
    return p
