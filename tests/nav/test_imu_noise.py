"""sinsnav.nav.imu_noise: the IMU noise level learned from the GNSS innovations (``process``'s
default; ``--no-learn-imu`` keeps the preset's)."""

from __future__ import annotations

import dataclasses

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
    f = {"gyro_white": 0.1, "gyro_bias": 0.01, "accel_white": 0.3, "accel_bias": 0.03}
    s = imu_noise.scaled(cfg, f, imu_noise.learnable_keys(cfg))
    assert s.imu.gyro_arw_deg_rt_h == pytest.approx(cfg.imu.gyro_arw_deg_rt_h * 0.1)
    assert s.imu.gyro_bias_sd_deg_h == pytest.approx(cfg.imu.gyro_bias_sd_deg_h * 0.01)
    assert s.imu.gyro_turn_on_sd_deg_h == pytest.approx(cfg.imu.gyro_turn_on_sd_deg_h * 0.01)
    assert s.imu.accel_vrw_m_s_rt_h == pytest.approx(cfg.imu.accel_vrw_m_s_rt_h * 0.3)
    assert s.imu.accel_bias_sd_mg == pytest.approx(cfg.imu.accel_bias_sd_mg * 0.03)
    assert s.imu.accel_turn_on_sd_mg == pytest.approx(cfg.imu.accel_turn_on_sd_mg * 0.03)
    assert s.imu.gyro_bias_tau_s == cfg.imu.gyro_bias_tau_s  # correlation times kept
    assert s.sources["imu.gyro_arw_deg_rt_h"] == "learned"
    assert s.sources["imu.gyro_bias_tau_s"] == cfg.sources["imu.gyro_bias_tau_s"]
    assert imu_noise.scaled(cfg, imu_noise.PRIOR, NOISE_KEYS) == cfg
    # a key the config sets is not scaled, whatever its group's factor
    kept = imu_noise.scaled(given, f, imu_noise.learnable_keys(given))
    assert kept.imu.gyro_arw_deg_rt_h == 0.5


def test_a_quiet_imu_without_a_config_gets_the_velocity_of_its_datasheet(short):
    """The `short` flight's MEMS IMU is 15-20 times quieter than the autopilot preset: the
    defaults double the velocity error; the learned noise brings it back to the datasheet
    run's (measured 0.0219 -> 0.0108 m/s against 0.0111 with the config)."""
    with_config = process_stream(short.stream, resolve(short.config))
    cfg = resolve_config(short.stream)
    default = process_stream(short.stream, cfg, ProcessOptions(learn_imu=False))  # the preset
    learned = process_stream(short.stream, cfg)  # the default
    block = learned.summary["imu_noise_scale"]
    assert block["gyro_scale"] < 1 and block["accel_scale"] < 1
    assert block["innovations"] >= imu_noise.MIN_INNOVATIONS
    assert learned.summary["config_sources"]["imu.gyro_arw_deg_rt_h"] == "learned"
    # the summary's config hash stays the one of the config as given (batch resumption)
    assert learned.summary["config_sha256"] == cfg.hash() == default.summary["config_sha256"]
    v_cfg, v_def, v_learn = (_vel_rms(r, short) for r in (with_config, default, learned))
    assert v_learn < 0.6 * v_def
    assert v_learn < 1.15 * v_cfg
    # the scores the search saw: the chosen factors are the lowest, the prior's is there
    names = ("gyro", "gyro_bias", "accel", "accel_bias")
    runs = {tuple(r[k] for k in names): r["score"] for r in block["scales_tried"]}
    assert (1.0, 1.0, 1.0, 1.0) in runs
    assert min(runs, key=runs.get) == tuple(block[f"{k}_scale"] for k in names)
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

    cfg = resolve_config(short.stream)
    lowest = imu_noise.lowest_factors(cfg)
    assert all(0 < v < 1 for v in lowest.values())  # short's MEMS IMU is quieter than the preset
    assert lowest["accel_bias"] == lowest["accel_white"]
    inp = inputs.prepare(short.stream, cfg)
    noise, made = imu_noise.learn(inp, cfg)
    assert len(noise.runs) > 4
    # the runs come back as their seconds only (the solutions are let go once scored); the
    # prior is run twice: before and after the turn-on bias is set from its estimate
    assert len(made) == len(noise.runs) + 1 and all(r["forward"] > 0 for r in made)
    for factors, _ in noise.runs:
        assert all(factors[g] >= lowest[g] for g in imu_noise.GROUPS)
    f = noise.factors
    assert f["gyro_white"] * cfg.imu.gyro_arw_deg_rt_h >= cfg.learned["gyro_arw_deg_rt_h"]
    assert f["accel_white"] * cfg.imu.accel_vrw_m_s_rt_h >= cfg.learned["accel_vrw_m_s_rt_h"]
    # each floor is itself a point of its grid (the rest's figure, not the half-decade above)
    assert imu_noise.grid(0.04953) == (1.0, 0.3, 0.1, 0.0496)
    assert imu_noise.grid(0.6) == (1.0, 0.6) and imu_noise.grid(1.2) == (1.0,)
    assert imu_noise.grid(0.8953) == (1.0,)  # too close to the prior to be worth a run
    no_rest = dataclasses.replace(cfg, learned={"why_not": "no rest stretch of 5 s or more"})
    assert imu_noise.lowest_factors(no_rest) is None
    noise, runs = imu_noise.learn(inp, no_rest)
    assert not noise.learned() and runs == [] and "rest" in noise.reason


