"""Batch throughput: ``sinsnav process FOLDER -j 1`` against ``-j 2`` (and any other -j).

    python benchmarks/bench_batch.py [--logs 20] [--minutes 10] [--jobs 1 2] [--repeat 1]
                                     [--work DIR]

Simulates ``--logs`` flights of the ``mems`` scenario (400 Hz IMU, 5 Hz GNSS), ``--minutes``
each, seeds 1..N with varied tracks, laid out as a fleet (``DIR/logs/droneNN/00000001.BIN``;
kept between runs, so a rerun skips the simulation), then times the whole command end to end
(start-up, reading, smoothing, writing, worker start-up) for each ``-j``, every run with
``--force`` into a fresh output folder. Also times a resumed run (everything up to date: the
cost of the skip check) and checks that every ``-j`` gave the same outputs, timing aside.

Figures: wall time of the command, its CPU time (with its workers: CPU / wall near -j when
the cores were free for it, lower when other work shared them), logs per minute, speed-up
against the first ``-j``; with ``--repeat N`` the best of N interleaved runs.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CLI = "from sinsnav.cli.main import main; main()"


def simulate_fleet(root: Path, n: int, minutes: float) -> list[Path]:
    from sinsnav.sim import simulate_flight, write_simulation

    logs = []
    for i in range(1, n + 1):
        log = root / f"drone{i:02d}" / "00000001.BIN"
        tag = log.with_suffix(".json")
        want = {"scenario": "mems", "seed": i, "minutes": minutes}
        if not (log.exists() and tag.exists() and json.loads(tag.read_text()) == want):
            log.parent.mkdir(parents=True, exist_ok=True)
            t0 = time.perf_counter()
            res = simulate_flight("mems", i, duration_s=60.0 * minutes, track_seed=i)
            paths = write_simulation(res, log)
            for k in ("truth", "toml"):
                paths[k].unlink()
            tag.write_text(json.dumps(want))
            print(f"  simulated {log} in {time.perf_counter() - t0:.1f} s", flush=True)
        logs.append(log)
    return logs


def run_cli(args: list[str]) -> tuple[float, float, int]:
    """Wall time, CPU time (the command and its workers, user + system) and exit status."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-c", CLI, "process", *args],
        check=False,
        stderr=subprocess.PIPE,
        text=True,
    )
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    if proc.returncode != 0:
        sys.stderr.write(proc.stderr)
    return wall, cpu, proc.returncode


def snapshot(out: Path) -> dict[str, object]:
    snap: dict[str, object] = {}
    for f in sorted(out.rglob("*")):
        if not f.is_file() or f.name == "batch.csv":
            continue
        if f.name.endswith(".summary.json"):
            d = json.loads(f.read_text())
            d.pop("timing_s")
            snap[str(f.relative_to(out))] = d
        else:
            snap[str(f.relative_to(out))] = f.read_bytes()
    return snap


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--logs", type=int, default=20)
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--jobs", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeat", type=int, default=1, help="runs per -j, interleaved; best kept")
    ap.add_argument(
        "--work", type=Path, default=Path(tempfile.gettempdir()) / "sinsnav-bench-batch"
    )
    a = ap.parse_args()
    logs_dir = a.work / "logs"
    print(
        f"fleet: {a.logs} x {a.minutes:g} min, scenario mems (400 Hz IMU, 5 Hz GNSS) in {logs_dir}",
        flush=True,
    )
    logs = simulate_fleet(logs_dir, a.logs, a.minutes)
    size = sum(p.stat().st_size for p in logs) / 2**20
    # one warm-up on a single log: numba's kernels compiled into its cache, files in the page
    # cache, so that the first timed -j does not pay for them
    warm = a.work / "out-warm"
    shutil.rmtree(warm, ignore_errors=True)
    run_cli([str(logs[0]), "-o", str(warm), "-q", "--force"])
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    print(
        f"machine: {platform.processor() or platform.machine()}, {cores} cores available, "
        f"Python {platform.python_version()}; {size:.0f} MiB of logs; load average "
        f"{os.getloadavg()[0]:.2f} (other work on the machine slows -j 2 most)",
        flush=True,
    )
    best: dict[int, tuple[float, float, float]] = {}
    snaps = {}
    for rep in range(a.repeat):  # interleaved, so that a burst of other load hits both
        for j in a.jobs:
            out = a.work / f"out-j{j}"
            shutil.rmtree(out, ignore_errors=True)
            load = os.getloadavg()[0]
            wall, cpu, code = run_cli(
                [str(logs_dir), "-o", str(out), "-j", str(j), "-q", "--force"]
            )
            if code != 0:
                raise SystemExit(f"-j {j}: exit status {code}")
            snaps[j] = snapshot(out)
            if j not in best or wall < best[j][0]:
                best[j] = (wall, cpu, load)
            print(
                f"  run {rep + 1}, -j {j}: {wall:6.1f} s wall, {cpu:6.1f} s CPU "
                f"(load average before: {load:.2f})",
                flush=True,
            )
    j0 = a.jobs[-1]
    resume, _, code = run_cli(
        [str(logs_dir), "-o", str(a.work / f"out-j{j0}"), "-j", str(j0), "-q"]
    )
    same = all(s == snaps[a.jobs[0]] for s in snaps.values())
    print()
    print(f"best of {a.repeat}:")
    print("| -j | wall (s) | CPU (s) | CPU / wall | logs/min | speed-up |")
    print("|---:|---:|---:|---:|---:|---:|")
    base = best[a.jobs[0]][0]
    for j in a.jobs:
        wall, cpu, _ = best[j]
        print(
            f"| {j} | {wall:.1f} | {cpu:.1f} | {cpu / wall:.2f} | {60 * a.logs / wall:.1f} "
            f"| {base / wall:.2f} |"
        )
    print(f"\nresumed run, all {a.logs} logs up to date (-j {j0}): {resume:.1f} s (exit {code})")
    print(f"outputs identical across -j (timing fields aside): {same}")
    print(f"load average at the end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
