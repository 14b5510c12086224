"""Time-correlated GNSS position errors: the innovations' integrated autocorrelation, the
fixes thinned to one per correlation time where the velocity is held by white GNSS
velocities, every fix kept elsewhere (sinsnav.nav.gnss_corr)."""

from __future__ import annotations

import numpy as np
import pytest

from sinsnav.config import resolve
from sinsnav.nav import gnss_corr
from sinsnav.nav.measurements import GnssPosition
from sinsnav.pipeline import process_stream
from sinsnav.sim import simulate_flight
from sinsnav.sim.evaluate import solution_errors


def test_integrated_autocorr_white_and_ar1():
    rng = np.random.default_rng(5)
    white = rng.standard_normal(8000)
    assert gnss_corr.integrated_autocorr([white]) == pytest.approx(1.0, abs=0.3)
    rho = 0.9  # an AR(1): 1 + 2 sum rho^k = (1 + rho) / (1 - rho) = 19
    x = np.zeros(20000)
    e = rng.standard_normal(x.size)
    for k in range(1, x.size):
        x[k] = rho * x[k - 1] + e[k]
    assert gnss_corr.integrated_autocorr([x[:10000], x[10000:]]) == pytest.approx(19.0, rel=0.25)
    assert gnss_corr.integrated_autocorr([white[:10]]) is None  # too few to tell


def test_thin_keeps_one_per_interval_and_the_broken_chain():
    t = np.arange(20) * 0.5
    z = np.zeros(20)
    ok = np.ones(20, bool)
    ok[5] = False  # a jump among the fixes the thinning drops
    p = GnssPosition(t, z, z, z, np.ones((20, 3)), np.zeros(3), ok)
    q = gnss_corr.thin(p, 2.0)
    assert q.times.tolist() == [0.0, 2.0, 4.0, 6.0, 8.0]
    # the kept fix after the jump (at 4 s, fix 8) is not consistent: the chain broke
    assert q.consistent.tolist() == [True, True, False, True, True]
    assert gnss_corr.thin(p, 0.0) is p


@pytest.fixture(scope="module")
def correlated():
    return simulate_flight("gnss-correlated", 1)


def _inside(r, truth, k):
    e, ev, _ = solution_errors(r.smoothed, truth)
    return [
        float(np.mean(np.abs(x) < k * s))
        for x, s in ((e, r.smoothed.sd_pos), (ev, r.smoothed.sd_vel))
    ]


def test_correlated_receiver_is_thinned_and_consistent_again(correlated, monkeypatch):
    res = correlated
    r = process_stream(res.stream, resolve(res.config))
    g = r.summary["gnss_correlation"]
    assert g["source"] == "learned" and g["velocity_held_by"].startswith("GNSS velocity")
    assert min(g["innovation_iac"][0].values()) > 10  # 1.4 m Gauss-Markov over 120 s
    assert 5.0 <= g["interval_s"] <= gnss_corr.INTERVAL_MAX_S
    assert g["fixes_kept"] < g["fixes"] / 20
    monkeypatch.setattr(gnss_corr, "INTERVAL_MAX_S", 0.0)  # every fix, as before
    white = process_stream(res.stream, resolve(res.config))
    assert white.summary["gnss_correlation"]["fixes_kept"] == g["fixes"]
    pos3, vel1 = _inside(r, res.truth, 3)[0], _inside(r, res.truth, 1)[1]
    pos3_w, vel1_w = _inside(white, res.truth, 3)[0], _inside(white, res.truth, 1)[1]
    print(f"pos in 3 sd {pos3_w:.3f} -> {pos3:.3f}, vel in 1 sd {vel1_w:.3f} -> {vel1:.3f}")
    # measured 0.18 -> 0.95 and 0.37 -> 0.71
    assert pos3_w < 0.4 and pos3 > 0.85
    assert vel1_w < 0.5 and vel1 > 0.6
    # and no less accurate: smoothed velocity RMS measured 0.0228/0.0176/0.0250 ->
    # 0.0110/0.0122/0.0108 m/s
    ev, ev_w = (solution_errors(x.smoothed, res.truth)[1] for x in (r, white))
    assert np.all(np.sqrt(np.mean(ev**2, 0)) < np.sqrt(np.mean(ev_w**2, 0)))


def test_white_receiver_keeps_every_fix():
    res = simulate_flight("mems", 1, duration_s=240.0)
    r = process_stream(res.stream, resolve(res.config))
    g = r.summary["gnss_correlation"]
    assert g["fixes_kept"] == g["fixes"] and g["interval_s"] == 0.0
    assert g["source"] == "every fix kept: the innovations are white"
    assert max(g["innovation_iac"][0].values()) < gnss_corr.WHITE_IAC