def test_the_report_says_what_was_learned():
    from sinsnav.report.build import imu_noise_row

    assert imu_noise_row({}) is None  # a run with --no-learn-imu
    block = {
        "gyro_scale": 0.1,
        "gyro_bias_scale": 0.01,
        "accel_scale": 0.3,
        "accel_bias_scale": 0.03,
        "scales_tried": [{}, {}, {}],
        "reason": "",
    }
    assert imu_noise_row({"imu_noise_scale": block}) == (
        "IMU noise learned",
        "gyro white noise x0.1, biases x0.01; accelerometer white noise x0.3, biases x0.03 of "
        "the prior's noise, by the GNSS innovations' likelihood over 3 forward runs",
    )
    wider = dict(block, accel_turn_on_scale=0.4)
    assert (
        "accelerometer white noise x0.3, biases x0.03 (turn-on x0.4, from the bias "
        in (imu_noise_row({"imu_noise_scale": wider})[1])
    )
    old = {k: v for k, v in block.items() if "bias" not in k}  # an older summary
    assert imu_noise_row({"imu_noise_scale": old})[1].startswith("gyro x0.1; accelerometer x0.3 ")
    row = imu_noise_row({"imu_noise_scale": {"reason": "the config sets the IMU noise"}})
    assert row == ("IMU noise learned", "not learned: the config sets the IMU noise")


def test_a_gyro_offset_at_rest_keeps_the_turn_on_bias_wide(short):
    """White noise says nothing about a gyro's offset: a quiet MEMS gyro can still be 0.5
    deg/s off at rest (the real log 0036 reads 1518 deg/h about y). The search keeps the
    gyro's bias sd per axis at the offset's maximum-likelihood figure or more: its norm, less
    the Earth's rate it includes, over sqrt(3)."""
    import math

    cfg = resolve_config(short.stream)
    prior = math.hypot(cfg.imu.gyro_turn_on_sd_deg_h, cfg.imu.gyro_bias_sd_deg_h)
    plain = imu_noise.lowest_factors(cfg)
    offset = dict(cfg.learned, gyro_rest_rate_deg_h=[10.0, -1800.0, 5.0])
    low = imu_noise.lowest_factors(dataclasses.replace(cfg, learned=offset))
    norm = math.sqrt(10.0**2 + 1800.0**2 + 5.0**2)
    want = (norm - imu_noise.EARTH_RATE_DEG_H) / math.sqrt(3.0) / prior
    assert low["gyro_bias"] == pytest.approx(want)
    assert low["gyro_white"] == plain["gyro_white"] and low["accel_bias"] == plain["accel_bias"]
    # a tactical gyro's offset is the Earth's rate: nothing bounds its biases but the grid
    earth = dict(cfg.learned, gyro_rest_rate_deg_h=[-2.0, 1.0, -12.7])
    low = imu_noise.lowest_factors(dataclasses.replace(cfg, learned=earth))
    assert low["gyro_bias"] == imu_noise.SCALES[-1]
    assert low["gyro_bias"] < low["gyro_white"]  # the biases are free of the white noise
    huge = dict(cfg.learned, gyro_rest_rate_deg_h=[0.0, 1e5, 0.0])
    assert imu_noise.lowest_factors(dataclasses.replace(cfg, learned=huge))["gyro_bias"] == 1.0


def test_the_runs_cover_the_opening_rest_and_two_minutes_more(short):
    inp = inputs.prepare(short.stream, resolve_config(short.stream))
    moving = inp.imu.t[np.flatnonzero(~inp.rest)[0]] - inp.imu.t[0]
    assert 30.0 < moving < 120.0  # short stands a minute before take-off
    assert imu_noise.span_s(inp) == pytest.approx(moving + imu_noise.MOTION_S)


