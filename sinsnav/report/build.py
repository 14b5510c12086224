"""``make_report``: the outputs of ``process`` for one log -> one self-contained HTML page."""

from __future__ import annotations

import contextlib
import importlib.util
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import SinsnavError
from ..files import atomic_write
from .checks import Check, run_checks, worst
from .data import REPORT_SUFFIX, FlightOutputs, check_outputs, load_outputs, output_path
from .heading import segment_rows, vehicle_row
from .observe import flight_timeline
from .sources import LogExtras, load_extras, stored_extras


@dataclass
class ReportResult:
    """What :func:`make_report` wrote and found.

    path : the HTML file.  overall : worst verdict (pass / warn / fail).  checks : the
    verdicts.  numbers : (label, value) rows of the key numbers.  figures : keys of the
    figures drawn.  skipped : (figure, reason) of those not drawn.  notes : everything else
    the report says (reader and pipeline notes, what could not be read).
    """

    path: Path
    overall: str
    checks: list[Check]
    numbers: list[tuple[str, str]]
    figures: list[str]
    skipped: list[tuple[str, str]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def check(self, key: str) -> Check:
        for c in self.checks:
            if c.key == key:
                return c
        raise KeyError(key)


def _fmt3(v: Any, nd: int = 3) -> str:
    try:
        return " / ".join(f"{float(x):.{nd}g}" for x in v)
    except (TypeError, ValueError):
        return "-"


def key_numbers(out: FlightOutputs) -> list[tuple[str, str]]:
    s = out.summary
    ep = s.get("epochs", {})
    upd = s.get("updates", {})
    rows = [
        (
            "duration",
            (f"{out.duration_s:.1f} s of solution, {len(s.get('segments', []))} segment(s)"),
        )
    ]
    ch = s.get("imu_choice")
    if isinstance(ch, dict) and len(ch.get("scores", [])) > 1:  # which IMU and why
        rows.append(("IMU choice", str(ch.get("reason", "?"))))
    if isinstance(ch, dict) and ch.get("saturation_stretches_s"):
        st = ch["saturation_stretches_s"]
        rows.append(
            (
                "IMU saturation",
                f"{ch.get('saturation_s', 0):g} s in {len(st)} "
                "stretch(es) of the IMU used, from "
                + ", ".join(f"{a:.1f}-{b:.1f} s" for a, b in st[:5])
                + (" ..." if len(st) > 5 else ""),
            )
        )
    n = ep.get("gnss_position", 0)
    rows.append(
        (
            "GNSS position epochs",
            (
                f"{ep.get('used', 0)} used, {ep.get('rejected', 0)} rejected "
                f"({100 * ep.get('rejected_fraction', 0.0):.1f} % of {n}), "
                f"{ep.get('resets', 0)} resets"
            ),
        )
    )
    if "gnss_vel" in upd:
        v = upd["gnss_vel"]
        rows.append(("GNSS velocity epochs", f"{v['used']} used, {v['rejected']} rejected"))
    if "zupt" in upd:
        z = upd["zupt"]
        rows.append(("zero-velocity updates", f"{z['used']} used, {z['rejected']} rejected"))
    nis = s.get("nis_rms", {})
    if nis:
        rows.append(
            (
                "NIS RMS (1 = consistent)",
                ", ".join(f"{k} {v:.2f}" for k, v in nis.items() if v is not None),
            )
        )
    for which in ("smoothed", "forward"):
        st = s.get(which, {})
        if st:
            rows.append(
                (
                    f"median sd, {which}",
                    (
                        f"pos N/E/D {_fmt3(st.get('median_sd_pos_m'))} m; vel "
                        f"{_fmt3(st.get('median_sd_vel_mps'))} m/s; roll/pitch/yaw "
                        f"{_fmt3(st.get('median_sd_rpy_deg'))} deg; max yaw sd "
                        f"{st.get('max_sd_yaw_deg', float('nan')):.3g} deg"
                    ),
                )
            )
    cam = s.get("camera")
    if cam:  # only logs with camera triggers have the section
        rows.append(
            (
                "camera triggers",
                (
                    f"{cam.get('triggers', 0)} ({cam.get('solved', 0)} solved); median sd "
                    f"N/E/D {_fmt3(cam.get('median_sd_pos_m'))} m, roll/pitch/yaw "
                    f"{_fmt3(cam.get('median_sd_rpy_deg'))} deg"
                ),
            )
        )
    learned = imu_noise_row(s)
    if learned is not None:
        rows.append(learned)
    veh = vehicle_row(s)
    if veh is not None:
        rows.append(veh)
    rows.extend(segment_rows(s))
    return rows


def imu_noise_row(s: dict[str, Any]) -> tuple[str, str] | None:
    """The key-numbers row of the IMU noise ``process`` learned (the summary's
    ``imu_noise_scale``): the factors on the prior's gyro and accelerometer noise, or why
    none was learned."""
    b = s.get("imu_noise_scale")
    if not isinstance(b, dict):
        return None
    if b.get("reason"):
        return ("IMU noise learned", f"not learned: {b['reason']}")

    def sensor(name: str, key: str) -> str:
        white, bias = b.get(f"{key}_scale", 1), b.get(f"{key}_bias_scale")
        if bias is None:  # a summary from before the biases had a factor of their own
            return f"{name} x{white:g}"
        turn_on = b.get(f"{key}_turn_on_scale", bias)
        # set from the bias estimated, not on the grid: 3 digits as the floors are
        own = f" (turn-on x{turn_on:.3g}, from the bias estimated)" if turn_on != bias else ""
        return f"{name} white noise x{white:g}, biases x{bias:g}{own}"

    return (
        "IMU noise learned",
        f"{sensor('gyro', 'gyro')}; {sensor('accelerometer', 'accel')} of the prior's noise, "
        f"by the GNSS innovations' likelihood over {len(b.get('scales_tried', []))} forward "
        "runs",
    )


def _meta(out: FlightOutputs) -> list[tuple[str, str]]:
    s = out.summary
    inp = s.get("input", {})
    imu = s.get("imu", {})
    gn = s.get("gnss", {})
    rows = [
        (
            "log",
            (
                f"{inp.get('path', '?')} ({inp.get('format', '?')}, "
                f"{inp.get('firmware') or 'firmware unknown'})"
            ),
        ),
        ("outputs", str(out.prefix) + ".*"),
        (
            "IMU",
            (f"{imu.get('name', '?')} at {imu.get('rate_hz', '?')} Hz ({imu.get('kind', '?')})"),
        ),
        ("GNSS", f"{gn.get('name', '?')}, noise from {gn.get('noise_from', '?')}"),
        ("heights", str(s.get("height_datum", "?"))),
        (
            "sinsnav",
            (
                f"{s.get('sinsnav_version', '?')}, config sha256 "
                f"{str(s.get('config_sha256', '?'))[:12]}"
            ),
        ),
    ]
    return rows


def figure_weights(flight: FlightOutputs, extras: LogExtras) -> list[float]:
    """The expected drawing cost of each figure, in the order of :func:`figure_makers`
    (CPU ms, measured on paper-6min and a real copter log; about 1 ms for one that is
    skipped), so that the most costly are drawn first."""
    n_src = len({str(s) for s in flight.innovations["source"]})
    cam = 100.0 if flight.events is not None and flight.events["time_s"].size else 1.0
    temp = flight.states["temp_c"]
    warm = np.isfinite(temp).sum() >= 10 and np.nanmax(temp) - np.nanmin(temp) >= 0.5
    n_vibe = len(extras.health.vibe) if extras.health is not None else 0
    return [
        75.0,  # track
        70.0,  # altitude
        125.0,  # velocity
        115.0,  # attitude
        155.0,  # sigmas
        cam,
        150.0,  # biases
        135.0 if warm else 1.0,
        15.0 + 85.0 * n_src,  # innovations
        20.0 + 55.0 * n_src,  # normalised
        130.0,  # observability
        125.0 if extras.attitude_ref is not None else 1.0,
        10.0 + 55.0 * n_vibe if n_vibe else 1.0,
        100.0 if "yaw_nn_deg" in flight.trajectory else 1.0,
    ]


def make_report(
    prefix: Path,
    out: Path | None = None,
    progress: Callable[[str], None] | None = None,
    jobs: int | None = None,
    artist_docs: bool = True,
) -> ReportResult:
    """Write the HTML report of a processed flight.

    Parameters
    ----------
    prefix : the output prefix of ``process`` (``DIR/<name>``: the files
        ``DIR/<name>.trajectory.csv`` etc. must exist).
    out : the HTML file to write; default ``DIR/<name>.report.html``.
    progress : called with one line per stage.
    jobs : processes at work (:mod:`sinsnav.report.parallel`: the outputs parsed and
        analysed while matplotlib loads, then the figures); default: as many as pays on this
        machine; 1: all in this process. The page is the same either way.
    artist_docs : False: where this call is the first to load matplotlib, the ``set()``
        docstrings it generates for each of its artist classes are left empty (the command
        line, which exits after the report: a quarter of matplotlib's import time). True
        (default) keeps them, for a process that goes on to use matplotlib.

    Raises
    ------
    SinsnavError : a file of the prefix is missing or malformed (the message names it), or
        matplotlib is not installed.
    """
    from . import parallel

    if importlib.util.find_spec("matplotlib") is None:  # before any work, not after it
        raise SinsnavError(_NEEDS_MATPLOTLIB.format("No module named 'matplotlib'"))
    say = progress or (lambda _msg: None)
    prefix = Path(prefix)
    say(f"reading {prefix}.*")
    check_outputs(prefix)  # a missing file fails here, before any child starts
    target = Path(out) if out is not None else output_path(prefix, REPORT_SUFFIX)
    say("observability timeline")
    # the outputs parsed and analysed in a child process while matplotlib loads here
    task = parallel.start_task(lambda: read_and_analyse(prefix), jobs)
    drawing = None
    try:
        F = _figures_module(artist_docs)
        flight, obs, obs_note, extras = (
            task.result() if task is not None else read_and_analyse(prefix, jobs)
        )
        if flight.summary.get("imu_health", False) is False:
            say("the outputs predate the copies of the log's records: the log was read again")
        makers = figure_makers(F, flight, obs, extras)
        drawing = parallel.start(makers, F.Skip, jobs, figure_weights(flight, extras))
        if drawing is not None:
            say(f"drawing {len(makers)} figures in {len(drawing.children)} processes")
        notes: list[str] = [str(n) for n in flight.summary.get("notes", [])]
        if flight.time_base_note():
            notes.insert(0, flight.time_base_note())
        notes += extras.notes
        if obs_note:
            notes.append(obs_note)
        health_note = "; ".join(extras.notes) if extras.health is None else ""
        checks = run_checks(flight, obs, extras.health, health_note)
        overall = worst(c.status for c in checks)
        if drawing is not None:
            outcomes = drawing.collect()
        else:
            outcomes = []
            for title, make in makers:
                say(f"figure: {title}")
                outcomes.append(parallel.draw(make, F.Skip))
    finally:  # children not collected (an error here): stopped, not left running
        for child in (task, drawing):
            if child is not None:
                child.close()
    figs = []
    skipped = []
    for (title, _), (kind, value) in zip(makers, outcomes, strict=False):
        if kind == "ok":
            figs.append(value)
        else:
            skipped.append((title, value))
    page = render_page(flight, overall, checks, figs, skipped, notes)
    say(f"writing {target}")
    atomic_write(target, page)
    return ReportResult(
        target, overall, checks, key_numbers(flight), [f.key for f in figs], skipped, notes
    )


_NEEDS_MATPLOTLIB = (
    "the report needs matplotlib ({}); install it with `pip install sinsnav[report]`"
)


def _figures_module(artist_docs: bool = True) -> Any:
    try:
        with contextlib.nullcontext() if artist_docs else _no_artist_docs():
            from . import figures
    except ImportError as err:
        raise SinsnavError(_NEEDS_MATPLOTLIB.format(err)) from err
    return figures


@contextlib.contextmanager
def _no_artist_docs() -> Iterator[None]:
    """While matplotlib loads: each artist class it defines builds the docstring of its
    ``set()`` from a listing of every property of the class (``matplotlib.artist.kwdoc``),
    0.14 s of a 0.57-s import on this project's machine, for help text nobody reads in a
    command that exits after drawing. ``kwdoc`` gives "" meanwhile (and so do the property
    tables matplotlib's docstrings interpolate, which it keeps), and is put back after:
    classes defined later document themselves as usual. Only docstrings change."""
    if "matplotlib.figure" in sys.modules:  # loaded already: nothing to save
        yield
        return
    import matplotlib.artist as artist

    kwdoc = artist.kwdoc
    artist.kwdoc = lambda artist: ""
    try:
        yield
    finally:
        artist.kwdoc = kwdoc


def read_and_analyse(
    prefix: Path, jobs: int | None = 1
) -> tuple[FlightOutputs, dict[str, Any] | None, str, LogExtras]:
    """(the outputs, their observability timeline and its note, the log's own records):
    what the report needs before drawing, and nothing of matplotlib. The log's records come
    from the outputs, or for outputs written before ``process`` copied them, from the log
    read again."""
    flight = load_outputs(prefix, jobs)
    obs, obs_note = flight_timeline(flight)
    extras = stored_extras(flight)
    return flight, obs, obs_note, extras if extras is not None else load_extras(flight.summary)


def figure_makers(
    F: Any, flight: FlightOutputs, obs: dict[str, Any] | None, extras: LogExtras
) -> list[tuple[str, Callable[[], Any]]]:
    """The figures, in the page's order."""
    return [
        ("Track map", lambda: F.fig_track(flight)),
        ("Altitude", lambda: F.fig_altitude(flight)),
        ("Velocity", lambda: F.fig_velocity(flight)),
        ("Attitude", lambda: F.fig_attitude(flight)),
        ("Uncertainties", lambda: F.fig_sigmas(flight)),
        ("Camera events", lambda: F.fig_events(flight)),
        ("Sensor errors over time", lambda: F.fig_biases(flight)),
        ("Sensor errors against temperature", lambda: F.fig_bias_temperature(flight)),
        ("Innovations", lambda: F.fig_innovations(flight)),
        ("Normalised innovations", lambda: F.fig_normalised(flight)),
        ("Observability timeline", lambda: F.fig_observability(flight, obs)),
        (
            "Differences from the onboard estimator",
            lambda: F.fig_onboard(flight, extras.attitude_ref),
        ),
        ("IMU vibration", lambda: F.fig_imu_health(extras.health)),
        ("The network's correction", lambda: F.fig_network(flight)),
    ]


def render_page(flight, overall, checks, figs, skipped, notes) -> str:
    from .html import render

    return render(
        name=flight.name,
        meta=_meta(flight),
        overall=overall,
        checks=checks,
        numbers=key_numbers(flight),
        figures=figs,
        skipped=skipped,
        notes=notes,
    )


def format_result(res: ReportResult) -> str:
    """The key numbers and verdicts as text (what ``sinsnav report`` prints)."""
    w = max(len(c.title) for c in res.checks) if res.checks else 10
    lines = [f"report: {res.path}"]
    lines += [f"{k}: {v}" for k, v in res.numbers]
    lines.append(f"overall verdict: {res.overall.upper()}")
    lines += [
        f"  {c.status.upper():4s}  {c.title:{w}s}  {c.value}"
        + (f"  [fails: {c.reason}]" if c.status == "fail" and c.reason else "")
        for c in res.checks
    ]
    if res.skipped:
        lines.append("figures not drawn: " + "; ".join(f"{k} ({why})" for k, why in res.skipped))
    return "\n".join(lines)
