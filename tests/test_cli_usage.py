"""Usage errors of every command: found while the command line is parsed, before any log is
read (exit status 2, one line on stderr naming the option and the value, nothing written);
the wording of the help; the progress line of ``process``."""

from __future__ import annotations

import io
import os
import pty
import re
import select
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
from click.testing import CliRunner

import sinsnav.cli.options as options
import sinsnav.pipeline
import sinsnav.readers
from sinsnav.cli.common import StageProgress
from sinsnav.cli.main import main

ROOT = Path(__file__).resolve().parents[1]
SHORT = ROOT / "sample_logs" / "short.bin"
SINSNAV = shutil.which("sinsnav") or str(Path(sys.executable).parent / "sinsnav")


@pytest.fixture
def no_reading(monkeypatch):
    """Any attempt to read a log fails the test: the checks must come first."""

    def refuse(*args, **kwargs):
        raise AssertionError(f"a log was read: {args}")

    monkeypatch.setattr(sinsnav.readers, "read_log", refuse)
    monkeypatch.setattr(sinsnav.pipeline, "process_file", refuse)


def usage_error(args: list[str], *needles: str, cwd: Path) -> str:
    """Run the command in ``cwd``; assert a one-line usage error holding ``needles``; return
    the line."""
    before = sorted(p.relative_to(cwd) for p in cwd.rglob("*"))
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 2, (args, r.output)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sinsnav: error: "), (args, r.stderr)
    assert r.stdout == "" and "Traceback" not in r.output
    for n in needles:
        assert n in lines[0], (args, lines[0])
    assert sorted(p.relative_to(cwd) for p in cwd.rglob("*")) == before, "something written"
    return lines[0]


@pytest.fixture
def here(tmp_path):
    (tmp_path / "afile").write_text("x")
    (tmp_path / "unknown.toml").write_text("[imu]\ngyro_arw = 0.1\n")
    (tmp_path / "broken.toml").write_text("[imu\n")
    (tmp_path / "badvalue.toml").write_text("[imu]\ngyro_bias_tau_s = -5.0\n")
    return tmp_path


def test_process_output_is_checked_before_the_log(here, no_reading):
    f = str(here / "afile")
    # the log does not even exist: the error is about -o, not about the log
    line = usage_error(
        ["process", str(here / "missing.bin"), "-o", f],
        "'-o' / '--output'",
        "is a file, not a folder",
        f,
        cwd=here,
    )
    assert "missing.bin" not in line
    usage_error(["process", str(SHORT), "-o", f + "/sub"], "'-o'", "is a file", cwd=here)
    usage_error(["process", str(SHORT)], "Missing option '-o'", cwd=here)


def test_unwritable_output_folder(here, no_reading, monkeypatch):
    ro = here / "ro"
    ro.mkdir()
    real = os.access
    monkeypatch.setattr(
        options.os,
        "access",  # a folder nobody may write into, even root
        lambda p, mode: False if Path(p) == ro and mode & os.W_OK else real(p, mode),
    )
    usage_error(
        ["process", str(SHORT), "-o", str(ro)], "'-o'", "permission denied", str(ro), cwd=here
    )
    usage_error(["process", str(SHORT), "-o", str(ro / "new")], "'-o'", "not writable", cwd=here)
    usage_error(["report", str(SHORT), "-o", str(ro)], "'-o'", "permission denied", cwd=here)


@pytest.mark.parametrize(
    "cfg, needle",
    [
        ("unknown.toml", "unknown key [imu] gyro_arw"),
        ("broken.toml", "not valid TOML"),
        ("badvalue.toml", "gyro_bias_tau_s must be positive, got -5.0"),
        ("none.toml", "no such config file"),
    ],
)
def test_config_is_checked_before_the_log(here, no_reading, cfg, needle):
    usage_error(
        ["process", str(SHORT), "-o", str(here / "out"), "--config", str(here / cfg)],
        "'--config'",
        cfg,
        needle,
        cwd=here,
    )


def test_imu_must_be_an_instance_number(here, no_reading):
    usage_error(
        ["process", str(SHORT), "-o", str(here / "out"), "--imu", "-1"], "'--imu'", "-1", cwd=here
    )
    usage_error(
        ["process", str(SHORT), "-o", str(here / "out"), "--imu", "one"],
        "'--imu'",
        "'one'",
        cwd=here,
    )


def test_imu_not_in_the_log_says_how_many_it_has(tmp_path):
    r = CliRunner().invoke(main, ["process", str(SHORT), "-o", str(tmp_path / "o"), "--imu", "7"])
    assert r.exit_code == 1
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert "no IMU instance 7: the log has 1 IMU (instance 0)" in lines[0]
    assert not list((tmp_path / "o").glob("*.csv"))


