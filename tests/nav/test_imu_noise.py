"""sinsnav.nav.imu_noise: the IMU noise level learned from the GNSS innovations (opt-in,
``process --learn-imu``)."""

from __future__ import annotations

import numpy as np
import pytest

from sinsnav.config import resolve
from sinsnav.nav import imu_noise, inputs
from sinsnav.options import DEFAULT_OPTIONS, ProcessOptions
from sinsnav.pipeline import process_stream, resolve_config
from sinsnav.sim import simulate_flight
from sinsnav.sim.evaluate import solution_errors

NOISE_KEYS = imu_noise.GYRO_KEYS + imu_noise.ACCEL_KEYS


@pytest.fixture(scope="module")
def short():
    return simulate_flight("short", 1)


def _vel_rms(res, sim) -> float:
    _, ev, _ = solution_errors(res.smoothed, sim.truth)
    return float(np.sqrt(np.mean(np.sum(ev**2, axis=1))))


def test_only_keys_nobody_set_are_learned_and_scaled(short):
    cfg = resolve_config(short.stream)
    assert imu_noise.learnable_keys(cfg) == NOISE_KEYS
    given = resolve_config(short.stream, DEFAULT_OPTIONS, {"imu": {"gyro_arw_deg_rt_h": 0.5}})
    assert "gyro_arw_deg_rt_h" not in imu_noise.learnable_keys(given)
    assert imu_noise.learnable_keys(resolve(short.config)) == ()  # the datasheet config
    s = imu_noise.scaled(cfg, 0.1, 0.3, imu_noise.learnable_keys(cfg))
    assert s.imu.gyro_arw_deg_rt_h == pytest.approx(cfg.imu.gyro_arw_deg_rt_h * 0.1)
    assert s.imu.accel_bias_sd_mg == pytest.approx(cfg.imu.accel_bias_sd_mg * 0.3)
    assert s.imu.gyro_bias_tau_s == cfg.imu.gyro_bias_tau_s  # correlation times kept
    assert s.sources["imu.gyro_arw_deg_rt_h"] == "learned"
    assert s.sources["imu.gyro_bias_tau_s"] == cfg.sources["imu.gyro_bias_tau_s"]
    assert imu_noise.scaled(cfg, 1.0, 1.0, NOISE_KEYS) == cfg


def test_a_quiet_imu_without_a_config_gets_the_velocity_of_its_datasheet(short):
    """The `short` flight's MEMS IMU is 15-20 times quieter than the autopilot preset: the
    defaults double the velocity error; the learned noise brings it back to the datasheet
    run's (measured 0.0219 -> 0.0108 m/s against 0.0111 with the config)."""
    with_config = process_stream(short.stream, resolve(short.config))
    cfg = resolve_config(short.stream)
    default = process_stream(short.stream, cfg)
    learned = process_stream(short.stream, cfg, ProcessOptions(learn_imu=True))
    block = learned.summary["imu_noise_scale"]
    assert block["gyro_scale"] < 1 and block["accel_scale"] < 1
    assert block["innovations"] >= imu_noise.MIN_INNOVATIONS
    assert learned.summary["config_sources"]["imu.gyro_arw_deg_rt_h"] == "learned"
    # the summary's config hash stays the one of the config as given (batch resumption)
    assert learned.summary["config_sha256"] == cfg.hash() == default.summary["config_sha256"]
    v_cfg, v_def, v_learn = (_vel_rms(r, short) for r in (with_config, default, learned))
    assert v_learn < 0.6 * v_def
    assert v_learn < 1.15 * v_cfg
    # the scores the search saw: the chosen pair is the lowest, the prior's is there
    runs = {(r["gyro"], r["accel"]): r["score"] for r in block["scales_tried"]}
    assert (1.0, 1.0) in runs
    assert min(runs, key=runs.get) == (block["gyro_scale"], block["accel_scale"])
    assert "imu_noise_scale" not in default.summary


