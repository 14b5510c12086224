"""The numba kernels' compilation: one decorator, where the compiled code is cached, and a hook
that says when a compilation happens.

Every kernel is declared with :func:`njit` (``numba.njit(cache=True)``): compiled on its first
call for the argument types it meets, then cached on disk, so a later run loads it instead
of compiling (a cold cache costs seconds, see ``benchmarks/bench_first_run.py``).

Where the cache lives: numba's default is a ``__pycache__`` folder beside each source file.
When the installed package's folders are not writable (a system-wide or read-only install),
:func:`configure_cache` (run when :mod:`sinsnav` is imported, before any kernel module
imports numba) points ``NUMBA_CACHE_DIR`` at a user cache folder instead,
``$XDG_CACHE_HOME/sinsnav/numba`` (default ``~/.cache/sinsnav/numba``; on macOS
``~/Library/Caches/sinsnav/numba``, on Windows ``%LOCALAPPDATA%\\sinsnav\\numba``). A
``NUMBA_CACHE_DIR`` the user set is always kept.

:func:`on_compile` registers a callback called once per process when numba starts compiling
one of sinsnav's kernels (a cache miss); the command line prints one line for it, and asks
for a cheaper optimisation level (:func:`prefer_fast_compile`).

A cold cache is compiled on two cores where one is idle: :func:`compile_in_helper` names
kernels that one helper process compiles into the cache, started at this process's first
compilation, while this process compiles the rest. Where this process then needs one of
those kernels and does not find it in the cache, it waits for the helper and loads it from
there; when the helper fails or exits without it, this process compiles it itself (slower,
the same code). The helper exits when its kernels are done, or when this process exits (its
stdin closes).
"""

from __future__ import annotations

import atexit
import importlib
import os
import queue
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

PACKAGE_DIR = Path(__file__).resolve().parent
# the folders that hold kernels (their __pycache__ receives numba's cache files)
KERNEL_DIRS = ("geo", "nav", "outputs", "readers", "readers/ros", "sim")

COMPILE_MESSAGE = "compiling the numerical kernels (first run only)"

_callbacks: list[Callable[[], None]] = []
_state = {"listening": False, "fired": False, "no_helper": False}


