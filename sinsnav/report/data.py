"""The outputs of ``process`` for one log, read back for the report.

A report needs all five files of an output prefix ``DIR/<name>``: ``<name>.trajectory.csv``,
``<name>.forward.csv``, ``<name>.states.csv``, ``<name>.innovations.csv`` and
``<name>.summary.json`` (see :mod:`sinsnav.outputs`). This module only reads; it knows nothing
about figures or verdicts.
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import SinsnavError
from ..outputs.csv import (
    INNOVATION_COLUMNS,
    ONBOARD_COLUMNS,
    STATES_COLUMNS,
    TRAJECTORY_COLUMNS,
    VIBRATION_COLUMNS,
)

#: Suffixes of the files of an output prefix, in the order they are looked for.
OUTPUT_SUFFIXES = (
    ".trajectory.csv",
    ".forward.csv",
    ".states.csv",
    ".innovations.csv",
    ".summary.json",
)
REPORT_SUFFIX = ".report.html"


Columns = dict[str, np.ndarray]


def split_prefix(arg: str | Path) -> Path | None:
    """The output prefix ``DIR/<name>`` that ``arg`` names, or None if it names none.

    ``arg`` may be the prefix itself or any one of its files (``DIR/<name>.summary.json``,
    ``DIR/<name>.report.html``, ...). The prefix counts as named when its summary or its
    trajectory exists.
    """
    s = str(arg)
    for suffix in (*OUTPUT_SUFFIXES, REPORT_SUFFIX):
        if s.endswith(suffix):
            return Path(s[: -len(suffix)])
    p = Path(s)
    if Path(s + ".summary.json").is_file() or Path(s + ".trajectory.csv").is_file():
        return p
    return None


def output_path(prefix: Path, suffix: str) -> Path:
    return prefix.with_name(prefix.name + suffix)


def _fill_empty(body: str) -> str:
    """CSV text with every empty field written ``nan`` (plain string replacement: a regular
    expression over an hour of rows took longer than parsing them)."""
    body = body.rstrip("\n")
    # between two commas (twice: ",,," holds two), at a line's start or end
    body = body.replace(",,", ",nan,").replace(",,", ",nan,")
    body = body.replace("\n,", "\nnan,").replace(",\n", ",nan\n")
    if body.startswith(","):
        body = "nan" + body
    if body.endswith(","):
        body += "nan"
    return body


def _read_numeric(path: Path, required: tuple[str, ...]) -> Columns:
    """A CSV of numbers (empty field = NaN) into columns; the columns in ``required`` must be
    there. Vectorised (``np.loadtxt``): an hour at 50 Hz is 180 000 rows."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise SinsnavError(f"cannot read: {err.strerror or err}", path) from err
    head, _, body = text.partition("\n")
    header = [h.strip() for h in head.split(",")]
    missing = [c for c in required if c not in header]
    if missing:
        raise SinsnavError(
            f"not an output of `sinsnav process`: lacks the columns {', '.join(missing)}", path
        )
    try:
        data = np.loadtxt(io.StringIO(_fill_empty(body)), delimiter=",", ndmin=2)
    except ValueError as err:
        raise SinsnavError(f"not numeric CSV: {err}", path) from err
    if data.shape[0] == 0:
        raise SinsnavError("has no data rows", path)
    if data.shape[1] != len(header):
        raise SinsnavError(f"{data.shape[1]} values per row, header names {len(header)}", path)
    return {name: data[:, j] for j, name in enumerate(header)}


