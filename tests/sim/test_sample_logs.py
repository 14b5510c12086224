"""The bundled sample logs are what sample_logs/regenerate.sh makes with this simulator."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from sinsnav.config import load_toml
from sinsnav.sim import simulate_flight
from sinsnav.sim.output import TRUTH_COLUMNS, log_bytes, truth_table

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"
# name -> (scenario, seed, overrides), as in regenerate.sh
FLIGHTS = {
    "short": ("short", 1, {}),
    "paper-6min": ("paper", 1, {"duration_s": 360.0, "imu_rate_hz": 100.0}),
    "survey-8min": ("survey", 1, {"duration_s": 480.0, "imu_rate_hz": 100.0}),
}


@pytest.mark.parametrize("name", list(FLIGHTS))
def test_sample_log_is_current(name):
    scenario, seed, over = FLIGHTS[name]
    files = {k: SAMPLES / f"{name}{k}" for k in (".bin", ".truth.csv", ".toml")}
    for p in files.values():
        assert p.exists(), f"{p} missing: run bash sample_logs/regenerate.sh"
    assert files[".bin"].stat().st_size < 5e6
    res = simulate_flight(scenario, seed, **over)
    assert files[".bin"].stat().st_size == len(log_bytes(res)), "regenerate the sample logs"
    with open(files[".truth.csv"], newline="") as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == TRUTH_COLUMNS
    # compared with tolerance (libm may differ by an ulp between machines), not by bytes
    assert np.allclose(
        np.array(rows[1:], dtype=float), truth_table(res, 10.0), rtol=1e-6, atol=1e-6
    ), "regenerate the sample logs"
    assert load_toml(files[".toml"]) == res.config