@pytest.mark.parametrize(
    "args, needles",
    [
        (["process", "{log}", "-o", "{out}", "--rate", "-3"], ["'--rate'", "-3"]),
        (["process", "{log}", "-o", "{out}", "--preset", "nope"], ["'--preset'", "'nope'"]),
        (["process", "{log}", "-o", "{out}", "--reader", "nope"], ["'--reader'", "'nope'"]),
        (["process", "{log}", "-o", "{out}", "-j", "0"], ["'-j' / '--jobs'", "0"]),
        (["process", "{log}", "-o", "{out}", "--vehicle", "boat"], ["'--vehicle'", "'boat'"]),
        (["process", "{log}", "-o", "{out}", "--nn", "{file}"], ["'--nn'", "afile"]),
        (["process", "{log}", "-o", "{out}", "--images", "{here}/none"], ["'--images'"]),
        (["process", "{log}", "-o", "{out}", "-j", "2", "--dask", "tcp://x:1"], ["-j or --dask"]),
        (["info", "{log}", "--reader", "nope"], ["'--reader'"]),
        (["report", "{log}"], ["is a log: give -o DIR"]),
        (["report", "{log}", "-o", "{file}"], ["'-o'", "is a file"]),
        (["train-nn", "x.csv", "-o", "{here}"], ["'-o'", "is a folder"]),
        (["train-nn", "x.csv", "-o", "{here}/no/m.json"], ["'-o'", "does not exist"]),
        (
            ["train-nn", "x.csv", "-o", "{here}/m.json", "--config", "{here}/unknown.toml"],
            ["'--config'", "gyro_arw"],
        ),
        (["simulate", "{file}/x.bin"], ["'[OUT]'", "does not exist"]),
        (["simulate", "{here}/x.bin", "--duration", "-1"], ["'--duration'"]),
        (["observability", "--tau-a", "0"], ["'--tau-a'", "0"]),
        (["observability", "--window", "-30"], ["'--window'", "-30"]),
        (["observability", "--tol", "2"], ["'--tol'", "2"]),
        (["process", "{log}", "-o", "{out}", "--bogus"], ["No such option '--bogus'"]),
        (["bogus"], ["No such command 'bogus'"]),
    ],
)
def test_every_command_checks_its_options_first(here, no_reading, args, needles):
    sub = {
        "log": str(SHORT),
        "out": str(here / "out"),
        "file": str(here / "afile"),
        "here": str(here),
    }
    usage_error([a.format(**sub) for a in args], *needles, cwd=here)


