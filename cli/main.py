"""Entry point: ``sinsnav COMMAND ...``. Commands load lazily, so ``sinsnav info`` does not
pay for (or import) what ``train-nn`` needs."""

from __future__ import annotations

import atexit
import importlib
import importlib.util
import os
import sys
import threading

import click

from sinsnav import __version__, jit

from .common import TERMINAL
from .options import Group

jit.prefer_fast_compile()  # before any command imports numba

# command name -> module under sinsnav.cli that defines ``command``
COMMANDS = {
    "info": "info",
    "process": "process",
    "simulate": "simulate",
    "observability": "observability",
    "report": "report",
    "train-nn": "train_nn",
}


class LazyGroup(Group):
    def list_commands(self, ctx: click.Context) -> list[str]:
        return [name for name in COMMANDS if self._available(name)]

    @staticmethod
    def _available(name: str) -> bool:
        return importlib.util.find_spec(f"sinsnav.cli.{COMMANDS[name]}") is not None

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in COMMANDS or not self._available(name):
            return None
        mod = importlib.import_module(f"sinsnav.cli.{COMMANDS[name]}")
        return mod.command


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="sinsnav")
def main() -> None:
    """sinsnav: offline INS/GNSS smoothing of drone and robot flight logs.

    Reads ArduPilot DataFlash logs (.bin), PX4 ULog logs (.ulg), ROS 1 bags (.bag) and ROS 2
    bags (sqlite3 .db3 or MCAP .mcap), runs a strapdown INS with a 15-state error-state
    Kalman filter and an RTS smoother, and writes the corrected trajectory, attitude and
    sensor errors with their uncertainties.
    """
    TERMINAL.reset()  # one invocation's state (tests run many in one process)


def run() -> None:
    """The console script ``sinsnav``: :func:`main`, then a quick exit.

    Tearing the interpreter down after a command costs more than many commands: 0.25-0.3 s
    after a ``process`` (numba's loaded kernels are finalised one by one), 0.08 s after a
    ``report``, for nothing a finished command needs. So once the command has returned and
    only this thread is left, stdout and stderr are flushed, the ``atexit`` handlers run as
    at a normal exit, and the process ends with the command's status without the teardown.
    Every output file is closed by then (the writers close, or rename into place, what they
    write). Anything else (another thread still running, an exception out of a command)
    exits the normal way."""
    try:
        main()  # click's standalone mode: always ends in SystemExit
    except SystemExit as done:
        code = done.code
    else:  # pragma: no cover - standalone mode does not return
        code = 0
    if code is None:
        code = 0
    elif not isinstance(code, int):
        print(code, file=sys.stderr)  # what sys.exit("message") prints
        code = 1
    if threading.active_count() > 1:
        sys.exit(code)  # a thread may still have work to finish: Python joins it
    sys.stdout.flush()
    sys.stderr.flush()
    atexit._run_exitfuncs()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
