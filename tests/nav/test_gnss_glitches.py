"""GNSS glitches refused on physical grounds, before or by the filter, never true fixes:

* velocity (``aiding.velocity_screen``): a fix whose change from both neighbours exceeds what
  the IMU's specific force and gravity allow in any attitude (beyond the fixes' stated
  accuracy) is refused before the filter; an interval the IMU does not cover (a gap,
  saturation) is not judged;
* position (``aiding.jumps``): a fix whose step from the previous one disagrees with the
  receiver's own velocities is rejected by the filter whatever its innovation, and is no part
  of a reset; the step back from such a jump is not."""

from __future__ import annotations

import numpy as np
import pytest

from sinsnav.config import resolve
from sinsnav.nav import aiding, gnss_corr, inputs
from sinsnav.pipeline import process_stream
from sinsnav.sim import simulate_flight
from sinsnav.sim.evaluate import solution_errors

G = 9.80665


def _hover(n_fix: int = 50, rate: float = 100.0):
    """A vehicle at rest for n_fix fixes at 5 Hz: the IMU reads gravity only."""
    t_imu = np.arange(0.0, n_fix * 0.2 + 1.0, 1.0 / rate)
    accel = np.tile([0.0, 0.0, -G], (t_imu.size, 1))
    gyro = np.zeros((t_imu.size, 3))
    t = 0.5 + 0.2 * np.arange(n_fix)
    rng = np.random.default_rng(5)
    sd = np.full((n_fix, 3), 0.3)
    vel = rng.normal(0.0, 0.3, (n_fix, 3))
    return t, vel, sd, t_imu, accel, gyro


def test_a_spike_beyond_any_attitude_is_refused_and_the_rest_kept():
    t, vel, sd, ti, f, w = _hover()
    # at rest |f| = g: in 0.2 s no attitude changes the velocity by more than about 2 g dt
    # = 4 m/s (5 m/s with the stamps' margin); 4.6 sigma of the difference adds 2 m/s
    vel[10] += [9.0, 0.0, 0.0]
    vel[30] += [0.0, 0.0, -9.0]
    vel[20] += [5.0, 0.0, 0.0]  # within the bound and the noise: possible, kept
    refused, tested = aiding.velocity_screen(t, vel, sd, ti, f, w, np.zeros(3))
    assert np.flatnonzero(refused).tolist() == [10, 30]
    assert tested.all()
    # the receiver says its velocity is worse: the same spike is within its noise
    sd[9:12] = 3.0
    refused, _ = aiding.velocity_screen(t, vel, sd, ti, f, w, np.zeros(3))
    assert np.flatnonzero(refused).tolist() == [30]


def test_a_step_is_not_refused_the_change_from_both_neighbours_counts():
    t, vel, sd, ti, f, w = _hover()
    vel[25:] += [12.0, 0.0, 0.0]  # which side is wrong the bound cannot tell
    refused, _ = aiding.velocity_screen(t, vel, sd, ti, f, w, np.zeros(3))
    assert not refused.any()


def test_what_the_imu_does_not_cover_is_not_judged():
    t, vel, sd, ti, f, w = _hover()
    vel[10] += [20.0, 0.0, 0.0]
    vel[40] += [20.0, 0.0, 0.0]
    near = np.abs(ti - t[10]) < 0.3
    sat = np.zeros((ti.size, 2))
    sat[near, 1] = 16 * G  # the accelerometer at its range there: |f| unknown
    keep = ~((ti > t[40] - 0.15) & (ti < t[40] + 0.15))  # an IMU gap around fix 40
    refused, tested = aiding.velocity_screen(
        t, vel, sd, ti[keep], f[keep], w[keep], np.zeros(3), sat[keep]
    )
    assert not refused[10] and not refused[40]
    assert not tested[40]
    # a strong specific force allows the change: 8 g along x for the interval
    f2 = f.copy()
    f2[(ti > t[9]) & (ti < t[11])] = [8 * G, 0.0, -G]
    refused, _ = aiding.velocity_screen(t, vel, sd, ti, f2, w, np.zeros(3))
    assert not refused[10] and refused[40]


def test_the_antenna_turning_on_its_lever_is_allowed():
    t, vel, sd, ti, f, w = _hover()
    vel[10] += [9.0, 0.0, 0.0]
    w[:] = [0.0, 0.0, 10.0]  # 10 rad/s on a 0.5 m lever: up to 5 m/s each end
    refused, _ = aiding.velocity_screen(t, vel, sd, ti, f, w, np.array([0.5, 0.0, 0.0]))
    assert not refused[10]
    refused, _ = aiding.velocity_screen(t, vel, sd, ti, f, w, np.zeros(3))
    assert refused[10]


@pytest.fixture(scope="module")
def flight():
    sim = simulate_flight("short", 7)
    return sim, resolve(sim.config)


def test_a_simulated_flight_no_true_fix_refused(flight):
    sim, cfg = flight
    inp = inputs.prepare(sim.stream, cfg)
    assert inp.aiding.vel_screen["refused"] == 0
    assert inp.aiding.vel_screen["tested"] >= 0.95 * inp.aiding.velocity.times.size