def test_a_rest_as_noisy_as_the_prior_costs_no_run(short):
    """Where the rest's own noise leaves no factor below 1 to try (a vibrating autopilot
    IMU) and the gyro's offset at rest keeps its biases at the prior, nothing is run (log
    0036's rest is 0.83-0.93 of the prior's noise: too close to try)."""

    cfg = resolve_config(short.stream)
    noisy = dict(cfg.learned, gyro_arw_deg_rt_h=cfg.imu.gyro_arw_deg_rt_h * 1.1)
    noisy["accel_vrw_m_s_rt_h"] = cfg.imu.accel_vrw_m_s_rt_h * 1.1
    noisy["gyro_rest_rate_deg_h"] = [0.0, 3.0 * cfg.imu.gyro_turn_on_sd_deg_h, 0.0]
    inp = inputs.prepare(short.stream, cfg)
    noise, runs = imu_noise.learn(inp, dataclasses.replace(cfg, learned=noisy))
    assert runs == [] and not noise.learned() and "rest" in noise.reason


def test_the_runs_solve_the_span_at_the_search_rate(short):
    """The search's inputs: the IMU cut after the span and averaged over whole blocks of
    samples down to SEARCH_RATE_HZ, the rest mask with it (a block at rest where all its
    samples are)."""
    inp = inputs.prepare(short.stream, resolve_config(short.stream))
    span = 60.0
    k = int(inp.imu_rate_hz // imu_noise.SEARCH_RATE_HZ)
    assert k >= 2  # short's IMU is fast enough to be averaged
    rest = inp.rest.copy()
    rest[k * 10 + 1] = not rest[k * 10 + 1]  # one sample of block 10 flips it to moving
    inp = dataclasses.replace(inp, rest=rest)
    got = imu_noise.search_inputs(inp, span)
    n = got.imu.t.size
    assert got.imu_rate_hz == pytest.approx(inp.imu_rate_hz / k)
    assert got.imu.average and got.rest.size == n
    np.testing.assert_array_equal(got.imu.t, inp.imu.t[k - 1 : n * k : k])
    np.testing.assert_allclose(got.imu.gyro[3], inp.imu.gyro[3 * k : 4 * k].mean(axis=0))
    np.testing.assert_allclose(got.imu.accel[-1], inp.imu.accel[(n - 1) * k : n * k].mean(0))
    assert not got.rest[10] and got.rest[10] != inp.rest[k * 10]
    fix0 = inp.aiding.position.times[0]
    assert fix0 + span < got.imu.t[-1] < inp.imu.t[-1]  # the span kept, the rest cut
    # a run at the search rate scores the candidate as the full-rate run does
    cfg = resolve_config(short.stream)
    full = imu_noise.score(imu_noise.solve_all(inp, cfg, smooth=False, span_s=span))[0]
    fast = imu_noise.score(imu_noise.solve_all(got, cfg, smooth=False, span_s=span))[0]
    assert fast == pytest.approx(full, abs=0.005)  # -0.66808 and -0.66809 when written


def test_the_turn_on_bias_covers_the_bias_a_run_estimated():
    """The expectation-maximisation update of the turn-on bias's variance: the estimate
    squared plus its variance, averaged over the axes; never below the accelerometer's floor,
    never above the prior."""
    g = 9.80665e-3  # m/s^2 per mg
    bias = np.array([30.0, -20.0, 10.0]) * g
    var = np.array([5.0, 5.0, 1.0]) ** 2 * g**2
    prior = 50.0 * g
    f, ratio = imu_noise.turn_on_factor(bias, var, prior, lowest=0.1)
    assert ratio * 50.0 == pytest.approx(np.sqrt((900 + 400 + 100 + 25 + 25 + 1) / 3))  # mg
    assert f == pytest.approx(ratio)
    assert imu_noise.turn_on_factor(bias * 0, var * 0, prior, 0.1)[0] == 0.1  # the floor
    assert imu_noise.turn_on_factor(bias * 10, var, prior, 0.1)[0] == 1.0  # never over the prior


def test_the_learned_turn_on_bias_reaches_the_config_solved_with(short):
    cfg = resolve_config(short.stream)
    res = process_stream(short.stream, cfg)
    b = res.summary["imu_noise_scale"]
    assert b["floors"]["accel_bias"] <= b["accel_turn_on_scale"] <= 1.0
    assert b["accel_turn_on_estimate_mg"] > 0
    want = cfg.imu.accel_turn_on_sd_mg * b["accel_turn_on_scale"]
    sources = res.summary["config_sources"]
    assert sources["imu.accel_turn_on_sd_mg"] == "learned"
    assert res.summary["config"]["imu"]["accel_turn_on_sd_mg"] == pytest.approx(want, rel=1e-6)
