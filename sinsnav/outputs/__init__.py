"""Writers of ``process``'s outputs, all atomic (temporary file in the same folder, then
rename), so an interrupted run never leaves half a file.

Files per log (``<name>`` = the log's file name without its suffix):

* ``<name>.trajectory.csv`` smoothed solution, ``<name>.forward.csv`` forward-only solution;
  columns :data:`TRAJECTORY_COLUMNS`, then ``gps_week, gps_tow_s`` where the log gives GPS
  time, then :data:`EXTRA_COLUMNS`.
* ``<name>.states.csv`` smoothed sensor errors and attitude-error signals, :data:`STATES_COLUMNS`.
* ``<name>.events.csv`` and ``<name>.geotags.csv`` (and ``<name>.geo.txt`` with ``--images``)
  where the log has camera triggers: :mod:`sinsnav.outputs.events` documents the columns.
* With ``process --nn``: :data:`NN_TRAJECTORY_COLUMNS` after the trajectory's columns
  and :data:`NN_STATES_COLUMNS` after the states' (``<name>.forward.csv`` unchanged).
* ``<name>.innovations.csv`` one row per measurement event and component.
* ``<name>.onboard.csv`` where the log has an onboard attitude estimate: that estimate as
  logged, :data:`ONBOARD_COLUMNS` (its record is named in the summary's ``onboard_attitude``);
  ``<name>.vibration.csv`` where it has vibration records (ArduPilot VIBE),
  :data:`VIBRATION_COLUMNS`. The report compares against them without the log.
* ``<name>.summary.json``.
* ``<name>.mcap`` with ``--format mcap``: the same results for Foxglove
  (:mod:`sinsnav.outputs.mcap`).
"""

from __future__ import annotations

import contextlib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from ..files import atomic_write, file_sha256
from .csv import (
    innovations_spec,
    nn_columns,
    onboard_spec,
    states_spec,
    table_chunks,
    trajectory_spec,
    vibration_spec,
)

# The CSVs are written in this many threads at once: their number formatting runs in a
# compiled kernel that releases the GIL, so a second core formats one table while the
# first formats another. Three, on two cores: the three large tables (trajectory, forward,
# states, ~35 MB each at 1 h) then share both cores to the end, where two threads left one
# core idle while the other wrote the last large table (1 h: write 1.14-1.27 -> 0.95-1.06 s;
# 4 h: 4.59 -> 4.14 s, the peak unchanged at 915 MB: it is the forward pass's).
WRITE_THREADS = 3


def write_all(
    res,
    out_dir: Path,
    stem: str,
    formats: tuple[str, ...] = ("csv",),
    digests: dict[str, str] | None = None,
) -> list[Path]:
    """Write the CSV (and other requested) outputs of a :class:`ProcessResult`. Interrupted
    (Ctrl-C, a batch's timeout, any error), it removes what it had written, once the files
    being written are done (no half-written set of this run is left). ``digests``: receives
    the SHA-256 of the files it hashed while writing them (by file name)."""
    done: list[Path] = []
    try:
        return _write_all(res, out_dir, stem, formats, done, {} if digests is None else digests)
    except BaseException:
        _remove(done)
        raise


def _remove(paths: list[Path]) -> None:
    for p in paths:
        with contextlib.suppress(OSError):
            p.unlink()


def _write_all(
    res,
    out_dir: Path,
    stem: str,
    formats: tuple[str, ...],
    done: list[Path],
    digests: dict[str, str],
) -> list[Path]:
    """:func:`write_all`: the files in the order of the tables, and each in ``done`` as soon
    as it is complete; the CSVs' SHA-256, hashed as they are written, in ``digests``."""
    written: list[Path] = []
    if "csv" in formats:
        nn = getattr(res, "nn", None)
        nn_traj, nn_states = nn_columns(nn) if nn is not None else ((), ())
        # each table is built in its worker and streamed to its file in blocks of rows
        tables = {
            f"{stem}.trajectory.csv": lambda: trajectory_spec(
                res.smoothed, res.temp_c, res.gps_time, nn_traj
            ),
            f"{stem}.forward.csv": lambda: trajectory_spec(res.forward, res.temp_c, res.gps_time),
            f"{stem}.states.csv": lambda: states_spec(res.smoothed, res.temp_c, nn_states),
            f"{stem}.innovations.csv": lambda: innovations_spec(res.innovations),
        }
        att, health = getattr(res, "onboard_attitude", None), getattr(res, "imu_health", None)
        if att is not None and len(att):  # only for logs with an onboard estimate
            tables[f"{stem}.onboard.csv"] = lambda: onboard_spec(att)
        if health is not None and health.vibe:  # only for logs with vibration records
            tables[f"{stem}.vibration.csv"] = lambda: vibration_spec(health)

        def write(name: str) -> Path:
            sha = atomic_write(out_dir / name, table_chunks(*tables[name]()), digest=True)
            assert sha is not None
            digests[name] = sha  # dict and list updates are atomic: no lock needed
            done.append(out_dir / name)
            return out_dir / name

        pool = ThreadPoolExecutor(WRITE_THREADS)
        try:
            written += [f.result() for f in [pool.submit(write, name) for name in tables]]
        finally:  # interrupted: the files not begun are dropped, those begun are finished
            pool.shutdown(wait=True, cancel_futures=True)
        if getattr(res, "camera", None) is not None:  # only for logs with triggers
            from .events import write_event_files

            written += write_event_files(res.camera, out_dir, stem, done)
    if "mcap" in formats:
        from .mcap import write_mcap

        written.append(write_mcap(res, out_dir / f"{stem}.mcap"))
        done.append(written[-1])
    return written


def write_run(res, out_dir: Path, stem: str, formats: tuple[str, ...], started: float) -> None:
    """Write every output of a processed log (:func:`write_all`), then its summary, which
    gets the list of files written and the time spent (``started``: the run's
    ``time.perf_counter()`` at its start)."""
    import time

    from .summary import write_summary

    tw = time.perf_counter()
    digests: dict[str, str] = {}
    written = write_all(res, out_dir, stem, formats, digests)
    try:
        # the summary is written last: its presence, with this list and the outputs' hashes,
        # marks a complete output set (resumption compares the hashes)
        res.summary["outputs"] = [p.name for p in written] + [f"{stem}.summary.json"]
        res.summary["output_sha256"] = {
            p.name: digests[p.name] if p.name in digests else file_sha256(p) for p in written
        }
        res.summary["timing_s"]["write"] = round(time.perf_counter() - tw, 4)
        res.summary["timing_s"]["total"] = round(time.perf_counter() - started, 4)
        write_summary(res.summary, out_dir, stem)
    except BaseException:  # interrupted before the set was marked complete: none of it stays
        _remove(written)
        raise
