"""Shared test helpers. Keep it small: helpers and fixtures more than one test module uses."""

from __future__ import annotations

from pathlib import Path

import pytest


def shared_logs() -> Path:
    """The real logs, ``../shared/logs`` next to the repository (never copied into it)."""
    return Path(__file__).resolve().parents[1] / ".." / "shared" / "logs"


@pytest.fixture(scope="session")
def short_flight():
    """The simulator's ``short`` scenario (3 min, 200 Hz MEMS IMU, 5 Hz GNSS, lever arm,
    delay), shared by the simulator's and the DataFlash writer's tests."""
    from sinsnav.sim import simulate_flight

    return simulate_flight("short", 7)


@pytest.fixture(scope="session")
def short_files(short_flight, tmp_path_factory):
    """``short_flight`` written: dict of paths (bin, truth, toml)."""
    from sinsnav.sim import write_simulation

    out = tmp_path_factory.mktemp("sim") / "short.bin"
    return write_simulation(short_flight, out, truth_rate_hz=50.0)
