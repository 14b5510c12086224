"""Shared pieces of the commands: error handling, messages, progress."""

from __future__ import annotations

import contextlib
import functools
import sys
import time
import warnings
from collections.abc import Callable
from typing import IO, Any

import click

from sinsnav.errors import SinsnavError
from sinsnav.jit import COMPILE_MESSAGE as COMPILE_NOTICE


class Terminal:
    """What the commands write to stderr besides errors: notes, and at most one progress line
    (redrawn in place on a terminal), which is cleared before anything else is written."""

    def __init__(self) -> None:
        self.quiet = False
        self.line: Any = None  # the active progress line (has clear())
        self._said: set[str] = set()

    def reset(self) -> None:
        """One invocation's state afresh (tests run many commands in one process)."""
        self.quiet = False
        self.line = None
        self._said = set()

    def clear(self) -> None:
        if self.line is not None:
            self.line.clear()

    def echo(self, text: str) -> None:
        self.clear()
        click.echo(text, err=True)

    def note(self, message: str, once: bool = False) -> None:
        """``sinsnav: message`` on stderr (nothing with --quiet); ``once``: only the first
        time this message is given in this process."""
        if self.quiet or (once and message in self._said):
            return
        self._said.add(message)
        self.echo(f"sinsnav: {message}")


TERMINAL = Terminal()


def compile_notice() -> None:
    TERMINAL.note(COMPILE_NOTICE, once=True)


def say(text: str) -> None:
    """One line on stderr, control characters escaped (a log's name may hold a newline or an
    escape sequence: it must not break or drive the terminal)."""
    from sinsnav.files import terminal_safe

    TERMINAL.echo(terminal_safe(text))


def fail(message: str, code: int = 1) -> None:
    say(f"sinsnav: error: {message}")
    sys.exit(code)


def on_sigterm() -> None:
    """SIGTERM unwinds like an error (locks released, temporary files removed), exit 143."""
    import signal

    def handler(signum: int, frame: Any) -> None:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        raise SystemExit(128 + signal.SIGTERM)

    # not the main thread (tests calling the command in a thread): no handler
    with contextlib.suppress(ValueError):
        signal.signal(signal.SIGTERM, handler)


def handle_errors(func: Callable[..., Any]) -> Callable[..., Any]:
    """Turn the library's errors into one line on stderr and exit status 1; show library
    warnings as one line each (``sinsnav: warning: ...``); say when the numerical kernels
    are being compiled (a cold numba cache)."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        def show(message, category, filename, lineno, file=None, line=None):
            say(f"sinsnav: warning: {message}")

        from sinsnav import jit

        jit.on_compile(compile_notice)
        old = warnings.showwarning
        warnings.showwarning = show
        try:
            return func(*args, **kwargs)
        except SinsnavError as err:
            fail(str(err))
        except KeyboardInterrupt:
            fail("interrupted", 130)
        finally:
            warnings.showwarning = old

    return wrapper


def _clock(seconds: float) -> str:
    s = int(seconds)
    if s >= 3600:
        return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"
    return f"{s // 60}:{s % 60:02d}"


class StatusLine:
    """A line on ``file`` (stderr by default) redrawn in place, the terminal's one progress
    line while shown; :meth:`clear` removes it."""

    def __init__(self, file: IO[str] | None = None) -> None:
        self.file = sys.stderr if file is None else file
        self.shown = False

    def show(self, text: str) -> None:
        self.file.write(f"\r{text}\x1b[K")
        self.file.flush()
        self.shown = True
        TERMINAL.line = self

    def clear(self) -> None:
        if self.shown:
            self.file.write("\r\x1b[K")
            self.file.flush()
            self.shown = False
        if TERMINAL.line is self:
            TERMINAL.line = None


class StageProgress(StatusLine):
    """One progress line for one log over all the stages of ``process`` (read, the IMU noise
    learned, forward filter, smoother, compose, write), with the elapsed time and an estimate
    of the time left.

    Called as ``progress(stage, fraction)`` by :func:`sinsnav.pipeline.process_file`; each
    stage carries a share of the whole (what it takes on a typical log). The forward filter
    and the smoother alternate segment by segment, so their fractions are tracked apart.
    Drawn only on a terminal, never with --quiet; :meth:`clear` removes it (before the final
    line, a warning or an error), the next call draws it again.
    """

    STAGES = (
        ("read", 0.24),
        ("learn", 0.05),  # the IMU noise search (skipped where the log is not learned)
        ("forward", 0.37),
        ("smooth", 0.07),
        ("compose", 0.05),
        ("write", 0.22),
    )
    WIDTH = 24

    def __init__(
        self,
        label: str,
        enabled: bool,
        file: IO[str] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        super().__init__(file)
        self.enabled = enabled and self.file.isatty()
        self.label = label
        self.clock = clock
        self.t0 = clock()
        self.done = {name: 0.0 for name, _ in self.STAGES}
        self.stage = self.STAGES[0][0]
        self._last: tuple[str, int] | None = None
        self._last_t = -1.0

    def fraction(self) -> float:
        return min(1.0, sum(w * self.done[name] for name, w in self.STAGES))

    def __call__(self, stage: str, fraction: float) -> None:
        if stage not in self.done:
            return
        order = [name for name, _ in self.STAGES]
        for name in order[: order.index(stage)]:
            if not (stage == "smooth" and name == "forward"):
                self.done[name] = 1.0  # a later stage has started: the earlier ones are over
        self.done[stage] = max(self.done[stage], min(max(fraction, 0.0), 1.0))
        self.stage = stage
        if self.enabled:
            self.draw()

    def text(self) -> str:
        f = self.fraction()
        el = self.clock() - self.t0
        fill = int(round(self.WIDTH * f))  # noqa: RUF046 (f may be np.float64)
        eta = _clock(el / f * (1.0 - f)) if f >= 0.05 and el >= 0.5 else "--:--"
        return (
            f"{self.label} {self.stage:8s} [{'#' * fill}{'.' * (self.WIDTH - fill)}] "
            f"{100 * f:3.0f}% {_clock(el)} elapsed, ETA {eta}"
        )

    def draw(self) -> None:
        now = self.clock()
        key = (self.stage, int(100 * self.fraction()))
        # redraw when the stage or the percentage changes, else twice a second (the clock)
        if self.shown and key == self._last and now - self._last_t < 0.5:
            return
        self._last, self._last_t = key, now
        self.show(self.text())
