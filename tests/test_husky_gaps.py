"""The Husky ROS bag with GNSS withheld over three 20-s windows in which the robot turns:
the smoothed track must be closer to the withheld fixes (median horizontal distance) than the
straight line across each gap.

The turn of a window is the IMU's: its rate about the mean specific force (the vehicle's
vertical), integrated. The fixes' course is no measure of it: at 55 s the fixes swing by
204 deg (they step 2.3 m backwards in 1.6 s) while the gyro and the wheel odometry agree that
the robot drove straight at 1 m/s, turning 5 deg."""

import math
import warnings

import numpy as np
import pytest

from sinsnav.geo import earth
from sinsnav.pipeline import process_stream, resolve_config
from sinsnav.readers import read_log

BAG = "rosbag1/robot_localization_test1_husky_imu_fix_odom.bag"  # of the corpus
WINDOW_S = 20.0


def _ne(lat_deg, lon_deg, lat0, lon0):
    rm, rn = earth.radii(math.radians(lat0))
    return np.stack(
        [
            np.radians(lat_deg - lat0) * rm,
            np.radians(lon_deg - lon0) * rn * math.cos(math.radians(lat0)),
        ],
        1,
    )


def imu_yaw(imu):
    """(t, the IMU's integrated rate about its mean specific force, rad)."""
    down = -imu.accel.mean(axis=0)
    down /= np.linalg.norm(down)
    w = imu.gyro @ down
    return imu.t, np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(imu.t))])


def turning_windows(t, ne, imu, n=3, min_turn_deg=45.0):
    """Non-overlapping WINDOW_S windows with the largest turn by the IMU (module docstring),
    while moving by the fixes (2-s position differences over 0.3 m/s), at least min_turn_deg
    each."""
    lag = 5  # fixes at 2.5 Hz: 2 s
    d = ne[lag:] - ne[:-lag]
    spd = np.linalg.norm(d, axis=1) / (t[lag:] - t[:-lag])
    tc = 0.5 * (t[lag:] + t[:-lag])
    ti, yaw = imu_yaw(imu)
    cands = []
    for start in np.arange(t[0] + 10.0, t[-1] - WINDOW_S - 10.0, 1.0):
        sel = (tc >= start) & (tc <= start + WINDOW_S) & (spd > 0.3)
        if sel.sum() < 10:
            continue
        turn = math.degrees(abs(np.interp(start + WINDOW_S, ti, yaw) - np.interp(start, ti, yaw)))
        cands.append((turn, start))
    chosen = []
    for turn, start in sorted(cands, reverse=True):
        if turn < min_turn_deg:
            break
        if all(abs(start - s) > WINDOW_S + 5.0 for _, s in chosen):
            chosen.append((turn, start))
        if len(chosen) == n:
            break
    return sorted(chosen, key=lambda c: c[1])


@pytest.fixture(scope="module")
def husky(real_log):
    path = real_log(BAG)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return read_log(path)


def test_smoothed_track_bridges_turning_gaps_better_than_a_straight_line(husky):
    g = husky.primary_gnss()
    ok = g.has_fix
    t = g.t[ok]
    lat0, lon0 = float(g.lat_deg[ok][0]), float(g.lon_deg[ok][0])
    ne = _ne(g.lat_deg[ok], g.lon_deg[ok], lat0, lon0)
    windows = turning_windows(t, ne, husky.imus[0])
    assert len(windows) == 3, windows
    keep = np.ones(len(g), bool)
    for _, s in windows:
        keep &= ~((g.t >= s) & (g.t <= s + WINDOW_S))
    import dataclasses

    stream = dataclasses.replace(husky, gnss=(g.select(keep),))
    res = process_stream(stream, resolve_config(stream))
    sol = res.smoothed
    sne = _ne(sol.lat_deg, sol.lon_deg, lat0, lon0)
    for turn, s in windows:
        w = (t >= s) & (t <= s + WINDOW_S)
        tw, new = t[w], ne[w]
        est = np.stack([np.interp(tw, sol.t, sne[:, k]) for k in range(2)], 1)
        before, after = np.flatnonzero(t < s)[-1], np.flatnonzero(t > s + WINDOW_S)[0]
        f = (tw - t[before]) / (t[after] - t[before])
        line = ne[before] + f[:, None] * (ne[after] - ne[before])
        d_sm = float(np.median(np.linalg.norm(est - new, axis=1)))
        d_ln = float(np.median(np.linalg.norm(line - new, axis=1)))
        print(
            f"window {s - t[0]:.0f} s, turn {turn:.0f} deg: smoothed {d_sm:.2f} m, "
            f"straight line {d_ln:.2f} m"
        )
        assert d_sm < d_ln