def _read_innovations(path: Path) -> Columns:
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as err:
        raise SinsnavError(f"cannot read: {err.strerror or err}", path) from err
    if not lines or tuple(h.strip() for h in lines[0].split(",")) != INNOVATION_COLUMNS:
        raise SinsnavError(
            f"not an innovations file: the header must be {','.join(INNOVATION_COLUMNS)}", path
        )
    rows = [ln.split(",") for ln in lines[1:] if ln]
    if any(len(r) != len(INNOVATION_COLUMNS) for r in rows):
        bad = next(i for i, r in enumerate(rows) if len(r) != len(INNOVATION_COLUMNS))
        raise SinsnavError(
            f"row {bad + 1} has {len(rows[bad])} fields, expected {len(INNOVATION_COLUMNS)}", path
        )
    cols = list(zip(*rows, strict=False)) if rows else [()] * len(INNOVATION_COLUMNS)
    try:
        return {
            "time_s": np.array(cols[0], dtype=float),
            "source": np.array(cols[1], dtype=object),
            "component": np.array(cols[2], dtype=object),
            "innovation": np.array(cols[3], dtype=float),
            "sd": np.array(cols[4], dtype=float),
            "normalised": np.array(cols[5], dtype=float),
            "accepted": np.array(cols[6], dtype=float).astype(bool),
        }
    except ValueError as err:
        raise SinsnavError(f"not numeric where numbers are expected: {err}", path) from err


@dataclass
class FlightOutputs:
    """Everything ``process`` wrote for one log.

    trajectory, forward, states : columns by name (float arrays, NaN where empty), see
    :data:`sinsnav.outputs.csv.TRAJECTORY_COLUMNS` / :data:`~sinsnav.outputs.csv.STATES_COLUMNS`;
    columns added later (e.g. the network's ``yaw_nn_deg``) appear under their own names.
    innovations : ``time_s, source, component, innovation, sd, normalised, accepted``.
    summary : the parsed ``<name>.summary.json``.
    events : the camera events ``<name>.events.csv`` where the log has triggers,
    else None; numeric columns (NaN where empty), ``image`` as strings when present.
    onboard, vibration : ``<name>.onboard.csv`` and ``<name>.vibration.csv`` where the run
    wrote them (the summary lists them), else None; ``imu`` as strings.
    """

    prefix: Path
    trajectory: Columns
    forward: Columns
    states: Columns
    innovations: Columns
    summary: dict[str, Any]
    events: Columns | None = None
    onboard: Columns | None = None
    vibration: Columns | None = None

    @property
    def name(self) -> str:
        return self.prefix.name

    def time_base_note(self) -> str:
        """A note when the innovations lie outside the trajectory's time span (files on
        different clocks): the figures that combine them are then wrong."""
        ti, tt = self.innovations["time_s"], self.trajectory["time_s"]
        if not ti.size or not tt.size:
            return ""
        lo, hi = float(tt[0]) - 1.0, float(tt[-1]) + 1.0
        out = int(np.sum((ti < lo) | (ti > hi)))
        if not out:
            return ""
        return (
            f"{out} innovation rows lie outside the trajectory's time span "
            f"({tt[0]:.1f}-{tt[-1]:.1f} s; innovations {ti.min():.1f}-{ti.max():.1f} s): "
            "the files are on different clocks, so the GNSS points drawn from the "
            "innovations are misplaced"
        )

    @property
    def duration_s(self) -> float:
        t = self.trajectory["time_s"]
        return float(t[-1] - t[0]) if t.size else 0.0


def check_outputs(prefix: Path) -> None:
    """A :class:`~sinsnav.errors.SinsnavError` naming the first of the five files of an
    output prefix that is not there."""
    for suffix in OUTPUT_SUFFIXES:
        p = output_path(prefix, suffix)
        if not p.is_file():
            raise SinsnavError(
                "no such file: a report needs the five outputs of `sinsnav process` for "
                f"{prefix.name} ({', '.join('*' + s for s in OUTPUT_SUFFIXES)})",
                p,
            )


