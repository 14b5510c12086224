"""``sinsnav observability [FLIGHT]``: rank and unobservable directions of the paper's model."""

from __future__ import annotations

import json
import math

import click

from . import options as opt
from .common import handle_errors


def _fmt_vec(v) -> str:
    return "(" + ", ".join(f"{x:g}" for x in v) + ")"


def _paper_text(res, accels, tau_a, tau_w) -> str:
    from sinsnav.analysis.observability import G0, R_EARTH

    t = res.time_unit
    lines = [
        "Observability of the paper's 15-state error model (eq. 7, no Earth rate), measuring",
        "GNSS position and velocity (eq. 9: C = [I 0 0 0 0; 0 I 0 0 0]).",
        f"Frame xi, eta, zeta (zeta up), B_m = I, r = (0, 0, {R_EARTH:.0f}) m, "
        f"g = {G0} m/s^2, nu^2 = g/r.",
        f"Correlation times: tau_a = {tau_a:g} s, tau_w = {tau_w:g} s.",
        f"Segments (specific force a, m/s^2; observability matrices stacked): {len(accels)}",
    ]
    lines += [f"  {i + 1}: a = {_fmt_vec(a)}" for i, a in enumerate(accels)]
    att = math.degrees(res.scale[6]) * 60.0
    gyro = math.degrees(res.scale[12]) * 3600.0
    lines += [
        f"Scaling: time unit T = {t:g} s; state units position 1 m, velocity 1/T m/s,",
        f"  attitude 1/(g T^2) rad = {att:.3g} arcmin, accelerometer bias 1/T^2 m/s^2 = "
        f"{res.scale[9]:.3g} m/s^2,",
        f"  gyro drift 1/(g T^3) rad/s = {gyro:.3g} deg/h; measurement rows normalised.",
        f"Tolerance: singular values below {res.tol:g} of the largest count as zero.",
        f"Rank: {res.rank} of {res.n_states}",
    ]
    if res.unobservable:
        lines.append("Unobservable directions (SI units: m, m/s, rad, m/s^2, rad/s):")
        lines += [f"  {d}" for d in res.unobservable]
    else:
        lines.append("Unobservable directions: none (fully observable)")
    lines.append("Singular values (relative to the largest):")
    sv = [f"{s:.3e}" for s in res.singular_values]
    for i in range(0, len(sv), 5):
        lines.append("  " + "  ".join(sv[i : i + 5]))
    return "\n".join(lines)


def _flight_text(res) -> str:
    p = res.params
    lines = [
        f"Observability of {p['trajectory']}",
        f"Model: {p['model']}; tau_a = {p['tau_a_s']:g} s, tau_w = {p['tau_w_s']:g} s.",
        f"Windows of {p['window_s']:g} s, each with the one before it; sub-segments of "
        f"{p['segment_s']:g} s.",
        f"Rank: conditions differing by >= {p['min_change_mps2']:g} m/s^2 or "
        f">= {p['min_rotation_deg']:g} deg, scaled (T = {p['time_unit_s']:g} s), tolerance "
        f"{p['rank_tolerance_relative']:g}.",
        "Heading degree of observability: 1 - sd_post/sd_prior of psi_D from the normalised "
        "Gramian",
        f"  (GNSS every {p['step_s']:g} s, sd {p['gnss_pos_sd_m']:g} m and "
        f"{p['gnss_vel_sd_mps']:g} m/s; prior heading sd "
        f"{math.degrees(p['prior_sd']['heading']):g} deg).",
        f"Unobservable: horizontal specific force changing by < {p['min_change_mps2']:g} m/s^2.",
        "",
        f"{'t_start_s':>10} {'t_end_s':>10} {'rank':>4} {'heading_obs':>11} {'heading_sd_deg':>14} "
        f"{'dfh_mps2':>8}  verdict",
    ]
    for k in range(res.t_start.size):
        verdict = "unobservable" if res.unobservable[k] else "observable"
        lines.append(
            f"{res.t_start[k]:10.1f} {res.t_end[k]:10.1f} {int(res.rank[k]):4d} "
            f"{res.heading_degree[k]:11.3f} {res.heading_sd_deg[k]:14.2f} "
            f"{res.fh_change[k]:8.3f}  {verdict}"
        )
    n = res.t_start.size
    n_un = int(res.unobservable.sum())
    lines.append("")
    lines.append(
        f"Heading unobservable in {n_un} of {n} windows ({100.0 * n_un / max(n, 1):.0f} %)."
    )
    return "\n".join(lines)


