"""One simulated flight written in every format and smoothed through every reader: the same
trajectory within a tight tolerance (the strongest check of each reader's units, frames and
clocks)."""

import warnings

import numpy as np
import pytest

from sinsnav.outputs.csv import read_csv
from sinsnav.pipeline import process_file
from sinsnav.sim import simulate_flight, write_simulation

FORMATS = {
    "bin": "flight.bin",
    "ulg": "flight.ulg",
    "bag": "flight.bag",
    "db3": "flight_db3",
    "mcap": "flight.mcap",
}


@pytest.fixture(scope="module")
def solutions(tmp_path_factory):
    d = tmp_path_factory.mktemp("xformat")
    # no onboard attitude: a ROS IMU orientation is not trusted for heading (see the README),
    # so every format aligns the same way, on the magnetometer
    res = simulate_flight("short", 3, att=False)
    out = {}
    for fmt, name in FORMATS.items():
        paths = write_simulation(res, d / name, truth_rate_hz=10.0, fmt=fmt)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            summary = process_file(
                paths["bin"],
                d / "out",
                config_file=d / "flight.toml" if fmt == "bin" else paths["toml"],
            )
        stem = name.rsplit(".", 1)[0] if "." in name else name
        out[fmt] = (read_csv(d / "out" / f"{stem}.trajectory.csv"), summary)
    return out


@pytest.mark.parametrize("fmt", ["ulg", "bag", "db3", "mcap"])
def test_every_reader_gives_the_same_trajectory(solutions, fmt):
    ref, sref = solutions["bin"]
    tr, s = solutions[fmt]
    assert s["epochs"]["used"] == sref["epochs"]["used"]
    np.testing.assert_array_equal(tr["time_s"], ref["time_s"])  # same clock, same rows
    assert np.abs(tr["lat_deg"] - ref["lat_deg"]).max() * 111e3 < 0.1
    assert np.abs(tr["lon_deg"] - ref["lon_deg"]).max() * 71e3 < 0.1
    assert np.abs(tr["alt_m"] - ref["alt_m"]).max() < 0.05
    for c in ("vn_mps", "ve_mps", "vd_mps"):
        assert np.abs(tr[c] - ref[c]).max() < 0.02, c
    for c in ("roll_deg", "pitch_deg", "yaw_deg"):
        assert np.abs((tr[c] - ref[c] + 180) % 360 - 180).max() < 0.1, c
    for c in ("sd_n_m", "sd_yaw_deg"):
        np.testing.assert_allclose(tr[c], ref[c], rtol=0.1)
