"""Heading hold at rest (issue 11 item 2) and model failures (item 6): the zero-rate
measurement, the rest detection, F at a fixed attitude on the ground, the bias bound."""

import math

import numpy as np
import pytest

from sinsnav.config import resolve
from sinsnav.geo import earth
from sinsnav.geo.rotations import euler_to_mat, mat_to_quat
from sinsnav.nav import aiding
from sinsnav.nav.align import gnss_at_rest
from sinsnav.nav.measurements import EpochContext, ZeroRate
from sinsnav.nav.states import BG, N_STATES, PSI_N
from sinsnav.pipeline import process_stream
from sinsnav.sim import simulate_flight
from sinsnav.sim.evaluate import solution_errors


def _nav(lat, c_nb):
    nav = np.zeros(10)
    nav[0] = lat
    nav[6:10] = mat_to_quat(c_nb)
    return nav


def test_zero_rate_innovation_and_jacobian():
    """At rest the window's bias-corrected vertical rate equals the Earth rate's: nu = 0 for
    the true rate; H's drift row matches a finite difference of the prediction."""
    lat = math.radians(50.45)
    c = euler_to_mat(0.02, -0.01, 1.1)
    w_ie_n = np.array([earth.OMEGA_IE * math.cos(lat), 0.0, -earth.OMEGA_IE * math.sin(lat)])
    w_b = c.T @ w_ie_n  # the true body rate at rest
    dg = np.array([1e-4, -2e-4, 3e-4])  # window mean minus the epoch's sample
    src = ZeroRate([1.0], dg[None, :], [1e-5])
    ctx = EpochContext(1.0, _nav(lat, c), c, w_b - dg, np.zeros(3))
    nu, H, R = src.evaluate(0, ctx)
    assert nu.shape == (1,) and abs(nu[0]) < 1e-15
    assert R[0, 0] == pytest.approx(1e-10)
    for k in range(3):  # a drift residual x_bg = omega_est - omega_true
        d = np.zeros(3)
        d[k] = 1e-5
        ctx2 = EpochContext(1.0, _nav(lat, c), c, w_b - dg + d, np.zeros(3))
        nu2, _, _ = src.evaluate(0, ctx2)
        assert (nu2[0] - nu[0]) / 1e-5 == pytest.approx(H[0, BG][k], rel=1e-6)
    assert H.shape == (1, N_STATES) and np.abs(H[0, PSI_N : PSI_N + 3]).max() < 1e-4


def test_zero_rate_windows_only_on_the_ground():
    t = np.arange(0, 100, 0.01)
    rest = (t < 10) | (t > 90) | ((t > 40) & (t < 50))  # a quiet hover is not the ground
    rng = np.random.default_rng(1)
    gyro = rng.normal(0, 1e-3, (t.size, 3))
    psd = (math.radians(0.3) / 60) ** 2
    z = aiding.ground_zero_rate(t, gyro, rest, 0, t.size - 1, psd)
    assert z is not None and ((z.times < 10) | (z.times > 90)).all()
    assert z.times.size == 19  # whole 1 s windows: 10 before take-off, 9 after landing
    k = int(np.searchsorted(t, z.times[0]))
    np.testing.assert_allclose(z.dgyro[0], gyro[k - 99 : k + 1].mean(0) - gyro[k])
    assert z.sd[0] == pytest.approx(math.sqrt(psd / 1.0))
    hold = aiding.ground_rest(t, rest, 0, t.size - 1)
    assert hold[t < 10].all() and not hold[(t > 11) & (t < 89)].any()
    assert aiding.ground_zero_rate(t, gyro, np.zeros(t.size, bool), 0, t.size - 1, psd) is None


def test_gnss_rest_test_scales_with_the_receiver_accuracy():
    """One noisy fix does not end a rest stretch; a slow creep the receiver resolves does."""
    t = np.arange(0, 120, 0.2)
    rng = np.random.default_rng(3)
    sd = np.full((t.size, 3), 0.08)
    v = rng.normal(0, 0.08, (t.size, 3))
    v[300] = [0.25, 0.2, 0.1]  # one 3D speed of 0.34 m/s: over the old fixed 0.3 m/s
    assert gnss_at_rest(t, v, sd).mean() > 0.99
    creep = v.copy()
    creep[:, 0] += 0.25  # 0.25 m/s forward, well above the mean's sd (0.036 m/s)
    assert gnss_at_rest(t, creep, sd).mean() < 0.01  # the last fix has a half window
    # the same creep with a receiver claiming 0.5 m/s is still capped at 0.3 m/s mean speed
    fast = v.copy()
    fast[:, 0] += 0.4
    assert not gnss_at_rest(t, fast, np.full((t.size, 3), 0.5)).any()


