"""``sinsnav info LOG``: what a log holds (sensors, rates, fixes, gaps, parameters)."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import click

from . import options as opt
from .common import handle_errors


@opt.command("info", short_help="What a log holds: sensors, rates, fixes, gaps, parameters.")
@click.argument("log", type=click.Path(path_type=Path))
@click.option(
    "--json",
    "as_json",
    is_flag=True,
    help="Print the summary as JSON (machine-readable) instead of text.",
)
@opt.imu_topic()
@opt.gnss_topic()
@opt.reader()
@handle_errors
def command(
    log: Path,
    as_json: bool,
    imu_topic: str | None = None,
    gnss_topic: str | None = None,
    reader: str = "sinsnav",
) -> None:
    """Summarise LOG: format and firmware, duration, each IMU (rate, temperature range),
    GNSS rate and fix statistics, recording gaps, the parameters that matter (antenna and IMU
    positions, GNSS delay, lever arm), onboard estimates, camera events, truncation.

    The reader's warnings are part of the summary; with --json they also go to stderr.
    """
    from sinsnav.analysis.info import format_info, log_info
    from sinsnav.readers import read_log

    with warnings.catch_warnings():
        # The text summary lists the reader's warnings itself: do not print them twice.
        # JSON readers parse stdout, so people watching the terminal get them on stderr.
        warnings.simplefilter("always" if as_json else "ignore")
        stream = read_log(
            log,
            reader=reader,
            **{k: v for k, v in (("imu_topic", imu_topic), ("gnss_topic", gnss_topic)) if v},
        )
    summary = log_info(stream)
    if as_json:
        click.echo(json.dumps(summary, indent=2))
    else:
        click.echo(format_info(summary))
