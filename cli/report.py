"""``sinsnav report PREFIX``: the HTML report (figures and verdicts) of a processed flight."""

from __future__ import annotations

from pathlib import Path

import click

from . import options as opt
from .common import handle_errors


@opt.command("report", short_help="The HTML report of a processed flight.")
@click.argument("target", type=click.Path(path_type=Path))
@opt.output_folder(
    "Folder for the report (default: the prefix's folder). Required when "
    "TARGET is a log: its outputs of `process` go there too.",
    required=False,
)
@opt.quiet("No progress lines on stderr (the key numbers still go to stdout).")
@handle_errors
def command(target: Path, out_dir: Path | None, quiet: bool) -> None:
    """Write NAME.report.html for TARGET and print its key numbers and verdicts.

    TARGET is the output prefix of `sinsnav process` (DIR/NAME, for the files
    DIR/NAME.trajectory.csv, .forward.csv, .states.csv, .innovations.csv and .summary.json;
    naming one of those files, or a folder holding one run's outputs, works too), or a log:
    then it is processed first, with the
    default sensor model, into the folder given by -o (run `sinsnav process` yourself for
    other options).

    The page is self-contained (figures embedded, no external resources): track map,
    altitude, velocity, attitude with +-3 sigma bands, forward against smoothed
    uncertainties, sensor errors against time and temperature, innovations and normalised
    innovations with the chi-square bound and the rejected epochs, the observability
    timeline and heading uncertainty, differences from the onboard estimator, IMU vibration,
    and the network's correction where applied. Verdicts (pass / warn / fail, see the README):
    innovation consistency, rejected GNSS epochs, covariance resets, heading uncertainty,
    unobservable heading spans, recording gaps, IMU vibration and clipping, forward against
    smoothed consistency.
    """
    from sinsnav.errors import SinsnavError
    from sinsnav.report import format_result, make_report
    from sinsnav.report.data import REPORT_SUFFIX, split_prefix

    def say(msg: str) -> None:
        if not quiet:
            click.echo(f"sinsnav report: {msg}", err=True)

    prefix = split_prefix(target)
    if prefix is None and target.is_dir():
        prefix = _folder_prefix(target)
    if prefix is None:
        if not target.exists():
            raise SinsnavError(
                "no such file: neither an output prefix of `sinsnav process` "
                f"({target}.summary.json is missing) nor a log",
                target,
            )
        if out_dir is None:
            raise click.UsageError(
                f"{target} is a log: give -o DIR for its processed outputs and report"
            )
        from sinsnav.files import PrefixLock, safe_name
        from sinsnav.pipeline import process_file

        say(f"processing {target} into {out_dir}")
        stem = safe_name(target.stem if target.is_file() else target.name)
        with PrefixLock(out_dir, stem):  # one run per output prefix
            process_file(target, out_dir, name=stem)
        prefix = out_dir / stem
    else:
        why = None if out_dir is not None else opt.check_output_folder(prefix.parent)
        if why:  # before drawing anything
            raise SinsnavError(f"cannot write the report: {why}; give -o DIR", target)
    html = None if out_dir is None else out_dir / f"{prefix.name}{REPORT_SUFFIX}"
    result = make_report(prefix, html, progress=say, artist_docs=False)  # exits after
    click.echo(format_result(result))


def _folder_prefix(folder: Path) -> Path | None:
    """The output prefix in a folder of `sinsnav process` outputs: the one run's prefix when
    the folder holds one summary, None when it holds none (it may be a ROS 2 bag); several
    runs are a usage error that names them."""
    from sinsnav.report.data import split_prefix

    runs = sorted(p for p in folder.glob("*.summary.json") if p.is_file())
    if len(runs) > 1:
        names = ", ".join(p.name[: -len(".summary.json")] for p in runs[:5])
        more = f" and {len(runs) - 5} more" if len(runs) > 5 else ""
        raise click.UsageError(
            f"{folder} holds the outputs of {len(runs)} processed logs ({names}{more}): "
            f"name one of them, e.g. {folder / runs[0].name}"
        )
    return split_prefix(runs[0]) if runs else None
