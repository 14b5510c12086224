"""Shared test helpers. Keep it small: helpers and fixtures more than one test module uses."""

from __future__ import annotations

from pathlib import Path

from sinsnav import jit

# In-process command tests compare stderr line by line; the one-time "compiling the numerical
# kernels" line (a cold numba cache, as in a fresh clone) would land in whichever of them
# compiles first. That line is tested in subprocesses (tests/test_first_run.py).
jit.suppress_compile_callbacks()


def shared_logs() -> Path:
    """The real logs, ``../shared/logs`` next to the repository (never copied into it)."""
    return Path(__file__).resolve().parents[1] / ".." / "shared" / "logs"
