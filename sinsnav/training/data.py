"""Training data for the network: segments of (dphi_y, dphi_z), read without torch.

A *segment* is one contiguous stretch of one flight where dphi_z is known (from truth, an
independent heading, or a manoeuvre); the validation split holds out whole segments.

Sources (:func:`load_inputs`, what ``sinsnav train-nn INPUTS...`` takes)
----------------------------------------------------------------------
* **A training CSV** (``time_s, dphi_y, dphi_z[, segment]``, below): used as it is.
* **A log** (any format ``process`` reads): processed first, as ``process`` would (same
  ``config_file`` / ``preset``), then its segments found as below. A simulated log with its
  truth beside it (``X.bin`` and ``X.truth.csv``, as ``sinsnav simulate`` writes them) gets
  dphi_z from the truth.
* **A ``process`` output prefix** (``DIR/NAME`` with ``NAME.trajectory.csv``,
  ``NAME.states.csv`` and ``NAME.summary.json``; naming one of those files works too): read
  back; the truth is used when ``NAME.truth.csv`` lies beside the prefix or beside the log the
  summary names.

The signals (:mod:`sinsnav.nn.apply` derives them): the input ``dphi_y`` is ``dphi_y_body``,
``-∫ b_y dt`` of the smoothed body-y gyro drift from the start of the processed segment; the
output ``dphi_z`` is the free-running solution's heading error about the paper's up axis as an
increment since that start (so the alignment's heading error, different in every flight, is
not in it). Both in rad.

Which samples train
-------------------
Where the IMU temperature changes (a warm-up: ``|dT/dt| >= min_temp_rate`` °C/min, default
:data:`MIN_TEMP_RATE_C_PER_MIN`, from the temperature averaged over :data:`TEMP_SMOOTH_S`
before and after each instant; the
network learns how a temperature-driven drift of one axis goes with another's, and stretches
at a constant temperature carry only the independent drift) **and** where dphi_z is known:

* from **truth** (simulated flights): everywhere. ``dphi_z_true`` is the free-running
  solution's error against the true attitude, composed exactly from the pipeline's
  ``dphi`` (free against smoothed) and the smoothed attitude against the truth.
* from a **manoeuvre**: the filter's own dphi_z, where the smoothed heading sd is at most
  ``max_heading_sd_deg`` (default :data:`MAX_HEADING_SD_DEG`), and only in segments whose
  start (the increments' reference) is known as well: the targets carry the smoothed heading
  errors, so the threshold bounds them.

Independent headings a log may carry are *not* used as targets, and the table says when a log
has one: the **onboard estimate** (ATT/AHR2/XKF, vehicle_attitude) is not independent (it
integrates the same gyro, fused with the magnetometer) and wanders by degrees; a
**magnetometer** heading is good to a few degrees at best (motor currents, calibration,
declination); **dual-antenna GNSS yaw** (GPS.Yaw with GPA.YAcc, read into
``GnssData.yaw_deg``) is independent and the best of the three, 0.1-0.5 deg for a 0.3-1 m
baseline, still coarser than the few tens of arc-minutes of dphi_z a tactical gyro's warm-up
makes; worth adding for MEMS-size drifts (degrees), but no log we have carries it.

Stretches shorter than :data:`MIN_SEGMENT_S` are skipped; each segment is resampled at
:data:`TRAIN_RATE_HZ` (the signals are integrals, smooth at that rate). Every stretch found
or skipped, and why, is a row of the table :func:`load_inputs` returns.

Training CSV::

    time_s,dphi_y,dphi_z[,segment]

- ``time_s``: s, strictly increasing within a segment;
- ``dphi_y``, ``dphi_z``: the network's input and output (above), **radians**;
- ``segment`` (optional): an integer label; rows with the same label form one segment. Without
  it the whole file is one segment. Other columns are ignored.
"""

from __future__ import annotations

import csv
import hashlib
import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError, LogReadError, MissingDataError

REQUIRED_COLUMNS = ("time_s", "dphi_y", "dphi_z")