def load_outputs(prefix: str | Path, jobs: int | None = 1) -> FlightOutputs:
    """Read the five files of an output prefix. A missing or malformed file raises
    :class:`~sinsnav.errors.SinsnavError` naming it. ``jobs``: as for ``make_report``; with
    more than one, the forward and states tables are parsed in a child process meanwhile
    (parsing is CPU-bound and holds the GIL, so threads would not overlap)."""
    from .parallel import start_task

    prefix = Path(prefix)
    check_outputs(prefix)
    sp = output_path(prefix, ".summary.json")
    try:
        summary = json.loads(sp.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise SinsnavError(f"not a readable JSON summary: {err}", sp) from err
    if not isinstance(summary, dict) or "epochs" not in summary:
        raise SinsnavError("not a summary of `sinsnav process` (no 'epochs')", sp)

    def others() -> tuple[Columns, Columns]:
        return (
            _read_numeric(output_path(prefix, ".forward.csv"), TRAJECTORY_COLUMNS),
            _read_numeric(output_path(prefix, ".states.csv"), STATES_COLUMNS),
        )

    task = start_task(others, jobs)
    try:
        traj = _read_numeric(output_path(prefix, ".trajectory.csv"), TRAJECTORY_COLUMNS)
        fwd, states = task.result() if task is not None else others()
        innov = _read_innovations(output_path(prefix, ".innovations.csv"))
    finally:
        if task is not None:
            task.close()
    if fwd["time_s"].shape != traj["time_s"].shape or not np.allclose(
        fwd["time_s"], traj["time_s"]
    ):
        raise SinsnavError(
            "forward and smoothed trajectories have different time stamps "
            "(files from different runs?)",
            output_path(prefix, ".forward.csv"),
        )
    ev_path = output_path(prefix, ".events.csv")
    events = _read_events(ev_path) if ev_path.is_file() else None
    listed = set(summary.get("outputs") or ())
    onboard = vibration = None
    if f"{prefix.name}.onboard.csv" in listed:
        onboard = _read_numeric(output_path(prefix, ".onboard.csv"), ONBOARD_COLUMNS)
    if f"{prefix.name}.vibration.csv" in listed:
        vibration = _read_vibration(output_path(prefix, ".vibration.csv"))
    return FlightOutputs(prefix, traj, fwd, states, innov, summary, events, onboard, vibration)


def _read_vibration(path: Path) -> Columns:
    """``<name>.vibration.csv``: numbers, except the ``imu`` series names."""
    try:
        head, _, body = path.read_text(encoding="utf-8").partition("\n")
    except OSError as err:
        raise SinsnavError(f"cannot read: {err.strerror or err}", path) from err
    if tuple(h.strip() for h in head.split(",")) != VIBRATION_COLUMNS:
        raise SinsnavError(
            f"not a vibration file: the header must be {','.join(VIBRATION_COLUMNS)}", path
        )
    try:
        num = np.loadtxt(
            io.StringIO(_fill_empty(body)), delimiter=",", usecols=(0, 2, 3, 4), ndmin=2
        )
        imu = np.loadtxt(io.StringIO(body), delimiter=",", usecols=1, dtype=str, ndmin=1)
    except ValueError as err:
        raise SinsnavError(f"not numeric where numbers are expected: {err}", path) from err
    return {"time_s": num[:, 0], "imu": imu, "vibe": num[:, 1:4]}


def _read_events(path: Path) -> Columns:
    """``<name>.events.csv`` (optional): numbers, except the ``image`` column."""
    import csv

    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except OSError as err:
        raise SinsnavError(f"cannot read: {err.strerror or err}", path) from err
    if not rows or "time_s" not in rows[0] or "sd_n_m" not in rows[0]:
        raise SinsnavError("not a camera-events file of `sinsnav process`", path)
    out: Columns = {}
    for j, name in enumerate(rows[0]):
        col = [r[j] if j < len(r) else "" for r in rows[1:]]
        if name == "image":
            out[name] = np.array(col, dtype=object)
            continue
        try:
            out[name] = np.array([float(v) if v else np.nan for v in col])
        except ValueError as err:
            raise SinsnavError(f"column {name}: not a number ({err})", path) from err
    return out
