"""Options shared by the commands, declared once: one type, one help text, one check each.

Every check runs while the command line is parsed, before a command reads any log, so a
mistake costs no processing time: an output folder that is a file or cannot be written, a
config file that is not valid TOML or has an unknown key or a bad value, a negative IMU
instance. A usage error is one line on stderr (``sinsnav: error: ...``, naming the option
and the value) and exit status 2 (:class:`OneLineUsageErrors`).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from sinsnav.errors import ConfigError

from .common import TERMINAL, fail

Decorator = Callable[[Callable[..., Any]], Callable[..., Any]]
# click >= 8.2 raises this (a UsageError) for a group called without arguments: show the help
_HELP = getattr(click.exceptions, "NoArgsIsHelpError", ())


class OneLineUsageErrors:
    """Mixin for commands and groups: a usage error (a bad option value, a missing argument,
    an unknown option, or one raised by the command before it starts work) is one line on
    stderr and exit status 2, instead of click's usage block."""

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        try:
            return super().parse_args(ctx, args)  # type: ignore[misc]
        except _HELP:
            raise
        except click.UsageError as err:
            _usage_exit(err)
            raise  # not reached

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)  # type: ignore[misc]
        except _HELP:
            raise
        except click.UsageError as err:
            _usage_exit(err)
            raise  # not reached


def _usage_exit(err: click.UsageError) -> None:
    msg = " ".join(err.format_message().split())
    # "sinsnav" whatever the program was called (python -m, a test runner)
    sub = err.ctx.command_path.split(" ")[1:] if err.ctx is not None else []
    cmd = " ".join(["sinsnav", *sub])
    fail(f"{msg} (see '{cmd} --help')", 2)


class Command(OneLineUsageErrors, click.Command):
    """A sinsnav command (see :class:`OneLineUsageErrors`)."""


class Group(OneLineUsageErrors, click.Group):
    """The sinsnav command group (see :class:`OneLineUsageErrors`)."""


def command(name: str | None = None, **kw: Any) -> Decorator:
    """``click.command`` with one-line usage errors and -h for help."""
    kw.setdefault("context_settings", {"help_option_names": ["-h", "--help"]})
    return click.command(name, cls=Command, **kw)


# --------------------------------------------------------------------------------------------
# Checks
# --------------------------------------------------------------------------------------------


def _can_create_in(folder: Path) -> bool:
    """Whether a file can be created in an existing folder: permissions first, then a real
    probe (root passes every permission check, but not a read-only file system)."""
    if not os.access(folder, os.W_OK | os.X_OK):
        return False
    try:
        fd, probe = tempfile.mkstemp(prefix=".sinsnav-probe-", dir=folder)
    except OSError:
        return False
    os.close(fd)
    os.unlink(probe)
    return True


def _nearest_existing(path: Path) -> Path:
    p = path.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def check_output_folder(path: Path) -> str | None:
    """Why outputs cannot be written into the folder ``path`` (created if missing), or None."""
    if path.exists():
        if not path.is_dir():
            return f"{str(path)!r} is a file, not a folder"
        if not _can_create_in(path):
            return f"cannot write into the folder {str(path)!r} (permission denied)"
        return None
    base = _nearest_existing(path)
    if not base.is_dir():
        return f"cannot create the folder {str(path)!r}: {str(base)!r} is a file"
    if not _can_create_in(base):
        return f"cannot create the folder {str(path)!r}: {str(base)!r} is not writable"
    return None


def check_output_file(path: Path) -> str | None:
    """Why the file ``path`` cannot be written (its folder must exist), or None."""
    if path.is_dir():
        return f"{str(path)!r} is a folder; give a file name"
    parent = path.absolute().parent
    if not parent.exists():
        return f"the folder {str(parent)!r} does not exist"
    if not parent.is_dir():
        return f"{str(parent)!r} is a file, not a folder"
    if path.exists() and not os.access(path, os.W_OK):
        return f"cannot overwrite {str(path)!r} (permission denied)"
    if not _can_create_in(parent):
        return f"cannot write into the folder {str(parent)!r} (permission denied)"
    return None


Callback = Callable[[click.Context, click.Parameter, Any], Any]


def _rejecting(fault: Callable[[Path], str | None]) -> Callback:
    """A callback that makes what ``fault`` finds wrong with a given path a usage error."""

    def callback(ctx: click.Context, param: click.Parameter, value: Path | None) -> Path | None:
        if value is not None:
            why = fault(value)
            if why:
                raise click.BadParameter(why, ctx, param)
        return value

    return callback


