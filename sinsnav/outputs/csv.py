"""The CSV tables of ``process`` (trajectory, forward, states, innovations): pinned columns
and their printed precision, numbers formatted at C level and text columns quoted by the
``csv`` module; and :func:`read_csv` to read them back.
"""

from __future__ import annotations

import csv
import io
import re
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

TRAJECTORY_COLUMNS = (
    "time_s", "lat_deg", "lon_deg", "alt_m", "vn_mps", "ve_mps", "vd_mps",
    "roll_deg", "pitch_deg", "yaw_deg",
    "sd_n_m", "sd_e_m", "sd_d_m", "sd_vn_mps", "sd_ve_mps", "sd_vd_mps",
    "sd_roll_deg", "sd_pitch_deg", "sd_yaw_deg",
)  # fmt: skip


GPS_TIME_COLUMNS = ("gps_week", "gps_tow_s")


EXTRA_COLUMNS = ("temp_c",)


# only with process --nn (sinsnav.nn.apply): the corrected yaw (the smoothed yaw where
# not applied) and where it was applied; the network's input and its identified dphi_z (the
# paper's up axis, absolute like dphi_z_arcmin; empty where the input leaves its training range)
NN_TRAJECTORY_COLUMNS = ("yaw_nn_deg", "nn_applied")


NN_STATES_COLUMNS = ("dphi_y_body_arcmin", "dphi_z_nn_arcmin", "nn_applied")


STATES_COLUMNS = (
    "time_s",
    "accel_bias_x_mps2", "accel_bias_y_mps2", "accel_bias_z_mps2",
    "sd_accel_bias_x_mps2", "sd_accel_bias_y_mps2", "sd_accel_bias_z_mps2",
    "gyro_drift_x_deg_h", "gyro_drift_y_deg_h", "gyro_drift_z_deg_h",
    "sd_gyro_drift_x_deg_h", "sd_gyro_drift_y_deg_h", "sd_gyro_drift_z_deg_h",
    "att_err_n_arcmin", "att_err_e_arcmin", "att_err_d_arcmin",
    "sd_att_err_n_arcmin", "sd_att_err_e_arcmin", "sd_att_err_d_arcmin",
    "dphi_y_arcmin", "dphi_z_arcmin",
    "temp_c",
)  # fmt: skip


INNOVATION_COLUMNS = ("time_s", "source", "component", "innovation", "sd", "normalised", "accepted")


# where the log has one: the onboard estimator's attitude as logged, on the outputs' clock
ONBOARD_COLUMNS = ("time_s", "roll_deg", "pitch_deg", "yaw_deg")


# where the log has them: the autopilot's vibration metric, one row per record and IMU series
VIBRATION_COLUMNS = ("time_s", "imu", "vibe_x_mps2", "vibe_y_mps2", "vibe_z_mps2")


RAD_H_TO_DEG_H = np.degrees(1.0) * 3600.0


RAD_TO_ARCMIN = np.degrees(1.0) * 60.0


_QUOTED = re.compile(r'[,"\r\n]')  # characters that make the csv module quote a field


def format_table(columns: list[str], data: list, fmts: list[str]) -> str:
    """CSV text of equal-length columns.

    fmts : per column, a %-format for numbers (all numeric columns of a row are formatted in one
        C-level ``%`` operation; NaN is written as an empty field), or ``""`` for a text column
        (strings; None is an empty field), which the ``csv`` module writes, quoted where needed.
    """
    return b"".join(table_chunks(columns, data, fmts)).decode("utf-8")


def table_chunks(columns: list[str], data: list, fmts: list[str]) -> Iterator[bytes]:
    """:func:`format_table`'s text as UTF-8 bytes, in blocks of rows (so a table is never
    held whole): the compiled formatter's, text columns included where none of their strings
    (nor the column names) needs the ``csv`` module's quoting (see :func:`_needs_quotes`);
    else the ``csv`` module's, in one block."""
    text = [j for j, f in enumerate(fmts) if not f]
    body = None
    if not text:
        body = _numeric_blocks(data, fmts)
    elif len(columns) > 1 and not any(
        _needs_quotes(v) for v in [columns, *(data[j] for j in text)]
    ):
        body = _iter_body([np.asarray(c) for c in data], fmts) if len(data[0]) else iter([])
    if body is None:
        yield _csv_module_table(columns, data, fmts).encode("utf-8")
        return
    yield (",".join(columns) + "\n").encode("utf-8")
    yield from body


