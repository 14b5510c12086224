"""The Gaussian-sum yaw bank (sinsnav.nav.gsf): the start heading from the motion alone.

Issue 11's acceptance: start yaw at 24 values over the full circle (7.5 + 15 k deg: on neither
the bank's model grid, 11.25 + 22.5 k, nor the old hypothesis grid, 30 k), `mems` sensors, no
magnetometer and no onboard attitude. The full-pipeline sweep flies the whole 900 s `mems`
flight (seed 1): a 360 s variant (one loop, then descent and landing) recovers the start
heading as well (same start errors) but its smoothed yaw RMS is ~22' with the start yaw set
exactly true too: the main filter's heading over the final descent and ground stretch (44' RMS
over its last 66 s), not the start heading, so the shorter flight cannot stand in for it.
The quick bank-only tests use the 360 s variant.
"""

import math

import numpy as np
import pytest

from sinsnav.config import resolve
from sinsnav.nav import align as al
from sinsnav.nav import gsf
from sinsnav.nav.aiding import gnss_sigmas
from sinsnav.nav.filter import ImuArrays
from sinsnav.pipeline import process_stream
from sinsnav.sim import simulate_flight
from sinsnav.sim.evaluate import solution_errors
from sinsnav.types import ImuKind

SWEEP_S = 360.0
YAWS = [7.5 + 15.0 * k for k in range(24)]


def wrap_deg(a):
    return (np.asarray(a) + 180.0) % 360.0 - 180.0


def test_merge_is_circular():
    """Two equally weighted models at 359 and 1 deg merge to 0 deg, spread 1 deg."""
    ang = np.radians([[359.0, 1.0]])
    mean, var = gsf._merge(np.log([[0.5, 0.5]]), ang, np.zeros((1, 2)))
    assert abs(wrap_deg(np.degrees(mean[0]))) < 1e-9
    assert math.degrees(math.sqrt(var[0])) == pytest.approx(1.0, rel=1e-6)


def test_accel_detection_ignores_receiver_noise():
    """At rest a 0.3 m/s-noise receiver never looks like acceleration; a 1 m/s^2 push does."""
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 600.0, 0.2)
    sd = np.full((t.size, 2), 0.3)
    v = rng.normal(0.0, 0.3, (t.size, 2))
    assert gsf.first_accel_time(t, v, sd) is None
    v[t >= 500.0, 0] += np.minimum(t[t >= 500.0] - 500.0, 5.0)
    ta = gsf.first_accel_time(t, v, sd)
    assert ta is not None and 496.0 < ta < 502.0


def _bank(res):
    """The bank run as the pipeline runs it, on a simulated flight's stationary start."""
    cfg = resolve(res.config)
    imu = res.stream.imu(None)
    g = res.stream.primary_gnss()
    arr = ImuArrays(
        t=imu.t,
        gyro=np.ascontiguousarray(imu.gyro),
        accel=np.ascontiguousarray(imu.accel),
        average=imu.kind == ImuKind.AVERAGE,
    )
    t = arr.t
    pos_sd, vel_sd, _ = gnss_sigmas(g, cfg)
    vv = g.has_fix & g.vel_valid
    tg = g.t - cfg.gnss.delay_s
    i0 = int(np.searchsorted(t, tg[g.has_fix][0]))
    rest = al.stationary_mask(t, arr.gyro, arr.accel)
    nq = min(int(np.argmin(rest[i0:])), int(30 * imu.rate_hz))
    roll, pitch = al.level(arr.accel[i0 : i0 + nq].mean(0))
    return gsf.run_gsf(
        arr,
        i0,
        t.size - 1,
        math.radians(res.scenario.lat0_deg),
        roll,
        pitch,
        np.zeros(2),
        cfg.imu,
        tg[vv],
        g.vel_ned[vv, :2],
        vel_sd[vv, :2],
        np.asarray(cfg.gnss.lever_arm_m),
        True,
        rest_n=nq,
        vel0_sd=0.05,
        pos_sd=pos_sd[0],
    )


@pytest.mark.parametrize(
    "yaw",  # one heading in the inner loop; the other two (and the full circle below): slow
    [
        52.5,
        pytest.param(187.5, marks=pytest.mark.slow),
        pytest.param(292.5, marks=pytest.mark.slow),
    ],
)
def test_bank_finds_the_start_heading(yaw):
    """Seed 2 (the sweep flies seed 1): the bank converges within 30 s of the first
    horizontal acceleration, its start heading within 2 deg of the truth and 3 of its sd,
    and before the acceleration it claims nothing (merged sd > 20 deg)."""
    res = simulate_flight("mems", 2, duration_s=SWEEP_S, att=False, mag=False, start_yaw_deg=yaw)
    r = _bank(res)
    assert r.converged and not r.weak
    t_acc = min(s.t_start_s for s in res.segments if s.kind == "accel")
    assert t_acc - 2.0 < r.t_accel < t_acc + 5.0
    k = r.pick
    assert r.t[k] < t_acc + 30.0
    err = wrap_deg(math.degrees(r.start_yaw_rad[k]) - yaw)
    sd = math.degrees(r.start_yaw_sd_rad[k])
    print(f"yaw {yaw}: start error {err:+.2f} deg, sd {sd:.2f} deg at {r.t[k]:.1f} s")
    assert sd < gsf.SD_CONVERGED_DEG
    assert abs(err) < 2.0 and abs(err) < 3.0 * sd
    before = r.t < t_acc - 5.0
    assert np.all(np.degrees(r.yaw_sd_rad[before]) > 20.0)


@pytest.mark.slow
@pytest.mark.parametrize("yaw", YAWS)
def test_start_heading_over_the_full_circle(yaw):
    """Full pipeline, no ATT and no MAG: the heading comes from the bank; 60 s after the
    first horizontal acceleration the forward yaw stays within 3 deg, and the smoothed yaw
    RMS over the flight is below 15 arcmin."""
    res = simulate_flight("mems", 1, att=False, mag=False, start_yaw_deg=yaw)
    r = process_stream(res.stream, resolve(res.config))
    seg = r.summary["segments"][0]
    assert seg["heading_source"] == "gsf", seg["heading_from"]
    assert seg["gsf"]["converged"] and seg["heading_sd_deg"] == seg["gsf"]["sd_deg"]
    t_acc = min(s.t_start_s for s in res.segments if s.kind == "accel")
    _, _, ef = solution_errors(r.forward, res.truth)
    _, _, es = solution_errors(r.smoothed, res.truth)
    late = r.forward.t >= t_acc + 60.0
    fwd_max = float(np.abs(ef[late, 2]).max())
    smo_rms = float(np.sqrt(np.mean(es[:, 2] ** 2))) * 60.0
    print(
        f"yaw {yaw}: start {ef[0, 2]:+.2f} deg, forward max after +60 s {fwd_max:.2f} deg, "
        f"smoothed RMS {smo_rms:.1f} arcmin"
    )
    assert fwd_max < 3.0
    assert smo_rms < 15.0
