"""Initial alignment (sinsnav.nav.align) from a synthetic static stretch: the stationary
detector, levelling with its tilt / accelerometer-bias correlation, the gyro bias at rest,
and the heading sources (onboard attitude, magnetometer)."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from sinsnav.geo import earth
from sinsnav.geo.rotations import euler_to_mat, quat_to_mat
from sinsnav.nav import align
from sinsnav.nav.states import ATT, BA, BG
from sinsnav.types import AttitudeRef, MagData

G = 9.80665
LAT = math.radians(52.0)
RATE_HZ = 100.0
IMU_MODEL = SimpleNamespace(
    accel_turn_on_sd=0.05, accel_bias_sd=0.02, gyro_turn_on_sd=math.radians(50.0) / 3600,
    gyro_bias_sd=math.radians(20.0) / 3600, gyro_psd=math.radians(0.3 / 60) ** 2,
)  # fmt: skip

_ZERO3 = np.zeros(3)  # a default, never written to


def _static(
    roll, pitch, yaw, ba=_ZERO3, bg=_ZERO3, seconds=30.0, seed=0, accel_noise=0.02, gyro_noise=1e-4
):
    """IMU samples at rest: gravity and the Earth rate seen in the body, plus biases and
    white noise."""
    rng = np.random.default_rng(seed)
    n = int(seconds * RATE_HZ)
    c_nb = euler_to_mat(roll, pitch, yaw)
    f_b = c_nb.T @ np.array([0.0, 0.0, -G]) + ba
    w_b = c_nb.T @ earth.earth_rate_n(LAT) + bg
    t = np.arange(n) / RATE_HZ
    accel = f_b + rng.normal(0.0, accel_noise, (n, 3))
    gyro = w_b + rng.normal(0.0, gyro_noise, (n, 3))
    return t, gyro, accel, c_nb


def _psi(c_est, c_true):
    """psi of mat_nb_est = (I + [psi x]) mat_nb_true (small angles)."""
    m = c_est @ c_true.T
    return 0.5 * np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])


def test_stationary_mask_finds_the_static_stretch():
    t, gyro, accel, _ = _static(0.05, -0.03, 1.0, seconds=20.0)
    moving = np.arange(t.size) >= t.size // 2
    accel = accel.copy()
    gyro = gyro.copy()
    accel[moving, 0] += 2.0 * np.sin(2 * np.pi * 0.7 * t[moving])  # shaken about
    gyro[moving, 2] += 0.3  # and turning
    mask = align.stationary_mask(t, gyro, accel)
    assert mask[: t.size // 2 - 100].all()  # half a window from the change
    assert not mask[t.size // 2 + 100 :].any()
    assert not align.stationary_mask(t[:2], gyro[:2], accel[:2]).any()


@pytest.mark.parametrize("rpy_deg", [(0.0, 0.0, 0.0), (5.0, -3.0, 120.0), (-20.0, 15.0, -60.0)])
def test_level_recovers_a_known_tilt(rpy_deg):
    roll, pitch, yaw = np.radians(rpy_deg)
    _t, _gyro, accel, _c_nb = _static(roll, pitch, yaw, accel_noise=0.0)
    r, p = align.level(accel.mean(axis=0))
    assert (r, p) == pytest.approx((roll, pitch), abs=1e-12)


def test_level_with_a_bias_tilts_as_the_initial_covariance_says():
    """An accelerometer bias at rest cannot be told from a tilt: levelling turns it into the
    attitude error psi = J b_a that the stationary initial covariance correlates."""
    roll, pitch, yaw = math.radians(4.0), math.radians(-2.0), math.radians(35.0)
    ba = np.array([0.08, 0.06, 0.02])
    _t, _gyro, accel, c_nb = _static(roll, pitch, yaw, ba=ba, accel_noise=0.0)
    r, p = align.level(accel.mean(axis=0))
    c_est = euler_to_mat(r, p, yaw)
    psi = _psi(c_est, c_nb)
    assert abs(psi[0]) > 2e-3 and abs(psi[1]) > 2e-3  # a real tilt error, milliradians
    p0 = align.initial_covariance(IMU_MODEL, np.ones(3), 0.1, 1e-4, 0.1, True, c_est)
    J = p0[ATT, BA] @ np.linalg.inv(p0[BA, BA])
    np.testing.assert_allclose(psi[:2], (J @ ba)[:2], atol=3e-5)  # to first order in psi
    assert np.allclose(J[2], 0.0)  # the heading does not depend on it
    # and the covariance is the tilt's own plus the bias's, so the filter can separate them
    assert p0[ATT, ATT][0, 0] == pytest.approx((J @ p0[BA, BA] @ J.T)[0, 0] + 1e-8)
    free = align.initial_covariance(IMU_MODEL, np.ones(3), 0.1, 1e-4, 0.1, False, c_est)
    assert np.all(free[ATT, BA] == 0.0)


def test_gyro_bias_at_rest_is_recovered():
    roll, pitch, yaw = math.radians(2.0), math.radians(1.0), math.radians(200.0)
    bg = np.radians([30.0, -45.0, 60.0]) / 3600.0  # deg/h
    _t, gyro, _accel, c_nb = _static(
        roll,
        pitch,
        yaw,
        bg=bg,
        seconds=60.0,
        seed=2,
        gyro_noise=math.radians(0.3 / 60) * math.sqrt(RATE_HZ),
    )
    p0 = np.zeros((15, 15))
    p0[BG, BG] = np.eye(3) * (math.radians(100.0) / 3600.0) ** 2  # a wide prior
    est = align.gyro_bias_at_rest(gyro, c_nb, LAT, 60.0, IMU_MODEL, p0)
    # the mean of 6000 samples: 0.3 deg/sqrt(h) over a minute is 2.3 deg/h
    np.testing.assert_allclose(np.degrees(est) * 3600, np.degrees(bg) * 3600, atol=8.0)
    post = np.sqrt(np.diag(p0[BG, BG]))
    assert np.all(post < math.radians(100.0) / 3600.0 / 5)  # the prior has narrowed
    # without the Earth rate removed the vertical estimate would be 40 deg/h off: it is not
    assert abs(np.degrees(est[2] - bg[2]) * 3600) < 8.0


def test_heading_from_the_onboard_attitude():
    t = np.arange(0.0, 10.0, 0.1)
    yaw = (350.0 + 5.0 * t) % 360.0  # through north: 350 ... 359, 4, 9 ...
    ref = AttitudeRef(
        time_us=(t * 1e6).astype(np.int64),
        roll_deg=np.full(t.size, 2.0),
        pitch_deg=np.full(t.size, -1.0),
        yaw_deg=yaw,
        name="ATT",
        source="x",
    )
    r, p, y = align.onboard_attitude_at(ref, 2.05)
    assert math.degrees(r) == pytest.approx(2.0) and math.degrees(p) == pytest.approx(-1.0)
    assert math.degrees(y) % 360.0 == pytest.approx(0.25, abs=1e-9)  # not the 180 of a mean
    assert align.onboard_attitude_at(ref, 20.0) is None  # after the reference
    assert align.onboard_attitude_at(ref, -5.0) is None  # more than a second before it


@pytest.mark.parametrize("yaw_deg", [0.0, 75.0, -140.0])
def test_heading_from_a_tilted_magnetometer(yaw_deg):
    roll, pitch, yaw = math.radians(12.0), math.radians(-8.0), math.radians(yaw_deg)
    c_nb = euler_to_mat(roll, pitch, yaw)
    field_n = np.array([20.0, 0.0, 45.0])  # uT, magnetic north, dipping down
    t = np.arange(0.0, 5.0, 0.1)
    field_b = np.tile(c_nb.T @ field_n, (t.size, 1))
    mag = MagData(time_us=(t * 1e6).astype(np.int64), field_ut=field_b, name="MAG", source="x")
    h = align.mag_heading(mag, 2.0, roll, pitch)
    assert math.remainder(h - yaw, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
    assert align.mag_heading(mag, 30.0, roll, pitch) is None  # no sample near t0


def test_make_nav_and_carry_biases():
    nav = align.make_nav(LAT, 0.1, 250.0, np.array([1.0, 2.0, 3.0]), 0.1, -0.2, 2.5)
    assert nav[:6].tolist() == [LAT, 0.1, 250.0, 1.0, 2.0, 3.0]
    np.testing.assert_allclose(quat_to_mat(nav[6:]), euler_to_mat(0.1, -0.2, 2.5), atol=1e-12)
    model = SimpleNamespace(
        **vars(IMU_MODEL), accel_bias_tau_eff_s=100.0, gyro_bias_tau_eff_s=300.0
    )
    pb = np.eye(6) * 1e-6
    p0 = np.zeros((15, 15))
    ba, bg = align.carry_biases((50.0, np.full(3, 0.1), np.full(3, 1e-4), pb), 150.0, model, p0)
    np.testing.assert_allclose(ba, 0.1 * math.exp(-1.0))  # a 100 s gap, tau 100 s
    np.testing.assert_allclose(bg, 1e-4 * math.exp(-1.0 / 3.0))
    # the variance relaxes towards the process's own: sd^2 + turn-on sd^2
    ss = IMU_MODEL.accel_bias_sd**2 + IMU_MODEL.accel_turn_on_sd**2
    assert p0[BA, BA][0, 0] == pytest.approx(1e-6 * math.exp(-2.0) + ss * (1 - math.exp(-2.0)))
    assert np.all(p0[9:15, :9] == 0.0)
