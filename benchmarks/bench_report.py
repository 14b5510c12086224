"""Benchmark: `sinsnav report` against `sinsnav process` of the same log.

For each log: `process LOG -o DIR --force -q`, then `report DIR/NAME -q`, alternately, each a
fresh process of the installed command (numba's cache warm: one untimed run first). Runs
alternate so that both see the same load on a shared machine; the best of the runs is the
figure for each (the least disturbed), the median is printed too, wall and CPU time. On a
machine that other work keeps busy the report's child processes find no idle core, so its
wall time follows its CPU time: the CPU ratio is printed too.

Logs: sample_logs/paper-6min.bin and the real ArduPilot log 0036 of the corpus
(tests/data/corpus.txt; from $SINSNAV_TEST_DATA, else ../shared/logs; skipped when absent).
``--compare DIR``: also time the `report` of another checkout DIR (an older commit, run with
PYTHONPATH=DIR) in the same alternation, on the same outputs.
Run:  python benchmarks/bench_report.py [--runs N] [--compare DIR]
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CORPUS = Path(os.environ.get("SINSNAV_TEST_DATA") or ROOT.parent / "shared" / "logs")
LOGS = [
    ROOT / "sample_logs" / "paper-6min.bin",
    CORPUS / "ardupilot" / "discuss_copter344rc1_pixhawk_log0036.bin",
]
SINSNAV = str(Path(sys.executable).parent / "sinsnav")  # the installed command


def timed(cmd: list[str], env: dict[str, str] | None = None) -> tuple[float, float]:
    """(wall s, CPU s of the process and its children) of one command."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, env=env)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--compare", type=Path, help="another checkout whose report to time too")
    args = ap.parse_args()
    other = None
    if args.compare is not None:
        other = {**os.environ, "PYTHONPATH": str(args.compare.resolve())}
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:
        cores = os.cpu_count() or 1
    print(f"machine: {platform.machine()}, {cores} cores, Python {platform.python_version()}")
    with tempfile.TemporaryDirectory(prefix="sinsnav-bench-") as tmp:
        for log in LOGS:
            if not log.is_file():
                print(f"{log.name}: not found, skipped")
                continue
            process = [SINSNAV, "process", str(log), "-o", tmp, "--force", "-q"]
            report = [SINSNAV, "report", str(Path(tmp) / log.stem), "-q"]
            subprocess.run(process, check=True)  # warm-up (numba's cache, the file cache)
            subprocess.run(report, check=True, stdout=subprocess.DEVNULL)
            runs: dict[str, list[tuple[float, float]]] = {"process": [], "report": []}
            if other is not None:
                subprocess.run(report, check=True, stdout=subprocess.DEVNULL, env=other)
                runs[f"report of {args.compare.name}"] = []
            for _ in range(args.runs):
                runs["process"].append(timed(process))
                runs["report"].append(timed(report))
                if other is not None:
                    runs[f"report of {args.compare.name}"].append(timed(report, other))
            load = os.getloadavg()[0]
            print(f"{log.name} (load average {load:.1f}):")
            best, best_cpu = {}, {}
            for name, r in runs.items():
                walls = [w for w, _ in r]
                cpus = [c for _, c in r]
                best[name], best_cpu[name] = min(walls), min(cpus)
                print(
                    f"  {name:8s} wall best {min(walls):5.2f} s, median "
                    f"{statistics.median(walls):5.2f} s; CPU best {min(cpus):5.2f} s"
                )
            print(
                f"  report / process: best wall {best['report'] / best['process']:.2f}, "
                f"best CPU {best_cpu['report'] / best_cpu['process']:.2f} (what a busy "
                "machine's walls follow)"
            )


if __name__ == "__main__":
    main()