_POSITIVE = click.FloatRange(min=0, min_open=True)


@opt.command("observability", short_help="Rank and unobservable directions of the error model.")
@click.argument("flight", required=False, metavar="[FLIGHT]")
@click.option("--tau-a", type=_POSITIVE, default=None, metavar="S",
              help="Accelerometer-bias correlation time, s (paper's case: 100; a flight: its "
                   "summary's config, else the defaults).")  # fmt: skip
@click.option(
    "--tau-w",
    type=_POSITIVE,
    default=None,
    metavar="S",
    help="Gyro-drift correlation time, s (paper's case: 3600).",
)
@click.option("--accel", "accels", type=float, nargs=3, multiple=True, metavar="AX AY AZ",
              help="Specific force of one segment in the paper's frame (zeta up), m/s^2; "
                   "repeat for a piecewise-constant sequence. Default: level flight "
                   "(0, 0, g).")  # fmt: skip
@click.option(
    "--tol",
    type=click.FloatRange(0, 1, min_open=True, max_open=True),
    default=None,
    metavar="REL",
    help="Relative rank tolerance (default 1e-8).",
)
@click.option(
    "--window",
    "window_s",
    type=_POSITIVE,
    default=30.0,
    show_default=True,
    metavar="S",
    help="Window length for a flight, s.",
)
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of text.")
@handle_errors
def command(flight, tau_a, tau_w, accels, tol, window_s, as_json):
    """Rank and unobservable directions of the paper's 15-state model.

    Without FLIGHT: the paper's case (level flight, tau_a = 100 s, tau_w = 3600 s: rank 13 of
    15, heading error and vertical gyro drift unobservable), or the segments given with
    --accel. With FLIGHT (the output prefix DIR/<name> of `sinsnav process`, or its
    .trajectory.csv): the per-window timeline of rank and heading observability, the specific
    force taken from the smoothed velocity's derivative minus gravity.
    """
    from sinsnav.analysis import observability as obs

    tol = obs.DEFAULT_TOL if tol is None else tol
    if flight is not None:
        if accels:
            raise click.UsageError("--accel is for the paper's case; not with FLIGHT")
        along = obs.flight_observability(flight, window_s=window_s, tau_a=tau_a, tau_w=tau_w,
                                         tol=tol)  # fmt: skip
        click.echo(json.dumps(along.to_dict(), indent=2) if as_json else _flight_text(along))
        return
    tau_a = obs.PAPER_TAU_A_S if tau_a is None else tau_a
    tau_w = obs.PAPER_TAU_W_S if tau_w is None else tau_w
    accels = [tuple(a) for a in accels] or [(0.0, 0.0, obs.G0)]
    res = obs.paper_case(accels, tau_a=tau_a, tau_w=tau_w, tol=tol)
    if as_json:
        out = {
            "model": "paper eq. 7 (no Earth rate), C = [I 0 0 0 0; 0 I 0 0 0], zeta up, B_m = I",
            "tau_a_s": tau_a, "tau_w_s": tau_w, "g_mps2": obs.G0, "r_m": obs.R_EARTH,
            "segments_specific_force_mps2": [list(a) for a in accels],
            **res.to_dict(),
        }  # fmt: skip
        click.echo(json.dumps(out, indent=2))
    else:
        click.echo(_paper_text(res, accels, tau_a, tau_w))