def raising(check: Callable[[Path], object], error: type[Exception]) -> Callback:
    """A callback that runs ``check`` on a given path: the ``error`` it raises is a usage
    error (its message, one line, no traceback)."""

    def callback(ctx: click.Context, param: click.Parameter, value: Path | None) -> Path | None:
        if value is not None:
            try:
                check(value)
            except error as err:
                raise click.BadParameter(str(err), ctx, param) from None
        return value

    return callback


def _load_config(path: Path) -> None:
    """The whole file checked now: TOML syntax, tables, keys and values."""
    from sinsnav.config import load_toml

    load_toml(path)


_out_folder = _rejecting(check_output_folder)
_out_file = _rejecting(check_output_file)
_config = raising(_load_config, ConfigError)


def check_model(ctx: click.Context, param: click.Parameter, value: str | None) -> str | None:
    """A network model (``--nn``): a valid model file or a built-in name, checked once."""
    if value is not None:
        import warnings

        from sinsnav.errors import ModelError
        from sinsnav.nn.model import load_model

        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # each log's run warns (paper-table1)
                load_model(value)
        except ModelError as err:
            raise click.BadParameter(str(err), ctx, param) from None
    return value


def _quiet(ctx: click.Context, param: click.Parameter, value: bool) -> bool:
    TERMINAL.quiet = bool(value)
    return value


# --------------------------------------------------------------------------------------------
# The options
# --------------------------------------------------------------------------------------------


def output_folder(help: str, required: bool = True) -> Decorator:
    """``-o/--output DIR`` (into ``out_dir``): created if missing; must be writable."""
    # no explicit default: with click >= 8.3 a default of None satisfies required=True
    return click.option(
        "-o",
        "--output",
        "out_dir",
        required=required,
        metavar="DIR",
        type=click.Path(path_type=Path),
        callback=_out_folder,
        help=help,
    )


def output_file(help: str, metavar: str = "FILE") -> Decorator:
    """``-o/--output FILE`` (into ``output``): its folder must exist and be writable."""
    return click.option(
        "-o",
        "--output",
        "output",
        required=True,
        metavar=metavar,
        type=click.Path(path_type=Path),
        callback=_out_file,
        help=help,
    )


def config(
    help: str = "Sensor-model TOML ([imu], [gnss], [camera]; see the README).",
) -> Decorator:
    """``--config FILE`` (into ``config_file``), read and validated while parsing."""
    return click.option(
        "--config",
        "config_file",
        default=None,
        metavar="FILE",
        type=click.Path(dir_okay=False, path_type=Path),
        callback=_config,
        help=help,
    )


def preset(
    help: str = "Named sensor model used for what neither the config nor the log gives.",
) -> Decorator:
    from sinsnav.config import PRESETS

    return click.option("--preset", default=None, type=click.Choice(sorted(PRESETS)), help=help)


def quiet(help: str = "Print only errors: no progress, no per-log lines.") -> Decorator:
    return click.option("-q", "--quiet", is_flag=True, callback=_quiet, help=help)


def imu() -> Decorator:
    """``--imu N`` (into ``imu_instance``): an instance number, as the log numbers them."""
    return click.option(
        "--imu",
        "imu_instance",
        type=click.IntRange(min=0),
        default=None,
        metavar="N",
        help="IMU instance to use, numbered as the log numbers them (default: the first).",
    )


def _topic(sensor: str, message: str) -> Decorator:
    """``--SENSOR-topic TOPIC``: which topic of a ROS bag holds that sensor's messages."""
    return click.option(
        f"--{sensor}-topic",
        default=None,
        metavar="TOPIC",
        help=f"ROS bags: the sensor_msgs/{message} topic to use (default: the one with most "
        "messages).",
    )


def imu_topic() -> Decorator:
    return _topic("imu", "Imu")


def gnss_topic() -> Decorator:
    return _topic("gnss", "NavSatFix")


READERS = ("sinsnav", "pymavlink")


def reader() -> Decorator:
    """``--reader NAME``: which decoder reads an ArduPilot DataFlash log."""
    return click.option(
        "--reader",
        type=click.Choice(READERS),
        default="sinsnav",
        show_default=True,
        help="Decoder of ArduPilot DataFlash logs: sinsnav (the fast one) or "
        "pymavlink (its DFReader, the reference decoder; slower). When "
        "sinsnav's refuses a DataFlash log, pymavlink's is tried and the "
        "summary says so.",
    )
