"""``sinsnav train-nn INPUTS... -o MODEL``: train the paper's network (needs torch)."""

from __future__ import annotations

import math
import sys

import click

from . import options as opt
from .common import handle_errors


@opt.command("train-nn", short_help="Train the heading network (paper eq. 11); needs torch.")
@click.argument("inputs", nargs=-1, required=True)
@opt.output_file("Model file to write (JSON).", metavar="MODEL")
@click.option("--hidden", "n_hidden", type=click.IntRange(min=1, max=1000), default=10,
              show_default=True, metavar="N", help="Hidden units.")  # fmt: skip
@click.option("--activation", type=click.Choice(["tanh", "logistic"]), default="tanh",
              show_default=True, help="Hidden activation.")  # fmt: skip
@click.option("--seed", type=int, default=0, show_default=True, metavar="S",
              help="Seed of the validation split and the initial weights.")  # fmt: skip
@click.option("--val-fraction", type=click.FloatRange(0.0, 1.0, max_open=True), default=0.25,
              show_default=True, metavar="F",
              help="Fraction of the segments held out (whole) for validation.")  # fmt: skip
@opt.config("Sensor-model TOML for processing the logs (give the same to process).")
@opt.preset("Named sensor model for processing the logs (give the same to process).")
@click.option("--min-temp-rate", type=click.FloatRange(min=0.0, min_open=True), default=0.1,
              show_default=True, metavar="C_PER_MIN",
              help="A warm-up: |dT/dt| of the IMU temperature (averaged over 60 s) at least "
                   "this, °C/min.")  # fmt: skip
@click.option("--max-heading-sd", type=click.FloatRange(min=0.0, min_open=True), default=0.1,
              show_default=True, metavar="DEG",
              help="Without truth: use the filter's heading where its smoothed sd is at most "
                   "this, deg.")  # fmt: skip
@opt.quiet("No progress, no table and no summary.")
@handle_errors
def command(
    inputs,
    output,
    n_hidden,
    activation,
    seed,
    val_fraction,
    config_file,
    preset,
    min_temp_rate,
    max_heading_sd,
    quiet,
):
    """Train the network of the paper's eq. 11 (dphi_y -> dphi_z) and write MODEL.

    \b
    INPUTS may be:
      - logs (any format process reads; processed here as process would, with the same
        --config/--preset). A simulated log with its truth beside it (X.bin and
        X.truth.csv, as 'sinsnav simulate' writes them) is trained on the truth;
      - process output prefixes (DIR/NAME for NAME.trajectory.csv, NAME.states.csv,
        NAME.summary.json; naming one of them works too); with NAME.truth.csv beside
        them or beside the log the summary names, on the truth;
      - training CSVs: time_s, dphi_y, dphi_z (rad), optional integer segment.

    \b
    The signals: dphi_y is dphi_y_body, the integral of the smoothed body-y gyro drift
    (paper's y axis) from the start of the processed segment; dphi_z the heading error of
    the free-running inertial solution (paper's up axis) as an increment since that start.
    A segment is a stretch where the IMU temperature changes (--min-temp-rate) and dphi_z is
    known: from the truth, or, without truth, where the smoothed heading sd is at most
    --max-heading-sd (manoeuvres; at the start of the processed segment too, the increments'
    reference). The onboard yaw and the magnetometer are not used (degrees of error), nor is
    dual-antenna GNSS yaw yet. Every stretch found or skipped, and why, is printed as a
    table; a log that cannot be processed is a row too, and the others go on.

    \b
    Full-batch L-BFGS in float64 with early stopping on whole held-out segments; the same
    inputs and seed give the same model. The model file is plain JSON with its scaling, units,
    training input range (process --nn applies it only inside) and the inputs' sha256.
    Needs torch (pip install 'sinsnav[nn]').
    """
    from sinsnav.training.data import format_segment_table
    from sinsnav.training.train import train_from_inputs

    bar = None

    def on_input(path):
        if not quiet:
            click.echo(f"reading {path}", err=True)

    def on_table(rows):
        nonlocal bar
        if quiet:
            return
        click.echo(format_segment_table(rows), err=True)
        bar = click.progressbar(length=100, label="training", file=sys.stderr)
        bar.__enter__()

    def progress(epoch, max_epochs, train_loss, val_loss):
        if bar is not None:
            bar.length = max_epochs
            bar.update(1)

    try:
        model, report, _ = train_from_inputs(
            inputs, n_hidden=n_hidden, activation=activation, seed=seed,
            val_fraction=val_fraction, callback=progress, on_input=on_input, on_table=on_table,
            config_file=config_file, preset=preset, min_temp_rate=min_temp_rate,
            max_heading_sd_deg=max_heading_sd,
        )  # fmt: skip
    finally:
        if bar is not None:
            bar.update((bar.length or 0) - bar.pos)
            bar.__exit__(None, None, None)
    model.save(output)
    if quiet:
        return
    arcmin = 180.0 * 60.0 / math.pi
    msg = (
        f"trained {n_hidden} {activation} units on {report.n_segments} segment(s): "
        f"{len(report.train_segments)} for training ({report.n_train} samples), "
        f"{len(report.val_segments)} for validation ({report.n_val} samples); "
        f"{report.epochs} epochs, {report.stop_reason}"
    )
    click.echo(msg, err=True)
    if report.val_rmse is not None:
        rel = ""
        if report.val_rel_error is not None:
            rel = f", max error {100 * report.val_rel_error:.2f} % of range"
        click.echo(f"validation RMSE {report.val_rmse * arcmin:.4g} arcmin{rel}", err=True)
    click.echo(f"training RMSE {report.train_rmse * arcmin:.4g} arcmin; model written to {output}",
               err=True)  # fmt: skip
