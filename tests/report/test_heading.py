"""The report's heading provenance rows, from summaries shaped like those ``process`` writes
for a copter with a magnetometer and a ground robot with odometry."""

from sinsnav.report.heading import segment_rows, vehicle_row

SEG = {
    "start_s": 35.369,
    "end_s": 159.73,
    "tilt_from": "onboard estimate (ATT)",
    "heading_from": "onboard (ATT)",
    "heading_sd_deg": 5.0,
}


def test_air_vehicle_with_magnetometer():
    mag = {
        "use": True,
        "name": "MAG",
        "model": "WMM2010",
        "declination_deg": -0.99,
        "heading_sd_deg": 5.0,
        "samples": 1245,
        "norm_rejected": 156,
    }
    s = {
        "vehicle": {"type": "air", "type_from": "log vehicle type 'copter'", "mag": mag},
        "segments": [dict(SEG, heading_aided_by={"magnetometer": 82})],
    }
    key, text = vehicle_row(s)
    assert key == "vehicle"
    assert text.startswith("air (from log vehicle type 'copter')")
    assert "declination -0.99 deg" in text and "156 of 1245 samples refused" in text
    [(k, row)] = segment_rows(s)
    assert k == "segment 1 alignment"
    assert "35.4-159.7 s" in row and "heading from onboard (ATT) (sd 5 deg)" in row
    assert row.endswith("then observed by magnetometer (82 updates)")


def test_ground_vehicle_mount_odometry_and_gsf():
    veh = {
        "type": "ground",
        "type_from": "wheel odometry (/odom)",
        "mag": {"use": True, "reason": "no magnetometer"},
        "mount_rpy_deg": [-79.22, -87.64, -12.03],
        "mount_from": "estimated from the motion",
        "mount_coherence": 0.537,
        "odometry": "/odom",
    }
    gsf = {"models": 16, "converged": False, "min_sd_deg": 20.03}
    seg = dict(SEG, gsf=gsf, heading_aided_by={"motion (ground vehicle)": 790, "odometry": 395})
    s = {"vehicle": veh, "segments": [seg, dict(SEG, heading_aided_by={})]}
    _, text = vehicle_row(s)
    assert "-79.2 / -87.6 / -12.0 deg estimated from the motion (coherence 0.54)" in text
    assert "odometry /odom" in text and "magnetometer: not used (no magnetometer)" in text
    rows = segment_rows(s)
    assert [k for k, _ in rows] == ["segment 1 alignment", "segment 2 alignment"]
    assert (
        "Gaussian-sum yaw estimator (16 models) did not converge (best sd 20.0 deg)" in rows[0][1]
    )
    assert "odometry (395 updates)" in rows[0][1]
    assert "observed only by horizontal acceleration" in rows[1][1]


def test_untrusted_mount_and_old_summary():
    veh = {
        "type": "ground",
        "type_from": "motion",
        "mag": {"use": False},
        "mount": "not trusted (coherence 0.03 < 0.3): no vehicle constraints",
    }
    _, text = vehicle_row({"vehicle": veh})
    assert "IMU mount not trusted" in text and "magnetometer: off" in text
    assert vehicle_row({}) is None  # a summary from before the block: no row
