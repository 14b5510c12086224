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
    """(t, f_n, mat_nb): level at `speed`, one 180-degree turn from 300 to 330 s."""
    t = np.arange(0.0, duration, 1.0 / rate)
    yaw = np.pi * np.clip((t - 300.0) / 30.0, 0.0, 1.0)
    rate_z = np.where((t >= 300.0) & (t < 330.0), np.pi / 30.0, 0.0)
    centripetal = speed * rate_z  # to the right of the velocity
    f = np.column_stack(
        [-centripetal * np.sin(yaw), centripetal * np.cos(yaw), -G * np.ones_like(t)]
    )
    f += np.random.default_rng(seed).normal(0.0, 0.3, f.shape)
    return t, f, euler_to_mat(np.zeros_like(t), np.zeros_like(t), yaw)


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
