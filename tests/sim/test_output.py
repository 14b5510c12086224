"""The truth CSV and the sensor-model TOML."""

from __future__ import annotations

import csv
import math
import tomllib

import numpy as np
import pytest

from sinsnav.config import load_toml, resolve
from sinsnav.errors import ConfigError
from sinsnav.sim import TRUTH_COLUMNS, output_paths, simulate_flight, write_simulation
from sinsnav.sim.sensors import DEG_H


def _read_csv(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


def test_output_paths():
    p = output_paths("out/flight.bin")
    assert (str(p["truth"]), str(p["toml"])) == ("out/flight.truth.csv", "out/flight.toml")
    assert str(output_paths("x")["truth"]) == "x.truth.csv"


def test_truth_csv_columns_and_values(short_flight, short_files):
    header, rows = _read_csv(short_files["truth"])
    assert tuple(header) == TRUTH_COLUMNS
    tr = short_flight.truth
    step = 4  # 200 Hz / 50 Hz
    ix = np.arange(0, tr.time_us.size, step)
    assert rows.shape == (ix.size, len(TRUTH_COLUMNS))
    col = {c: rows[:, i] for i, c in enumerate(header)}
    assert np.allclose(col["time_s"], tr.t[ix], atol=1e-9)
    assert np.allclose(col["lat_deg"], tr.lat_deg[ix], atol=1e-10)
    assert np.allclose(col["lon_deg"], tr.lon_deg[ix], atol=1e-10)
    assert np.allclose(col["alt_m"], tr.alt_m[ix], atol=1e-4)
    assert np.allclose(col["vd_mps"], tr.vel_ned[ix, 2], atol=1e-6)
    assert np.allclose(col["yaw_deg"], tr.yaw_deg[ix], atol=1e-8)
    assert (col["yaw_deg"] >= 0).all() and (col["yaw_deg"] < 360).all()
    assert np.allclose(col["accel_bias_z_mps2"], tr.accel_bias[ix, 2], rtol=1e-8)
    assert np.allclose(col["gyro_drift_x_deg_h"], tr.gyro_drift[ix, 0] / DEG_H, atol=1e-8)
    total = col["gyro_drift_temp_y_deg_h"] + col["gyro_drift_ind_y_deg_h"]
    assert np.allclose(total, col["gyro_drift_y_deg_h"], atol=1e-7)
    # the drift in NED has the length of the body drift
    body = np.column_stack([col[f"gyro_drift_{a}_deg_h"] for a in "xyz"])
    ned = np.column_stack([col[f"gyro_drift_{a}_deg_h"] for a in "ned"])
    assert np.allclose(np.linalg.norm(body, axis=1), np.linalg.norm(ned, axis=1), atol=1e-6)


def test_truth_rate_zero_writes_every_sample(tmp_path):
    res = simulate_flight(
        "short",
        1,
        duration_s=115.0,
        ground_s=5.0,
        altitude_m=5.0,
        imu_rate_hz=100.0,
        mag=False,
        att=False,
    )
    paths = write_simulation(res, tmp_path / "a.bin", truth_rate_hz=0)
    _, rows = _read_csv(paths["truth"])
    assert rows.shape[0] == res.truth.time_us.size
    paths = write_simulation(res, tmp_path / "b.bin", truth_rate_hz=10)
    _, rows = _read_csv(paths["truth"])
    assert rows.shape[0] == math.ceil(res.truth.time_us.size / 10)
    with pytest.raises(ConfigError, match="truth rate"):
        write_simulation(res, tmp_path / "c.bin", truth_rate_hz=-1)
    assert not (tmp_path / "c.bin").exists()
    # atomic writes leave no temporary files behind
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "a.bin",
        "a.toml",
        "a.truth.csv",
        "b.bin",
        "b.toml",
        "b.truth.csv",
    ]


def test_toml_round_trips_through_the_config_schema(short_flight, short_files):
    cfg = load_toml(short_files["toml"])
    assert cfg == short_flight.config
    resolved = resolve(file_config=cfg)  # process would accept it
    assert resolved.gnss.delay_s == short_flight.scenario.delay_s
    assert resolved.gnss.lever_arm_m == tuple(short_flight.scenario.lever_arm_m)
    raw = tomllib.loads(short_files["toml"].read_text())
    t = raw["truth"]
    assert t["scenario"] == "short" and t["seed"] == 7
    assert t["temp_ratio"] == pytest.approx(short_flight.scenario.effective_temp_ratio)
    assert t["parameters"]["temp_coef_deg_h_c"] == list(short_flight.scenario.temp_coef_deg_h_c)
    assert len(t["gyro_turn_on_deg_h"]) == 3
    seg = t["segments"]
    assert len(seg["start_s"]) == len(seg["kind"]) == len(short_flight.segments)


def test_imu_model_is_honest_about_the_temperature_drift():
    """The written gyro_bias_sd covers the warm-up drift; the true GM sd is in [truth]."""
    res = simulate_flight(
        "paper-temp",
        1,
        duration_s=200.0,
        ground_s=10.0,
        altitude_m=5.0,
        imu_rate_hz=100.0,
        mag=False,
        att=False,
    )
    sc = res.scenario
    imu = res.config["imu"]
    d = sc.temp_drift_rms_deg_h
    expect = math.sqrt(sc.gyro_bias_sd_deg_h**2 + d * d * sc.gyro_bias_tau_s / (2 * sc.temp_tau_s))
    assert imu["gyro_bias_sd_deg_h"] == pytest.approx(expect, rel=1e-6)
    assert imu["gyro_bias_sd_deg_h"] > 10 * sc.gyro_bias_sd_deg_h
    assert res.truth_params["parameters"]["gyro_bias_sd_deg_h"] == sc.gyro_bias_sd_deg_h
    # the other values are the true ones
    assert imu["gyro_arw_deg_rt_h"] == sc.gyro_arw_deg_rt_h
    assert imu["accel_bias_tau_s"] == sc.accel_bias_tau_s


def test_mems_scenario_matches_the_mems_preset():
    from sinsnav.config import PRESETS
    from sinsnav.sim import SCENARIOS

    sc = SCENARIOS["mems"]
    for k, v in PRESETS["mems"]["imu"].items():
        assert getattr(sc, k) == v, k
    assert list(sc.gnss_pos_sd_m) == PRESETS["mems"]["gnss"]["pos_sd_m"]
    assert sc.gnss_vel_sd_m_s == PRESETS["mems"]["gnss"]["vel_sd_m_s"]