@dataclass(frozen=True)
class TrainingSegment:
    """One segment: time (s), dphi_y and dphi_z (rad), all shape (n,); where it came from."""

    t: np.ndarray
    dphi_y: np.ndarray
    dphi_z: np.ndarray
    source: str
    label: str
    kind: str = "csv"  # where dphi_z came from: "csv", "truth" or "manoeuvre"
    x_range: tuple[float, float] | None = None  # dphi_y's range before resampling


def sha256_file(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def read_training_csv(path: str | Path) -> list[TrainingSegment]:
    """The segments of one training CSV (format in the module docstring)."""
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            header = [h.strip() for h in next(reader, [])]
            rows = [r for r in reader if r and any(c.strip() for c in r)]
    except (OSError, UnicodeDecodeError) as err:
        raise LogReadError(f"cannot read training CSV: {err}", path) from err
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise MissingDataError(
            f"training CSV lacks column(s) {', '.join(missing)} (needs time_s, dphi_y, dphi_z "
            "in rad, optional segment)",
            path,
        )
    cols = [header.index(c) for c in REQUIRED_COLUMNS]
    seg_col = header.index("segment") if "segment" in header else None
    values = np.empty((len(rows), 3))
    labels: list[str] = []
    for i, r in enumerate(rows):
        try:
            values[i] = [float(r[c]) for c in cols]
        except (ValueError, IndexError):
            raise LogReadError(
                f"row {i + 2}: not a number in time_s, dphi_y or dphi_z", path
            ) from None
        labels.append(r[seg_col].strip() if seg_col is not None and seg_col < len(r) else "0")
    bad = np.flatnonzero(~np.all(np.isfinite(values), axis=1))
    if bad.size:
        raise LogReadError(f"row {int(bad[0]) + 2}: non-finite value", path)
    out: list[TrainingSegment] = []
    labels_arr = np.array(labels)
    for label in dict.fromkeys(labels):  # first-appearance order
        idx = np.flatnonzero(labels_arr == label)
        v = values[idx]
        if v.shape[0] < 2:
            raise MissingDataError(f"segment {label!r} has {v.shape[0]} row, need at least 2", path)
        d = np.diff(v[:, 0])
        if np.any(d <= 0):
            j = int(np.flatnonzero(d <= 0)[0])
            raise LogReadError(
                f"segment {label!r}: time_s not strictly increasing at t={v[j + 1, 0]:.3f} s", path
            )
        out.append(TrainingSegment(v[:, 0], v[:, 1], v[:, 2], str(path), label))
    if not out:
        raise MissingDataError("training CSV has no data rows", path)
    return out


# --------------------------------------------------------------------------------------------
# Processed flights

MIN_TEMP_RATE_C_PER_MIN = 0.1  # °C/min: a warm-up (the paper scenario ends at 0.16)
TEMP_SMOOTH_S = 60.0  # s, moving average of the logged temperature before differentiating
MAX_HEADING_SD_DEG = 0.1  # deg (6 arcmin): a manoeuvre-observed heading good enough to learn
MIN_SEGMENT_S = 60.0  # s
TRAIN_RATE_HZ = 1.0
_ARCMIN = 180.0 * 60.0 / math.pi


@dataclass
class FlightSignals:
    """One processed flight, at the output times (the smoothed solution).

    t : (K,) s.  dphi : (K, 3) rad, free-running attitude error (NED psi) against the
    smoothed solution.  gyro_drift : (K, 3) rad/s body FRD.  rpy_deg, vel (NED m/s) : (K, 3).
    lat_deg, alt_m, sd_yaw_deg, temp_c : (K,).  bounds : index ranges of the processed
    segments.  dphi_z_true : (K,) rad, the free-running heading error against the truth
    (paper's up axis), or None.  files : the files read (their sha256 go into the model).
    heading_refs : independent headings the log carries (names), reported, not used.
    """

    name: str
    source: str
    t: np.ndarray
    dphi: np.ndarray
    gyro_drift: np.ndarray
    rpy_deg: np.ndarray
    vel: np.ndarray
    lat_deg: np.ndarray
    alt_m: np.ndarray
    sd_yaw_deg: np.ndarray
    temp_c: np.ndarray
    bounds: list[tuple[int, int]]
    dphi_z_true: np.ndarray | None = None
    files: list[Path] = field(default_factory=list)
    heading_refs: list[str] = field(default_factory=list)
    truth_file: str | None = None
    log_path: str = ""  # the log a process output was made from (its summary's input.path)
    rpy_true_deg: np.ndarray | None = None  # (K, 3) the true attitude, with dphi_z_true
    sd_dphi: np.ndarray | None = None  # (K, 3) rad, sd of the smoothed attitude error

    @property
    def x(self) -> np.ndarray:
        """The network's input dphi_y_body, rad (:func:`sinsnav.nn.apply.body_input`)."""
        from ..nn.apply import body_input

        return body_input(self.t, self.gyro_drift, self.bounds)

    @property
    def dphi_z_filter(self) -> np.ndarray:
        from ..nn.apply import filter_dphi_z

        return filter_dphi_z(self.dphi)

    @property
    def target(self) -> np.ndarray:
        """The true dphi_z increment since each segment's start (NaN without truth)."""
        from ..nn.apply import increments

        if self.dphi_z_true is None:
            return np.full(self.t.size, np.nan)
        return increments(self.dphi_z_true, self.bounds)

    def unobservable(self) -> np.ndarray:
        from ..nn.apply import heading_unobservable

        return heading_unobservable(
            self.t, self.vel, self.lat_deg, self.alt_m, self.rpy_deg, self.bounds
        )


def _heading_refs(stream) -> list[str]:
    refs = [f"onboard yaw ({a.name})" for a in stream.attitude_ref]
    refs += [f"magnetometer ({m.name})" for m in stream.mags]
    for g in stream.gnss:
        if g.yaw_deg is not None and np.isfinite(g.yaw_deg).any():
            refs.append(f"GNSS yaw ({g.name})")
    return refs


def signals_from_result(res, name: str, source: str = "", stream=None) -> FlightSignals:
    """:class:`FlightSignals` of a :class:`sinsnav.pipeline.ProcessResult`."""
    from ..nn.apply import solution_bounds

    s = res.smoothed
    return FlightSignals(
        name=name,
        source=source or name,
        t=s.t,
        dphi=s.dphi,
        gyro_drift=s.gyro_drift,
        rpy_deg=s.rpy_deg,
        vel=s.vel,
        lat_deg=s.lat_deg,
        alt_m=s.alt_m,
        sd_yaw_deg=s.sd_rpy_deg[:, 2],
        temp_c=np.asarray(res.temp_c, dtype=float),
        bounds=solution_bounds(s.t, res.summary.get("segments")),
        heading_refs=_heading_refs(stream) if stream is not None else [],
        sd_dphi=s.sd_dphi,
    )


def output_prefix(path: str | Path) -> Path | None:
    """The ``process`` output prefix a path names (the prefix itself, or one of its
    trajectory/states/summary files), or None."""
    s = str(path)
    for suffix in (".trajectory.csv", ".states.csv", ".summary.json"):
        if s.endswith(suffix):
            return Path(s[: -len(suffix)])
    if Path(s + ".states.csv").is_file() and Path(s + ".trajectory.csv").is_file():
        return Path(s)
    return None


#: The columns of NAME.trajectory.csv read back for the velocity and the attitude.
_VEL_COLUMNS = ("vn_mps", "ve_mps", "vd_mps")
_RPY_COLUMNS = ("roll_deg", "pitch_deg", "yaw_deg")


def signals_from_outputs(prefix: str | Path) -> FlightSignals:
    """:class:`FlightSignals` read back from ``process`` outputs ``PREFIX.*``."""
    import json

    from ..nn.apply import solution_bounds
    from ..outputs.csv import read_csv

    prefix = Path(prefix)
    files = {k: Path(f"{prefix}.{k}") for k in ("trajectory.csv", "states.csv", "summary.json")}
    for p in files.values():
        if not p.is_file():
            raise MissingDataError(f"process output {p.name} is missing", p)
    try:
        summary = json.loads(files["summary.json"].read_text(encoding="utf-8"))
        traj = read_csv(files["trajectory.csv"])
        st = read_csv(files["states.csv"])
    except (OSError, ValueError, UnicodeDecodeError, IndexError) as err:
        raise LogReadError(f"cannot read process outputs: {err}", prefix) from err
    need_t = ("time_s", "lat_deg", "alt_m", *_VEL_COLUMNS, *_RPY_COLUMNS, "sd_yaw_deg")
    need_s = (
        "time_s",
        "gyro_drift_x_deg_h",
        "gyro_drift_y_deg_h",
        "gyro_drift_z_deg_h",
        "att_err_n_arcmin",
        "att_err_e_arcmin",
        "att_err_d_arcmin",
        "temp_c",
    )
    for cols, need, p in (
        (traj, need_t, files["trajectory.csv"]),
        (st, need_s, files["states.csv"]),
    ):
        miss = [c for c in need if c not in cols]
        if miss:
            raise MissingDataError(f"lacks column(s) {', '.join(miss)}", p)
    t = np.asarray(traj["time_s"], dtype=float)
    if t.size < 3 or st["time_s"].size != t.size or np.max(np.abs(st["time_s"] - t)) > 1e-5:
        raise LogReadError("trajectory and states do not share their times", prefix)
    deg_h = math.pi / 180.0 / 3600.0
    log_path = str(summary.get("input", {}).get("path") or "")
    return FlightSignals(
        name=prefix.name,
        source=str(prefix),
        t=t,
        dphi=np.stack([st[f"att_err_{c}_arcmin"] for c in "ned"], 1) / _ARCMIN,
        gyro_drift=np.stack([st[f"gyro_drift_{c}_deg_h"] for c in "xyz"], 1) * deg_h,
        rpy_deg=np.stack([traj[c] for c in _RPY_COLUMNS], 1),
        vel=np.stack([traj[c] for c in _VEL_COLUMNS], 1),
        lat_deg=traj["lat_deg"],
        alt_m=traj["alt_m"],
        sd_yaw_deg=traj["sd_yaw_deg"],
        temp_c=np.asarray(st["temp_c"], dtype=float),
        bounds=solution_bounds(t, summary.get("segments")),
        files=[files["trajectory.csv"], files["states.csv"]],
        log_path=log_path,
        sd_dphi=np.stack([st[f"sd_att_err_{c}_arcmin"] for c in "ned"], 1) / _ARCMIN
        if all(f"sd_att_err_{c}_arcmin" in st for c in "ned")
        else None,
    )


def truth_beside(path: str | Path, prefix: bool = False) -> Path | None:
    """``X.truth.csv`` for the log ``X.bin`` (or for the output prefix ``X``), if it exists."""
    p = Path(path)
    stem = p if prefix else p.with_suffix("")
    cand = Path(f"{stem}.truth.csv")
    return cand if cand.is_file() else None


def _log_map(m: np.ndarray) -> np.ndarray:
    """Rotation vectors of rotation matrices (..., 3, 3) (angles below 180 deg)."""
    v = 0.5 * np.stack(
        [m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1
    )
    c = np.clip((np.trace(m, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    th = np.arccos(c)
    s = np.sin(th)
    f = np.where(s > 1e-12, th / np.where(s > 1e-12, s, 1.0), 1.0)
    return v * f[..., None]


def true_dphi(dphi, rpy_deg, rpy_true_deg) -> np.ndarray:
    """The free-running attitude error against the truth (NED psi, rad), (K, 3).

    ``C_free C_true^T = (C_free C_smoothed^T)(C_smoothed C_true^T)``: the pipeline's ``dphi``
    is the skew part of the first factor, ``sin(angle)`` times its axis, inverted exactly.
    """
    from ..geo.rotations import euler_to_mat, rotvec_to_mat

    dphi = np.asarray(dphi, dtype=float)
    n = np.linalg.norm(dphi, axis=-1)
    ang = np.arcsin(np.clip(n, 0.0, 1.0))
    rv = dphi * np.where(n > 0, ang / np.where(n > 0, n, 1.0), 1.0)[:, None]
    r = np.radians(np.asarray(rpy_deg, dtype=float))
    rt = np.radians(np.asarray(rpy_true_deg, dtype=float))
    c_s = euler_to_mat(r[:, 0], r[:, 1], r[:, 2])
    c_t = euler_to_mat(rt[:, 0], rt[:, 1], rt[:, 2])
    c_free = rotvec_to_mat(rv) @ c_s
    return _log_map(c_free @ np.transpose(c_t, (0, 2, 1)))


def read_truth_attitude(path: str | Path, t: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (deg) of a simulator truth CSV interpolated at ``t``, (K, 3)."""
    path = Path(path)
    try:
        with open(path, encoding="utf-8") as fh:
            header = [h.strip() for h in fh.readline().split(",")]
        cols = ("time_s", "roll_deg", "pitch_deg", "yaw_deg")
        miss = [c for c in cols if c not in header]
        if miss:
            raise MissingDataError(f"truth CSV lacks column(s) {', '.join(miss)}", path)
        data = np.loadtxt(
            path, delimiter=",", skiprows=1, usecols=[header.index(c) for c in cols], ndmin=2
        )
    except (OSError, ValueError, UnicodeDecodeError) as err:
        raise LogReadError(f"cannot read truth CSV: {err}", path) from err
    tt = data[:, 0]
    if tt.size < 2 or np.any(np.diff(tt) <= 0):
        raise LogReadError("truth time_s is not strictly increasing", path)
    tol = max(0.5, 2.0 * float(np.median(np.diff(tt))))  # the last rows of a coarse truth
    if t[0] < tt[0] - tol or t[-1] > tt[-1] + tol:
        raise MissingDataError(
            f"the truth covers {tt[0]:.2f}-{tt[-1]:.2f} s, the solution "
            f"{t[0]:.2f}-{t[-1]:.2f} s: not the same flight?",
            path,
        )
    yaw = np.degrees(np.unwrap(np.radians(data[:, 3])))
    return np.stack(
        [np.interp(t, tt, data[:, 1]), np.interp(t, tt, data[:, 2]), np.interp(t, tt, yaw)], 1
    )


def with_truth(
    fs: FlightSignals,
    rpy_true_deg: np.ndarray,
    truth_file: str | None = None,
) -> FlightSignals:
    """``fs`` with ``dphi_z_true`` from the true attitude at its times (K, 3) deg."""
    from ..nav.states import paper_axes

    z = paper_axes(true_dphi(fs.dphi, fs.rpy_deg, rpy_true_deg))[2]
    files = list(fs.files) + ([Path(truth_file)] if truth_file else [])
    return replace(
        fs,
        dphi_z_true=z,
        files=files,
        truth_file=truth_file,
        rpy_true_deg=np.asarray(rpy_true_deg, dtype=float),
    )


# --------------------------------------------------------------------------------------------
# Segments


def _temp_rate(t: np.ndarray, temp: np.ndarray, width_s: float = TEMP_SMOOTH_S) -> np.ndarray:
    """dT/dt in °C/min: the difference of the temperature averaged over ``width_s`` before
    and after each instant, over the distance of the two averages' centres (less at the
    ends of the flight). Robust to the logged temperature's quantisation and noise."""
    ok = np.isfinite(temp)
    if ok.sum() < 2:
        return np.full(t.size, np.nan)
    tt, yy = t[ok], temp[ok]
    c = np.concatenate([[0.0], np.cumsum(yy)])
    ct = np.concatenate([[0.0], np.cumsum(tt)])

    def mean_between(a, b):
        lo = np.searchsorted(tt, a)
        hi = np.searchsorted(tt, b, side="right")
        n = hi - lo
        with np.errstate(invalid="ignore", divide="ignore"):
            return ((c[hi] - c[lo]) / n, (ct[hi] - ct[lo]) / n)

    before, tb = mean_between(t - width_s, t)
    after, ta = mean_between(t, t + width_s)
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = (after - before) / (ta - tb) * 60.0
    return np.where(np.isfinite(rate) & (ta - tb > 1.0), rate, np.nan)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))


def _row(
    fs: FlightSignals,
    seg: int,
    i0: int,
    i1: int,
    source: str,
    status: str,
    reason: str = "",
    samples: int = 0,
    rate: float | None = None,
) -> dict[str, Any]:
    t, temp = fs.t, fs.temp_c
    tt = temp[i0:i1]
    fin = tt[np.isfinite(tt)]
    return {
        "input": fs.name,
        "segment": seg,
        "start_s": round(float(t[i0]), 2),
        "end_s": round(float(t[i1 - 1]), 2),
        "duration_s": round(float(t[i1 - 1] - t[i0]), 1),
        "temp_start_c": round(float(fin[0]), 2) if fin.size else None,
        "temp_end_c": round(float(fin[-1]), 2) if fin.size else None,
        "temp_rate_c_per_min": None if rate is None else round(rate, 3),
        "dphi_z_from": source,
        "samples": samples,
        "status": status,
        "reason": reason,
    }


def training_segments(
    fs: FlightSignals,
    min_temp_rate: float = MIN_TEMP_RATE_C_PER_MIN,
    max_heading_sd_deg: float = MAX_HEADING_SD_DEG,
    rate_hz: float = TRAIN_RATE_HZ,
    min_segment_s: float = MIN_SEGMENT_S,
) -> tuple[list[TrainingSegment], list[dict[str, Any]]]:
    """The training segments of one flight, and a row per stretch found or skipped.

    See the module docstring for the rules. Without truth, dphi_z comes from manoeuvres.
    """
    rules = _Rules(min_temp_rate, max_heading_sd_deg, rate_hz, min_segment_s)
    segs: list[TrainingSegment] = []
    rows: list[dict[str, Any]] = []
    for k, (i0, i1) in enumerate(fs.bounds):
        found, table = _processed_segment(fs, k, i0, i1, rules)
        segs.extend(found)
        rows.extend(table)
    if fs.heading_refs and rows:
        rows[-1] = {
            **rows[-1],
            "note": "has "
            + ", ".join(fs.heading_refs)
            + " (not used as dphi_z: see sinsnav.training.data)",
        }
    return segs, rows


@dataclass(frozen=True)
class _Rules:
    """The thresholds of :func:`training_segments`."""

    min_temp_rate: float
    max_heading_sd_deg: float
    rate_hz: float
    min_segment_s: float


def _source(fs: FlightSignals) -> str:
    return "truth" if fs.dphi_z_true is not None else "manoeuvre"


def _z_known(fs: FlightSignals) -> np.ndarray:
    """dphi_z where it is known: the truth's, else the filter's (masked by the heading sd)."""
    return fs.dphi_z_true if fs.dphi_z_true is not None else fs.dphi_z_filter


def _processed_segment(
    fs: FlightSignals, k: int, i0: int, i1: int, rules: _Rules
) -> tuple[list[TrainingSegment], list[dict[str, Any]]]:
    """The training segments of processed segment ``k`` (samples i0:i1) and its table rows."""
    source = _source(fs)

    def skipped(reason: str, rate: float | None = None) -> list[dict[str, Any]]:
        return [_row(fs, k, i0, i1, source, "skipped", reason, rate=rate)]

    ts = fs.t[i0:i1]
    if i1 - i0 < 3 or ts[-1] - ts[0] < rules.min_segment_s:
        return [], skipped(f"processed segment shorter than {rules.min_segment_s:g} s")
    temp = fs.temp_c[i0:i1]
    if not np.isfinite(temp).any():
        return [], skipped("no IMU temperature logged")
    rate = _temp_rate(ts, temp)
    warm = np.abs(np.nan_to_num(rate)) >= rules.min_temp_rate
    max_rate = float(np.nanmax(np.abs(rate))) if np.isfinite(rate).any() else 0.0
    if not warm.any():
        return [], skipped(
            f"temperature steady (|dT/dt| at most {max_rate:.3g} °C/min, "
            f"threshold {rules.min_temp_rate:g})",
            max_rate,
        )
    known, reason = _known_heading(fs, i0, i1, rules.max_heading_sd_deg)
    if reason:
        return [], skipped(reason, max_rate)
    segs, rows = _warm_stretches(fs, k, i0, warm & known, rate, rules)
    if not segs and not rows:
        rows = skipped("no warm-up stretch where dphi_z is known", max_rate)
    return segs, rows


def _known_heading(
    fs: FlightSignals, i0: int, i1: int, max_sd_deg: float
) -> tuple[np.ndarray, str]:
    """Where dphi_z is known in samples i0:i1, or why the segment cannot train (a reason)."""
    if fs.dphi_z_true is not None:
        return np.isfinite(fs.dphi_z_true[i0:i1]), ""
    sd = fs.sd_yaw_deg[i0:i1]
    known = sd <= max_sd_deg
    if not sd[0] <= max_sd_deg:
        return known, (
            f"heading at the segment start not known (smoothed sd "
            f"{sd[0]:.3g} deg > {max_sd_deg:g}): the increments "
            "would carry its error"
        )
    if not known.any():
        return known, (
            f"heading never observed well enough (smoothed sd at least "
            f"{float(np.nanmin(sd)):.3g} deg > {max_sd_deg:g})"
        )
    return known, ""


def _warm_stretches(
    fs: FlightSignals, k: int, i0: int, use: np.ndarray, rate: np.ndarray, rules: _Rules
) -> tuple[list[TrainingSegment], list[dict[str, Any]]]:
    """The runs of ``use`` (from sample i0 of processed segment ``k``), resampled at
    ``rules.rate_hz``, as training segments; a row for each, used or too short."""
    t, x, source = fs.t, fs.x, _source(fs)
    z_known = _z_known(fs)
    segs: list[TrainingSegment] = []
    rows: list[dict[str, Any]] = []
    for a, b in _runs(use):
        ia, ib = i0 + a, i0 + b
        dur = float(t[ib - 1] - t[ia])
        r = float(np.nanmean(np.abs(rate[a:b])))
        if dur < rules.min_segment_s:
            reason = (
                f"warm-up with known dphi_z only {dur:.0f} s long (< {rules.min_segment_s:g} s)"
            )
            rows.append(_row(fs, k, ia, ib, source, "skipped", reason, rate=r))
            continue
        dt = float(np.median(np.diff(t[ia:ib])))
        stride = max(1, round(1.0 / (rules.rate_hz * dt))) if dt > 0 else 1
        idx = np.arange(ia, ib, stride)
        y = z_known[idx] - z_known[i0]
        label = f"{k}.{len(segs)}"
        xr = (float(np.min(x[ia:ib])), float(np.max(x[ia:ib])))
        segs.append(TrainingSegment(t[idx], x[idx], y, fs.source, label, source, xr))
        rows.append(_row(fs, k, ia, ib, source, "used", samples=int(idx.size), rate=r))
    return segs, rows


# --------------------------------------------------------------------------------------------
# Inputs of train-nn


@dataclass
class InputReport:
    """What one input of ``train-nn`` gave: its kind, the files read, the table rows."""

    path: str
    kind: str  # "csv", "log", "log+truth", "outputs", "outputs+truth"
    files: list[Path]
    rows: list[dict[str, Any]]
    n_segments: int


def _process_log(path: Path, config_file, preset, progress) -> FlightSignals:
    from ..options import ProcessOptions
    from ..pipeline import process_stream, resolve_config
    from ..readers import read_log

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        stream = read_log(path)
    for w in caught:
        warnings.warn(str(w.message), stacklevel=3)
    cfg = resolve_config(stream, ProcessOptions(config_file=config_file, preset=preset))
    res = process_stream(stream, cfg, progress=progress)
    fs = signals_from_result(res, path.stem if path.is_file() else path.name, str(path), stream)
    fs.files = [path]
    return fs


def load_input(
    path: str | Path,
    config_file: str | Path | None = None,
    preset: str | None = None,
    min_temp_rate: float = MIN_TEMP_RATE_C_PER_MIN,
    max_heading_sd_deg: float = MAX_HEADING_SD_DEG,
    progress: Callable[[str, float], None] | None = None,
) -> tuple[list[TrainingSegment], InputReport]:
    """The training segments of one ``train-nn`` input (module docstring) and its report."""
    p = Path(path)
    name = str(path)
    if name.endswith(".truth.csv"):
        raise ConfigError("a simulator truth file: give its log (the .bin beside it) instead", p)
    prefix = output_prefix(p)
    if prefix is None and p.is_file() and p.suffix.lower() == ".csv":
        segs = read_training_csv(p)
        rows = [
            {
                "input": p.name,
                "segment": s.label,
                "start_s": round(float(s.t[0]), 2),
                "end_s": round(float(s.t[-1]), 2),
                "duration_s": round(float(s.t[-1] - s.t[0]), 1),
                "temp_start_c": None,
                "temp_end_c": None,
                "temp_rate_c_per_min": None,
                "dphi_z_from": "csv",
                "samples": int(s.t.size),
                "status": "used",
                "reason": "",
            }
            for s in segs
        ]
        return segs, InputReport(name, "csv", [p], rows, len(segs))
    if prefix is not None:
        fs = signals_from_outputs(prefix)
        truth = truth_beside(prefix, prefix=True) or (
            truth_beside(fs.log_path) if fs.log_path else None
        )
        kind = "outputs"
    else:
        if not p.exists():
            raise LogReadError("no such file or folder", p)
        fs = _process_log(p, config_file, preset, progress)
        truth = truth_beside(p) if p.is_file() else None
        kind = "log"
    if truth is not None:
        fs = with_truth(fs, read_truth_attitude(truth, fs.t), str(truth))
        kind += "+truth"
    segs, rows = training_segments(fs, min_temp_rate, max_heading_sd_deg)
    return segs, InputReport(name, kind, list(fs.files), rows, len(segs))


def load_inputs(
    paths: Sequence[str | Path],
    **options: Any,
) -> tuple[list[TrainingSegment], list[InputReport]]:
    """:func:`load_input` over several inputs."""
    segs: list[TrainingSegment] = []
    reports: list[InputReport] = []
    for p in paths:
        s, r = load_input(p, **options)
        segs.extend(s)
        reports.append(r)
    return segs, reports


def format_segment_table(rows: Sequence[dict[str, Any]]) -> str:
    """The segments found and skipped, as a text table (one line per row)."""
    head = (
        "input",
        "seg",
        "from_s",
        "to_s",
        "dur_s",
        "T_c",
        "dT/dt",
        "dphi_z",
        "samples",
        "status",
    )
    lines = []
    for r in rows:
        t0, t1 = r.get("temp_start_c"), r.get("temp_end_c")
        temp = "-" if t0 is None else f"{t0:.1f}->{t1:.1f}"
        rate = r.get("temp_rate_c_per_min")
        status = r["status"] + (f": {r['reason']}" if r.get("reason") else "")
        if r.get("note"):
            status += f"; {r['note']}"
        lines.append(
            (
                str(r["input"]),
                str(r["segment"]),
                f"{r['start_s']:.1f}",
                f"{r['end_s']:.1f}",
                f"{r['duration_s']:.0f}",
                temp,
                "-" if rate is None else f"{rate:.2f}",
                str(r["dphi_z_from"]),
                str(r["samples"]),
                status,
            )
        )
    widths = [
        max(len(h), *(len(ln[i]) for ln in lines)) if lines else len(h)
        for i, h in enumerate(head[:-1])
    ]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths) + "  {}"
    out = [fmt.format(*head), fmt.format(*("-" * w for w in widths), "-" * 6)]
    out += [fmt.format(*ln) for ln in lines]
    return "\n".join(out)


def signals_from_simulation(
    result,
    config: dict | None = None,
    **process_options: Any,
) -> FlightSignals:
    """Process a simulated flight (:class:`sinsnav.sim.SimResult`) in memory, with the sensor
    model it was written with (``result.config``, as ``--config X.toml`` would) unless
    ``config`` is given, and attach its truth: for evaluations and tests. ``process_options``:
    fields of :class:`sinsnav.options.ProcessOptions` (``passes``, ``vehicle``, ...)."""
    from ..options import ProcessOptions
    from ..pipeline import process_stream, resolve_config

    cfg = resolve_config(result.stream, overrides=config or result.config)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = process_stream(result.stream, cfg, ProcessOptions(**process_options))
    sc = result.scenario
    name = f"{sc.name}:seed={result.seed}" + (
        f":track={sc.track_seed}" if sc.track_seed is not None else ""
    )
    fs = signals_from_result(res, name, result.stream.source, result.stream)
    tr = result.truth
    tt = tr.t
    yaw = np.degrees(np.unwrap(np.radians(tr.yaw_deg)))
    rpy_true = np.stack(
        [
            np.interp(fs.t, tt, tr.roll_deg),
            np.interp(fs.t, tt, tr.pitch_deg),
            np.interp(fs.t, tt, yaw),
        ],
        1,
    )
    return with_truth(fs, rpy_true)
