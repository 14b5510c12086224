"""The sensor model learned from the log (issue 12, item 1): white noise from the rest
stretches, Allan deviation, bounds around the prior, config and options still win."""

import dataclasses
import math

import numpy as np
import pytest

from sinsnav.analysis import sensor_model as sm
from sinsnav.config import PRESETS, load_toml
from sinsnav.options import ProcessOptions
from sinsnav.pipeline import resolve_config
from sinsnav.sim import simulate_flight
from sinsnav.types import ImuData


@pytest.fixture(scope="module")
def short():
    # MEMS sensors of PRESETS["mems"] at 200 Hz, 60 s on the ground at the start
    return simulate_flight("short", 7)


def test_white_noise_learned_on_a_simulated_flight(short):
    cfg = short.config["imu"]
    out = sm.learn_imu(short.stream.imus[0], PRESETS["autopilot"]["imu"], short.stream.gnss[0])
    raw = out["raw"]
    assert raw["rest_stretches"] >= 1
    # within 15 % of the simulator's truth (0.3 deg/sqrt(h), 0.1 m/s/sqrt(h))
    assert raw["gyro_arw_deg_rt_h"] == pytest.approx(cfg["gyro_arw_deg_rt_h"], rel=0.15)
    assert raw["accel_vrw_m_s_rt_h"] == pytest.approx(cfg["accel_vrw_m_s_rt_h"], rel=0.15)
    assert "gyro_bias_not_used" in raw  # a 60 s rest cannot show a 300 s bias floor
    assert "gyro_bias_sd_deg_h" not in out["values"]


def test_off_by_default_figures_still_reported(short):
    assert sm.LEARN_BY_DEFAULT is False  # see its comment: not better on simulation yet
    cfg = resolve_config(short.stream)
    assert "learned" not in cfg.sources.values()
    assert cfg.learned["enabled"] is False
    assert cfg.learned["gyro_arw_deg_rt_h"] == pytest.approx(0.3, rel=0.15)


def test_sources_learned_but_config_and_options_win(short, tmp_path, monkeypatch):
    monkeypatch.setattr(sm, "LEARN_BY_DEFAULT", True)
    cfg = resolve_config(short.stream)
    assert cfg.sources["imu.gyro_arw_deg_rt_h"] == "learned"
    assert cfg.sources["imu.accel_vrw_m_s_rt_h"] == "learned"
    assert cfg.sources["imu.gyro_bias_sd_deg_h"] == "default"
    assert cfg.imu.gyro_arw_deg_rt_h == pytest.approx(0.3, rel=0.15)
    assert cfg.learned["enabled"] and cfg.learned["imu"] == "IMU[0]"
    toml = tmp_path / "c.toml"
    toml.write_text("[imu]\ngyro_arw_deg_rt_h = 0.7\n")
    cfg2 = resolve_config(
        short.stream,
        ProcessOptions(config_file=toml),
        overrides={"imu": {"accel_vrw_m_s_rt_h": 0.4}},
    )
    assert cfg2.sources["imu.gyro_arw_deg_rt_h"] == "config"
    assert cfg2.imu.gyro_arw_deg_rt_h == 0.7
    assert cfg2.sources["imu.accel_vrw_m_s_rt_h"] == "option"
    assert load_toml(toml)  # the file is valid


def test_learned_values_are_bounded_by_the_prior(short):
    imu = short.stream.imus[0]
    loud = dataclasses.replace(
        imu, gyro=imu.gyro * 1.0 + np.random.default_rng(0).normal(0, 1.0, imu.gyro.shape)
    )  # 1 rad/s white noise: no rest is found
    out = sm.learn_imu(loud, PRESETS["mems"]["imu"])
    assert out["values"] == {} and "why_not" in out["raw"]
    prior = dict(PRESETS["autopilot"]["imu"], gyro_arw_deg_rt_h=30.0)  # learned 0.3: too low
    out = sm.learn_imu(imu, prior, short.stream.gnss[0])
    assert out["values"]["gyro_arw_deg_rt_h"] == pytest.approx(30.0 / sm.LEARN_DOWN)


def test_allan_deviation_of_white_noise():
    dt, sigma = 0.01, 0.02
    x = np.random.default_rng(2).normal(0, sigma, 200_000)
    taus, ad = sm.allan_deviation(x, dt)
    assert taus[0] == dt and taus.size > 10
    # white rate noise: sigma_A(tau) = sigma sqrt(dt / tau)
    np.testing.assert_allclose(ad[:10], sigma * np.sqrt(dt / taus[:10]), rtol=0.1)


def test_no_imu_rest_no_values():
    t = np.arange(1000, dtype=np.int64) * 20_000
    g = np.column_stack([np.full(1000, 0.5), np.zeros(1000), np.zeros(1000)])  # turning
    a = np.tile([0.0, 0.0, -9.8], (1000, 1))
    imu = ImuData(time_us=t, gyro=g, accel=a)
    out = sm.learn_imu(imu, PRESETS["autopilot"]["imu"])
    assert out["values"] == {} and math.isfinite(out["raw"]["rest_s"])
