"""User mistakes and bad input through the installed command: one line naming the file and
the problem, a non-zero exit, no traceback, no output file half-written."""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sinsnav.config import resolve
from sinsnav.errors import EstimationError
from sinsnav.nav.filter import ImuArrays, run_forward

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "sample_logs" / "short.bin"
SINSNAV = shutil.which("sinsnav") or str(Path(sys.executable).parent / "sinsnav")


def run(*args, cwd=None):
    return subprocess.run(
        [SINSNAV, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=300
    )


def one_line_error(r, *needles):
    assert r.returncode != 0
    err = r.stderr.strip().splitlines()
    assert "Traceback" not in r.stderr
    assert any(all(n in line for n in needles) for line in err), r.stderr


def test_missing_file(tmp_path):
    r = run("process", tmp_path / "nope.bin", "-o", tmp_path / "out")
    one_line_error(r, "nope.bin", "no such file")
    assert not list((tmp_path).glob("out/*.csv"))


def test_not_a_log(tmp_path):
    bad = tmp_path / "notes.bin"
    bad.write_text("this is not a flight log\n" * 100)
    r = run("process", bad, "-o", tmp_path / "out")
    one_line_error(r, "notes.bin")
    assert not list((tmp_path).glob("out/*.csv"))


def test_unknown_config_key(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[imu]\ngyro_arw = 0.1\n")
    r = run("process", SAMPLE, "-o", tmp_path / "out", "--config", cfg)
    one_line_error(r, "c.toml", "gyro_arw")
    assert not list((tmp_path).glob("out/*.csv"))


def test_bad_config_value(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[gnss]\nlever_arm_m = [0.1, 0.2]\n")
    r = run("process", SAMPLE, "-o", tmp_path / "out", "--config", cfg)
    one_line_error(r, "c.toml", "lever_arm_m")


def test_unknown_imu_instance(tmp_path):
    r = run("process", SAMPLE, "-o", tmp_path / "out", "--imu", "7")
    one_line_error(r, "short.bin", "IMU instance 7")


def test_bad_option_is_a_usage_error(tmp_path):
    r = run("process", SAMPLE, "-o", tmp_path / "out", "--rate", "-3")
    assert r.returncode == 2 and "Traceback" not in r.stderr


def test_nan_in_the_filter_names_the_time():
    n = 400
    t = np.arange(n) / 100.0
    gyro = np.zeros((n, 3))
    accel = np.tile([0.0, 0.0, -9.81], (n, 1))
    accel[200] = np.nan  # bypasses the stream's own validation on purpose
    imu = ImuArrays(t, gyro, accel, False)
    nav0 = np.array([0.8, 0.5, 100.0, 0, 0, 0, 1.0, 0, 0, 0])
    cfg = resolve(preset="mems")
    with pytest.raises(EstimationError, match=r"t=\d"):
        run_forward(
            imu,
            0,
            n - 1,
            nav0,
            np.eye(15) * 1e-4,
            np.zeros(3),
            np.zeros(3),
            cfg.imu,
            [],
            np.zeros(0),
        )
