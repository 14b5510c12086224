"""Accuracy and consistency of the estimator on seeded simulated flights with truth.

These are the issue's acceptance figures; the README quotes them (benchmarks/accuracy.py
prints the same numbers)."""

import math

import numpy as np
import pytest

from sinsnav.config import resolve
from sinsnav.geo import earth
from sinsnav.nav.align import make_nav
from sinsnav.nav.strapdown import integrate
from sinsnav.pipeline import process_stream
from sinsnav.sim import simulate_flight
from sinsnav.sim.evaluate import solution_errors

truth_errors = solution_errors

# 25-minute paper flights, 15-20-minute MEMS flights and 10 seeded runs: the full suite only
# (the inner loop is pytest -m "not slow")
pytestmark = pytest.mark.slow


def rms(a):
    return np.sqrt(np.mean(a**2, axis=0))


@pytest.fixture(scope="module")
def paper1():
    res = simulate_flight("paper", 1)
    return res, process_stream(res.stream, resolve(res.config))


def test_error_free_imu_integrates_to_truth():
    """20 minutes at 400 Hz of the simulator's error-free IMU stay within 1 m and 5 mm/s."""
    res = simulate_flight("mems", 1, duration_s=1200)
    tr = res.truth
    t = tr.time_us * 1e-6
    assert t[-1] - t[0] >= 1199 and round(1 / np.median(np.diff(t))) == 400
    und = float(np.nanmedian(res.stream.gnss[0].undulation_m))
    nav0 = make_nav(
        math.radians(tr.lat_deg[0]),
        math.radians(tr.lon_deg[0]),
        tr.alt_m[0] + und,
        tr.vel_ned[0],
        *np.radians([tr.roll_deg[0], tr.pitch_deg[0], tr.yaw_deg[0]]),
    )
    out = integrate(nav0, t, tr.gyro_true, tr.accel_true, False, np.zeros(3), np.zeros(3))
    rm, rn = earth.radii(np.radians(tr.lat_deg))
    e = np.stack(
        [
            (out[:, 0] - np.radians(tr.lat_deg)) * (rm + out[:, 2]),
            (out[:, 1] - np.radians(tr.lon_deg)) * (rn + out[:, 2]) * np.cos(out[:, 0]),
            -(out[:, 2] - und - tr.alt_m),
        ],
        1,
    )
    assert np.abs(e).max() < 1.0
    assert np.abs(out[:, 3:6] - tr.vel_ned).max() < 0.005


def test_paper_scenario_beats_the_paper(paper1):
    res, r = paper1
    e_pos, e_vel, e_att = truth_errors(r.smoothed, res.truth)
    p, v, a = rms(e_pos), rms(e_vel), rms(e_att)
    print(
        f"paper seed 1 smoothed RMS: N {p[0]:.3f} E {p[1]:.3f} D {p[2]:.3f} m, "
        f"vel {v.round(4)} m/s, heading {a[2] * 60:.1f} arcmin"
    )
    assert p[0] <= 0.54 and p[1] <= 0.49 and p[2] <= 0.71
    assert np.all(v <= 0.0086)
    assert a[2] * 60 <= 20.0  # the paper's heading figure, reached here without the network


def test_smoothed_no_worse_than_forward(paper1):
    res, r = paper1
    fwd = [rms(e) for e in truth_errors(r.forward, res.truth)]
    smo = [rms(e) for e in truth_errors(r.smoothed, res.truth)]
    for f, s in zip(fwd, smo, strict=True):
        assert np.all(s <= f)
    # and the smoothed sigma never exceeds the forward one
    assert np.all(r.smoothed.sd_pos <= r.forward.sd_pos * (1 + 1e-9))
    assert np.all(r.smoothed.sd_rpy_deg <= r.forward.sd_rpy_deg * (1 + 1e-9))


def test_consistency_pooled_over_seeds():
    """Two-sided: the true error within 1 sd in 55-80 % and within 3 sd in >= 98 % of
    epochs, per component, pooled over 5 seeds of `paper` and 5 of `mems`; normalised
    innovation RMS between 0.8 and 1.25 for every GNSS component of every flight."""
    z = {"pos": [], "vel": [], "att": []}
    for scenario in ("paper", "mems"):
        for seed in range(1, 6):
            res = simulate_flight(scenario, seed)
            r = process_stream(res.stream, resolve(res.config))
            sol = r.smoothed
            e_pos, e_vel, e_att = truth_errors(sol, res.truth)
            z["pos"].append(np.abs(e_pos) / sol.sd_pos)
            z["vel"].append(np.abs(e_vel) / sol.sd_vel)
            z["att"].append(np.abs(e_att) / sol.sd_rpy_deg)
            for comp in ("pn", "pe", "pd", "vn", "ve", "vd"):
                assert 0.8 <= r.summary["nis_rms"][comp] <= 1.25, (scenario, seed, comp)
    for name, parts in z.items():
        zz = np.concatenate(parts)
        within1 = (zz < 1).mean(axis=0)
        within3 = (zz < 3).mean(axis=0)
        print(name, "within 1 sd", within1.round(3), "within 3 sd", within3.round(4))
        assert np.all((within1 >= 0.55) & (within1 <= 0.80)), (name, within1)
        assert np.all(within3 >= 0.98), (name, within3)


def test_heading_from_motion_without_onboard_estimate_or_magnetometer():
    """No ATT, no MAG: the Gaussian-sum yaw bank finds the heading (issue 11) and the smoother
    carries the manoeuvres' heading information back to the start."""
    res = simulate_flight("mems", 1, att=False, mag=False)
    r = process_stream(res.stream, resolve(res.config))
    assert r.summary["segments"][0]["heading_source"] == "gsf"
    _, _, e_att = truth_errors(r.smoothed, res.truth)
    assert rms(e_att)[2] < 1.0  # deg; the forward filter's is ~9 deg (early, before turns)
    _, _, e_fwd = truth_errors(r.forward, res.truth)
    assert rms(e_att)[2] < rms(e_fwd)[2]
