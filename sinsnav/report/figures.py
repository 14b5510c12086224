"""The report's figures: matplotlib through the Agg canvas directly (no pyplot, no global
backend state, no display), each returned as PNG bytes with a caption saying what to look
for.

Every figure function takes the flight's outputs (and what else it needs) and returns a
:class:`Figure`, or raises :class:`Skip` with the reason it cannot be drawn for this flight;
the report lists skipped figures with their reasons.

The network's correction
------------------------
:func:`fig_network` is drawn when the smoothed trajectory has the column ``yaw_nn_deg`` (the
heading after the network's correction); optional columns it uses: ``sd_yaw_nn_deg`` (its
sd) and ``nn_applied`` (1 where the correction was applied, 0 elsewhere). ``process --nn``
adds those columns to ``<name>.trajectory.csv``; nothing else here needs to change.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure as MplFigure
from matplotlib.ticker import FormatStrFormatter, LogLocator, MaxNLocator

from ..nav.gates import GATE_3DOF
from ..types import ImuHealth
from .checks import GROUPS
from .data import FlightOutputs
from .ticks import draw_ticks

DPI = 96
WIDTH_IN = 10.0
# What a figure can show: a plot 10 in wide at 96 dpi has under 1000 pixel columns, so a line
# needs no more than a couple of points per column. Longer series are reduced to the minimum
# and the maximum of each of ENVELOPE_BINS bins (in time order), so spikes stay visible;
# bands to the lowest lower and highest upper bound per bin. Markers are never dropped.
ENVELOPE_BINS = 1500
XY_POINTS = 5000  # a path drawn in the plane (the track) is strided to this many points
CHI2_3DOF_95 = 7.815
TICKS = 6  # at most this many intervals per axis: each tick is a costly object to draw
C_SMO, C_FWD, C_GNSS, C_REJ, C_BAND = "#1f4e9c", "#999999", "#2ca02c", "#d62728", "#1f4e9c"
C_CAM = "#ff7f0e"
C_AXES = ("#1f77b4", "#ff7f0e", "#9467bd")  # x, y, z (or N, E, D)
AXES3 = ("x", "y", "z")
MPS2_PER_MG = 9.80665e-3
# Margins (inches): fixed, not computed per figure by a layout engine (constrained layout
# drew every figure twice and cost as much as the drawing itself). Left room for two-line
# axis labels and tick labels such as -0.025; right room for a second y axis where asked.
MARGIN_IN = {"left": 1.0, "right": 0.25, "top": 0.4, "bottom": 0.55}


class Skip(Exception):
    """The figure cannot be drawn for this flight; the message says why."""


@dataclass
class Figure:
    key: str
    title: str
    caption: str  # what to look for
    png: bytes
    width: int
    height: int


def _new(
    h_in: float,
    rows: int = 1,
    cols: int = 1,
    hgap: float = 0.15,
    wgap: float = 0.9,
    right: float | None = None,
    **kw: Any,
):
    """A figure WIDTH_IN x h_in inches with rows x cols axes and fixed margins; ``hgap`` and
    ``wgap`` are the gaps between axes in inches (more where the axes have titles)."""
    fig = MplFigure(figsize=(WIDTH_IN, h_in), dpi=DPI)
    FigureCanvasAgg(fig)
    m = dict(MARGIN_IN)
    if right is not None:
        m["right"] = right
    ax_h = (h_in - m["top"] - m["bottom"] - (rows - 1) * hgap) / rows
    ax_w = (WIDTH_IN - m["left"] - m["right"] - (cols - 1) * wgap) / cols
    grid = {
        "left": m["left"] / WIDTH_IN,
        "right": 1 - m["right"] / WIDTH_IN,
        "bottom": m["bottom"] / h_in,
        "top": 1 - m["top"] / h_in,
        "hspace": hgap / ax_h,
        "wspace": wgap / ax_w,
    }
    grid.update(kw.pop("gridspec_kw", {}))
    if "height_ratios" in kw:
        grid["height_ratios"] = kw.pop("height_ratios")
    axes = fig.subplots(rows, cols, squeeze=False, gridspec_kw=grid, **kw)
    return fig, axes


def _png(fig: MplFigure) -> tuple[bytes, int, int]:
    buf = io.BytesIO()
    # zlib level 1: a third of the default's encoding time, files ~20 % larger
    fig.savefig(
        buf, format="png", dpi=DPI, metadata={"Software": None}, pil_kwargs={"compress_level": 1}
    )
    w, h = fig.canvas.get_width_height()
    return buf.getvalue(), int(w), int(h)


def _done(key: str, title: str, caption: str, fig: MplFigure) -> Figure:
    """The figure as PNG, with its caption as one line (the constants wrap it)."""
    draw_ticks(fig)
    png, w, h = _png(fig)
    return Figure(key, title, " ".join(caption.split()), png, w, h)


def _s(n: int) -> slice:
    """A stride for a path in the plane (not a time series: see :func:`envelope`)."""
    return slice(None, None, max(1, -(-n // XY_POINTS)))


def _bins(n: int, bins: int) -> int:
    return -(-n // bins)  # samples per bin


def envelope(
    t: np.ndarray, y: np.ndarray, bins: int = ENVELOPE_BINS
) -> tuple[np.ndarray, np.ndarray]:
    """A time series reduced to the minimum and the maximum of each of ``bins`` bins of
    consecutive samples, in time order (2 points per bin): what a line of a plot ``bins``
    pixels wide shows, spikes included. NaN (a gap) is kept where a whole bin is NaN."""
    n = t.size
    if n <= 2 * bins:
        return t, y
    k = _bins(n, bins)
    rows = -(-n // k)
    pad = np.full(rows * k, np.nan)
    pad[:n] = y
    blk = pad.reshape(rows, k)
    nan = np.isnan(blk)
    lo = np.where(nan, np.inf, blk).argmin(axis=1)
    hi = np.where(nan, -np.inf, blk).argmax(axis=1)
    base = np.arange(rows) * k
    idx = np.stack([base + np.minimum(lo, hi), base + np.maximum(lo, hi)], 1).ravel()
    idx = np.minimum(idx, n - 1)
    return t[idx], y[idx]


def band_envelope(
    t: np.ndarray, lo: np.ndarray, hi: np.ndarray, bins: int = ENVELOPE_BINS
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A band (lo <= y <= hi) reduced to ``bins`` bins, each spanning its first to its last
    sample time with the lowest ``lo`` and the highest ``hi`` in it: it covers the band."""
    n = t.size
    if n <= 2 * bins:
        return t, lo, hi
    k = _bins(n, bins)
    rows = -(-n // k)

    def blocks(v: np.ndarray, fill: float) -> np.ndarray:
        pad = np.full(rows * k, fill)
        pad[:n] = v
        return pad.reshape(rows, k)

    lo_b = np.fmin.reduce(blocks(lo, np.nan), axis=1)
    hi_b = np.fmax.reduce(blocks(hi, np.nan), axis=1)
    first = np.arange(rows) * k
    last = np.minimum(first + k - 1, n - 1)
    tb = np.stack([t[first], t[last]], 1).ravel()
    return tb, np.repeat(lo_b, 2), np.repeat(hi_b, 2)


def _line(ax, t: np.ndarray, y: np.ndarray, *args: Any, **kw: Any):
    return ax.plot(*envelope(t, y), *args, **kw)


def _fill(ax, t: np.ndarray, lo: np.ndarray, hi: np.ndarray, **kw: Any):
    return ax.fill_between(*band_envelope(t, lo, hi), **kw)


def _band(ax, t, y, sd, color=C_BAND, label="smoothed", k=3.0, alpha=0.2, band_label=True):
    """A series and its ±k sd band (labelled in the legend where ``band_label``)."""
    s = _s(t.size)
    ax.plot(t[s], y[s], color=color, lw=1.0, label=label)
    kw = {"label": f"±{k:g}σ"} if band_label else {}
    ax.fill_between(t[s], (y - k * sd)[s], (y + k * sd)[s], color=color, alpha=alpha, lw=0, **kw)


def _used_rejected(ax, x, y, acc, used: str, rejected: str, ms=(2, 4), color=C_GNSS):
    """Measurements the filter used (dots) and rejected (red crosses, where there are any)."""
    ax.plot(x[acc], y[acc], ".", ms=ms[0], color=color, label=used)
    if (~acc).any():
        ax.plot(x[~acc], y[~acc], "x", ms=ms[1], color=C_REJ, label=rejected)


def _shade(ax, t0, t1, mask):
    """Shade the windows [t0, t1) where ``mask`` (unobservable heading)."""
    for k in np.flatnonzero(mask):
        ax.axvspan(t0[k], t1[k], color=C_REJ, alpha=0.08, lw=0)


def _n_rejected(acc: np.ndarray) -> int:
    return int((~acc).sum())


def _logy(ax):
    """Log y axis with plain tick labels (0.5, 2, 10, not 5x10^-1); minor ticks at 2 and 5
    only (eight per decade are dozens of tick objects on a wide axis, the costliest part of
    drawing it, and no easier to read)."""
    ax.set_yscale("log")
    ax.yaxis.set_major_formatter(FormatStrFormatter("%g"))
    ax.yaxis.set_minor_locator(LogLocator(base=10.0, subs=(2.0, 5.0)))
    ax.yaxis.set_minor_formatter(FormatStrFormatter(""))


def _tlabel(ax):
    ax.set_xlabel("time (s, log clock)")


def _grid(axes):
    for ax in np.ravel(axes):
        ax.grid(True, lw=0.4, alpha=0.5)
        for axis in (ax.xaxis, ax.yaxis):
            if axis.get_scale() == "linear":
                axis.set_major_locator(MaxNLocator(nbins=TICKS, steps=[1, 2, 2.5, 5, 10]))


# -- helpers on the outputs -------------------------------------------------------------------


def pivot(out: FlightOutputs, source: str) -> dict[str, np.ndarray]:
    """The innovations of one source as per-event arrays: ``t`` (n,), ``nu``, ``sd``, ``z``
    (n, 3) in the order of its components (NaN where absent), ``accepted`` (n,)."""
    inn = out.innovations
    comps = GROUPS[source][1]
    sel = inn["source"] == source
    t_all = inn["time_s"][sel]
    t, inv = np.unique(t_all, return_inverse=True)
    res = {k: np.full((t.size, 3), np.nan) for k in ("nu", "sd", "z")}
    acc = np.ones(t.size, bool)
    for j, c in enumerate(comps):
        m = inn["component"][sel] == c
        res["nu"][inv[m], j] = inn["innovation"][sel][m]
        res["sd"][inv[m], j] = inn["sd"][sel][m]
        res["z"][inv[m], j] = inn["normalised"][sel][m]
    np.logical_and.at(acc, inv, inn["accepted"][sel])
    return {"t": t, "accepted": acc, **res}


def local_ned(out: FlightOutputs, cols: dict[str, np.ndarray]) -> np.ndarray:
    """(K, 3) NED metres of a trajectory's points from the smoothed start."""
    from ..geo.ellipsoid import ned_offset  # numpy only: the figure needs no numba

    tr = out.trajectory
    lat0, lon0, h0 = (
        float(np.radians(tr["lat_deg"][0])),
        float(np.radians(tr["lon_deg"][0])),
        float(tr["alt_m"][0]),
    )
    return ned_offset(
        np.radians(cols["lat_deg"]), np.radians(cols["lon_deg"]), cols["alt_m"], lat0, lon0, h0
    )


def _at_prior(out: FlightOutputs, t_ev: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Forward-solution values ``y`` (K, ...) at the last output time at or before each event
    (the filter's prediction side of an update)."""
    t = out.forward["time_s"]
    i = np.clip(np.searchsorted(t, t_ev, side="right") - 1, 0, t.size - 1)
    return y[i]


def gnss_fixes(out: FlightOutputs, ned_fwd: np.ndarray):
    """GNSS positions (NED m from the start) as the filter saw them: the forward solution at
    the fix minus the innovation (INS minus GNSS), and which were accepted."""
    p = pivot(out, "gnss_pos")
    if not p["t"].size:
        return p["t"], np.zeros((0, 3)), p["accepted"]
    return p["t"], _at_prior(out, p["t"], ned_fwd) - p["nu"], p["accepted"]


# -- the figures ------------------------------------------------------------------------------


CAPTION_TRACK = """\
The smoothed track (blue) should run through the GNSS fixes used (green) and be smoother than
the forward solution (grey). Red crosses are fixes the chi-square gate rejected: isolated ones
far off the track are glitches; a run of them beside a track that drifts away means the inertial
solution, not the GNSS, was wrong. Fixes are drawn as the filter saw them (the forward solution
minus the innovation; the lever arm, centimetres, neglected). Orange triangles, where the log
has camera triggers: the camera at each trigger.
"""


def fig_track(out: FlightOutputs) -> Figure:
    ned = local_ned(out, out.trajectory)
    ned_f = local_ned(out, out.forward)
    tf, fix, acc = gnss_fixes(out, ned_f)
    fig, ax = _new(6.0)
    a = ax[0, 0]
    s = _s(ned.shape[0])
    a.plot(ned_f[s, 1], ned_f[s, 0], color=C_FWD, lw=0.8, label="forward")
    a.plot(ned[s, 1], ned[s, 0], color=C_SMO, lw=1.2, label="smoothed")
    if tf.size:
        _used_rejected(
            a,
            fix[:, 1],
            fix[:, 0],
            acc,
            "GNSS fix used",
            f"GNSS fix rejected ({_n_rejected(acc)})",
            ms=(3, 6),
        )
    if out.events is not None and out.events["time_s"].size:  # the camera triggers
        cam = local_ned(out, out.events)
        a.plot(
            cam[:, 1],
            cam[:, 0],
            "^",
            ms=4,
            color=C_CAM,
            mfc="none",
            label=f"camera trigger ({out.events['time_s'].size})",
        )
    a.plot(ned[0, 1], ned[0, 0], "o", color="k", ms=6, label="start")
    a.plot(ned[-1, 1], ned[-1, 0], "s", color="k", ms=6, label="end")
    a.set_aspect("equal", adjustable="datalim")
    a.set_xlabel("east (m)")
    a.set_ylabel("north (m)")
    a.legend(loc="best", fontsize=8)
    _grid(ax)
    return _done("track", "Track map", CAPTION_TRACK, fig)


CAPTION_EVENTS = """\
{solved} camera triggers solved{outside}: the 1-sigma of the camera's smoothed position and
attitude at each. A tight cluster is a steady survey; a tail means triggers where the solution
was weak (far from GNSS fixes, heading not yet observed). NAME.geotags.csv hands these sigmas
to the photogrammetry tool as the accuracies.
"""


def fig_events(out: FlightOutputs) -> Figure:
    """Camera events: the distribution of the smoothed sigma of the camera's
    position and attitude at the triggers."""
    ev = out.events
    if ev is None or not ev["time_s"].size:
        raise Skip("the log has no camera triggers")
    ok = np.isfinite(ev["sd_n_m"])
    if not ok.any():
        raise Skip("no camera trigger lies in the solved time span")

    def bins(*series: np.ndarray) -> np.ndarray:
        # one set of bins for the series drawn together, so that none collapses to a sliver
        v = np.concatenate([x[np.isfinite(x)] for x in series])
        lo, hi = float(v.min()), float(v.max())
        pad = max(0.05 * (hi - lo), 1e-3 * max(abs(hi), 1e-6))
        return np.linspace(lo - pad, hi + pad, 41)

    hor = np.hypot(ev["sd_n_m"][ok], ev["sd_e_m"][ok])
    ver = ev["sd_d_m"][ok]
    fig, ax = _new(3.6, 1, 2)
    a = ax[0, 0]
    edges = bins(hor, ver)
    a.hist(hor, bins=edges, color=C_SMO, alpha=0.7, label="horizontal, sqrt(sd_n² + sd_e²)")
    a.hist(ver, bins=edges, color=C_CAM, alpha=0.6, label="vertical, sd_d")
    a.set_xlabel("camera position sigma (m)")
    a.set_ylabel("triggers")
    a.legend(fontsize=8)
    b = ax[0, 1]
    att = {k: ev[f"sd_{k}_deg"][ok] for k in ("roll", "pitch", "yaw")}
    edges = bins(*att.values())
    for k, c in (("roll", "#7f7f7f"), ("pitch", C_GNSS), ("yaw", C_SMO)):
        b.hist(att[k][np.isfinite(att[k])], bins=edges, color=c, alpha=0.55, label=k)
    b.set_xlabel("camera attitude sigma (deg)")
    b.legend(fontsize=8)
    _grid(ax)
    n_out = int((~ok).sum())
    outside = f" ({n_out} outside the solved time span)" if n_out else ""
    return _done(
        "events", "Camera events", CAPTION_EVENTS.format(solved=int(ok.sum()), outside=outside), fig
    )


CAPTION_ALTITUDE = """\
The smoothed altitude with its ±3σ band should follow the GNSS heights without steps; a step
where GNSS jumps is a glitch let through, a slow divergence with many rejections an inertial
(vertical accelerometer bias) problem. GNSS vertical noise is 1.5-3 times the horizontal.
"""


def fig_altitude(out: FlightOutputs) -> Figure:
    tr, fw = out.trajectory, out.forward
    t = tr["time_s"]
    fig, ax = _new(3.6)
    a = ax[0, 0]
    _band(a, t, tr["alt_m"], tr["sd_d_m"])
    _line(a, t, fw["alt_m"], color=C_FWD, lw=0.8, ls="--", label="forward")
    p = pivot(out, "gnss_pos")
    if p["t"].size:
        h = _at_prior(out, p["t"], fw["alt_m"]) + p["nu"][:, 2]
        _used_rejected(a, p["t"], h, p["accepted"], "GNSS used", "GNSS rejected", ms=(3, 5))
    a.set_ylabel(f"altitude (m, {out.summary.get('height_datum', 'log datum').split(' ')[0]})")
    _tlabel(a)
    a.legend(loc="best", fontsize=8)
    _grid(ax)
    return _done("altitude", "Altitude", CAPTION_ALTITUDE, fig)


CAPTION_VELOCITY = """\
NED velocity with ±3σ bands and the GNSS velocities. The band should be a few cm/s to dm/s and
hold the GNSS points; spikes in the GNSS velocity that the solution ignores were rightly
rejected.
"""


def fig_velocity(out: FlightOutputs) -> Figure:
    tr, fw = out.trajectory, out.forward
    t = tr["time_s"]
    fig, ax = _new(6.6, 3, 1, sharex=True)
    p = pivot(out, "gnss_vel")
    names = (
        ("vn_mps", "sd_vn_mps", "north"),
        ("ve_mps", "sd_ve_mps", "east"),
        ("vd_mps", "sd_vd_mps", "down"),
    )
    for j, (c, sc, lab) in enumerate(names):
        a = ax[j, 0]
        _band(a, t, tr[c], tr[sc])
        if p["t"].size:
            v = _at_prior(out, p["t"], fw[c]) - p["nu"][:, j]
            _used_rejected(a, p["t"], v, p["accepted"], "GNSS used", "GNSS rejected")
        a.set_ylabel(f"v {lab} (m/s)")
    ax[0, 0].legend(loc="best", fontsize=8, ncols=4)
    _tlabel(ax[-1, 0])
    _grid(ax)
    return _done("velocity", "Velocity", CAPTION_VELOCITY, fig)


def _unwrap_deg(y: np.ndarray) -> np.ndarray:
    ok = np.isfinite(y)
    out = y.copy()
    out[ok] = np.degrees(np.unwrap(np.radians(y[ok])))
    return out


CAPTION_ATTITUDE = """\
Roll, pitch and yaw (unwrapped) with ±3σ bands. Roll and pitch bands should be a fraction of a
degree; the yaw band widens where the heading is unobservable (hover, straight and level flight)
and narrows after turns and accelerations.
"""


def fig_attitude(out: FlightOutputs) -> Figure:
    tr = out.trajectory
    t = tr["time_s"]
    fig, ax = _new(6.6, 3, 1, sharex=True)
    names = (
        ("roll_deg", "sd_roll_deg", "roll"),
        ("pitch_deg", "sd_pitch_deg", "pitch"),
        ("yaw_deg", "sd_yaw_deg", "yaw"),
    )
    for j, (c, sc, lab) in enumerate(names):
        y = _unwrap_deg(tr[c]) if c == "yaw_deg" else tr[c]
        _band(ax[j, 0], t, y, tr[sc])
        ax[j, 0].set_ylabel(f"{lab} (deg)")
    ax[0, 0].legend(loc="best", fontsize=8)
    _tlabel(ax[-1, 0])
    _grid(ax)
    return _done("attitude", "Attitude", CAPTION_ATTITUDE, fig)


CAPTION_SIGMAS = """\
Each solid (smoothed) sigma must lie on or below its dashed (forward) counterpart: the smoother
only adds information. Smoothed sigmas are smallest mid-flight and meet the forward ones at the
end. A solid curve above a dashed one is an estimator defect (the forward-vs-smoothed check).
"""


def fig_sigmas(out: FlightOutputs) -> Figure:
    tr, fw = out.trajectory, out.forward
    t = tr["time_s"]
    fig, ax = _new(6.6, 3, 1, sharex=True)
    groups = (
        (("sd_n_m", "N"), ("sd_e_m", "E"), ("sd_d_m", "D"), "position sd (m)"),
        (("sd_vn_mps", "N"), ("sd_ve_mps", "E"), ("sd_vd_mps", "D"), "velocity sd (m/s)"),
        (
            ("sd_roll_deg", "roll"),
            ("sd_pitch_deg", "pitch"),
            ("sd_yaw_deg", "yaw"),
            "attitude sd (deg)",
        ),
    )
    for r, g in enumerate(groups):
        a = ax[r, 0]
        for (c, lab), col in zip(g[:3], C_AXES, strict=False):
            _line(a, t, fw[c], color=col, lw=0.8, ls="--", alpha=0.8)
            _line(a, t, tr[c], color=col, lw=1.2, label=lab)
        a.set_ylabel(g[3])
        _logy(a)
        a.legend(loc="upper right", fontsize=8, ncols=3)
    ax[0, 0].set_title("solid: smoothed, dashed: forward", fontsize=9)
    _tlabel(ax[-1, 0])
    _grid(ax)
    return _done("sigmas", "Uncertainties: forward vs smoothed", CAPTION_SIGMAS, fig)


CAPTION_BIASES = """\
Accelerometer biases and gyro drifts (body axes) with ±3σ bands, and the IMU temperature.
Estimates should settle within their bands and stay within the sensor's specification; a band
that never shrinks means that error was not observable in this flight (the vertical gyro drift
without manoeuvres). Drifts that follow the temperature are what the heading network (--nn)
learns.
"""


def fig_biases(out: FlightOutputs) -> Figure:
    st = out.states
    t = st["time_s"]
    fig, ax = _new(5.6, 2, 1, sharex=True, right=0.8)
    for k, col in enumerate(C_AXES):
        ba = st[f"accel_bias_{AXES3[k]}_mps2"] / MPS2_PER_MG
        sba = st[f"sd_accel_bias_{AXES3[k]}_mps2"] / MPS2_PER_MG
        _band(ax[0, 0], t, ba, sba, col, AXES3[k], alpha=0.15, band_label=False)
        bg = st[f"gyro_drift_{AXES3[k]}_deg_h"]
        sbg = st[f"sd_gyro_drift_{AXES3[k]}_deg_h"]
        _band(ax[1, 0], t, bg, sbg, col, AXES3[k], alpha=0.15, band_label=False)
    ax[0, 0].set_ylabel("accelerometer bias (mg)")
    ax[1, 0].set_ylabel("gyro drift (deg/h)")
    ax[0, 0].legend(
        loc="upper right", fontsize=8, ncols=3, title="body axis (FRD)", title_fontsize=8
    )
    temp = st["temp_c"]
    if np.isfinite(temp).any():
        tw = ax[1, 0].twinx()
        _line(tw, t, temp, color="#d62728", lw=0.8, alpha=0.7)
        tw.set_ylabel("IMU temperature (°C)", color="#d62728")
    _tlabel(ax[-1, 0])
    _grid(ax)
    return _done("biases", "Estimated sensor errors over time", CAPTION_BIASES, fig)


CAPTION_BIAS_TEMPERATURE = """\
Each estimate against the IMU temperature (dot: the start). A clear trend (a line, the same on
warm-up and cool-down) is a temperature coefficient worth calibrating; a loop or scatter means
the drift wanders independently of temperature, where no temperature model can help.
"""


def fig_bias_temperature(out: FlightOutputs) -> Figure:
    st = out.states
    temp = st["temp_c"]
    ok = np.isfinite(temp)
    if ok.sum() < 10:
        raise Skip("the log has no IMU temperature")
    if np.ptp(temp[ok]) < 0.5:
        raise Skip(f"the IMU temperature hardly changed ({np.ptp(temp[ok]):.1f} °C)")
    fig, ax = _new(3.8, 1, 2)
    s = _s(int(ok.sum()))
    tt = temp[ok][s]
    for k, col in enumerate(C_AXES):
        ba = st[f"accel_bias_{AXES3[k]}_mps2"][ok][s] / MPS2_PER_MG
        bg = st[f"gyro_drift_{AXES3[k]}_deg_h"][ok][s]
        for a, y in ((ax[0, 0], ba), (ax[0, 1], bg)):
            a.plot(tt, y, color=col, lw=1.0, label=AXES3[k])
            a.plot(tt[0], y[0], "o", color=col, ms=5)
    ax[0, 0].set_ylabel("accelerometer bias (mg)")
    ax[0, 1].set_ylabel("gyro drift (deg/h)")
    for a in ax[0]:
        a.set_xlabel("IMU temperature (°C)")
        a.legend(loc="best", fontsize=8, title="body axis (dot: start)", title_fontsize=8)
    _grid(ax)
    return _done(
        "bias_temperature",
        "Estimated sensor errors against temperature",
        CAPTION_BIAS_TEMPERATURE,
        fig,
    )


CAPTION_INNOVATIONS = """\
Innovations should scatter around zero inside the ±3 sd envelope the filter predicts (black),
with no trend: a bias means a lever arm, latency or sensor-model error; points well inside a
wide envelope mean pessimistic noise. Rejected events (red) lie outside; runs of them mark GNSS
glitches or a diverging inertial solution. The axis is clipped at 1.3 times the 99.5th
percentile.
"""


def fig_innovations(out: FlightOutputs) -> Figure:
    sources = [s for s in GROUPS if (out.innovations["source"] == s).any()]
    if not sources:
        raise Skip("no innovations were recorded")
    units = {"gnss_pos": "m", "gnss_vel": "m/s", "zupt": "m/s"}
    fig, ax = _new(6.8, 3, len(sources), sharex=True, wgap=0.95)
    for c, src in enumerate(sources):
        p = pivot(out, src)
        acc = p["accepted"]
        for j, comp in enumerate(GROUPS[src][1]):
            a = ax[j, c]
            a.plot(p["t"], 3 * p["sd"][:, j], color="k", lw=0.6, alpha=0.6, label="±3 sd")
            a.plot(p["t"], -3 * p["sd"][:, j], color="k", lw=0.6, alpha=0.6)
            _used_rejected(
                a,
                p["t"],
                p["nu"][:, j],
                acc,
                "accepted",
                f"rejected ({_n_rejected(acc)})",
                color=C_SMO,
            )
            a.set_ylabel(f"{comp} ({units[src]})")
            lim = np.nanpercentile(np.abs(p["nu"][:, j]), 99.5) if p["t"].size else 1.0
            lim = max(lim, float(np.nanmax(3 * p["sd"][:, j])) if p["t"].size else 1.0)
            if np.isfinite(lim) and lim > 0:
                a.set_ylim(-1.3 * lim, 1.3 * lim)
        ax[0, c].set_title(GROUPS[src][0], fontsize=10)
        ax[0, c].legend(loc="upper right", fontsize=7)
        _tlabel(ax[-1, c])
    _grid(ax)
    return _done("innovations", "Innovations (INS minus measurement)", CAPTION_INNOVATIONS, fig)


CAPTION_NORMALISED = """\
Per update, the sum of the squared normalised innovations of its three components (each
innovation divided by its predicted sd). For a consistent filter it follows a chi-square
distribution with 3 degrees of freedom: mean 3, 95 % below the dotted line. Points above the
dashed gate were rejected (red; the gate uses the full innovation covariance, so a few points
near the line can fall on either side). A cloud well above 3 is an over-confident filter, well
below a pessimistic one.
"""


def fig_normalised(out: FlightOutputs) -> Figure:
    sources = [s for s in GROUPS if (out.innovations["source"] == s).any()]
    if not sources:
        raise Skip("no innovations were recorded")
    fig, ax = _new(2.0 + 1.6 * len(sources), len(sources), 1, sharex=True)
    for r, src in enumerate(sources):
        p = pivot(out, src)
        a = ax[r, 0]
        q = np.nansum(p["z"] ** 2, axis=1)
        q = np.maximum(q, 1e-4)
        acc = p["accepted"]
        _used_rejected(a, p["t"], q, acc, "accepted", f"rejected ({_n_rejected(acc)})", color=C_SMO)
        a.axhline(
            GATE_3DOF, color=C_REJ, lw=1.0, ls="--", label=f"gate χ²₃ (1-1e-4) = {GATE_3DOF:g}"
        )
        a.axhline(CHI2_3DOF_95, color="k", lw=0.8, ls=":", label=f"χ²₃ 95 % = {CHI2_3DOF_95:g}")
        a.axhline(3.0, color="k", lw=0.6, alpha=0.5, label="mean 3")
        _logy(a)
        a.set_ylabel(f"{GROUPS[src][0]}\nΣ z²")
        a.legend(loc="upper right", fontsize=7, ncols=3)
    _tlabel(ax[-1, 0])
    _grid(ax)
    return _done(
        "normalised", "Normalised innovations and the chi-square bound", CAPTION_NORMALISED, fig
    )


CAPTION_OBSERVABILITY = """\
Top: per window, how well the flight made the heading observable (the paper's model; {method}).
Bottom: the heading sd of the forward filter and the smoother, with the unobservable windows
shaded. The forward sd grows through shaded windows and drops after manoeuvres; the smoother
carries the information back, so its curve should stay low except in long unobservable
stretches.
"""


def fig_observability(out: FlightOutputs, obs: dict[str, Any] | None) -> Figure:
    if obs is None:
        raise Skip("the trajectory is too short for an observability timeline")
    tr, fw = out.trajectory, out.forward
    t = tr["time_s"]
    fig, ax = _new(5.4, 2, 1, sharex=True, hgap=0.3, height_ratios=(1, 1.4))
    a = ax[0, 0]
    t0, t1 = obs["t_start"], np.minimum(obs["t_end"], obs["t_last"])
    un = obs["unobservable"]
    if obs.get("heading_degree") is not None:
        y = obs["heading_degree"]
        a.set_ylabel("heading degree of\nobservability")
        a.set_ylim(0, 1.05)
    else:
        y = obs["fh_change"]
        a.set_ylabel("horizontal accel.\nchange (m/s²)")
    _shade(a, t0, t1, un)
    cols = np.where(un, C_REJ, C_GNSS)
    a.bar(t0, y, width=t1 - t0, align="edge", color=cols, alpha=0.6, edgecolor="k", lw=0.4)
    if obs.get("rank") is not None:
        for j in range(t0.size):
            a.text(
                0.5 * (t0[j] + t1[j]),
                0.02,
                f"{int(obs['rank'][j])}",
                ha="center",
                va="bottom",
                fontsize=7,
            )
    a.set_title("red: heading unobservable, green: observable; numbers: rank of 15", fontsize=9)
    b = ax[1, 0]
    _shade(b, t0, t1, un)
    s = _s(t.size)
    b.plot(t[s], fw["sd_yaw_deg"][s], color=C_FWD, lw=0.9, ls="--", label="forward")
    b.plot(t[s], tr["sd_yaw_deg"][s], color=C_SMO, lw=1.2, label="smoothed")
    if obs.get("heading_sd_deg") is not None:
        b.step(
            np.append(t0, t1[-1]),
            np.append(obs["heading_sd_deg"], obs["heading_sd_deg"][-1]),
            where="post",
            color="#ff7f0e",
            lw=0.9,
            label="attainable in the window (Gramian)",
        )
    b.set_ylabel("heading sd (deg)")
    _logy(b)
    b.legend(loc="upper right", fontsize=8)
    _tlabel(b)
    _grid(ax)
    return _done(
        "observability",
        "Observability timeline and heading uncertainty",
        CAPTION_OBSERVABILITY.format(method=obs["method"]),
        fig,
    )


def _interp_angle(t_ref: np.ndarray, a_deg: np.ndarray, t: np.ndarray) -> np.ndarray:
    r = np.radians(a_deg)
    c = np.interp(t, t_ref, np.cos(r))
    s = np.interp(t, t_ref, np.sin(r))
    return np.degrees(np.arctan2(s, c))


CAPTION_ONBOARD = """\
The smoothed attitude minus the autopilot's own estimate. Differences within the ±3σ band are
agreement; a constant roll/pitch offset is usually the autopilot's board-level trim (AHRS_TRIM),
a yaw offset its magnetometer (declination, interference); differences growing in manoeuvres
point at one of the two estimators lagging.
"""


def fig_onboard(out: FlightOutputs, att_ref) -> Figure:
    if att_ref is None:
        raise Skip("no onboard attitude (see the notes)")
    tr = out.trajectory
    t = tr["time_s"]
    tref = att_ref.t
    inside = (t >= tref[0]) & (t <= tref[-1])
    if inside.sum() < 10:
        raise Skip(f"the onboard attitude ({att_ref.name}) does not overlap the solution")
    fig, ax = _new(6.0, 3, 1, sharex=True)
    tt = t[inside]
    names = (
        ("roll_deg", "sd_roll_deg", "roll_deg"),
        ("pitch_deg", "sd_pitch_deg", "pitch_deg"),
        ("yaw_deg", "sd_yaw_deg", "yaw_deg"),
    )
    stats = []
    for j, (c, sc, rc) in enumerate(names):
        ref = _interp_angle(tref, getattr(att_ref, rc), tt)
        d = (tr[c][inside] - ref + 180.0) % 360.0 - 180.0
        a = ax[j, 0]
        _fill(
            a,
            tt,
            -3 * tr[sc][inside],
            3 * tr[sc][inside],
            color=C_BAND,
            alpha=0.15,
            lw=0,
            label="±3σ smoothed",
        )
        _line(a, tt, d, color="k", lw=0.8, label=f"sinsnav - {att_ref.name}")
        a.set_ylabel(f"Δ {c.split('_')[0]} (deg)")
        stats.append(f"{c.split('_')[0]} {np.median(d):+.2f}")
    ax[0, 0].legend(loc="upper right", fontsize=8)
    ax[0, 0].set_title(f"median differences (deg): {', '.join(stats)}", fontsize=9)
    _tlabel(ax[-1, 0])
    _grid(ax)
    return _done(
        "onboard", f"Differences from the onboard estimator ({att_ref.name})", CAPTION_ONBOARD, fig
    )


CAPTION_IMU_HEALTH = """\
The autopilot's vibration metric per axis. Below 30 m/s² is normally fine, above 60 m/s²
degrades position and altitude estimates; clipping (the accelerometer at its range limit)
corrupts the integrated velocity.
"""


def fig_imu_health(health: ImuHealth | None) -> Figure:
    from .checks import VIBE_PASS, VIBE_WARN

    if health is None or not health.vibe:
        raise Skip("the log has no vibration records")
    n = len(health.vibe)
    fig, ax = _new(1.6 + 1.8 * n, n, 1, sharex=True, hgap=0.35)
    for r, (k, v) in enumerate(health.vibe.items()):
        a = ax[r, 0]
        t = health.vibe_t[k]
        for j, col in enumerate(C_AXES):
            a.plot(t, v[:, j], color=col, lw=0.8, label=f"Vibe{'XYZ'[j]}")
        a.axhline(VIBE_PASS, color="#e6a000", ls="--", lw=0.9, label=f"{VIBE_PASS:g} m/s²")
        a.axhline(VIBE_WARN, color=C_REJ, ls="--", lw=0.9, label=f"{VIBE_WARN:g} m/s²")
        clip = health.clip.get(k)
        a.set_ylabel(f"{k}\nvibration (m/s²)")
        if clip is not None:
            a.set_title(f"{k}: {clip} clipping events", fontsize=9)
        a.legend(loc="upper right", fontsize=7, ncols=5)
    _tlabel(ax[-1, 0])
    _grid(ax)
    return _done("imu_health", "IMU vibration", CAPTION_IMU_HEALTH, fig)


CAPTION_NETWORK = """\
The heading correction the network (paper eq. 11) applied where the heading was unobservable
(shaded), and the corrected yaw. It should be small and smooth, and zero where the heading was
observable; the paper's network is a reproducible demonstration, not a calibrated correction for
this IMU.
"""


def fig_network(out: FlightOutputs) -> Figure:
    tr = out.trajectory
    if "yaw_nn_deg" not in tr:
        raise Skip("the network's correction was not applied (no yaw_nn_deg column)")
    t = tr["time_s"]
    d = (tr["yaw_nn_deg"] - tr["yaw_deg"] + 180.0) % 360.0 - 180.0
    fig, ax = _new(4.2, 2, 1, sharex=True)
    yaw = _unwrap_deg(tr["yaw_deg"])
    _line(ax[0, 0], t, yaw, color=C_SMO, lw=1.0, label="smoothed")
    _line(ax[0, 0], t, yaw + d, color="#ff7f0e", lw=1.0, label="with the network's correction")
    ax[0, 0].set_ylabel("yaw (deg)")
    ax[0, 0].legend(loc="best", fontsize=8)
    _line(ax[1, 0], t, d, color="#ff7f0e", lw=1.0, label="correction")
    if "sd_yaw_nn_deg" in tr:
        _fill(
            ax[1, 0],
            t,
            d - 3 * tr["sd_yaw_nn_deg"],
            d + 3 * tr["sd_yaw_nn_deg"],
            color="#ff7f0e",
            alpha=0.2,
            lw=0,
            label="±3σ",
        )
    if "nn_applied" in tr:
        on = tr["nn_applied"] > 0.5
        ax[1, 0].fill_between(
            t,
            0,
            1,
            where=on,
            transform=ax[1, 0].get_xaxis_transform(),
            color="#cccccc",
            alpha=0.4,
            lw=0,
            label="applied",
        )
    ax[1, 0].set_ylabel("correction (deg)")
    ax[1, 0].legend(loc="best", fontsize=8)
    _tlabel(ax[-1, 0])
    _grid(ax)
    return _done("network", "The network's heading correction", CAPTION_NETWORK, fig)
