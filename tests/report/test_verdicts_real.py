"""Issue 12, done-when: the report's verdict on real logs tells good runs from bad. PASS or
WARN for the healthy flights (a real copter flight, the PX4 hover without magnetometer
aiding, the two SITL logs with perfect fixes), FAIL for the GNSS-glitch log, and every fail
names its reason."""

import warnings

import pytest

from sinsnav.pipeline import process_file
from sinsnav.report.build import make_report

HEALTHY = [
    "ardupilot/discuss_copter344rc1_pixhawk_log0036.bin",
    "px4/cubeorange_px4v1.15_hover_rtk_ascend.ulg",
    "ardupilot/SITL_copter470dev_uavsysid_00000001.BIN",
    "px4/pyulog_SITL_px4_events_takeoff.ulg",
]
GLITCH = "ardupilot/erle_pxf_copter33dev_2014-11-26_181_gpsglitch.BIN"


def _report(log, tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        process_file(log, tmp_path)
    return make_report(tmp_path / log.stem, jobs=1)


@pytest.mark.parametrize("name", HEALTHY, ids=[n.rsplit("/", 1)[-1] for n in HEALTHY])
def test_healthy_flights_pass_or_warn(name, tmp_path, real_log):
    rep = _report(real_log(name), tmp_path)
    print(name, rep.overall, [(c.key, c.status) for c in rep.checks])
    assert rep.overall in ("pass", "warn"), [(c.key, c.reason) for c in rep.checks if c.reason]


def test_gnss_glitch_log_fails_and_says_why(tmp_path, real_log):
    rep = _report(real_log(GLITCH), tmp_path)
    fails = {c.key: c.reason for c in rep.checks if c.status == "fail"}
    print(fails)
    assert rep.overall == "fail" and all(fails.values())
    assert "rejected" in fails  # the receiver's glitches, refused by the gate
    assert "position" in fails["rejected"] and "rejected >" in fails["rejected"]
