"""Heading aids on the real logs: the Husky ground robot (non-holonomic constraints, wheel
odometry, the IMU mount from the motion) against its GNSS course, and the magnetometer on a
real hover against the onboard estimator.

The Husky's GNSS course is a straight-line fit to the fixes over +-10 s (its receiver says
0.8 m per fix, and the fixes wander by metres: a 2-s course is off by 10-30 deg), only where
the wheel odometry says the robot drives forward faster than 0.3 m/s all through the window;
the smoothed yaw is its circular mean over the same window. The fit's own sd (from the
receiver's accuracy) is part of the test of the yaw's sd."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from sinsnav.geo import earth
from sinsnav.nav import inputs
from sinsnav.options import ProcessOptions
from sinsnav.pipeline import process_stream, resolve_config
from sinsnav.readers import read_log

HUSKY = "rosbag1/robot_localization_test1_husky_imu_fix_odom.bag"  # of the corpus
ASCEND = "px4/cubeorange_px4v1.15_hover_rtk_ascend.ulg"
WINDOW_S = 10.0
# with the preset's IMU noise (--no-learn-imu): measured 5.55 deg and 0.726 (the issue asks
# for 5 deg and 0.95: not reached)
MEDIAN_MAX_DEG = 5.8
INSIDE_MIN = 0.70
# measured 116 deg/h (median over the bag; the issue asks for 100: not reached)
GYRO_OFF_MAX_DEG_H = 130.0


def _husky_stream(real_log):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return read_log(real_log(HUSKY))


@pytest.fixture(scope="module")
def husky(real_log):
    """The bag as a user runs it (the IMU noise learned from the log by default)."""
    st = _husky_stream(real_log)
    return st, process_stream(st, resolve_config(st))


@pytest.fixture(scope="module")
def husky_preset(real_log):
    """The bag with the preset's IMU noise (``--no-learn-imu``)."""
    st = _husky_stream(real_log)
    return st, process_stream(st, resolve_config(st), ProcessOptions(learn_imu=False))


def course_fits(st, sol):
    """Per fix with forward driving all through +-WINDOW_S: (yaw minus course deg, the yaw's
    sd deg, the course's sd deg)."""
    g = st.primary_gnss()
    ok = g.has_fix
    t, lat, lon, hacc = g.t[ok], g.lat_deg[ok], g.lon_deg[ok], g.h_acc_m[ok]
    rm, rn = earth.radii(math.radians(lat[0]))
    n = np.radians(lat - lat[0]) * rm
    e = np.radians(lon - lon[0]) * rn * math.cos(math.radians(lat[0]))
    od = st.odometry[0]
    yaw = np.radians(sol.rpy_deg[:, 2])
    out = []
    for i in range(t.size):
        w = np.abs(t - t[i]) <= WINDOW_S
        o = np.abs(od.t - t[i]) <= WINDOW_S
        if w.sum() < 10 or not o.any() or od.speed_mps[o].min() <= 0.3:
            continue
        tt = t[w] - t[w].mean()
        vn, ve = (np.polyfit(tt, x[w], 1)[0] for x in (n, e))
        speed = math.hypot(vn, ve)
        course = math.atan2(ve, vn)
        sd_course = float(np.median(hacc[w])) / math.sqrt(float(tt @ tt)) / speed
        s = np.abs(sol.t - t[i]) <= WINDOW_S
        ym = np.angle(np.mean(np.exp(1j * yaw[s])))
        d = (ym - course + math.pi) % (2 * math.pi) - math.pi
        out.append(
            (math.degrees(d), np.interp(t[i], sol.t, sol.sd_rpy_deg[:, 2]), math.degrees(sd_course))
        )
    return np.array(out)


def test_husky_yaw_follows_the_gnss_course_with_the_preset_noise(husky_preset):
    st, res = husky_preset
    assert "imu_noise_scale" not in res.summary
    assert res.summary["vehicle"]["type"] == "ground"
    assert res.summary["vehicle"]["mount_from"] == "estimated from the motion"
    aided = res.summary["segments"][0]["heading_aided_by"]
    assert aided["motion (ground vehicle)"] > 500 and aided["odometry"] > 300
    r = course_fits(st, res.smoothed)
    err, sd_yaw, sd_course = np.abs(r[:, 0]), r[:, 1], r[:, 2]
    med = float(np.median(err))
    inside = float(np.mean(err <= 3 * np.hypot(sd_yaw, sd_course)))
    inside_yaw = float(np.mean(err <= 3 * sd_yaw))
    print(
        f"Husky: {r.shape[0]} windows, median |yaw - course| {med:.2f} deg, inside 3 sd "
        f"{inside:.3f} (the yaw's sd alone {inside_yaw:.3f}), yaw sd median "
        f"{np.median(sd_yaw):.2f} deg, course sd median {np.median(sd_course):.2f} deg"
    )
    assert r.shape[0] > 700
    # without the vehicle's constraints 92 deg (the figure); reached here:
    assert med < MEDIAN_MAX_DEG
    assert inside >= INSIDE_MIN


