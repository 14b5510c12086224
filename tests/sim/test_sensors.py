"""Sensor error statistics, the temperature model, GNSS errors, lever arm, delay, outages,
seeding."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sinsnav.errors import ConfigError
from sinsnav.geo import earth
from sinsnav.sim import SCENARIOS, resolve_scenario, simulate_flight
from sinsnav.sim.sensors import DEG_H, G0, gauss_markov

QUICK = {"duration_s": 120.0, "ground_s": 10.0, "altitude_m": 5.0, "mag": False, "att": False}


def _white(res):
    """The measured IMU minus the error-free one and the biases: the white noise (float32
    rounding of the logged values included)."""
    imu = res.stream.imus[0]
    tr = res.truth
    return imu.gyro - tr.gyro_true - tr.gyro_drift, imu.accel - tr.accel_true - tr.accel_bias


@pytest.mark.parametrize("name", ["paper", "mems"])
def test_white_noise_matches_arw_and_vrw(name):
    res = simulate_flight(name, 3, **QUICK)
    sc = res.scenario
    wg, wa = _white(res)
    rate = sc.imu_rate_hz
    g_sd = math.radians(sc.gyro_arw_deg_rt_h) / 60.0 * math.sqrt(rate)
    a_sd = sc.accel_vrw_m_s_rt_h / 60.0 * math.sqrt(rate)
    # sample sd: N = 24000 .. 48000 samples, so the estimate is within ~1 %
    assert np.std(wg, axis=0) / g_sd == pytest.approx(np.ones(3), abs=0.03)
    assert np.std(wa, axis=0) / a_sd == pytest.approx(np.ones(3), abs=0.03)
    # Allan deviation at 1 s of a white rate noise: ARW / sqrt(1 s), per axis
    m = int(rate)
    blocks = wg[: (wg.shape[0] // m) * m].reshape(-1, m, 3).mean(axis=1)
    adev = np.sqrt(0.5 * np.mean(np.diff(blocks, axis=0) ** 2, axis=0))
    assert adev / (math.radians(sc.gyro_arw_deg_rt_h) / 60.0) == pytest.approx(np.ones(3), abs=0.2)
    # white: no correlation from one sample to the next
    r1 = np.mean(wg[1:] * wg[:-1], axis=0) / np.var(wg, axis=0)
    assert np.abs(r1).max() < 0.03


def test_gauss_markov_exact_recursion_and_stationary_sd():
    rng = np.random.default_rng(5)
    dt, sd, tau = 0.01, 2.0, 0.5
    x = gauss_markov(rng, 200_000, dt, sd, tau)
    phi = math.exp(-dt / tau)
    w = x[1:] - phi * x[:-1]
    assert np.std(w, axis=0) / (sd * math.sqrt(1 - phi**2)) == pytest.approx(np.ones(3), abs=0.01)
    assert np.std(x, axis=0) / sd == pytest.approx(np.ones(3), abs=0.05)
    lag = int(tau / dt)
    r = np.mean(x[lag:] * x[:-lag], axis=0) / np.var(x, axis=0)
    assert r == pytest.approx(np.full(3, math.exp(-1.0)), abs=0.05)


def test_bias_decomposition_and_turn_on():
    res = simulate_flight("mems", 4, gyro_bias_tau_s=2.0, accel_bias_tau_s=2.0, **QUICK)
    sc, tr, tp = res.scenario, res.truth, res.truth_params
    on_g = np.array(tp["gyro_turn_on_deg_h"]) * DEG_H
    on_a = np.array(tp["accel_turn_on_mg"]) * 1e-3 * G0
    gm_g = tr.gyro_drift_ind - on_g
    gm_a = tr.accel_bias - on_a
    # 120 s of a 2 s process: ~60 correlation times, sd within ~20 %
    assert np.std(gm_g, axis=0) / (sc.gyro_bias_sd_deg_h * DEG_H) == pytest.approx(
        np.ones(3), abs=0.3
    )
    assert np.std(gm_a, axis=0) / (sc.accel_bias_sd_mg * 1e-3 * G0) == pytest.approx(
        np.ones(3), abs=0.3
    )
    phi = math.exp(-1.0 / (sc.imu_rate_hz * 2.0))
    w = gm_g[1:] - phi * gm_g[:-1]
    assert np.std(w, axis=0) / (sc.gyro_bias_sd_deg_h * DEG_H * math.sqrt(1 - phi**2)) == (
        pytest.approx(np.ones(3), abs=0.02)
    )


def test_temperature_drift_is_shared_by_the_axes():
    res = simulate_flight("paper", 2, **QUICK)
    sc, tr = res.scenario, res.truth
    t = tr.t
    expected_t = sc.temp_start_c + sc.temp_rise_c * (1 - np.exp(-t / sc.temp_tau_s))
    assert np.allclose(tr.temp_c, expected_t, atol=1e-12)
    k = np.array(sc.temp_coef_deg_h_c) * DEG_H
    assert np.allclose(
        tr.gyro_drift_temp, (tr.temp_c - sc.temp_start_c)[:, None] * k, rtol=0, atol=1e-18
    )
    c = np.corrcoef(tr.gyro_drift_temp.T)
    assert np.abs(c).min() > 1 - 1e-12  # one profile: the axes are perfectly correlated
    # the logged temperature adds 0.01 degC of noise to the true one
    logged = res.stream.imus[0].temperature_c
    assert np.std(logged - tr.temp_c) == pytest.approx(sc.temp_noise_c, rel=0.05)


def test_temp_ratio_scales_the_independent_drift_only():
    paper, temp = SCENARIOS["paper"], resolve_scenario("paper-temp")
    assert paper.effective_temp_ratio == pytest.approx(0.907, abs=0.001)
    assert temp.effective_temp_ratio == pytest.approx(10.0)
    assert temp.temp_drift_rms_deg_h == paper.temp_drift_rms_deg_h
    f = temp.gyro_bias_sd_deg_h / paper.gyro_bias_sd_deg_h
    assert temp.gyro_turn_on_sd_deg_h / paper.gyro_turn_on_sd_deg_h == pytest.approx(f)
    # a sweep down to the paper's own ratio gives back the paper's drift parameters
    back = resolve_scenario("paper-temp", temp_ratio=paper.effective_temp_ratio)
    assert back.gyro_bias_sd_deg_h == pytest.approx(paper.gyro_bias_sd_deg_h)
    # same seed: the same noise shapes, the independent drift scaled
    a = simulate_flight("paper", 9, **QUICK)
    b = simulate_flight("paper-temp", 9, **QUICK)
    assert np.array_equal(a.truth.gyro_drift_temp, b.truth.gyro_drift_temp)
    assert np.allclose(b.truth.gyro_drift_ind, a.truth.gyro_drift_ind * f, rtol=1e-12, atol=1e-20)
    assert np.array_equal(_white(a)[1], _white(b)[1])


def _gnss_errors_ned(res):
    g = res.stream.gnss[0]
    gt = res.gnss_truth
    lat_t = np.radians(gt["lat_deg"])
    h_t = gt["alt_m"] + res.scenario.undulation_m
    err = earth.ned_difference(
        np.radians(g.lat_deg),
        np.radians(g.lon_deg),
        g.height_m + g.undulation_m,
        lat_t,
        np.radians(gt["lon_deg"]),
        h_t,
    )
    return err, g.vel_ned - gt["vel_ned"], gt["valid"]


def test_gnss_white_noise_statistics():
    res = simulate_flight(
        "mems", 6, duration_s=600.0, imu_rate_hz=100.0, outages=(), mag=False, att=False
    )
    sc = res.scenario
    err, verr, valid = _gnss_errors_ned(res)
    assert valid.all() and err.shape[0] > 2500
    assert np.std(err, axis=0) / np.array(sc.gnss_pos_sd_m) == pytest.approx(np.ones(3), abs=0.06)
    assert np.std(verr, axis=0) / sc.gnss_vel_sd_m_s == pytest.approx(np.ones(3), abs=0.06)
    assert np.allclose(err, res.gnss_truth["err_white_ned"], atol=0.01)  # 1e-7 deg, 1 cm
    g = res.stream.gnss[0]
    h = math.sqrt(0.5 * (sc.gnss_pos_sd_m[0] ** 2 + sc.gnss_pos_sd_m[1] ** 2))
    assert np.allclose(g.h_acc_m, h, atol=0.006) and np.allclose(g.v_acc_m, sc.gnss_pos_sd_m[2])
    assert np.allclose(g.s_acc_mps, sc.gnss_vel_sd_m_s)


def test_paper_gnss_accuracies_use_the_rms_of_north_and_east():
    res = simulate_flight("paper", 1, **QUICK)
    assert res.stream.gnss[0].h_acc_m[0] == pytest.approx(math.sqrt((36 + 25) / 2), abs=0.006)
    assert res.stream.gnss[0].v_acc_m[0] == pytest.approx(10.0)


def test_correlated_gnss_errors():
    res = simulate_flight("gnss-correlated", 2, imu_rate_hz=100.0, mag=False, att=False)
    sc = res.scenario
    c = res.gnss_truth["err_corr_ned"]
    dt = 1.0 / sc.gnss_rate_hz
    phi = math.exp(-dt / sc.gnss_corr_tau_s)
    w = c[1:] - phi * c[:-1]
    assert np.std(w, axis=0) / (np.array(sc.gnss_corr_sd_m) * math.sqrt(1 - phi**2)) == (
        pytest.approx(np.ones(3), abs=0.05)
    )
    # the total error has the total sd (white and correlated), which the accuracies and the
    # sensor model report
    err, _, _ = _gnss_errors_ned(res)
    assert np.allclose(err, res.gnss_truth["err_white_ned"] + c, atol=0.012)
    # the accuracies and the sensor model report the total sd
    total = np.hypot(sc.gnss_pos_sd_m, sc.gnss_corr_sd_m)
    assert res.config["gnss"]["pos_sd_m"] == pytest.approx(list(total))
    assert res.stream.gnss[0].v_acc_m[0] == pytest.approx(total[2], abs=0.006)


def test_lever_arm_and_delay_without_noise():
    lever = (0.4, -0.3, -0.5)
    res = simulate_flight(
        "short",
        1,
        gnss_pos_sd_m=(0, 0, 0),
        gnss_vel_sd_m_s=0.0,
        lever_arm_m=lever,
        delay_s=0.2,
        mag=False,
        att=False,
    )
    g, sc = res.stream.gnss[0], res.scenario
    # the stamp is the measurement time plus the delay; GMS carries the measurement time
    t_meas_us = g.gps_tow_ms * 1000 - round(sc.gps_tow_at_boot_s * 1e6)
    assert np.array_equal(g.time_us - t_meas_us, np.full(len(g), 200_000))
    assert res.stream.params["GPS1_DELAY_MS"] == 200
    assert [res.stream.params[f"GPS1_POS_{a}"] for a in "XYZ"] == pytest.approx(list(lever))
    # position and velocity of the antenna: IMU + mat_nb l, v + mat_nb (w_eb x l)
    k = res.trajectory.evaluate(t_meas_us * 1e-6)
    mat_nb = k.mat_nb
    l_n = mat_nb @ np.array(lever)
    imu_pos_err = earth.ned_difference(
        np.radians(g.lat_deg), np.radians(g.lon_deg), g.height_m + g.undulation_m, k.lat, k.lon, k.h
    )
    assert np.abs(imu_pos_err - l_n).max() < 0.012  # file resolution 1e-7 deg, 1 cm
    v_expect = k.vel_ned + np.einsum("nij,nj->ni", mat_nb, np.cross(k.omega_eb_b, lever))
    assert np.abs(g.vel_ned - v_expect).max() < 1e-5  # float32 Spd/GCrs
    # the rotation term matters in turns: more than 1 cm/s somewhere
    assert np.abs(v_expect - k.vel_ned).max() > 0.01


def test_outages():
    res = simulate_flight("short", 1, outages=((100.0, 10.0),), mag=False, att=False)
    g = res.stream.gnss[0]
    t_meas = g.gps_tow_ms * 1e-3 - res.scenario.gps_tow_at_boot_s
    inside = (t_meas >= 100.0) & (t_meas < 110.0)
    assert inside.sum() == 50
    assert (g.fix_type[inside] == 1).all() and (g.fix_type[~inside] == 3).all()
    assert not g.vel_valid[inside].any() and g.vel_valid[~inside].all()
    assert not g.has_fix[inside].any()


def test_seed_reproducibility(short_flight):
    again = simulate_flight("short", 7)
    for rec in ("IMU", "GPS", "GPA", "MAG", "ATT"):
        assert again.records[rec][0].tobytes() == short_flight.records[rec][0].tobytes()
    other = simulate_flight("short", 8)
    assert not np.array_equal(other.stream.imus[0].gyro, short_flight.stream.imus[0].gyro)
    # switching the magnetometer off changes nothing else
    nomag = simulate_flight("short", 7, mag=False)
    assert "MAG" not in nomag.records and not nomag.stream.mags
    assert nomag.records["IMU"][0].tobytes() == short_flight.records["IMU"][0].tobytes()
    assert nomag.records["ATT"][0].tobytes() == short_flight.records["ATT"][0].tobytes()


def test_onboard_attitude_errors_are_realistic():
    res = simulate_flight("paper", 5, duration_s=1200.0, imu_rate_hz=100.0, mag=False)
    att = res.stream.attitude_ref[0]
    k = res.trajectory.evaluate(att.t)
    d = np.column_stack(
        [
            att.roll_deg - np.degrees(k.roll),
            att.pitch_deg - np.degrees(k.pitch),
            (att.yaw_deg - np.degrees(k.yaw) + 180) % 360 - 180,
        ]
    )
    rms = np.sqrt(np.mean(d**2, axis=0))
    assert 0.1 < rms[0] < 1.2 and 0.1 < rms[1] < 1.2
    assert 0.5 < np.abs(d[:, 2]).max() < 12.0
    # the yaw error wanders slowly: little change over one second
    assert np.std(np.diff(d[::10, 2])) < 0.3


def test_bad_scenario_parameters():
    with pytest.raises(ConfigError, match="unknown scenario 'nope'"):
        simulate_flight("nope", 1)
    with pytest.raises(ConfigError, match="unknown scenario parameter 'gyro_arw'"):
        simulate_flight("short", 1, gyro_arw=1.0)
    with pytest.raises(ConfigError, match="must not be negative"):
        simulate_flight("short", 1, gyro_arw_deg_rt_h=-1.0)
    with pytest.raises(ConfigError, match="whole number of microseconds"):
        simulate_flight("short", 1, imu_rate_hz=300.0)
    with pytest.raises(ConfigError, match="too short"):
        simulate_flight("short", 1, duration_s=60.0)
    with pytest.raises(ConfigError, match="seed"):
        simulate_flight("short", -1)
    with pytest.raises(ConfigError, match="lever_arm_m must be 3 numbers"):
        simulate_flight("short", 1, lever_arm_m=(0.1, 0.2))