def user_cache_dir(environ: Mapping[str, str] | None = None, platform: str | None = None) -> Path:
    """The per-user cache folder for sinsnav (XDG on Linux and other Unixes)."""
    env = os.environ if environ is None else environ
    plat = sys.platform if platform is None else platform
    if plat == "win32":
        base = Path(env.get("LOCALAPPDATA") or Path.home() / "AppData" / "Local")
    elif plat == "darwin":
        base = Path.home() / "Library" / "Caches"
    else:
        base = Path(env.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "sinsnav"


def _writable(folder: Path) -> bool:
    """Whether numba can keep its cache files in ``folder/__pycache__``."""
    cache = folder / "__pycache__"
    target = cache if cache.exists() else folder
    return os.access(target, os.W_OK)


def cache_dir_for(
    environ: Mapping[str, str],
    package_dir: Path = PACKAGE_DIR,
    writable: Callable[[Path], bool] | None = None,
) -> str | None:
    """The ``NUMBA_CACHE_DIR`` to set, or None to leave numba's choice alone: None when the
    user set one, or when every kernel folder of the package is writable."""
    if environ.get("NUMBA_CACHE_DIR"):
        return None
    writable = writable or _writable
    if all(writable(package_dir / d) for d in KERNEL_DIRS):
        return None
    return str(user_cache_dir(environ) / "numba")


def configure_cache() -> None:
    """Set ``NUMBA_CACHE_DIR`` to the user cache folder when the package folder is not
    writable (see the module docstring); also for numba when it is imported already."""
    path = cache_dir_for(os.environ)
    if path is None:
        return
    os.environ["NUMBA_CACHE_DIR"] = path
    numba = sys.modules.get("numba")
    if numba is not None:  # imported before sinsnav: its config has been read already
        numba.config.CACHE_DIR = path


CLI_OPT_LEVEL = "1"


def prefer_fast_compile() -> None:
    """For the command line: numba's LLVM optimisation level 1 (``NUMBA_OPT``) unless the user
    set one. Measured on this project's kernels: they run as fast as at numba's default level
    3 (integrating 1.44 M IMU samples 0.77 s against 0.76 s; outputs identical to the byte:
    neither level reorders floating point), and a cold cache compiles in about 25 % less CPU
    time (benchmarks/bench_first_run.py). Effective only before numba is imported; a library
    user's process keeps numba's own default."""
    if "NUMBA_OPT" not in os.environ and "numba" not in sys.modules:
        os.environ["NUMBA_OPT"] = CLI_OPT_LEVEL


def on_compile(callback: Callable[[], None]) -> None:
    """Call ``callback()`` (once per process) when numba starts compiling a sinsnav kernel,
    that is when a kernel is not in the cache yet. Registering does not import numba; the same
    callback registered twice is called once."""
    if callback not in _callbacks:
        _callbacks.append(callback)


def suppress_compile_callbacks() -> None:
    """From now on in this process, compile callbacks are not called (for tests that compare
    a command's stderr line by line: with a cold cache the line would land in whichever test
    compiles first); nor is a compile helper started (:func:`compile_in_helper`)."""
    _state["fired"] = True
    _state["no_helper"] = True
    _helper.plan = ""


def compiling_elsewhere() -> None:
    """Another process (a batch worker) is compiling: the callbacks as if it were this one
    (once per process, like a compilation here)."""
    _fire()


def _fire() -> None:
    if _state["fired"]:
        return
    _state["fired"] = True
    for cb in list(_callbacks):
        cb()


def _listen() -> None:
    if _state["listening"]:
        return
    _state["listening"] = True
    from numba.core import event

    class _Listener(event.Listener):
        def on_start(self, ev: Any) -> None:
            disp = (ev.data or {}).get("dispatcher")
            mod = getattr(getattr(disp, "py_func", None), "__module__", "") or ""
            if mod.startswith("sinsnav."):
                _start_helper()
                _fire()

        def on_end(self, ev: Any) -> None:
            pass

    event.register("numba:compile", _Listener())


def njit(func: Callable[..., Any] | None = None, **options: Any) -> Any:
    """``numba.njit(cache=True)``, with the compile hook listening; as ``@njit`` or
    ``@njit(cache=True, ...)`` (numba's own options, ``cache`` always on)."""
    import numba

    _listen()
    options["cache"] = True
    if func is None:
        return numba.njit(**options)
    return numba.njit(**options)(func)


# ----- the compile helper -----

# "0": compile every kernel in this process; "1": a helper even on a busy machine (2+ cores)
HELPER_ENV = "SINSNAV_COMPILE_HELPER"
HELPER_TIMEOUT_S = 600.0  # waiting longer for one kernel: stop the helper, compile here


class _Helper:
    def __init__(self) -> None:
        self.plan = ""  # the module that lists the helper's kernels
        self.proc: subprocess.Popen[str] | None = None
        self.lines: queue.Queue[str | None] = queue.Queue()
        self.done: set[str] = set()
        self.ended = False


_helper = _Helper()


def compile_in_helper(plan: str) -> None:
    """Plan a helper process for a cold cache: once this process compiles its first kernel
    (never while the cache is warm), the helper compiles the kernels that the module ``plan``
    lists (its ``kernels()``: (name, dispatcher, argument types) in the order this process
    needs them) into the cache. Not done with ``SINSNAV_COMPILE_HELPER=0``, on one core, on a
    machine whose load leaves no core idle (unless ``SINSNAV_COMPILE_HELPER=1``), or after
    :func:`suppress_compile_callbacks`."""
    if not _state["no_helper"] and _helper.proc is None:
        _helper.plan = plan
        _listen()


_share: list[int] = []  # this process's share of the cores, where it runs beside others


def share_cores(n: int) -> None:
    """Plan this process's own threads and processes by at most ``n`` cores: a worker of a
    batch that runs several logs at once, the others having the rest."""
    _share[:] = [max(1, int(n))]


def available_cores() -> int:
    """The cores this process may run on (its affinity where the system says, else every
    core; at most its :func:`share_cores`): what the compile helper, the report's figures, a
    batch's workers and the IMU noise search plan their processes and threads by."""
    affinity = getattr(os, "sched_getaffinity", None)
    n = len(affinity(0)) if affinity else os.cpu_count() or 1
    return min(n, _share[0]) if _share else n


_cores = available_cores  # this module's name for it (tests replace it)


IDLE_SAMPLE_S = 0.1  # how long the machine's idle time is sampled before a helper starts


def _cpu_times() -> list[int] | None:
    """The machine's CPU time counters (user, nice, system, idle, iowait, irq, softirq,
    steal; jiffies), or None where there is no /proc/stat."""
    try:
        with open("/proc/stat", encoding="ascii") as fh:
            head = fh.readline().split()
        return [int(x) for x in head[1:9]] if head and head[0] == "cpu" else None
    except (OSError, ValueError):
        return None


def _others_busy() -> float:
    """How many cores other processes keep busy now: the machine's idle time over
    :data:`IDLE_SAMPLE_S` while this process sleeps (/proc/stat), else the last minute's load
    average less this process. The load average lags by a minute: right after other work it
    still says busy, and the helper stayed off on a machine that had gone quiet."""
    before = _cpu_times()
    if before is not None:
        time.sleep(IDLE_SAMPLE_S)
        after = _cpu_times()
        if after is not None:
            total = sum(after) - sum(before)
            idle = (after[3] + after[4]) - (before[3] + before[4])
            if total > 0:
                return _cores() * (1.0 - idle / total)
    getloadavg = getattr(os, "getloadavg", None)
    return (getloadavg()[0] if getloadavg else 1.0) - 1.0


def _core_free() -> bool:
    """Whether a second core is free for the helper: two or more cores, and the others' work
    leaves one idle beside this process (half a core of slack). On a busy machine the helper
    would only add its share of duplicated work (its own start-up and numba's library
    functions, about 20 % more CPU)."""
    cores = _cores()
    if cores >= 2 and os.environ.get(HELPER_ENV) == "1":
        return True
    return cores >= 2 and _others_busy() <= cores - 1.5


def _start_helper() -> None:
    plan, _helper.plan = _helper.plan, ""
    if not plan or os.environ.get(HELPER_ENV) == "0" or not _core_free():
        return
    code = "from sinsnav.jit import helper_main; helper_main()"
    try:
        proc = subprocess.Popen(
            [sys.executable, "-c", code, plan],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
        )
    except OSError:
        return
    _helper.proc = proc
    atexit.register(stop_helper)
    threading.Thread(target=_read_helper, args=(proc,), daemon=True).start()
    try:
        for name, disp, _ in importlib.import_module(plan).kernels():
            disp._cache = _HelperCache(disp._cache, name)
    except AttributeError:  # a numba whose dispatchers keep their cache elsewhere: no helper
        stop_helper()


def _read_helper(proc: subprocess.Popen[str]) -> None:
    assert proc.stdout is not None
    for line in proc.stdout:
        _helper.lines.put(line.strip())
    _helper.lines.put(None)


def _wait_for(name: str) -> bool:
    """Whether the helper compiled the kernel ``name`` (waiting while it works on it)."""
    while name not in _helper.done and not _helper.ended:
        try:
            line = _helper.lines.get(timeout=HELPER_TIMEOUT_S)
        except queue.Empty:
            line = None
        if line is None:  # the helper exited (or took too long)
            _helper.ended = True
            stop_helper()
        else:
            _helper.done.add(line)
    return name in _helper.done


class _HelperCache:
    """A kernel's numba cache that, on a miss, waits for the helper to compile the kernel
    and looks again."""

    def __init__(self, cache: Any, name: str) -> None:
        self._cache = cache
        self._name = name

    def load_overload(self, sig: Any, target_context: Any) -> Any:
        cres = self._cache.load_overload(sig, target_context)
        if cres is None and _wait_for(self._name):
            cres = self._cache.load_overload(sig, target_context)
        return cres

    def __getattr__(self, attr: str) -> Any:
        return getattr(self._cache, attr)


def stop_helper() -> None:
    """End the compile helper (if one runs) and wait for it to exit."""
    proc, _helper.proc = _helper.proc, None
    if proc is None:
        return
    if proc.stdin is not None:
        proc.stdin.close()  # the helper's signal to stop
    try:
        proc.wait(timeout=5)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def helper_main(plan: str | None = None) -> None:
    """The helper process: compile the plan's kernels into the cache, printing each one's
    name when done; exit as soon as stdin closes (the parent is done or gone)."""

    def watch_parent() -> None:
        sys.stdin.read()
        os._exit(1)

    threading.Thread(target=watch_parent, daemon=True).start()
    for name, disp, sig in importlib.import_module(plan or sys.argv[1]).kernels():
        disp.compile(sig)
        print(name, flush=True)