def _iter_body(data: list[np.ndarray], fmts: list[str]) -> Iterator[bytes] | None:
    """The compiled formatter's blocks (:func:`sinsnav.outputs.numfmt.iter_body`), imported
    here: it brings numba, which reading the column names back (the report) does not need."""
    from .numfmt import iter_body

    return iter_body(data, fmts)


def _needs_quotes(values) -> bool:
    """True where a text column holds a value the ``csv`` module would quote, one holding
    "nan" (the compiled path blanks that in whole blocks) or one that is not an ASCII str or
    None."""
    for v in set(values.tolist() if isinstance(values, np.ndarray) else values):
        if v is None:
            continue
        if not (isinstance(v, str) and v.isascii()) or _QUOTED.search(v) or "nan" in v:
            return True
    return False


def _csv_module_table(columns: list[str], data: list, fmts: list[str]) -> str:
    """The table through the ``csv`` module: numbers formatted first, text columns inserted
    and quoted where needed."""
    text = [j for j, f in enumerate(fmts) if not f]
    num = [j for j, f in enumerate(fmts) if f]
    n = len(data[0]) if data else 0
    if num and n:
        lines = b"".join(_numeric_blocks([data[j] for j in num], [fmts[j] for j in num]))
        rows = [ln.split(",") for ln in lines.decode("ascii").split("\n")[:-1]]
    else:
        rows = [[] for _ in range(n)]
    for j in text:  # ascending: each lands at its own column
        for row, v in zip(rows, data[j], strict=False):
            row.insert(j, "" if v is None else str(v))
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    w.writerows(rows)
    return buf.getvalue()


def _numeric_blocks(data: list[np.ndarray], fmts: list[str]) -> Iterator[bytes]:
    """The rows of numeric columns, each line ending in a newline, NaN an empty field."""
    n = data[0].shape[0] if data else 0
    if not n:
        return iter([])
    body = _iter_body([np.asarray(c) for c in data], fmts)
    if body is not None:
        return body
    # a column type the kernel does not format: one %-format per row
    fmt = ",".join(fmts)
    rows = zip(*[np.asarray(c).tolist() for c in data], strict=False)
    text = "\n".join(map(fmt.__mod__, rows)) + "\n"
    return iter([text.replace("nan", "").encode("utf-8")])  # "nan" is always a whole field


Table = tuple[list[str], list, list[str]]  # (columns, data, formats) of format_table


def trajectory_table(sol, temp_c, gps_time, extra=()) -> str:
    return format_table(*trajectory_spec(sol, temp_c, gps_time, extra))


def trajectory_spec(sol, temp_c, gps_time, extra=()) -> Table:
    """The trajectory (or forward) table's columns, data and formats."""
    cols = list(TRAJECTORY_COLUMNS)
    data = [
        sol.t,
        sol.lat_deg,
        sol.lon_deg,
        sol.alt_m,
        sol.vel[:, 0],
        sol.vel[:, 1],
        sol.vel[:, 2],
        sol.rpy_deg[:, 0],
        sol.rpy_deg[:, 1],
        sol.rpy_deg[:, 2],
        sol.sd_pos[:, 0],
        sol.sd_pos[:, 1],
        sol.sd_pos[:, 2],
        sol.sd_vel[:, 0],
        sol.sd_vel[:, 1],
        sol.sd_vel[:, 2],
        sol.sd_rpy_deg[:, 0],
        sol.sd_rpy_deg[:, 1],
        sol.sd_rpy_deg[:, 2],
    ]
    fmts = (
        ["%.6f", "%.10f", "%.10f", "%.4f"]
        + ["%.5f"] * 3
        + ["%.5f"] * 3
        + ["%.4f"] * 3
        + ["%.5f"] * 3
        + ["%.5f"] * 3
    )
    if gps_time is not None:
        cols += list(GPS_TIME_COLUMNS)
        data += [gps_time[0], gps_time[1]]
        fmts += ["%d", "%.6f"]
    cols += list(EXTRA_COLUMNS)
    data += [temp_c]
    fmts += ["%.2f"]
    for name, values, fmt in extra:
        cols.append(name)
        data.append(values)
        fmts.append(fmt)
    return cols, data, fmts


def states_table(sol, temp_c, extra=()) -> str:
    return format_table(*states_spec(sol, temp_c, extra))