def test_rest_covers_the_ground_stretch():
    """mems: 60 s on the ground before lift-off at 65 s; the rest stretch reaches it (the old
    test on the 3D speed against 0.3 m/s ended it after seconds on real receivers)."""
    from sinsnav.nav.inputs import prepare

    res = simulate_flight("mems", 1, duration_s=200)
    inp = prepare(res.stream, resolve(res.config))
    t = inp.imu.t
    first_motion = t[np.argmin(inp.rest)]
    tt = res.truth.time_us * 1e-6
    moving = tt[np.argmax(np.linalg.norm(res.truth.vel_ned, axis=1) > 0.05)]  # 65.8 s
    # rest to within 2 s of lift-off (65 s), and ended before the true speed reaches 5 cm/s
    assert 63.0 <= first_motion <= moving, (first_motion, moving)


def test_model_failure_reported():
    """A vertical gyro bias of 3000 deg/h on a MEMS IMU configured for 54 deg/h (the Husky
    case): reported with state, value and bound, not passed off as an estimate."""
    res = simulate_flight("short", 1, duration_s=180)
    ok = process_stream(res.stream, resolve(res.config))
    assert ok.summary["model_failures"] == []
    res.stream.imus[0].gyro[:, 2] += math.radians(3000.0) / 3600.0
    r = process_stream(res.stream, resolve(res.config))
    f = r.summary["model_failures"]
    assert f, r.summary["notes"]
    assert {"state", "value", "bound", "unit", "time_s", "segment"} <= set(f[0])
    assert all(abs(x["value"]) > x["bound"] for x in f)
    bgz = [x for x in f if x["state"] == "bgz"]
    assert bgz and bgz[0]["unit"] == "deg/h", f
    assert any(n.startswith("model failure") for n in r.summary["notes"])


@pytest.mark.slow
def test_attitude_consistent_on_the_ground_pooled():
    """Pooled over 5 seeds each of paper and mems: the smoothed attitude inside 3 sd for
    >= 98 % of epochs on every axis, overall and on the ground."""
    z_all, z_ground = [], []
    for scenario in ("paper", "mems"):
        for seed in range(1, 6):
            res = simulate_flight(scenario, seed)
            r = process_stream(res.stream, resolve(res.config))
            sol = r.smoothed
            _, _, ea = solution_errors(sol, res.truth)
            z = np.abs(ea) / sol.sd_rpy_deg
            ground = np.zeros(sol.t.size, bool)
            for s in res.segments:
                if s.kind == "ground":
                    ground |= (sol.t >= s.t_start_s) & (sol.t <= s.t_end_s)
            z_all.append(z)
            z_ground.append(z[ground])
            assert r.summary["model_failures"] == [], (scenario, seed)
    for label, parts in (("all", z_all), ("ground", z_ground)):
        w3 = (np.concatenate(parts) < 3).mean(0)
        print(label, "within 3 sd", w3.round(4))
        assert np.all(w3 >= 0.98), (label, w3)


def test_stationary_mask_in_blocks_is_the_one_pass_mask(monkeypatch):
    """The rest detection summed block by block gives, to the bit, the running sums and the
    mask of one cumsum over the whole series (rest and motion stretches across the blocks'
    edges, windows clipped at both ends)."""
    from sinsnav.nav import align

    rng = np.random.default_rng(3)
    n = 4000
    t = np.arange(n) / 400.0
    moving = (np.arange(n) // 700) % 2 == 1
    accel = np.tile([0.0, 0.0, -9.80665], (n, 1)) + rng.normal(0, 0.02, (n, 3))
    accel[moving] += rng.normal(0, 1.0, (moving.sum(), 3))
    gyro = rng.normal(0, 0.002, (n, 3)) + np.where(moving[:, None], 0.2, 0.0)
    fn, wn = np.linalg.norm(accel, axis=1), np.linalg.norm(gyro, axis=1)
    whole = [np.concatenate([[0.0], np.cumsum(x)]) for x in (fn, fn * fn, wn)]
    ref = align.stationary_mask(t, gyro, accel)  # one block: STATIONARY_BLOCK > n
    assert 0.2 < ref.mean() < 0.7 and not ref[moving].any()
    for block in (7, 256, 1000):
        monkeypatch.setattr(align, "STATIONARY_BLOCK", block)
        sums = align._cumulative_norms(gyro, accel)
        for got, want in zip(sums, whole, strict=True):
            np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(align.stationary_mask(t, gyro, accel), ref)
