"""Benchmark: the windowed heading-observability analysis of a one-hour flight at 50 Hz.

A level flight with one 180-degree turn and 0.3 m/s^2 accelerometer noise, the same synthetic
flight the tests use. Prints the best and median of several calls after a warm-up (numba's
cache warm). Run:  python benchmarks/bench_observability.py [--runs N]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import numpy as np

from sinsnav.analysis.observability import heading_observability
from sinsnav.geo.rotations import euler_to_mat

G = 9.80665


def flight(duration: float = 3600.0, rate: float = 50.0, speed: float = 10.0, seed: int = 1):
    t = np.arange(0.0, duration, 1.0 / rate)
    yaw = np.zeros_like(t)
    a, b = 300.0, 330.0
    w = np.pi / (b - a)
    m = (t >= a) & (t < b)
    yaw[m] = w * (t[m] - a)
    yaw[t >= b] = np.pi
    f = np.zeros((t.size, 3))
    f[:, 2] = -G
    f[m, 0] = speed * w * -np.sin(yaw[m])
    f[m, 1] = speed * w * np.cos(yaw[m])
    f += np.random.default_rng(seed).normal(0.0, 0.3, f.shape)
    c = euler_to_mat(np.zeros_like(t), np.zeros_like(t), yaw)
    return t, f, c


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    runs = ap.parse_args().runs
    t, f, c = flight()
    heading_observability(t[:5000], f[:5000], c[:5000])  # warm-up
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        heading_observability(t, f, c)
        times.append(time.perf_counter() - t0)
    py = platform.python_version()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {py}")
    print(f"load average: {os.getloadavg()[0]:.2f}")
    print(f"heading observability, 1 h at 50 Hz ({t.size} samples), {runs} runs:")
    print(f"  best {min(times):.3f} s, median {statistics.median(times):.3f} s")


if __name__ == "__main__":
    main()
