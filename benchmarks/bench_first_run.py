"""Benchmark: the first `sinsnav process` on a machine (a cold numba cache) against a warm run.

Each cold run gets a new, empty ``NUMBA_CACHE_DIR``, so every kernel `process` needs is
compiled; the warm runs then use that folder's cache. All runs are fresh processes of the
installed command on ``sample_logs/short.bin`` with ``--force`` (never the up-to-date skip).
Prints the wall time and the CPU time (user + system) of each run, the extra time of the
cold run, whether it said "compiling the numerical kernels" (once), and the machine's load.

Run:  python benchmarks/bench_first_run.py [--cold N] [--warm N]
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
    args = ap.parse_args()
    cold, warm = [], []
    notices = {"cold": [], "warm": []}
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
    load = os.getloadavg()
    print(
        f"machine: {cpu_model()}, {len(os.sched_getaffinity(0))} cores, Python "
        f"{platform.python_version()}, load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}"
    )
    print(f"log: {LOG.relative_to(ROOT)}")

    def show(name: str, runs: list[tuple[float, float]]) -> None:
        print(
            f"{name}: wall {', '.join(f'{w:.1f}' for w, _ in runs)} s; "
            f"CPU {', '.join(f'{c:.1f}' for _, c in runs)} s"
        )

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


if __name__ == "__main__":
    main()
