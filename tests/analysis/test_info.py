"""``sinsnav info`` on every real ArduPilot log, with each file's facts pinned (as found on
inspection; see the corpus, tests/data/corpus.txt), through the command line."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import corpus
import numpy as np
import pytest
from click.testing import CliRunner

from sinsnav.analysis.info import format_info, log_info
from sinsnav.cli.main import main
from sinsnav.readers import dataflash as df

ARDU = "ardupilot/"  # the corpus's ArduPilot logs


@dataclass(frozen=True)
class Facts:
    """What inspection found in a log. imus: (name, instance, samples, median rate Hz,
    temperature logged); temps: (min, max) degC per IMU or None; gnss: (records, median rate
    on the log clock, fix type counts); gaps: (series, duration s); lever: IMU -> antenna
    (None where the log has no antenna position); delay: resolved GNSS delay s; clock: GPS
    seconds per log second (None: log too short)."""

    firmware: str
    duration: float
    truncated: bool
    imus: list
    temps: list
    gnss: tuple
    gaps: list
    attitude: list
    position: list
    lever: list | None
    delay: float
    clock: float | None


FACTS: dict[str, Facts] = {
    "SITL_copter470dev_uavsysid_00000001.BIN": Facts(
        firmware="ArduCopter V4.7.0-dev",
        duration=39.1,
        truncated=False,
        imus=[("IMU[0]", 0, 913, 25.0, True), ("IMU[1]", 1, 913, 25.0, True)],
        temps=[(25.59, 27.96), (25.59, 27.96)],
        gnss=(182, 5.0, {"6": 182}),
        gaps=[("IMU[0]", 2.6), ("IMU[1]", 2.6), ("GPS[0]", 2.82)],
        attitude=["ATT", "AHR2", "XKF1"],
        position=["POS", "AHR2"],
        lever=[0.0, 0.0, 0.0],
        delay=0.22,
        clock=1.0,
    ),
    "copter462_pixhawk4_truncated80k.bin": Facts(
        firmware="ArduCopter V4.6.2",
        duration=0.41,
        truncated=True,
        imus=[("IMU[0]", 0, 10, 24.6, True), ("IMU[1]", 1, 10, 24.6, True)],
        temps=[(37.3, 37.31), (28.5, 28.5)],
        gnss=(2, 4.86, {"3": 2}),
        gaps=[],
        attitude=["ATT", "AHR2", "XKF1"],
        position=["POS", "AHR2"],
        lever=[0.0, 0.0, 0.0],
        delay=0.12,
        clock=None,
    ),
    "discuss_copter344rc1_pixhawk_log0036.bin": Facts(
        firmware="APM:Copter V3.4.4-rc1",
        duration=150.7,
        truncated=False,
        imus=[("IMU", 0, 3755, 25.0, True), ("IMU2", 1, 3755, 25.0, True)],
        temps=[(28.31, 35.58), (27.75, 33.75)],
        gnss=(753, 4.98, {"4": 753}),
        gaps=[],
        attitude=["ATT", "AHR2", "NKF1"],
        position=["POS", "AHR2"],
        lever=None,
        delay=0.22,
        clock=1.0,
    ),
    "erle_pxf_copter33dev_2014-11-06_Loiter_RTL.bin": Facts(
        firmware="ArduCopter V3.3-dev",
        duration=257.9,
        truncated=False,
        imus=[("IMU", 0, 11775, 50.0, False)],
        temps=[None],
        gnss=(992, 5.56, {"0": 1, "1": 1, "3": 990}),
        gaps=[
            ("IMU", 22.25),
            ("GPS", 0.92),
            ("GPS", 22.4),
            ("GPS", 0.92),
            ("GPS", 1.22),
            ("GPS", 5.18),
            ("GPS", 0.94),
        ],
        attitude=["ATT", "AHR2", "EKF1"],
        position=["AHR2"],
        lever=None,
        delay=0.22,
        clock=1.083,
    ),
    "erle_pxf_copter33dev_2014-11-26_181_gpsglitch.BIN": Facts(
        firmware="ArduCopter V3.3-dev",
        duration=124.5,
        truncated=True,
        imus=[("IMU", 0, 6223, 50.0, False)],
        temps=[None],
        gnss=(675, 5.56, {"3": 675}),
        gaps=[],
        attitude=["ATT", "AHR2", "EKF1"],
        position=["AHR2"],
        lever=None,
        delay=0.22,
        clock=1.083,
    ),
    "erle_pxf_copter33dev_2014-12-22_37_dualIMU.BIN": Facts(
        firmware="ArduCopter V3.3-dev",
        duration=180.4,
        truncated=False,
        imus=[("IMU", 0, 4415, 50.0, False), ("IMU2", 1, 4415, 50.0, False)],
        temps=[None, None],
        gnss=(444, 5.0, {"3": 444}),
        gaps=[
            ("IMU", 59.24),
            ("IMU", 32.95),
            ("IMU2", 59.24),
            ("IMU2", 32.95),
            ("GPS", 59.23),
            ("GPS", 33.19),
        ],
        attitude=["ATT", "AHR2", "EKF1"],
        position=["AHR2"],
        lever=None,
        delay=0.22,
        clock=1.0,
    ),
}


def run_info(*args: str):
    return CliRunner().invoke(main, ["info", *args])


def test_every_real_log_is_pinned() -> None:
    have = {Path(n).name for n in corpus.names("ardupilot", (".bin",))}
    assert have == set(FACTS), "a log was added to or removed from the corpus: pin its facts here"


@pytest.mark.parametrize("name", sorted(FACTS))
def test_info_json_facts(name: str, real_log) -> None:
    f = FACTS[name]
    r = run_info(str(real_log(ARDU + name)), "--json")
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert d["format"] == "ardupilot-dataflash"
    assert d["firmware"] == f.firmware and d["vehicle_type"] == "copter"
    assert d["duration_s"] == pytest.approx(f.duration, abs=0.06)
    assert d["truncated"] is f.truncated
    got = [
        (m["name"], m["instance"], m["samples"], m["rate_hz"], m["temperature_c"] is not None)
        for m in d["imus"]
    ]
    assert [g[:3] for g in got] == [e[:3] for e in f.imus]
    for g, e in zip(got, f.imus, strict=True):
        assert g[3] == pytest.approx(e[3], abs=0.05) and g[4] is e[4]
    for m, t in zip(d["imus"], f.temps, strict=True):
        if t is None:
            assert m["temperature_c"] is None
        else:
            assert m["temperature_c"]["min"] == pytest.approx(t[0], abs=0.01)
            assert m["temperature_c"]["max"] == pytest.approx(t[1], abs=0.01)
    n, rate, fixes = f.gnss
    g = d["gnss"][0]
    assert len(d["gnss"]) == 1
    assert g["samples"] == n and g["fix_types"] == fixes
    assert g["rate_hz"] == pytest.approx(rate, abs=0.01)
    gaps = [(x["series"], x["duration_s"]) for x in d["gaps"]]
    assert [x[0] for x in gaps] == [x[0] for x in f.gaps]
    np.testing.assert_allclose([x[1] for x in gaps], [x[1] for x in f.gaps], atol=0.01)
    ob = d["onboard_estimate"]
    assert ob["present"] and ob["attitude"] == f.attitude and ob["position"] == f.position
    nav = d["nav_params"]
    assert nav["lever_arm_m"] == f.lever
    assert nav["delay_s"] == pytest.approx(f.delay)
    if f.clock is None:
        assert d["clock_rate_vs_gps"] is None
    else:
        assert d["clock_rate_vs_gps"] == pytest.approx(f.clock, abs=1e-3)
    assert d["camera_events"] == 0


def test_info_text_is_readable_and_clear_about_truncation(real_log) -> None:
    r = run_info(str(real_log(ARDU + "copter462_pixhawk4_truncated80k.bin")))
    assert r.exit_code == 0
    out = r.stdout
    assert out.splitlines()[1].startswith("TRUNCATED") and "byte 81918" in out
    assert "IMU[0] (instance 0): 10 samples" in out and "temperature 37.3 degC" in out
    assert "GNSS delay 0.12 s" in out and "u-blox M8" in out
    r = run_info(str(real_log(ARDU + "erle_pxf_copter33dev_2014-12-22_37_dualIMU.BIN")))
    out = r.stdout
    assert "TRUNCATED" not in out and "temperature not logged" in out
    assert "IMU: 59.24 s without samples" in out
    assert "Onboard   attitude: ATT, AHR2, EKF1; position: AHR2" in out
    r = run_info(str(real_log(ARDU + "erle_pxf_copter33dev_2014-11-06_Loiter_RTL.bin")))
    assert "INCONSISTENT with GPS time" in r.stdout and "slow against GPS time" in r.stdout


def test_installed_command_on_the_truncated_log(real_log) -> None:
    exe = Path(sys.executable).with_name("sinsnav")
    log = real_log(ARDU + "copter462_pixhawk4_truncated80k.bin")
    p = subprocess.run(
        [str(exe), "info", str(log)], capture_output=True, text=True, timeout=120, check=False
    )
    assert p.returncode == 0, p.stderr
    assert "TRUNCATED" in p.stdout and "Traceback" not in p.stderr
    p = subprocess.run(
        [str(exe), "info", "--json", str(log)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert p.returncode == 0 and json.loads(p.stdout)["truncated"] is True
    assert "sinsnav: warning:" in p.stderr and "81918" in p.stderr
    assert "Traceback" not in p.stderr


def test_user_mistakes_are_one_line_errors(tmp_path: Path) -> None:
    for path, msg in (
        (tmp_path / "missing.bin", "no such file"),
        (tmp_path / "empty.bin", "empty"),
        (tmp_path / "text.bin", "not an ArduPilot DataFlash log"),
    ):
        if path.name == "empty.bin":
            path.write_bytes(b"")
        elif path.name == "text.bin":
            path.write_text("hello\n" * 50)
        r = run_info(str(path))
        assert r.exit_code == 1
        assert r.stderr.startswith("sinsnav: error: ") and str(path) in r.stderr
        assert msg in r.stderr and len(r.stderr.strip().splitlines()) == 1
        assert "Traceback" not in r.output


def test_log_without_imu(tmp_path: Path, real_log) -> None:
    """A log without IMU records is still summarised."""
    src = real_log(ARDU + "discuss_copter344rc1_pixhawk_log0036.bin")
    buf = np.fromfile(src, np.uint8)
    log = df.index_log(src)
    keep = np.ones(buf.size, bool)
    for name in ("IMU", "IMU2"):
        ln = log.formats[name].length
        for o in log.offsets(name).tolist():
            keep[o : o + ln] = False
    p = tmp_path / "no_imu.bin"
    buf[keep].tofile(p)
    r = run_info(str(p))
    assert r.exit_code == 0, r.output
    assert "IMU       none logged" in r.stdout
    d = json.loads(run_info(str(p), "--json").stdout)
    assert d["imus"] == [] and d["gnss"][0]["samples"] == 753


def test_log_info_library_api(real_log) -> None:
    s = df.read(real_log(ARDU + "discuss_copter344rc1_pixhawk_log0036.bin"))
    d = log_info(s)
    json.dumps(d)  # JSON-ready: no numpy types, no NaN
    assert d["gnss"][0]["sats"] == {"min": 15, "max": 17}
    assert d["gnss"][0]["h_acc_m"]["min"] == pytest.approx(0.46)
    text = format_info(d)
    assert "APM:Copter V3.4.4-rc1" in text and "satellites 15 to 17" in text
