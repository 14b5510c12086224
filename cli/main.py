"""Entry point: ``sinsnav COMMAND ...``. Commands load lazily, so ``sinsnav info`` does not
pay for (or import) what ``train-nn`` needs."""

from __future__ import annotations

import importlib
import importlib.util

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