def test_a_simulated_flight_injected_velocity_glitches_refused(flight):
    sim, cfg = flight
    g = sim.stream.primary_gnss()
    ok = np.flatnonzero(g.has_fix & g.vel_valid)
    truth = g.vel_ned.copy()
    rng = np.random.default_rng(11)
    # one glitch every 40 fixes (8 s), 10-25 m/s in a random direction, in flight and at rest
    hit = ok[20:-20:40]
    assert hit.size >= 10
    d = rng.normal(size=(hit.size, 3))
    d *= rng.uniform(10.0, 25.0, hit.size)[:, None] / np.linalg.norm(d, axis=1, keepdims=True)
    try:
        g.vel_ned[hit] += d
        inp = inputs.prepare(sim.stream, cfg)
        v = inp.aiding.velocity
        assert inp.aiding.vel_screen["refused"] == hit.size
        # exactly the glitches: no true fix refused
        gone = np.setdiff1d(g.t[ok] - inp.aiding.delay_s, v.times)
        np.testing.assert_array_equal(gone, np.sort(g.t[hit] - inp.aiding.delay_s))
        res = process_stream(sim.stream, cfg)
    finally:
        g.vel_ned[:] = truth
    assert res.summary["gnss"]["velocity_refused"] == hit.size
    _, ev, _ = solution_errors(res.smoothed, sim.truth)
    rms = np.sqrt(np.mean(ev**2, axis=0))
    print("smoothed velocity RMS with the glitches refused", rms)
    assert np.all(rms < 0.1)


def test_white_position_noise_is_no_jump(flight):
    """The simulated receivers' position noise is white (metres from fix to fix): their steps
    are no test of jumps, and no fix is rejected for one."""
    sim, cfg = flight
    pos = inputs.prepare(sim.stream, cfg).aiding.position
    assert not pos.consistent.all() and not pos.jumped.any()


def test_a_simulated_flight_position_jumps_rejected_the_step_back_kept(monkeypatch):
    """A receiver like the real ones: centimetres of white noise from fix to fix, metres of
    slowly varying error. Its fixes are thinned to one per correlation time
    (:mod:`sinsnav.nav.gnss_corr`); the interval is held at what the clean run learns (26.7 s)
    so that both runs keep the same fixes but for the jumps' stand-ins."""
    monkeypatch.setattr(gnss_corr, "_interval", lambda iac, dt: 26.7)
    smooth = {"gnss_pos_sd_m": (0.03, 0.03, 0.06), "gnss_corr_sd_m": (1.5, 1.5, 3.0)}
    sim = simulate_flight("short", 7, gnss_corr_tau_s=60.0, **smooth)
    cfg = resolve(sim.config)
    g = sim.stream.primary_gnss()
    ok = np.flatnonzero(g.has_fix)
    lat = g.lat_deg.copy()
    hit = ok[30:-30:50]  # one fix in 50 (10 s) 20 m north: a spike
    assert hit.size >= 8
    try:
        clean = inputs.prepare(sim.stream, cfg).aiding.position
        ref = process_stream(sim.stream, cfg)
        g.lat_deg[hit] += 20.0 / 111e3
        inp = inputs.prepare(sim.stream, cfg)
        res = process_stream(sim.stream, cfg)
    finally:
        g.lat_deg[:] = lat
    assert not clean.jumped.any()  # no true fix of the flight
    pos = inp.aiding.position
    np.testing.assert_array_equal(np.flatnonzero(pos.jumped), np.searchsorted(ok, hit))
    s = res.summary
    assert s["gnss"]["position_jumped"] == hit.size
    # rejected whatever their innovation; the fixes after them used (no reset needed)
    assert s["updates"]["gnss_pos"]["rejected"] == hit.size
    assert s["updates"]["gnss_pos"]["resets"] == 0
    # as good as without the jumps (the receiver's slowly varying error dominates both)
    rms = [
        np.sqrt(np.mean(solution_errors(r.smoothed, sim.truth)[0] ** 2, axis=0)) for r in (ref, res)
    ]
    print("smoothed position RMS without / with the jumps", rms)
    np.testing.assert_allclose(rms[1], rms[0], rtol=0.02)


def test_the_screen_pass_over_the_imu_does_not_depend_on_its_blocks(monkeypatch):
    """The IMU is passed in blocks (memory); blocks of 7 samples, with an IMU gap, saturated
    samples and fixes before the first and after the last sample, give what one block does."""
    rng = np.random.default_rng(3)
    n = 2000
    ti = np.cumsum(rng.uniform(0.002, 0.006, n))
    ti[n // 2 :] += 0.3  # an IMU gap
    f = rng.normal(0.0, 3.0, (n, 3)) - [0.0, 0.0, 9.8]
    w = rng.normal(0.0, 1.0, (n, 3))
    sat = np.zeros((n, 2))
    sat[[100, 101, 1500]] = [30.0, 150.0]
    m = 40
    t = np.sort(rng.uniform(ti[0] - 0.2, ti[-1] + 0.2, m))
    vel = rng.normal(0.0, 8.0, (m, 3))
    sd = rng.uniform(0.05, 0.5, (m, 3))
    lever = np.array([0.1, -0.2, 0.3])
    results = []
    for block in (7, 10**9):
        monkeypatch.setattr(aiding, "SCREEN_BLOCK", block)
        results.append(aiding.velocity_screen(t, vel, sd, ti, f, w, lever, sat))
    (r_small, t_small), (r_one, t_one) = results
    assert r_one.any() and t_one.any() and not t_one.all()  # refusals, and untested fixes
    np.testing.assert_array_equal(r_small, r_one)
    np.testing.assert_array_equal(t_small, t_one)
