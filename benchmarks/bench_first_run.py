"""Benchmark: the first `sinsnav process` on a machine (a cold numba cache) against a warm run.

Each cold run gets a new, empty ``NUMBA_CACHE_DIR``, so every kernel `process` needs is
compiled; the warm runs then use that folder's cache. All runs are fresh processes of the
installed command on ``sample_logs/short.bin`` with ``--force`` (never the up-to-date skip).
Prints the wall time and the CPU time (user + system) of each run, the extra time of the
cold run, whether it said "compiling the numerical kernels" (once), and the machine's load
(at the start and at the end: on a shared machine, compare figures of one run only). The CPU
time includes the compile helper's (``sinsnav.jit.compile_in_helper``: it runs only where the
load leaves a core idle; ``SINSNAV_COMPILE_HELPER=1`` forces it, ``=0`` turns it off).

``--kernels N`` adds one more cold run that records every numba compilation (numba's
``numba:compile`` events) and lists the N functions that took the most compile time, each
with its own time only (the functions it compiled on the way subtracted) and how many
specialisations (argument types) were compiled: where the first run's time goes (in the
`process` itself: a compile helper's share is not listed).

Run:  python benchmarks/bench_first_run.py [--cold N] [--warm N] [--kernels N]
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LOG = ROOT / "sample_logs" / "short.bin"
SINSNAV = str(Path(sys.executable).parent / "sinsnav")  # the installed command
NOTICE = "compiling the numerical kernels (first run only)"


def run(cache: Path, out: Path) -> tuple[float, float, int]:
    """(wall s, CPU s, notice lines) of one `process` run with this numba cache folder."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run(
        [SINSNAV, "process", str(LOG), "-o", str(out), "--force"],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, sum(NOTICE in line for line in p.stderr.splitlines())


# one cold `process` in this interpreter with numba's compile events recorded; prints
# "seconds<TAB>specialisations<TAB>function" per compiled function, most time first
_PROFILE = r"""
import collections, os, sys, time
from numba.core import event
stack, own, count = [], collections.Counter(), collections.Counter()
class Listener(event.Listener):
    def on_start(self, ev):
        f = getattr((ev.data or {}).get("dispatcher"), "py_func", None)
        name = f"{getattr(f, '__module__', '?')}.{getattr(f, '__qualname__', '?')}"
        stack.append([name, time.perf_counter(), 0.0])
    def on_end(self, ev):
        name, t0, inner = stack.pop()
        dt = time.perf_counter() - t0
        own[name] += dt - inner
        count[name] += 1
        if stack:
            stack[-1][2] += dt
event.register("numba:compile", Listener())
from sinsnav.cli.main import main
try:
    main.main(sys.argv[1:], standalone_mode=False)
except SystemExit:
    pass
for name, sec in own.most_common():
    print(f"{sec:.3f}\t{count[name]}\t{name}")
"""


def profile(cache: Path, out: Path, top: int) -> list[str]:
    """One cold run with numba's compile events recorded: the ``top`` functions by compile
    time (their own, nested compilations subtracted), and the total."""
    # numba is imported before the command line can choose its optimisation level: set
    # the command line's level here (unless NUMBA_OPT is set), as a real first run has it
    from sinsnav.jit import CLI_OPT_LEVEL

    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    env.setdefault("NUMBA_OPT", CLI_OPT_LEVEL)
    p = subprocess.run(
        [sys.executable, "-c", _PROFILE, "process", str(LOG), "-o", str(out), "--force", "-q"],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    rows = [line.split("\t") for line in p.stdout.splitlines() if line.count("\t") == 2]
    total = sum(float(r[0]) for r in rows)
    lines = [
        f"compile time by function (one more cold run): {total:.1f} s in "
        f"{sum(int(r[1]) for r in rows)} compilations of {len(rows)} functions; the {top} most:"
    ]
    lines += [f"  {float(sec):6.2f} s  x{n}  {name}" for sec, n, name in rows[:top]]
    return lines


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cold", type=int, default=2, help="cold runs (each a new cache)")
    ap.add_argument("--warm", type=int, default=3, help="warm runs after each cold one")
    ap.add_argument(
        "--kernels", type=int, default=0, metavar="N", help="profile one more cold run: N slowest"
    )
    args = ap.parse_args()
    load0 = os.getloadavg()
    cold, warm = [], []
    notices = {"cold": [], "warm": []}
    profiled: list[str] = []
    with tempfile.TemporaryDirectory(prefix="sinsnav-bench-") as tmp:
        for i in range(args.cold):
            cache = Path(tmp) / f"numba-{i}"
            cache.mkdir()
            w, c, n = run(cache, Path(tmp) / "out")
            cold.append((w, c))
            notices["cold"].append(n)
            for _ in range(args.warm):
                w, c, n = run(cache, Path(tmp) / "out")
                warm.append((w, c))
                notices["warm"].append(n)
        if args.kernels:
            cache = Path(tmp) / "numba-profile"
            cache.mkdir()
            profiled = profile(cache, Path(tmp) / "out", args.kernels)
    load = os.getloadavg()
    print(
        f"machine: {cpu_model()}, {len(os.sched_getaffinity(0))} cores, Python "
        f"{platform.python_version()}, load average at the start {load0[0]:.1f} {load0[1]:.1f} "
        f"{load0[2]:.1f}, at the end {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}"
    )
    print(f"log: {LOG.relative_to(ROOT)}")

    def show(name: str, runs: list[tuple[float, float]]) -> None:
        print(
            f"{name}: wall {', '.join(f'{w:.1f}' for w, _ in runs)} s; "
            f"CPU {', '.join(f'{c:.1f}' for _, c in runs)} s"
        )

    if cold and warm:  # (--cold 0: the profile only)
        show("cold cache (first run)", cold)
        show("warm cache", warm)
        w_cold = min(w for w, _ in cold)
        c_cold = min(c for _, c in cold)
        w_warm = min(w for w, _ in warm)
        c_warm = min(c for _, c in warm)
        print(
            f"first-run extra (best cold - best warm): wall {w_cold - w_warm:.1f} s, "
            f"CPU {c_cold - c_warm:.1f} s"
        )
        print(f"'{NOTICE}' lines: cold runs {notices['cold']}, warm runs {notices['warm']}")
    for line in profiled:
        print(line)


if __name__ == "__main__":
    main()
