"""Drawing the report's figures in forked processes, where that pays.

A figure costs 0.05-0.3 s of matplotlib (ticks, text, rasterising, PNG encoding) and the
figures are independent, so on a machine with several cores they are drawn by forked copies
of the process (which share the loaded outputs, nothing to send), each taking the next
figure from a queue when it is free, while the parent waits. Each child returns its figures
(PNG bytes) or the reason a figure was skipped through a pipe.

What comes before the figures (the outputs parsed, the observability timeline, for outputs
of older versions the log read again) runs the same way in one child (:func:`start_task`),
forked before matplotlib is loaded: that work and matplotlib's start-up overlap on two cores.

Used only where fork is safe and there is something to gain: POSIX but not macOS (forking a
process that loaded Apple's frameworks is not), at least 2 cores available, at least
:data:`MIN_FIGURES` figures (for :func:`start`). A child that fails or does not answer within
:data:`CHILD_TIMEOUT_S` costs nothing but time: its figures are drawn here, and any error is
then raised here, as without the children.
"""

from __future__ import annotations

import contextlib
import gc
import os
import pickle
import select
import signal
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

from ..jit import available_cores

MIN_FIGURES = 4
CHILD_TIMEOUT_S = 300.0

Maker = tuple[str, Callable[[], Any]]
# a figure's outcome: ("ok", Figure) or ("skip", reason)
Outcome = tuple[str, Any]


def _cores(jobs: int | None) -> int:
    """The processes the caller allows (``jobs``; 1 = this one only, None = the available
    cores); 1 where forking is not safe."""
    if jobs is not None and jobs <= 1:
        return 1
    if not hasattr(os, "fork") or sys.platform == "darwin":
        return 1
    return available_cores() if jobs is None else jobs


def workers_for(n_figures: int, jobs: int | None = None) -> int:
    """How many child processes to draw ``n_figures`` with (0: draw here). ``jobs``: the
    caller's choice (1 = none), else the available cores."""
    cores = _cores(jobs)
    if cores < 2 or n_figures < MIN_FIGURES:
        return 0
    return min(cores, n_figures // 2)


def draw(make: Callable[[], Any], skip: type[Exception]) -> Outcome:
    """One figure's outcome. The garbage collector is paused meanwhile: a figure is tens of
    thousands of short-lived objects, and the collections they set off walk every object of
    the process (15 % of the drawing time); the figure's cycles are collected after."""
    paused = gc.isenabled()
    gc.disable()
    try:
        return ("ok", make())
    except skip as why:
        return ("skip", str(why))
    finally:
        if paused:
            gc.enable()


class Drawing:
    """Figures being drawn by child processes (see the module docstring). The figures wait
    in a pipe, heaviest first, one byte each; each child takes the next one whenever it is
    free (a pipe's reads are atomic, so no figure is taken twice), so the children finish
    together however far the expected costs are off."""

    def __init__(
        self,
        makers: Sequence[Maker],
        skip: type[Exception],
        workers: int,
        weights: Sequence[float] | None = None,
    ) -> None:
        self.makers = list(makers)
        self.skip = skip
        self.children: list[tuple[int, int]] = []  # (pid, read fd)
        if len(self.makers) > 255:
            raise ValueError(f"{len(self.makers)} figures: at most 255 go through the queue")
        w = list(weights) if weights is not None else [1.0] * len(self.makers)
        order = sorted(range(len(self.makers)), key=lambda i: -w[i])
        queue, fill = os.pipe()
        os.write(fill, bytes(order))  # far below a pipe's buffer
        os.close(fill)  # before forking: once the queue is empty, a read returns b""
        try:
            for _ in range(workers):
                self._fork(queue)
        finally:
            os.close(queue)

    def _fork(self, queue: int) -> None:
        r, wfd = os.pipe()
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:  # the child: draw, send, leave without running the parent's exits
            os.close(r)
            code = 0
            try:
                signal.signal(signal.SIGINT, signal.SIG_DFL)
                out = {}
                while taken := os.read(queue, 1):
                    i = taken[0]
                    with contextlib.suppress(Exception):
                        out[i] = draw(self.makers[i][1], self.skip)
                data = pickle.dumps(out, protocol=pickle.HIGHEST_PROTOCOL)
                with os.fdopen(wfd, "wb") as fh:
                    fh.write(data)
            except BaseException:
                code = 1
            finally:
                os._exit(code)
        os.close(wfd)
        self.children.append((pid, r))

    def close(self) -> None:
        """Stop and reap the children that have not been collected (the caller failed)."""
        for pid, fd in self.children:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
            with contextlib.suppress(OSError):
                os.close(fd)
            with contextlib.suppress(OSError):
                os.waitpid(pid, 0)
        self.children = []

    def collect(self) -> list[Outcome]:
        """Every figure's outcome, in the makers' order; what a child did not deliver is
        drawn here (raising here what drawing raises)."""
        got: dict[int, Outcome] = {}
        deadline = time.monotonic() + CHILD_TIMEOUT_S
        while self.children:  # those not reached stay for close()
            pid, fd = self.children.pop(0)
            chunks: list[bytes] = []
            try:
                while True:
                    left = deadline - time.monotonic()
                    if left <= 0 or not select.select([fd], [], [], left)[0]:
                        os.kill(pid, signal.SIGKILL)  # hung: its figures are drawn here
                        chunks = []
                        break
                    b = os.read(fd, 1 << 20)
                    if not b:
                        break
                    chunks.append(b)
            finally:
                os.close(fd)
                os.waitpid(pid, 0)
            if chunks:
                with contextlib.suppress(Exception):
                    got.update(pickle.loads(b"".join(chunks)))
        return [got[i] if i in got else draw(m[1], self.skip) for i, m in enumerate(self.makers)]


def start(
    makers: Sequence[Maker],
    skip: type[Exception],
    jobs: int | None = None,
    weights: Sequence[float] | None = None,
) -> Drawing | None:
    """Start drawing ``makers`` in child processes, the heaviest by ``weights`` (a figure's
    expected cost) first; None where it does not pay (then the caller draws them itself)."""
    n = workers_for(len(makers), jobs)
    if not n:
        return None
    return Drawing(makers, skip, n, weights)


class _Never(Exception):
    """No task raises it: a task has no "skip" outcome."""


class Task:
    """One computation running in a child process (:func:`start_task`)."""

    def __init__(self, make: Callable[[], Any]) -> None:
        self.drawing = Drawing([("task", make)], _Never, 1)

    def result(self) -> Any:
        """The child's result; where the child did not deliver, the computation run here
        (raising here what it raises)."""
        return self.drawing.collect()[0][1]

    def close(self) -> None:
        self.drawing.close()


def start_task(make: Callable[[], Any], jobs: int | None = None) -> Task | None:
    """Start ``make()`` in a child process; None where that does not pay (one core, or
    ``jobs`` = 1) or forking is not safe: then the caller runs it itself."""
    return Task(make) if _cores(jobs) >= 2 else None
