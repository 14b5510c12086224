"""`process` on every real ArduPilot log: a trajectory or a one-line reason; attitude against
the onboard estimate; GNSS glitches rejected without divergence."""

import json
import warnings
from pathlib import Path

import corpus
import numpy as np
import pytest

from sinsnav.errors import SinsnavError
from sinsnav.outputs.csv import read_csv
from sinsnav.pipeline import process_file
from sinsnav.readers import read_log

AP = "ardupilot/"  # the corpus's ArduPilot logs
LOGS = corpus.names("ardupilot")


def _run(log, tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        summary = process_file(log, tmp_path)
    stem = log.stem
    return summary, read_csv(tmp_path / f"{stem}.trajectory.csv")


def _att_diff(log, traj, t_max=None):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = read_log(log).attitude_ref[0]
    assert ref.name == "ATT"
    sel = np.ones(traj["time_s"].size, bool) if t_max is None else traj["time_s"] < t_max
    out = {}
    for k in ("roll", "pitch"):
        r = np.degrees(
            np.interp(traj["time_s"][sel], ref.t, np.unwrap(np.radians(getattr(ref, k + "_deg"))))
        )
        out[k] = float(np.median(np.abs((traj[k + "_deg"][sel] - r + 180) % 360 - 180)))
    return out


@pytest.mark.parametrize("name", LOGS, ids=[Path(n).name for n in LOGS])
def test_every_log_gives_a_trajectory_or_one_line_reason(name, tmp_path, real_log):
    log = real_log(name)
    try:
        summary, traj = _run(log, tmp_path)
    except SinsnavError as err:
        msg = str(err)
        assert "\n" not in msg and str(log) in msg
        assert "truncated80k" in log.name  # the only log too short to smooth
        assert list(tmp_path.glob("*.csv")) == []  # nothing half-written
        return
    cols = [c for c in traj if c not in ("gps_week", "gps_tow_s", "temp_c")]
    for c in cols:
        assert np.isfinite(traj[c]).all(), c
    assert summary["epochs"]["used"] > 0
    # no velocity fix of a real log changes by more than any attitude allows beyond its
    # stated accuracy (the glitch log's jumps of 10-78 m/s come with sAcc 5-20 m/s)
    print(
        log.name,
        "velocity fixes refused",
        summary["gnss"]["velocity_refused"],
        "of",
        summary["gnss"]["velocity_screened"],
        "tested",
    )
    assert summary["gnss"]["velocity_refused"] == 0
    # position fixes that jumped (their step against the receiver's own velocities): the
    # glitch log's, and three of the dual-IMU log's during its 15 m/s speed spike (vertical
    # steps 1.3-1.6 m off the receiver's vertical velocity in 0.2 s); none elsewhere
    jumped = summary["gnss"]["position_jumped"]
    print(log.name, "position fixes that jumped", jumped)
    assert jumped == {"gpsglitch": 348, "dualIMU": 3}.get(log.stem.split("_")[-1], 0)


@pytest.mark.parametrize(
    "name",
    [
        "discuss_copter344rc1_pixhawk_log0036.bin",
        "erle_pxf_copter33dev_2014-11-06_Loiter_RTL.bin",
        "erle_pxf_copter33dev_2014-12-22_37_dualIMU.BIN",
    ],
)
def test_roll_pitch_agree_with_onboard_att(name, tmp_path, real_log):
    log = real_log(AP + name)
    _, traj = _run(log, tmp_path)
    d = _att_diff(log, traj)
    print(name, d)
    assert d["roll"] < 2.0 and d["pitch"] < 2.0


def test_gps_glitch_rejected_and_no_divergence(tmp_path, real_log):
    log = real_log(AP + "erle_pxf_copter33dev_2014-11-26_181_gpsglitch.BIN")
    summary, traj = _run(log, tmp_path)
    ep = summary["epochs"]
    assert ep["rejected"] >= 50 and ep["rejected"] == summary["updates"]["gnss_pos"]["rejected"]
    saved = json.loads((tmp_path / f"{log.stem}.summary.json").read_text())
    assert saved["epochs"]["rejected"] == ep["rejected"]
    inn = read_csv(tmp_path / f"{log.stem}.innovations.csv")
    assert int((inn["accepted"] == 0).sum()) >= 3 * 50
    # Bounded, not diverged: sigmas finite and below 100 m, and the solution never leaves the
    # envelope of the (glitching) fixes by more than 1 km horizontally or 100 m vertically
    # (the barometer, never gated, holds the height).
    for c in ("sd_n_m", "sd_e_m", "sd_d_m", "sd_yaw_deg"):
        assert np.isfinite(traj[c]).all()
    assert traj["sd_n_m"].max() < 100 and traj["sd_e_m"].max() < 100
    assert summary["updates"]["baro"]["used"] > 100
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        g = read_log(log).primary_gnss()
    ok = g.has_fix
    for col, fixes, scale, margin in (
        ("lat_deg", g.lat_deg, 111e3, 1000.0),
        ("lon_deg", g.lon_deg, 80e3, 1000.0),
        ("alt_m", g.height_m, 1.0, 100.0),
    ):
        lo, hi = fixes[ok].min(), fixes[ok].max()
        assert (lo - traj[col].min()) * scale < margin and (traj[col].max() - hi) * scale < margin
    # The attitude stays bounded; it is not within 2 deg of ATT on this log, which starts in
    # flight on a board whose clock runs 7.7 % off GPS time and loses GNSS for most of a minute.
    d = _att_diff(log, traj)
    print("glitch log roll/pitch vs ATT", d)
    assert d["roll"] < 20.0 and d["pitch"] < 20.0
    # The board's clock runs 7.7 % slow: every series, the barometer included, is solved on GPS
    # time (the barometer left on the log clock was 10 s late here: 17.5 m RMS).
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        b = read_log(log).baros[0]
    sel = (traj["time_s"] >= b.t[0]) & (traj["time_s"] <= b.t[-1])
    dh = traj["alt_m"][sel] - np.interp(traj["time_s"][sel], b.t, b.alt_m)
    rms = float(np.sqrt(np.mean((dh - np.median(dh)) ** 2)))
    print("glitch log altitude vs barometer RMS", round(rms, 2))
    assert rms < 5.0
    notes = summary["notes"]
    assert sum("% slow" in n for n in notes) == 1  # one clock statement: the reader's
    assert sum("solved on GPS time" in n for n in notes) == 1
    seg = summary["segments"][0]  # on the log clock, inside the log
    assert traj["time_s"][0] - 0.1 <= seg["start_s"] < seg["end_s"] <= traj["time_s"][-1] + 0.1
    sp = summary["speed"]
    flagged = any(n.startswith("the solution moves faster than a copter") for n in notes)
    assert flagged == (sp["horizontal_max_mps"] > sp["limit_mps"])
    # Not the 15 m/s of the target: a regression bound on what is reached (22.4 m/s, 28.0
    # before the fixes that jump were rejected; the top speed 29.6 m/s, 47.3 before). The
    # onboard EKF1, fed by the same receiver, says p95 31 m/s; the IMU and barometer alone
    # allow 15-25 m/s of horizontal speed change over 10-20 s of this stretch. The figure is
    # sensitive to which fixes are rejected: with the jump test at 1.5-3 m instead of the
    # step test's 1 m it is 25.6-36.9 m/s.
    print("glitch log horizontal speed p95", sp["horizontal_p95_mps"])
    assert sp["horizontal_p95_mps"] < 23.0
    assert summary["gnss"]["position_jumped"] >= 300


OTHER = corpus.names("px4", (".ulg",)) + corpus.names("rosbag1", (".bag",))


@pytest.mark.parametrize("name", OTHER, ids=[Path(n).name for n in OTHER])
def test_px4_and_ros_logs_give_a_trajectory_or_one_line_reason(name, tmp_path, real_log):
    log = real_log(name)
    try:
        summary, traj = _run(log, tmp_path)
    except SinsnavError as err:
        msg = str(err)
        assert "\n" not in msg and str(log) in msg
        # the logs without GNSS, and the decimated one whose IMU covers 6 s
        assert "no GNSS" in msg or "nothing to process" in msg, msg
        assert "noGPS" in log.name or "decimated" in log.name, msg
        assert list(tmp_path.glob("*.csv")) == []
        return
    assert "noGPS" not in log.name
    assert summary["epochs"]["used"] > 50
    for c in ("lat_deg", "lon_deg", "alt_m", "roll_deg", "sd_yaw_deg"):
        assert np.isfinite(traj[c]).all(), c
    print(log.name, "velocity fixes refused", summary["gnss"]["velocity_refused"])
    assert summary["gnss"]["velocity_refused"] == 0  # (the ROS bag has no GNSS velocity)
    assert summary["gnss"]["position_jumped"] == 0


def test_px4_ascend_hover_roll_pitch_agree_with_vehicle_attitude(tmp_path, real_log):
    log = real_log("px4/cubeorange_px4v1.15_hover_rtk_ascend.ulg")
    _, traj = _run(log, tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = read_log(log).attitude_ref[0]
    assert ref.name == "vehicle_attitude"
    for k in ("roll", "pitch", "yaw"):
        r = np.degrees(
            np.interp(traj["time_s"], ref.t, np.unwrap(np.radians(getattr(ref, k + "_deg"))))
        )
        d = float(np.median(np.abs((traj[k + "_deg"] - r + 180) % 360 - 180)))
        print("ascend", k, round(d, 2))
        # yaw too: the start heading is corrected by the onboard estimator's later reset
        assert d < (2.0 if k != "yaw" else 5.0), (k, d)


def test_readers_state_board_trim_and_untrusted_headings(real_log):
    ap_log = real_log(AP + "erle_pxf_copter33dev_2014-11-06_Loiter_RTL.bin")
    ros_log = real_log("rosbag1/robot_localization_test1_husky_imu_fix_odom.bag")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ap = read_log(ap_log)
        ros = read_log(ros_log)
    # AHRS_TRIM_Y = -0.0287 rad: the vehicle is the board pitched up by 1.64 deg
    _roll, pitch, yaw = ap.imu_to_vehicle_rpy_deg
    assert abs(pitch - np.degrees(0.0287)) < 0.01 and yaw == 0.0
    assert all(r.heading_valid for r in ap.attitude_ref)
    assert [r.heading_valid for r in ros.attitude_ref] == [False]
