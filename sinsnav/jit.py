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
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

PACKAGE_DIR = Path(__file__).resolve().parent
# the folders that hold kernels (their __pycache__ receives numba's cache files)
KERNEL_DIRS = ("geo", "nav", "outputs", "readers", "readers/ros", "sim")

COMPILE_MESSAGE = "compiling the numerical kernels (first run only)"

_callbacks: list[Callable[[], None]] = []
_state = {"listening": False, "fired": False}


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
    compiles first)."""
    _state["fired"] = True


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