def test_a_config_that_sets_the_noise_is_not_learned(short):
    cfg = resolve(short.config)
    inp = inputs.prepare(short.stream, cfg)
    noise, runs = imu_noise.learn(inp, cfg)
    assert not noise.learned() and runs == [] and "config" in noise.reason


def test_the_rest_stretch_bounds_the_search_from_below(short):
    """No factor takes the white noise below what the log's quietest rest measured, and a
    log without a rest stretch is not learned (the likelihood alone would go on tightening
    what the GNSS does not observe)."""
    import dataclasses

    cfg = resolve_config(short.stream)
    g_min, a_min = imu_noise.lowest_factors(cfg)
    assert 0 < g_min < 1 and 0 < a_min < 1  # short's MEMS IMU is quieter than the preset
    inp = inputs.prepare(short.stream, cfg)
    noise, _ = imu_noise.learn(inp, cfg)
    for g, a, _ in noise.runs:
        assert (g >= g_min or g == 1.0) and (a >= a_min or a == 1.0)
    assert noise.gyro * cfg.imu.gyro_arw_deg_rt_h >= cfg.learned["gyro_arw_deg_rt_h"]
    no_rest = dataclasses.replace(cfg, learned={"why_not": "no rest stretch of 5 s or more"})
    assert imu_noise.lowest_factors(no_rest) is None
    noise, runs = imu_noise.learn(inp, no_rest)
    assert not noise.learned() and runs == [] and "rest" in noise.reason


def test_the_report_says_what_was_learned():
    from sinsnav.report.build import imu_noise_row

    assert imu_noise_row({}) is None  # a run without --learn-imu
    row = imu_noise_row(
        {
            "imu_noise_scale": {
                "gyro_scale": 0.1,
                "accel_scale": 0.3,
                "scales_tried": [{}, {}, {}],
                "reason": "",
            }
        }
    )
    assert row == (
        "IMU noise learned",
        "gyro x0.1, accelerometer x0.3 of the prior's noise, by the GNSS innovations' "
        "likelihood over 3 forward runs",
    )
    row = imu_noise_row({"imu_noise_scale": {"reason": "the config sets the IMU noise"}})
    assert row == ("IMU noise learned", "not learned: the config sets the IMU noise")


def test_a_gyro_offset_at_rest_keeps_the_turn_on_bias_wide(short):
    """White noise says nothing about a gyro's offset: a quiet MEMS gyro can still be 0.5
    deg/s off at rest (the real log 0036 reads 1518 deg/h about y). The search keeps the
    turn-on sd at a third of the largest rate at rest or more."""
    import dataclasses

    cfg = resolve_config(short.stream)
    g_noise, a_noise = imu_noise.lowest_factors(cfg)
    offset = dict(cfg.learned, gyro_rest_rate_deg_h=[10.0, -1800.0, 5.0])
    g, a = imu_noise.lowest_factors(dataclasses.replace(cfg, learned=offset))
    assert g == pytest.approx(1800.0 / (3.0 * cfg.imu.gyro_turn_on_sd_deg_h)) and g > g_noise
    assert a == a_noise
    small = dict(cfg.learned, gyro_rest_rate_deg_h=[1.0, -2.0, 3.0])  # the white noise decides
    assert imu_noise.lowest_factors(dataclasses.replace(cfg, learned=small))[0] == g_noise


def test_a_rest_as_noisy_as_the_prior_costs_no_run(short):
    """Where the rest's own noise leaves no factor below 1 to try (a vibrating autopilot
    IMU, such as log 0036's), nothing is run."""
    import dataclasses

    cfg = resolve_config(short.stream)
    noisy = dict(cfg.learned, gyro_arw_deg_rt_h=cfg.imu.gyro_arw_deg_rt_h * 0.9)
    noisy["accel_vrw_m_s_rt_h"] = cfg.imu.accel_vrw_m_s_rt_h * 0.9
    inp = inputs.prepare(short.stream, cfg)
    noise, runs = imu_noise.learn(inp, dataclasses.replace(cfg, learned=noisy))
    assert runs == [] and not noise.learned() and "rest" in noise.reason