def states_spec(sol, temp_c, extra=()) -> Table:
    """The states table's columns, data and formats."""
    from ..nav.states import paper_axes

    _, dphi_y, dphi_z = paper_axes(sol.dphi)
    data = [sol.t]
    data += [sol.accel_bias[:, k] for k in range(3)]
    data += [sol.sd_accel_bias[:, k] for k in range(3)]
    data += [sol.gyro_drift[:, k] * RAD_H_TO_DEG_H for k in range(3)]
    data += [sol.sd_gyro_drift[:, k] * RAD_H_TO_DEG_H for k in range(3)]
    data += [sol.dphi[:, k] * RAD_TO_ARCMIN for k in range(3)]
    data += [sol.sd_dphi[:, k] * RAD_TO_ARCMIN for k in range(3)]
    data += [dphi_y * RAD_TO_ARCMIN, dphi_z * RAD_TO_ARCMIN, temp_c]
    fmts = ["%.6f"] + ["%.7f"] * 6 + ["%.5f"] * 6 + ["%.4f"] * 8 + ["%.2f"]
    cols = list(STATES_COLUMNS)
    for name, values, fmt in extra:
        cols.append(name)
        data.append(values)
        fmts.append(fmt)
    return cols, data, fmts


def nn_columns(nn) -> tuple[list, list]:
    """(trajectory, states) extra columns of an :class:`sinsnav.nn.apply.NNApplication`."""
    applied = nn.applied.astype(np.int64)
    traj = [("yaw_nn_deg", nn.yaw_nn_deg, "%.5f"), ("nn_applied", applied, "%d")]
    states = [
        ("dphi_y_body_arcmin", nn.x * RAD_TO_ARCMIN, "%.4f"),
        ("dphi_z_nn_arcmin", nn.dphi_z_nn * RAD_TO_ARCMIN, "%.4f"),
        ("nn_applied", applied, "%d"),
    ]
    return traj, states


def innovations_table(rows: list[tuple]) -> str:
    return format_table(*innovations_spec(rows))


def innovations_spec(rows: Sequence[tuple]) -> Table:
    """The innovations table's columns, data and formats (rows sorted by time, source and
    component)."""
    fmts = ["%.6f", "", "", "%.6f", "%.6f", "%.4f", "%d"]
    if not rows:
        return list(INNOVATION_COLUMNS), [np.zeros(0)] * 7, fmts
    rows = sorted(rows, key=lambda r: (r[0], r[1], r[2]))
    cols = list(zip(*rows, strict=True))
    data = [
        np.asarray(cols[0], float),
        np.asarray(cols[1], dtype=object),
        np.asarray(cols[2], dtype=object),
        np.asarray(cols[3], float),
        np.asarray(cols[4], float),
        np.asarray(cols[5], float),
        np.asarray(cols[6], bool).astype(np.int64),
    ]
    return list(INNOVATION_COLUMNS), data, fmts


def onboard_spec(att) -> Table:
    """The onboard attitude table of an :class:`sinsnav.types.AttitudeRef` (log clock)."""
    data = [att.t, att.roll_deg, att.pitch_deg, att.yaw_deg]
    return list(ONBOARD_COLUMNS), data, ["%.6f", "%.4f", "%.4f", "%.4f"]


def vibration_spec(health) -> Table:
    """The vibration table of an :class:`sinsnav.types.ImuHealth`, series after series."""
    keys = list(health.vibe)
    v = np.concatenate([health.vibe[k] for k in keys]).reshape(-1, 3)
    data = [
        np.concatenate([health.vibe_t[k] for k in keys]),
        np.concatenate([np.full(len(health.vibe_t[k]), k, dtype=object) for k in keys]),
        v[:, 0],
        v[:, 1],
        v[:, 2],
    ]
    return list(VIBRATION_COLUMNS), data, ["%.6f", "", "%.3f", "%.3f", "%.3f"]


def read_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Read one of our CSVs back into columns: numeric where every field is a number (empty
    fields NaN), strings otherwise (quoted fields, as the ``csv`` module writes them)."""
    with Path(path).open(newline="", encoding="utf-8") as fh:
        rows = [r for r in csv.reader(fh) if r]
    header, body = rows[0], rows[1:]
    out: dict[str, np.ndarray] = {}
    for j, name in enumerate(header):
        col = [r[j] if j < len(r) else "" for r in body]
        try:
            out[name] = np.array([float(v) if v != "" else np.nan for v in col])
        except ValueError:
            out[name] = np.array(col, dtype=object)
    return out