def test_a_bad_output_with_a_large_log_returns_at_once(tmp_path):
    """Through the installed command: no reading, so a large log costs nothing."""
    big = tmp_path / "big.bin"
    with big.open("wb") as fh:  # 2 GB, sparse: reading it would take minutes
        fh.truncate(2 << 30)
    (tmp_path / "afile").write_text("x")
    r = subprocess.run(
        [SINSNAV, "process", str(big), "-o", str(tmp_path / "afile")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "'-o' / '--output'" in lines[0] and "big.bin" not in lines[0]


def test_help_texts():
    r = CliRunner().invoke(main, ["--help"])
    assert r.exit_code == 0
    assert "as they land" not in r.output
    for fmt in ("DataFlash", "ULog", "ROS 1", "ROS 2", "MCAP"):
        assert fmt in r.output
    line = next(x for x in r.output.splitlines() if x.strip().startswith("train-nn"))
    assert not line.rstrip().endswith(("eq.", "...")), line
    for cmd in ("info", "process", "simulate", "observability", "report", "train-nn"):
        h = CliRunner().invoke(main, [cmd, "--help"])
        assert h.exit_code == 0 and "issue" not in h.output.lower(), cmd


def test_model_file_is_an_ordinary_file(tmp_path):
    from sinsnav.nn.model import load_model

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = load_model("paper-table1")
    umask = os.umask(0o022)
    try:
        model.save(tmp_path / "m.json")
        (tmp_path / "other.csv").write_text("x")
    finally:
        os.umask(umask)
    assert (tmp_path / "m.json").stat().st_mode & 0o777 == 0o644
    assert (tmp_path / "other.csv").stat().st_mode & 0o777 == 0o644


# ---- the progress line --------------------------------------------------------------------


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_covers_every_stage_with_elapsed_and_eta():
    now = [0.0]
    out = _Tty()
    p = StageProgress("x.bin", True, file=out, clock=lambda: now[0])
    seen = []
    for stage, frac in [
        ("read", 0.0),
        ("read", 1.0),
        ("learn", 0.5),
        ("forward", 0.3),
        ("smooth", 0.3),
        ("forward", 1.0),
        ("smooth", 1.0),
        ("compose", 0.0),
        ("write", 0.0),
        ("write", 1.0),
    ]:
        now[0] += 1.0
        p(stage, frac)
        seen.append(p.fraction())
    assert seen == sorted(seen) and seen[-1] == pytest.approx(1.0)  # never goes back
    skipped = StageProgress("y.bin", False)
    skipped("read", 1.0)
    skipped("forward", 0.0)  # a log whose IMU noise is not learned: no "learn" stage
    assert skipped.fraction() == pytest.approx(0.24 + 0.05)
    text = out.getvalue()
    for stage in ("read", "learn", "forward", "smooth", "compose", "write"):
        assert f"x.bin {stage}" in text
    assert "0:10 elapsed, ETA 0:00" in text and "ETA --:--" in text  # no estimate at first
    p.clear()
    assert out.getvalue().endswith("\r\x1b[K")
    quiet = _Tty()
    StageProgress("x.bin", False, file=quiet)("read", 1.0)  # --quiet
    assert quiet.getvalue() == ""
    pipe = io.StringIO()  # not a terminal
    StageProgress("x.bin", True, file=pipe)("read", 1.0)
    assert pipe.getvalue() == ""


def _run_on_a_terminal(args: list[str], cwd: Path) -> tuple[int, str]:
    """Run the command with stderr on a pseudo-terminal; what it wrote there."""
    master, slave = pty.openpty()
    proc = subprocess.Popen([SINSNAV, *args], stdout=subprocess.DEVNULL, stderr=slave, cwd=cwd)
    os.close(slave)
    chunks = []
    while True:
        ready, _, _ = select.select([master], [], [], 120)
        if not ready:
            proc.kill()
            break
        try:
            data = os.read(master, 65536)
        except OSError:  # the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    return proc.wait(timeout=60), b"".join(chunks).decode(errors="replace")


def test_progress_line_on_a_terminal_is_cleared_before_the_final_line(tmp_path):
    code, text = _run_on_a_terminal(
        ["process", str(SHORT), "-o", str(tmp_path), "--force"], tmp_path
    )
    assert code == 0, text
    assert re.search(r"short\.bin forward +\[#*\.*\] +\d+% \d+:\d\d elapsed, ETA ", text), text
    assert "short.bin write" in text
    # the bar is erased (carriage return, erase line) right before the log's own line, which
    # then stands alone as the last line
    m = re.search(r"\r\x1b\[K([^\r\n\x1b]*short\.bin): ok, [^\r\n\x1b]*\r?\n$", text)
    assert m, repr(text[-400:])
    q_code, q_text = _run_on_a_terminal(
        ["process", str(SHORT), "-o", str(tmp_path), "--force", "-q"], tmp_path
    )
    assert q_code == 0 and q_text == "", repr(q_text)


def test_the_learn_imu_flag_defaults_to_the_library_default():
    from sinsnav.cli.process import command
    from sinsnav.options import DEFAULT_OPTIONS

    flag = next(p for p in command.params if p.name == "learn_imu")
    assert flag.default is DEFAULT_OPTIONS.learn_imu


def test_learn_imu_option_is_recorded_and_a_rerun_is_up_to_date(tmp_path):
    """The IMU noise is learned by default (the summary's imu_noise_scale; the option, being
    the default, is not in its options); `--no-learn-imu` keeps the preset's, is recorded,
    and the same command again finds the outputs up to date."""
    import json

    run = CliRunner().invoke
    res = run(main, ["process", str(SHORT), "-o", str(tmp_path), "-q"])
    assert res.exit_code == 0, res.output
    s = json.loads((tmp_path / "short.summary.json").read_text())
    assert "learn_imu" not in s["options"]
    assert set(s["imu_noise_scale"]) >= {"gyro_scale", "accel_scale", "scales_tried"}
    same = run(main, ["process", str(SHORT), "-o", str(tmp_path), "--learn-imu"])
    assert same.exit_code == 0 and "up to date" in same.output + (same.stderr or ""), same.output
    # the option changes what the outputs are made with: without it they are out of date
    plain = run(main, ["process", str(SHORT), "-o", str(tmp_path), "--no-learn-imu", "-q"])
    assert plain.exit_code == 0
    s0 = json.loads((tmp_path / "short.summary.json").read_text())
    assert s0["options"]["learn_imu"] is False and "imu_noise_scale" not in s0
    again = run(main, ["process", str(SHORT), "-o", str(tmp_path), "--no-learn-imu"])
    assert again.exit_code == 0 and "up to date" in again.output + (again.stderr or ""), (
        again.output
    )
