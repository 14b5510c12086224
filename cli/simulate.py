"""``sinsnav simulate``: write a simulated flight with its truth."""

from __future__ import annotations

import sys
import time
import tomllib
from pathlib import Path
from typing import Any

import click

from sinsnav.errors import ConfigError, SinsnavError

from . import options as opt
from .common import handle_errors


def _parse_set(
    ctx: click.Context, param: click.Parameter, items: tuple[str, ...]
) -> dict[str, Any]:
    """KEY=VALUE pairs, values in TOML syntax (5, 0.2, true, [0.1, 0, -0.2], [[300, 20]])."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise click.BadParameter(f"wants KEY=VALUE, got {item!r}", ctx, param)
        try:
            out[key] = tomllib.loads(f"v = {value.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            raise click.BadParameter(
                f"{key}: {value!r} is not a TOML value (quote strings: {key}='\"text\"')",
                ctx,
                param,
            ) from None
    return out


def _check_output(out: Path) -> None:
    from sinsnav.sim.output import check_output

    check_output(out)


def _positive(name: str, metavar: str, help: str) -> opt.Decorator:
    """An optional number above zero (None: the scenario's own)."""
    positive = click.FloatRange(min=0, min_open=True)
    return click.option(name, type=positive, default=None, metavar=metavar, help=help)


def _non_negative(
    name: str, default: float, help: str, metavar: str | None = None
) -> opt.Decorator:
    """A number at least zero, its default shown: whole for an int default."""
    at_least_zero = (click.IntRange if isinstance(default, int) else click.FloatRange)(min=0)
    return click.option(
        name, type=at_least_zero, default=default, show_default=True, metavar=metavar, help=help
    )


def _list_scenarios() -> None:
    from sinsnav.sim import SCENARIOS

    for name, sc in SCENARIOS.items():
        click.echo(
            f"{name:16s} {sc.duration_s:6.0f} s  IMU {sc.imu_rate_hz:g} Hz  GNSS "
            f"{sc.gnss_rate_hz:g} Hz  {sc.description}"
        )


@opt.command("simulate", short_help="Write a simulated flight log with its truth.")
@click.argument(
    "out",
    required=False,
    type=click.Path(dir_okay=False, path_type=Path),
    callback=opt.raising(_check_output, SinsnavError),
)
@click.option(
    "--scenario",
    "-s",
    default="paper",
    show_default=True,
    metavar="NAME",
    help="Scenario name (see --list).",
)
@_non_negative("--seed", 0, "Seed: the flight is a pure function of scenario, seed and options.")
@_positive("--duration", "S", "Flight length in seconds (default: the scenario's).")
@_positive("--imu-rate", "HZ", "IMU sample rate (a whole number of microseconds per sample).")
@_positive("--gnss-rate", "HZ", "GNSS fix rate (a whole number of milliseconds per fix).")
@click.option("--no-mag", is_flag=True, help="Do not write MAG records.")
@click.option("--no-att", is_flag=True, help="Do not write the onboard attitude (ATT).")
@_non_negative(
    "--truth-rate",
    50.0,
    "Rows per second of OUT.truth.csv (the IMU rate divided by a whole number); 0 = every IMU "
    "sample.",
    metavar="HZ",
)
@click.option(
    "--set",
    "sets",
    multiple=True,
    metavar="KEY=VALUE",
    callback=_parse_set,
    help="Override any scenario parameter, value in TOML syntax, e.g. "
    "--set temp_ratio=5 --set 'outages=[[300, 20]]'. Repeatable.",
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["bin", "ulg", "bag", "db3", "mcap"]),
    default="bin",
    show_default=True,
    help="Log format: ArduPilot DataFlash, PX4 ULog, ROS 1 bag, ROS 2 bag folder "
    "(sqlite3) or MCAP with ROS 2 messages. The truth and TOML are the same.",
)
@click.option("--list", "list_", is_flag=True, help="List the scenarios and exit.")
@opt.quiet("Print nothing on success.")
@handle_errors
def command(
    out: Path | None,
    scenario: str,
    seed: int,
    duration: float | None,
    imu_rate: float | None,
    gnss_rate: float | None,
    no_mag: bool,
    no_att: bool,
    truth_rate: float,
    sets: dict[str, Any],
    fmt: str,
    list_: bool,
    quiet: bool,
) -> None:
    """Simulate a multicopter flight and write OUT (an ArduPilot DataFlash .bin log), its
    truth OUT.truth.csv and its sensor model OUT.toml (with the true error sources in a
    [truth] table).

    The IMU is computed from an analytic trajectory (WGS-84, normal gravity, Earth and
    transport rate); sensor errors, GNSS noise, lever arm, latency and outages follow the
    scenario. Example:

        sinsnav simulate flight.bin --scenario paper --seed 1
    """
    if list_:
        _list_scenarios()
        return
    if out is None:
        raise click.UsageError("missing argument OUT (the .bin file to write)")
    from sinsnav.sim import simulate_flight, write_simulation
    from sinsnav.sim.scenarios import build_trajectory, resolve_scenario

    overrides = dict(sets)
    if imu_rate is not None:
        overrides["imu_rate_hz"] = imu_rate
    if gnss_rate is not None:
        overrides["gnss_rate_hz"] = gnss_rate
    if no_mag:
        overrides["mag"] = False
    if no_att:
        overrides["att"] = False
    try:  # the scenario, every parameter and the flight plan checked before any work
        build_trajectory(resolve_scenario(scenario, duration, **overrides))
    except ConfigError as err:
        raise click.UsageError(str(err)) from None
    t0 = time.perf_counter()
    result = simulate_flight(scenario, seed, duration_s=duration, **overrides)
    paths = write_simulation(result, out, truth_rate_hz=truth_rate, fmt=fmt)
    if not quiet:
        sc = result.scenario
        n = len(result.stream.imus[0])
        lp = paths["bin"]
        size = (
            sum(f.stat().st_size for f in lp.rglob("*")) if lp.is_dir() else lp.stat().st_size
        ) / 1e6
        click.echo(
            f"sinsnav: {sc.name} seed {seed}: {sc.duration_s:g} s, {n} IMU samples at "
            f"{sc.imu_rate_hz:g} Hz, {len(result.stream.gnss[0])} GNSS fixes; wrote "
            f"{paths['bin']} ({size:.1f} MB), {paths['truth']}, {paths['toml']} in "
            f"{time.perf_counter() - t0:.1f} s",
            err=True,
        )
    sys.stdout.flush()
