"""Shared pieces of the commands: error handling, messages, progress."""

from __future__ import annotations

import functools
import sys
import warnings
from typing import Any, Callable

import click

from sinsnav.errors import SinsnavError


def say(text: str) -> None:
    """One line on stderr, control characters escaped (a log's name may hold a newline or an
    escape sequence: it must not break or drive the terminal)."""
    from sinsnav.files import terminal_safe

    click.echo(terminal_safe(text), err=True)


def fail(message: str, code: int = 1) -> None:
    say(f"sinsnav: error: {message}")
    sys.exit(code)


def on_sigterm() -> None:
    """SIGTERM unwinds like an error (locks released, temporary files removed), exit 143."""
    import signal

    def handler(signum: int, frame: Any) -> None:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        raise SystemExit(128 + signal.SIGTERM)

    try:
        signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread (tests calling the command in a thread)
        pass


def handle_errors(func: Callable[..., Any]) -> Callable[..., Any]:
    """Turn the library's errors into one line on stderr and exit status 1; show library
    warnings as one line each (``sinsnav: warning: ...``)."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        def show(message, category, filename, lineno, file=None, line=None):  # noqa: ANN001
            say(f"sinsnav: warning: {message}")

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
