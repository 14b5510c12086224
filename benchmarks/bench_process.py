"""Benchmark: `sinsnav process` end to end on simulated flights (IMU 400 Hz, GNSS 5 Hz) of
15 min, 1 h and 4 h, against pymavlink's bare read of the same file, measured in the same run.

Each flight is written once (scenario `bench-1h`, seed 1, its duration overridden) into
benchmarks/out/. Per flight: one warm-up `process` (numba's cache), then `runs` timed runs of
the installed command in a fresh process (--force: never the up-to-date skip) alternating with
pymavlink's full read (``mavutil.mavlink_connection(path)`` then ``recv_match()`` until None:
the normal read a user does), each in its own process. Prints the best times, their ratio,
the peak memory (max RSS of the process) and the per-stage split (summary.json timing_s).

Run:  python benchmarks/bench_process.py [--flights 15m,1h,4h] [--runs 3]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
from pathlib import Path

OUT = Path(__file__).resolve().parent / "out"
SINSNAV = str(Path(sys.executable).parent / "sinsnav")  # the installed command
FLIGHTS = {"15m": 900, "1h": 3600, "4h": 14400}
READ = (
    "import sys\nfrom pymavlink import mavutil\n"
    "m = mavutil.mavlink_connection(sys.argv[1])\nn = 0\n"
    "while m.recv_match() is not None:\n    n += 1\nprint(n)\n"
)
TIMED = (
    "import resource, subprocess, sys, time\nt0 = time.perf_counter()\n"
    "subprocess.run(sys.argv[1:], check=True, stdout=subprocess.DEVNULL)\n"
    "dt = time.perf_counter() - t0\n"
    "print(dt, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024)\n"
)


def _timed(cmd: list[str]) -> tuple[float, float]:
    """(wall s, max RSS MB) of cmd run in a fresh process of its own."""
    out = subprocess.run(
        [sys.executable, "-c", TIMED, *cmd], check=True, capture_output=True, text=True
    ).stdout.split()
    return float(out[0]), float(out[1])


def bench(label: str, runs: int) -> dict:
    log = OUT / f"bench-{label}.bin"
    if not log.exists():
        subprocess.run(
            [
                SINSNAV,
                "simulate",
                str(log),
                "--scenario",
                "bench-1h",
                "--seed",
                "1",
                "--duration",
                str(FLIGHTS[label]),
                "--truth-rate",
                "1",
            ],
            check=True,
        )
    out = OUT / f"process-{label}"
    cmd = [SINSNAV, "process", str(log), "-o", str(out), "-q", "--force"]
    subprocess.run(cmd, check=True)  # warm-up: numba's cache is compiled on the first run
    ours, theirs, peaks = [], [], []
    for _ in range(runs):
        t, peak = _timed(cmd)
        ours.append(t)
        peaks.append(peak)
        theirs.append(_timed([sys.executable, "-c", READ, str(log)])[0])
    timing = json.loads((out / f"bench-{label}.summary.json").read_text())["timing_s"]
    r = {
        "flight": label,
        "mb": log.stat().st_size / 1e6,
        "sinsnav_s": min(ours),
        "pymavlink_s": min(theirs),
        "ratio": min(ours) / min(theirs),
        "peak_mb": max(peaks),
        "runs": [round(x, 1) for x in ours],
        "read_runs": [round(x, 1) for x in theirs],
        "timing_s": timing,
    }
    print(
        f"{label}: {r['mb']:.0f} MB log; sinsnav {r['sinsnav_s']:.1f} s (runs {r['runs']}), "
        f"pymavlink read {r['pymavlink_s']:.1f} s (runs {r['read_runs']}), "
        f"ratio {r['ratio']:.2f}, peak {r['peak_mb']:.0f} MB, "
        f"load average {os.getloadavg()[0]:.1f}",
        flush=True,
    )
    split = ", ".join(f"{k} {v:.2f}" for k, v in timing.items())
    print(f"  stages (s, last run): {split}", flush=True)
    return r


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--flights", default="15m,1h,4h")
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    OUT.mkdir(exist_ok=True)
    print(
        f"machine: {platform.processor() or platform.machine()}, "
        f"{len(os.sched_getaffinity(0))} cores, Python {platform.python_version()}, "
        f"load average {os.getloadavg()[0]:.1f}",
        flush=True,
    )
    res = [bench(f, args.runs if f != "4h" else 1) for f in args.flights.split(",")]
    by = {r["flight"]: r for r in res}
    if "1h" in by and "4h" in by:
        print(
            f"4 h / 1 h time: {by['4h']['sinsnav_s'] / by['1h']['sinsnav_s']:.2f}x, "
            f"peak memory: {by['4h']['peak_mb'] / by['1h']['peak_mb']:.2f}x"
        )


if __name__ == "__main__":
    main()
