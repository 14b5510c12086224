"""Hostile and careless input (issue 14): every crafted file of :mod:`hostile` answered in
< 10 s and < 1 GB peak memory, under an address-space limit, with one line on stderr, a
non-zero exit, nothing written outside -o and no temporary file left; output names that stay
inside -o; two runs on one -o; a killed run never leaves outputs a re-run skips as up to date;
per-log timeouts; leftover temporary files cleaned."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import hostile
from expected import SIM_LOG_OUTPUTS

SHORT = hostile.SHORT
CONFIG = SHORT.with_suffix(".toml")
MEASURED: dict[str, tuple[float, float]] = {}


def _tree(folder: Path) -> set[str]:
    return {p.relative_to(folder).as_posix() for p in folder.rglob("*")}


@pytest.fixture(scope="module")
def corpus(tmp_path_factory) -> tuple[Path, dict[str, hostile.Case]]:
    d = tmp_path_factory.mktemp("hostile")
    return d, hostile.build(d / "in")


CASES = [
    "ros1_bz2_claims_2gib", "ros1_bz2_bomb", "ros1_bz2_lies", "ros1_lz4_lies",
    "mcap_zstd_bomb", "mcap_zstd_claims", "mcap_2m_tiny_messages", "mcap_message_limit",
    "ros2_message_mode_bomb", "ros2_file_mode_bomb", "ros2_mcap_message_mode_bomb",
    "ros2_yaml_alias_bomb", "db3_recursive_schema_view", "db3_topics_recursive_view",
    "db3_generated_column", "db3_work_limit", "fifo_log", "fifo_config", "dev_zero_config",
    "fifo_model", "fifo_metadata", "fifo_storage_file", "ulog_fanout",
    "dataflash_fmt_redefines_fmt", "dataflash_sparse_3gib", "gps_all_impossible",
    "model_20000_units", "model_tiny_in_scale",
]  # fmt: skip


def test_the_corpus_is_small_on_disk(corpus) -> None:
    d, cases = corpus
    assert set(cases) == set(CASES)
    for p in (d / "in").rglob("*"):
        if p.is_file() and not p.is_fifo():
            on_disk = p.stat().st_blocks * 512
            if p.name == "impossible.bin":  # a patched copy of sample_logs/short.bin
                continue
            assert on_disk < 2_100_000, p  # a few KB, the DataFlash walk case 2 MB


@pytest.mark.parametrize("name", CASES)
def test_crafted_file(corpus, name: str) -> None:
    d, cases = corpus
    case = cases[name]
    out = d / "out" / name
    before = _tree(d / "in")
    args = [a.replace("{out}", str(out)) for a in case.args]
    r = hostile.run_limited(hostile.sinsnav_argv(args), case.as_gb, case.env, timeout=60, cwd=d)
    MEASURED[name] = (r["wall_s"], r["peak_mb"])
    lines = r["stderr"].strip().splitlines()
    # a crafted --config or --nn file is a usage error, refused while the command line is
    # parsed (exit 2, before any log is read); a crafted log is refused by its reader (exit 1)
    usage = name in ("fifo_config", "dev_zero_config", "fifo_model") or name.startswith("model_")
    assert r["rc"] == (2 if usage else 1), r
    assert len(lines) == 1 and lines[0].startswith("sinsnav: error: "), lines
    assert case.expect in lines[0], lines[0]
    assert "Traceback" not in r["stderr"]
    assert r["wall_s"] < 10.0, r["wall_s"]
    assert r["peak_mb"] < 1024, r["peak_mb"]
    # nothing written beside the inputs or the output folder, no temporary file left
    assert _tree(d / "in") == before
    assert set(os.listdir(d)) <= {"in", "out"}
    assert not out.exists(), list(out.rglob("*"))  # not even an empty folder


def test_dataflash_fmt_redefining_fmt_reads_nothing_out_of_bounds(corpus, tmp_path) -> None:
    """With numba's bounds checks on (a fresh cache: the kernels recompiled with checks),
    the walk and every gather stay inside the buffer."""
    d, _ = corpus
    code = (
        "import sys\nfrom sinsnav.readers import dataflash as df\n"
        "from sinsnav.errors import LogReadError\n"
        "for p in sys.argv[1:]:\n"
        "    try:\n        df.read(p)\n        print('read')\n    except LogReadError as e:\n"
        "        print(e)\n"
    )
    crafted = tmp_path / "fmt_then_records.bin"
    # FMT redefining FMT as 5 bytes, then valid FMT records near the end of the file (the
    # old index gathered 86 bytes per FMT record past the buffer)
    data = hostile._fmt(0x80, 89, b"FMT", b"BBnNZ", b"Type,Length,Name,Format,Columns")
    data += hostile._fmt(0x80, 5, b"FMT", b"BB", b"Type,Length")
    data += hostile._fmt(0x81, 7, b"X", b"BBBB", b"a,b,c,d") * 3
    crafted.write_bytes(data[:-40])
    env = {**os.environ, "NUMBA_BOUNDSCHECK": "1", "NUMBA_CACHE_DIR": str(tmp_path / "nc")}
    p = subprocess.run(
        [sys.executable, "-c", code, str(d / "in" / "fmtfmt.bin"), str(crafted)],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
        check=False,
    )
    assert p.returncode == 0, p.stderr
    assert "IndexError" not in p.stderr and "Traceback" not in p.stderr
    lines = p.stdout.splitlines()
    assert len(lines) == 2 and "not an ArduPilot DataFlash log" in lines[0], p.stdout


def test_partly_impossible_gps_is_refused_per_sample_and_counted(tmp_path) -> None:
    log = hostile.dataflash_impossible_gps(tmp_path / "some.bin", every=10)
    out = tmp_path / "out"
    r = hostile.run_limited(
        hostile.sinsnav_argv(["process", str(log), "--config", str(CONFIG), "-o", str(out)]),
        1.5,
        timeout=120,
    )
    assert r["rc"] == 0, r["stderr"]
    assert "GPS[0]: 90 of 895 samples refused as impossible" in r["stderr"]
    summary = json.loads((out / "some.summary.json").read_text())
    assert summary["refused_samples"] == {"GPS[0]": 90}
    import numpy as np

    traj = np.genfromtxt(out / "some.trajectory.csv", delimiter=",", names=True)
    assert np.abs(traj["lat_deg"]).max() < 90 and traj["alt_m"].max() < 10_000


# ---- names ---------------------------------------------------------------------------------


def _process(
    *args: str, cwd: Path | None = None, timeout: float = 300
) -> subprocess.CompletedProcess:
    return subprocess.run(
        hostile.sinsnav_argv(["process", *args]),
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=timeout,
        check=False,
    )


def test_names_never_leave_the_output_folder(tmp_path) -> None:
    logs = tmp_path / "logs"
    logs.mkdir()
    shutil.copy(SHORT, logs / "..bin")
    (tmp_path / ".summary.json").write_text("keep")  # the old clean-up deleted this
    out = tmp_path / "o"
    p = _process(str(logs / "..bin"), "--config", str(CONFIG), "-o", str(out), "-q")
    assert p.returncode == 0, p.stderr
    assert (tmp_path / ".summary.json").read_text() == "keep"
    expected = {f"o/__.{k}" for k in SIM_LOG_OUTPUTS}
    assert _tree(tmp_path) == {"logs", "logs/..bin", ".summary.json", "o"} | expected


def test_mirrored_folder_that_is_a_symlink_out_is_refused(tmp_path) -> None:
    logs = tmp_path / "logs" / "drone1"
    logs.mkdir(parents=True)
    shutil.copy(SHORT, logs / "a.bin")
    out = tmp_path / "o"
    elsewhere = tmp_path / "elsewhere"
    out.mkdir()
    elsewhere.mkdir()
    (out / "drone1").symlink_to(elsewhere)
    p = _process(str(tmp_path / "logs"), "--config", str(CONFIG), "-o", str(out))
    assert p.returncode == 1
    assert "lies outside" in p.stderr and "Traceback" not in p.stderr
    assert list(elsewhere.iterdir()) == []


def test_control_characters_in_names_are_escaped(tmp_path) -> None:
    bad = tmp_path / "a\nb\x1b[31m.bin"
    bad.write_bytes(b"not a log at all")
    p = _process(str(bad), "-o", str(tmp_path / "o"))
    assert p.returncode == 1
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "a\\nb\\x1b[31m.bin" in lines[0] and "\x1b" not in p.stderr


def test_glob_with_dotdot_and_dot_inside_a_bag_folder(tmp_path) -> None:
    (tmp_path / "a" / "x").mkdir(parents=True)
    shutil.copy(SHORT, tmp_path / "y.bin")
    p = _process("a/*/../../*.bin", "--config", str(CONFIG), "-o", "o", "-q", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "o" / "y.summary.json").is_file()
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    p = _process(".", "-o", str(tmp_path / "o2"), cwd=bag)
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 1 and len(lines) == 1 and "Traceback" not in p.stderr, p.stderr
    assert "metadata.yaml lists no storage files" in lines[0]


# ---- one run per output prefix, resume by hashes, leftovers, timeouts ---------------------


def _wait_for(path: Path, timeout: float = 60.0) -> None:
    end = time.monotonic() + timeout
    while not path.exists():
        assert time.monotonic() < end, f"{path} never appeared"
        time.sleep(0.05)


def test_two_runs_on_one_prefix_and_a_kill_between(tmp_path) -> None:
    out = tmp_path / "o"
    argv = hostile.sinsnav_argv(["process", str(SHORT), "--config", str(CONFIG), "-o", str(out)])
    first = subprocess.Popen(argv, stderr=subprocess.PIPE, text=True)
    _wait_for(out / ".short.lock")
    second = subprocess.run(argv, capture_output=True, text=True, timeout=120, check=False)
    assert second.returncode == 1 and "busy: another sinsnav run" in second.stderr
    assert first.wait(120) == 0
    assert not (out / ".short.lock").exists()
    # a kill in the middle of a rewrite at another rate: the re-run must not skip
    argv5 = [*argv, "--rate", "5"]
    third = subprocess.Popen(argv5, stderr=subprocess.DEVNULL)
    _wait_for(out / ".short.lock")
    time.sleep(0.2)  # inside the run (a warm run of this log takes about a second)
    third.send_signal(signal.SIGKILL)
    assert third.wait() == -signal.SIGKILL, "the run ended before the kill: nothing was tested"
    again = subprocess.run(argv5, capture_output=True, text=True, timeout=120, check=False)
    assert again.returncode == 0 and "ok," in again.stderr, again.stderr
    assert "skipped" not in again.stderr  # the stale lock was taken over and the log redone
    summary = json.loads((out / "short.summary.json").read_text())
    assert summary["output_rate_hz"] == 5
    assert not [f for f in os.listdir(out) if f.startswith(".")]


def test_resume_compares_output_hashes(tmp_path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    base = ["--config", str(CONFIG), "-q"]
    assert _process(str(SHORT), "-o", str(a), *base, "--rate", "5").returncode == 0
    assert _process(str(SHORT), "-o", str(b), *base).returncode == 0
    # a 50 Hz trajectory beside the 5 Hz summary (what two runs racing used to leave)
    shutil.copy(b / "short.trajectory.csv", a / "short.trajectory.csv")
    p = _process(str(SHORT), "-o", str(a), "--config", str(CONFIG), "--rate", "5")
    assert p.returncode == 0 and "ok," in p.stderr and "skipped" not in p.stderr, p.stderr
    p = _process(str(SHORT), "-o", str(a), "--config", str(CONFIG), "--rate", "5")
    assert "skipped (outputs up to date)" in p.stderr


def test_leftover_temporary_files_are_cleaned(tmp_path) -> None:
    out = tmp_path / "o"
    logs = tmp_path / "logs"
    logs.mkdir()
    shutil.copy(SHORT, logs / "short.bin")
    out.mkdir()
    left = [
        ".short.mcap.abcd1234.tmp",
        ".short.trajectory.csv.x1y2z3w4.tmp",
        ".batch.csv.q1w2e3r4.tmp",
    ]
    keep = [".short.x.trajectory.csv.abcd1234.tmp", "notes.tmp"]  # not ours to delete
    for f in left + keep:
        (out / f).write_text("half")
    p = _process(str(logs), "--config", str(CONFIG), "--format", "mcap", "-o", str(out), "-q")
    assert p.returncode == 0, p.stderr
    assert sorted(f for f in os.listdir(out) if f.endswith(".tmp")) == sorted(keep)


def test_timeout_per_log_records_it_as_failed(tmp_path) -> None:
    logs = tmp_path / "logs"
    logs.mkdir()
    for k in range(2):
        shutil.copy(SHORT, logs / f"f{k}.bin")
    out = tmp_path / "o"
    t0 = time.monotonic()
    # 0.05 s: each worker is stopped while it still starts up. With 0.5 s a worker can already
    # be solving, inside a compiled call that defers the stop's signal; on a loaded machine it
    # then finished short.bin within the stop's grace, and a log that finished keeps its
    # record by design (batch._LocalWorkers.overdue): the test failed once in CI that way.
    p = _process(str(logs), "--config", str(CONFIG), "-o", str(out), "-j", "2", "--timeout", "0.05")
    assert time.monotonic() - t0 < 60
    assert p.returncode == 1
    rows = (out / "batch.csv").read_text().splitlines()[1:]
    assert len(rows) == 2 and all(",failed," in r and "timed out" in r for r in rows), rows
    assert not [f for f in os.listdir(out) if f.startswith(".")]
    assert sorted(os.listdir(out)) == ["batch.csv"]


def test_report_measured(corpus) -> None:
    """Prints the time and peak per crafted class (the figures quoted in the README)."""
    if MEASURED:
        width = max(map(len, MEASURED))
        for name, (wall, peak) in sorted(MEASURED.items()):
            print(f"{name:{width}s} {wall:6.2f} s {peak:6.0f} MB")