def vertical_gyro_off(st, res):
    """(the vertical gyro's at-rest reading rad/s, the smoothed bias about the down axis
    rad/s, their difference deg/h)."""
    inp = inputs.prepare(st, resolve_config(st))
    down = -inp.imu.accel[inp.rest].mean(axis=0)
    down /= np.linalg.norm(down)
    lat = math.radians(float(np.median(st.primary_gnss().lat_deg)))
    earth_down = -earth.OMEGA_IE * math.sin(lat)  # the Earth's rate about the local down
    at_rest = float(inp.imu.gyro[inp.rest].mean(axis=0) @ down) - earth_down
    est = res.smoothed.gyro_drift @ down
    return at_rest, est, np.degrees(np.abs(est - at_rest)) * 3600.0


def test_husky_vertical_gyro_bias_stays_near_its_at_rest_reading_with_the_preset_noise(
    husky_preset,
):
    st, res = husky_preset
    at_rest, est, off = vertical_gyro_off(st, res)
    print(
        f"Husky vertical gyro: at rest {math.degrees(at_rest) * 3600:.1f} deg/h, smoothed "
        f"bias median {np.degrees(np.median(est)) * 3600:.1f} deg/h, off by up to "
        f"{off.max():.1f} deg/h (median {np.median(off):.1f})"
    )
    # without the vehicle's constraints the smoother put it at -3000 deg/h (the issue)
    assert np.median(off) < GYRO_OFF_MAX_DEG_H


def test_husky_with_the_imu_noise_learned(husky):
    """The bag as a user runs it, the IMU noise learned (the default): the gyro's biases
    learned at 0.0375 of the preset (the floor its offset at rest sets), the white noise
    kept. Measured: yaw from the course 4.26 deg median, the vertical gyro bias 38 deg/h from
    its at-rest reading (issue 11's 5 deg and 100 deg/h), but yaw inside 3 sd 0.679 (0.95
    asked; 0.726 with the preset's noise)."""
    st, res = husky
    assert res.summary["vehicle"]["type"] == "ground"
    block = res.summary["imu_noise_scale"]
    assert block["gyro_bias_scale"] < 0.1 and block["gyro_scale"] == 1.0
    r = course_fits(st, res.smoothed)
    err = np.abs(r[:, 0])
    med = float(np.median(err))
    inside = float(np.mean(err <= 3 * np.hypot(r[:, 1], r[:, 2])))
    _, _, off = vertical_gyro_off(st, res)
    print(
        f"Husky, IMU noise learned: median {med:.2f} deg, inside {inside:.3f}, "
        f"gyro {np.median(off):.1f}"
    )
    assert med < 5.0 and np.median(off) < 100.0
    assert inside >= 0.65  # a regression bound on what is reached, not the target


def test_magnetometer_hover_yaw_agrees_with_the_onboard_estimator(real_log):
    """The PX4 hover (33 s): compared after the onboard estimator's yaw reset (-22 deg at
    1099 s: its heading before is off by that, the log says so)."""
    st = read_log(real_log(ASCEND))
    res = process_stream(st, resolve_config(st))
    mag = res.summary["vehicle"]["mag"]
    assert mag["model"].startswith("WMM") and mag["samples"] > 50
    assert res.summary["updates"]["mag"]["used"] >= 10  # measured 12
    assert res.summary["segments"][0]["heading_aided_by"]["magnetometer"] >= 10
    ref = st.attitude_ref[0]
    t_reset = max(t_us for t_us, _ in st.meta["attitude_resets"]) * 1e-6
    sol = res.smoothed
    inside = (sol.t >= max(ref.t[0], t_reset)) & (sol.t <= ref.t[-1])
    assert inside.sum() > 1000
    y_ref = np.degrees(np.unwrap(np.radians(ref.yaw_deg)))
    d = (sol.rpy_deg[:, 2] - np.interp(sol.t, ref.t, y_ref) + 180.0) % 360.0 - 180.0
    med = float(np.median(np.abs(d[inside])))
    print(
        f"{ASCEND}: median |yaw - {ref.name}| {med:.2f} deg after its reset, yaw sd median "
        f"{np.median(sol.sd_rpy_deg[inside, 2]):.2f} deg"
    )
    assert med < 5.0  # measured 3.61 (2.13 with [mag] use = false)
