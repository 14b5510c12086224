"""``sinsnav simulate`` from the command line."""

from __future__ import annotations

import numpy as np
from click.testing import CliRunner

from sinsnav.cli.main import main
from sinsnav.sim import simulate_flight

QUICK = ["--duration", "115", "--imu-rate", "100", "--set", "ground_s=5", "--set", "altitude_m=5"]


def test_simulate_writes_three_files(tmp_path):
    out = tmp_path / "f.bin"
    r = CliRunner().invoke(
        main,
        [
            "simulate",
            str(out),
            "--scenario",
            "short",
            "--seed",
            "3",
            "--no-mag",
            "--truth-rate",
            "10",
            *QUICK,
        ],
    )
    assert r.exit_code == 0, r.output
    assert out.exists() and (tmp_path / "f.truth.csv").exists() and (tmp_path / "f.toml").exists()
    assert "wrote" in r.stderr
    # the same flight as the API gives
    res = simulate_flight(
        "short", 3, duration_s=115, imu_rate_hz=100, ground_s=5, altitude_m=5, mag=False
    )
    from sinsnav.sim.output import log_bytes

    assert out.read_bytes() == log_bytes(res)
    q = CliRunner().invoke(main, ["simulate", str(tmp_path / "g.bin"), "-s", "short", "-q", *QUICK])
    assert q.exit_code == 0 and q.stderr == "" and q.stdout == ""


def test_list_and_help():
    r = CliRunner().invoke(main, ["simulate", "--list"])
    assert r.exit_code == 0
    for name in ("paper", "paper-temp", "mems", "gnss-correlated", "short", "bench-1h", "survey"):
        assert name in r.stdout
    h = CliRunner().invoke(main, ["simulate", "--help"])
    assert h.exit_code == 0 and "--truth-rate" in h.stdout and "--set" in h.stdout


def _one_line_error(args, code, text):
    r = CliRunner().invoke(main, ["simulate", *args])
    assert r.exit_code == code, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sinsnav: error:"), r.stderr
    assert text in lines[0]
    assert "Traceback" not in r.output


def test_errors_are_one_line(tmp_path):
    """Every bad option value, argument or scenario parameter is a usage error (exit 2),
    found before any simulation work, and nothing is written."""
    out = str(tmp_path / "x.bin")
    _one_line_error([out, "--scenario", "nope"], 2, "unknown scenario 'nope'")
    _one_line_error([out, "--seed", "abc"], 2, "'abc' is not a valid integer")
    _one_line_error([out, "--seed", "-1"], 2, "--seed")
    _one_line_error([out, "-s", "short", "--duration", "30"], 2, "too short")
    _one_line_error(
        [out, "-s", "short", "--set", "gyro_arw=1"], 2, "unknown scenario parameter 'gyro_arw'"
    )
    _one_line_error([out, "-s", "short", "--set", "oops"], 2, "KEY=VALUE")
    _one_line_error([out, "-s", "short", "--truth-rate", "-5"], 2, "--truth-rate")
    _one_line_error([out, "-s", "short", "--imu-rate", "300"], 2, "microseconds")
    _one_line_error([str(tmp_path / "no" / "x.bin"), "-s", "short"], 2, "the folder does not exist")
    _one_line_error([], 2, "missing argument OUT")
    _one_line_error([out, "--bogus"], 2, "No such option")
    assert not list(tmp_path.iterdir())


def test_set_takes_toml_values(tmp_path):
    out = tmp_path / "o.bin"
    r = CliRunner().invoke(
        main,
        [
            "simulate",
            str(out),
            "-s",
            "short",
            *QUICK,
            "--set",
            "lever_arm_m=[0.3, 0, -0.2]",
            "--set",
            "outages=[[60, 5]]",
            "--set",
            "temp_ratio=4",
        ],
    )
    assert r.exit_code == 0, r.output
    import tomllib

    t = tomllib.loads((tmp_path / "o.toml").read_text())
    assert t["gnss"]["lever_arm_m"] == [0.3, 0.0, -0.2]
    assert t["truth"]["outages"] == [[60.0, 5.0]]
    assert np.isclose(t["truth"]["temp_ratio"], 4.0)
