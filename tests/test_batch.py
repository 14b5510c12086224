"""Batch processing (sinsnav.batch, ``sinsnav process`` on many logs).

A small fleet of simulated ``short`` flights (about two minutes, 100 Hz IMU) is generated at
test time, laid out as ArduPilot does it (every log called 00000001.BIN), plus a corrupt log.
One reference run of the whole fleet (``-j 2``) is shared by the tests that compare outputs.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from click.testing import CliRunner
from expected import SIM_LOG_OUTPUTS

from sinsnav import batch
from sinsnav.cli.main import main
from sinsnav.errors import LogReadError
from sinsnav.outputs.csv import read_csv
from sinsnav.pipeline import process_file
from sinsnav.sim import simulate_flight, write_simulation

# the shortest flights the 'short' pattern allows, at a light IMU rate: ~1 s to process
SIM = {"duration_s": 115.0, "ground_s": 5.0, "altitude_m": 5.0, "imu_rate_hz": 100.0}
GOOD = ("drone1/00000001.BIN", "drone2/00000001.BIN", "drone2/00000002.BIN")
CORRUPT = "drone3/00000001.BIN"


def _simulate(path: Path, seed: int) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    paths = write_simulation(simulate_flight("short", seed, **SIM), path)
    for key in ("truth", "toml"):  # keep the folder to logs only
        paths[key].unlink()


@pytest.fixture(scope="module")
def fleet(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("fleet") / "fleet"
    for seed, rel in enumerate(GOOD, start=1):
        _simulate(root / rel, seed)
    bad = root / CORRUPT
    bad.parent.mkdir(parents=True)
    # a DataFlash log cut after a few hundred bytes of its header: no data at all
    bad.write_bytes((root / GOOD[0]).read_bytes()[:600])
    return root


def _cli(*args: str) -> tuple[int, str]:
    res = CliRunner().invoke(main, ["process", *args])
    if res.exception and not isinstance(res.exception, SystemExit):
        raise res.exception
    return res.exit_code, res.stderr


@pytest.fixture(scope="module")
def reference(fleet, tmp_path_factory) -> tuple[Path, int, str]:
    """The whole fleet processed once, uninterrupted, with -j 2."""
    out = tmp_path_factory.mktemp("ref") / "out"
    code, err = _cli(str(fleet), "-o", str(out), "-j", "2")
    return out, code, err


def _batch_rows(out: Path) -> dict[str, dict[str, str]]:
    table = read_csv(out / "batch.csv")
    n = len(table["log"])
    return {str(table["output"][i]): {k: str(v[i]) for k, v in table.items()} for i in range(n)}


def _snapshot(out: Path) -> dict[str, object]:
    """Every output file, summaries without their timing fields; batch.csv left out."""
    snap: dict[str, object] = {}
    for f in sorted(out.rglob("*")):
        rel = f.relative_to(out).as_posix()
        if not f.is_file() or rel == "batch.csv":
            continue
        if f.name.endswith(".summary.json"):
            d = json.loads(f.read_text())
            d.pop("timing_s")
            snap[rel] = d
        else:
            snap[rel] = f.read_bytes()
    return snap


def _expected_files(stem_rel: str) -> set[str]:
    return {f"{stem_rel}.{k}" for k in SIM_LOG_OUTPUTS}


# --------------------------------------------------------------------------------------------
# Planning (no processing)
# --------------------------------------------------------------------------------------------


def _touch(p: Path) -> Path:
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_bytes(b"x")
    return p


def test_plan_mirrors_folders_and_finds_logs(tmp_path):
    root = tmp_path / "logs"
    for rel in (
        "a/00000001.BIN",
        "a/00000002.bin",
        "b/c/00000001.BIN",
        "b/notes.txt",
        ".hidden/00000001.BIN",
        "bag/metadata.yaml",
        "bag/bag_0.db3",
    ):
        _touch(root / rel)
    p = batch.plan([root], tmp_path / "out")
    assert p.batch
    assert [j.output for j in p.jobs] == ["a/00000001", "a/00000002", "b/c/00000001", "bag"]
    # a bag folder is one log, named after the folder, never scanned inside
    assert p.jobs[3].path == str(root / "bag") and p.jobs[3].stem == "bag"
    assert p.jobs[0].out_dir == str(tmp_path / "out" / "a")
    assert p.jobs[0].display == str(root / "a/00000001.BIN")


def test_plan_bare_file_writes_into_dir(tmp_path):
    log = _touch(tmp_path / "x" / "flight.bin")
    p = batch.plan([log], tmp_path / "out")
    assert not p.batch
    (job,) = p.jobs
    assert (job.out_dir, job.stem, job.output) == (str(tmp_path / "out"), "flight", "flight")


def test_plan_same_name_from_two_folders_mirrors_common_parent(tmp_path):
    a = _touch(tmp_path / "fleet" / "d1" / "00000001.BIN")
    b = _touch(tmp_path / "fleet" / "d2" / "sub" / "00000001.BIN")
    c = _touch(tmp_path / "fleet" / "d3" / "other.BIN")
    p = batch.plan([a, b, c], tmp_path / "out")
    # all the bare files move under their common parent, not only the two that collide
    assert [j.output for j in p.jobs] == ["d1/00000001", "d2/sub/00000001", "d3/other"]
    # without a collision, bare files stay at the top
    assert [j.output for j in batch.plan([a, c], tmp_path / "out").jobs] == ["00000001", "other"]
    # two folder arguments with the same inner name: mirrored from their common parent too
    p2 = batch.plan(
        [tmp_path / "fleet" / "d1", tmp_path / "fleet" / "d2" / "sub"], tmp_path / "out"
    )
    assert [j.output for j in p2.jobs] == ["d1/00000001", "d2/sub/00000001"]


def test_plan_glob_expanded_relative_to_its_fixed_part(tmp_path, monkeypatch):
    for rel in ("d1/00000001.BIN", "d2/00000001.BIN", "d2/x.txt"):
        _touch(tmp_path / "logs" / rel)
    monkeypatch.chdir(tmp_path)
    p = batch.plan(["logs/*/*.BIN"], "out")
    assert p.batch
    assert [j.output for j in p.jobs] == ["d1/00000001", "d2/00000001"]
    assert [j.display for j in p.jobs] == ["logs/d1/00000001.BIN", "logs/d2/00000001.BIN"]
    assert [j.output for j in batch.plan(["logs/**/*.BIN"], "out").jobs] == [
        "d1/00000001",
        "d2/00000001",
    ]


def test_plan_errors_and_duplicates(tmp_path):
    a = _touch(tmp_path / "a" / "x.bin")
    _touch(tmp_path / "a" / "x.BIN")
    with pytest.raises(batch.BatchInputError, match=r"would both write .*x"):
        batch.plan([tmp_path / "a"], tmp_path / "out")
    with pytest.raises(batch.BatchInputError, match="no such file or folder"):
        batch.plan([tmp_path / "missing.bin"], tmp_path / "out")
    with pytest.raises(batch.BatchInputError, match="no match for this pattern"):
        batch.plan([str(tmp_path / "none" / "*.bin")], tmp_path / "out")
    (tmp_path / "empty").mkdir()
    with (
        pytest.warns(UserWarning, match="no logs found"),
        pytest.raises(batch.BatchInputError, match="no logs found"),
    ):
        batch.plan([tmp_path / "empty"], tmp_path / "out")
    # the same log named twice (directly and through a glob) is processed once
    assert len(batch.plan([a, str(tmp_path / "a" / "x.bin*")], tmp_path / "o").jobs) == 1


def test_plan_skips_output_folder_inside_input(tmp_path):
    _touch(tmp_path / "logs" / "a.bin")
    _touch(tmp_path / "logs" / "out" / "b.bin")  # e.g. outputs of another format
    p = batch.plan([tmp_path / "logs"], tmp_path / "logs" / "out")
    assert [j.output for j in p.jobs] == ["a"]


# --------------------------------------------------------------------------------------------
# One log's isolation (in-process, fake pipeline)
# --------------------------------------------------------------------------------------------


def test_process_one_records_errors_and_bugs(tmp_path, monkeypatch):
    log = _touch(tmp_path / "f.bin")
    (job,) = batch.plan([log], tmp_path / "out").jobs

    def user_error(path, *a, **k):
        raise LogReadError("the file is empty", path)

    monkeypatch.setattr("sinsnav.pipeline.process_file", user_error)
    rec = batch.process_one(job)
    assert (rec.status, rec.reason) == ("failed", "the file is empty")  # path not repeated

    def bug(*a, **k):
        raise ValueError("shapes (3,) and (4,)\nnot aligned")

    monkeypatch.setattr("sinsnav.pipeline.process_file", bug)
    rec = batch.process_one(job)
    assert rec.status == "failed"
    assert rec.reason == (
        "unexpected ValueError: shapes (3,) and (4,) not aligned "
        "(a bug in sinsnav: please report it with this log)"
    )
    assert "Traceback" in rec.traceback

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr("sinsnav.pipeline.process_file", interrupted)
    with pytest.raises(KeyboardInterrupt):
        batch.process_one(job)


def _stuck_worker() -> None:
    """A worker stuck in compiled code: it does not answer SIGTERM (only SIGKILL)."""
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    time.sleep(60)


@pytest.mark.skipif(sys.platform != "linux", reason="the fake worker is forked (Linux)")
def test_timeouts_stop_workers_together_and_finished_logs_stand(tmp_path):
    """Three workers past the timeout, none answering SIGTERM: all are stopped in one grace
    period (3 s), not one each, during which the others would run on and finish their logs.
    Worker 1 had sent its record before it was stopped: that record stands. Worker 2 had
    written its log's summary (a complete set) but sent nothing: its log finished, recorded
    from that summary. Worker 0's log times out."""
    import multiprocessing as mp

    ctx = mp.get_context("fork")
    finished: dict[int, batch.LogRecord] = {}
    jobs = [
        batch.Job(str(tmp_path / f"{k}.bin"), f"{k}.bin", str(tmp_path), str(k), str(k))
        for k in range(3)
    ]

    class Batch:
        def __init__(self) -> None:
            self.jobs, self.options, self.force = jobs, {}, False

        def finish(self, i, rec):
            finished[i] = rec

    workers = batch._LocalWorkers(Batch(), 3, 0.5, None)  # type: ignore[arg-type]
    workers.pending.clear()
    procs = []
    for k in range(3):
        here, there = ctx.Pipe()
        proc = ctx.Process(target=_stuck_worker, daemon=True)
        proc.start()
        procs.append(proc)
        if k == 1:
            there.send((1, batch.LogRecord("1.bin", batch.OK, output="1")))
        ago = time.monotonic() - 5, time.time() - 5
        workers.slots.append(batch._Slot(proc, here, (k, jobs[k]), *ago))
    (tmp_path / "2.summary.json").write_text(
        json.dumps({"segments": [{"start_s": 1.0, "end_s": 11.0}], "outputs": []})
    )
    time.sleep(0.2)  # all have set SIGTERM aside
    t0 = time.monotonic()
    workers.overdue(time.monotonic())
    took = time.monotonic() - t0
    assert 2.9 < took < 5.0, took  # one grace period of 3 s (one each: 9 s)
    assert not any(p.is_alive() for p in procs)
    assert finished[0].status == batch.FAILED and "timed out" in finished[0].reason
    assert (finished[1].status, finished[1].reason) == (batch.OK, "")
    assert (finished[2].status, finished[2].duration_s) == (batch.OK, 10.0)
    assert not workers.slots


def test_usage_errors_exit_2(tmp_path):
    code, err = _cli(str(tmp_path / "missing.bin"), "-o", str(tmp_path / "out"))
    assert code == 2 and "no such file or folder" in err
    log = _touch(tmp_path / "x.bin")
    code, err = _cli(
        str(log), "-o", str(tmp_path / "out"), "-j", "2", "--dask", "tcp://127.0.0.1:1"
    )
    assert code == 2 and "not both" in err


# --------------------------------------------------------------------------------------------
# End to end on simulated logs
# --------------------------------------------------------------------------------------------


def test_folder_with_corrupt_log_in_parallel(fleet, reference, tmp_path):
    out, code, err = reference
    assert code == 1  # one log failed
    rows = _batch_rows(out)
    assert set(rows) == {"drone1/00000001", "drone2/00000001", "drone2/00000002", "drone3/00000001"}
    bad = rows["drone3/00000001"]
    assert bad["status"] == "failed" and bad["reason"]
    assert f"{fleet / CORRUPT}: failed: {bad['reason']}" in err
    for rel in GOOD:
        r = rows[rel.removesuffix(".BIN")]
        assert r["status"] == "ok", r
        assert float(r["duration_s"]) > 100 and r["imu"] == "IMU[0]" and r["gnss"] == "GPS[0]"
        assert 0.5 < float(r["nis_rms_pos"]) < 2 and 0.5 < float(r["nis_rms_vel"]) < 2
    files = {f.relative_to(out).as_posix() for f in out.rglob("*") if f.is_file()}
    expected = {"batch.csv"}.union(*(_expected_files(r.removesuffix(".BIN")) for r in GOOD))
    assert files == expected  # nothing for the corrupt log, no temporary files
    # the rest is correct: what processing each log alone gives
    alone = tmp_path / "alone"
    process_file(fleet / GOOD[2], alone, name="00000002")
    ref = _snapshot(out)
    for name, content in _snapshot(alone).items():
        assert content == ref[f"drone2/{name}"], name


@pytest.mark.slow  # two multi-process runs of the fleet
def test_resume_after_half_done_logs(fleet, reference, tmp_path):
    ref, _, _ = reference
    out = tmp_path / "out"
    assert _cli(str(fleet), "-o", str(out), "-j", "2", "-q")[0] == 1
    # emulate an interruption: one log half written (a CSV and its summary gone, a temporary
    # file of a killed write left behind), another never started
    (out / "drone2/00000001.summary.json").unlink()
    (out / "drone2/00000001.states.csv").unlink()
    (out / "drone2/.00000001.trajectory.csv.k3j_x9.tmp").write_text("half")
    for f in (out / "drone1").iterdir():
        f.unlink()
    code, err = _cli(str(fleet), "-o", str(out), "-j", "2")
    assert code == 1
    status = {k: v["status"] for k, v in _batch_rows(out).items()}
    assert status == {
        "drone1/00000001": "ok",
        "drone2/00000001": "ok",
        "drone2/00000002": "skipped",
        "drone3/00000001": "failed",
    }
    assert _snapshot(out) == _snapshot(ref)
    assert "4 logs: 2 ok, 1 skipped, 1 failed" in err


def _child_pids(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(x) for x in text.split()]


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace")
    except OSError:
        return ""


def _start(fleet: Path, out: Path, *args: str) -> subprocess.Popen:
    code = "from sinsnav.cli.main import main; main()"
    # SIGINT back to its default in the child: a test run started in the background (CI,
    # nohup) inherits SIGINT ignored, and the command would then rightly ignore Ctrl-C too
    return subprocess.Popen(
        [sys.executable, "-c", code, "process", str(fleet), "-o", str(out), *args],
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )


@pytest.mark.slow  # an interrupted multi-process run of the fleet, then its resume
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_killed_worker_loses_only_its_log_and_resume_finishes(fleet, reference, tmp_path):
    ref, _, _ = reference
    out = tmp_path / "out"
    proc = _start(fleet, out, "-j", "2")
    deadline = time.monotonic() + 60
    victim = None
    while victim is None and time.monotonic() < deadline and proc.poll() is None:
        # spawned workers, once exec'd (not the resource tracker the spawn method also runs)
        workers = [k for k in _child_pids(proc.pid) if "--multiprocessing-fork" in _cmdline(k)]
        if workers:
            victim = workers[0]
            os.kill(victim, signal.SIGKILL)
        time.sleep(0.02)
    _, err = proc.communicate(timeout=120)
    assert victim is not None
    assert proc.returncode == 1, err
    rows = _batch_rows(out)
    died = [k for k, v in rows.items() if "worker process died" in v["reason"]]
    assert len(died) == 1 and "SIGKILL" in rows[died[0]]["reason"]
    assert sum(v["status"] == "ok" for v in rows.values()) == 2  # the others went on
    assert _cli(str(fleet), "-o", str(out), "-j", "2", "-q")[0] == 1  # the corrupt log
    assert _batch_rows(out)[died[0]]["status"] == "ok"
    assert _snapshot(out) == _snapshot(ref)


@pytest.mark.slow  # an interrupted multi-process run of the fleet, then its resume
def test_ctrl_c_stops_cleanly_and_resume_finishes(fleet, reference, tmp_path):
    ref, _, _ = reference
    out = tmp_path / "out"
    proc = _start(fleet, out, "-j", "1")
    deadline = time.monotonic() + 60
    while not list(out.rglob("*.summary.json")) and time.monotonic() < deadline:
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGINT)  # as Ctrl-C does: the whole process group
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1].startswith("sinsnav: error: interrupted: ")
    assert "Traceback" not in err
    assert not [f for f in out.rglob("*") if f.name.endswith(".tmp")]
    done = {
        f.relative_to(out).as_posix().removesuffix(".summary.json")
        for f in out.rglob("*.summary.json")
    }
    assert 1 <= len(done) < 3
    # batch.csv lists the logs reported back before the interrupt; a log whose worker wrote
    # its last output just as Ctrl-C came is complete on disk without a row
    assert set(read_csv(out / "batch.csv")["output"].tolist()) <= done
    assert _cli(str(fleet), "-o", str(out), "-j", "2", "-q")[0] == 1
    assert _snapshot(out) == _snapshot(ref)


def test_skip_when_unchanged_force_and_changes(fleet, tmp_path):
    log = fleet / GOOD[0]
    out = tmp_path / "out"
    assert _cli(str(log), "-o", str(out), "-q") == (0, "")
    assert not (out / "batch.csv").exists()  # a single bare log: its own outputs only
    summary = out / "00000001.summary.json"
    first = summary.stat().st_mtime_ns
    code, err = _cli(str(log), "-o", str(out))
    assert code == 0 and "skipped (outputs up to date)" in err
    assert summary.stat().st_mtime_ns == first
    code, err = _cli(str(log), "-o", str(out), "--force")
    assert code == 0 and ": ok," in err and summary.stat().st_mtime_ns != first
    # another option: reprocessed
    code, err = _cli(str(log), "-o", str(out), "--rate", "10")
    assert ": ok," in err
    assert json.loads(summary.read_text())["options"]["rate_hz"] == 10.0
    assert ": skipped" in _cli(str(log), "-o", str(out), "--rate", "10")[1]
    # the same config path with other content: reprocessed (config hash)
    cfg = tmp_path / "model.toml"
    cfg.write_text("[gnss]\nvel_sd_m_s = 0.1\n")
    assert ": ok," in _cli(str(log), "-o", str(out), "--rate", "10", "--config", str(cfg))[1]
    assert ": skipped" in _cli(str(log), "-o", str(out), "--rate", "10", "--config", str(cfg))[1]
    cfg.write_text("[gnss]\nvel_sd_m_s = 0.2\n")
    assert ": ok," in _cli(str(log), "-o", str(out), "--rate", "10", "--config", str(cfg))[1]
    # another log content at the same path: reprocessed
    _simulate(tmp_path / "other.BIN", 7)
    log2 = tmp_path / "x" / "00000001.BIN"
    log2.parent.mkdir()
    log2.write_bytes(log.read_bytes())
    assert ": ok," in _cli(str(log2), "-o", str(out))[1]
    assert ": skipped" in _cli(str(log2), "-o", str(out))[1]
    log2.write_bytes((tmp_path / "other.BIN").read_bytes())
    assert ": ok," in _cli(str(log2), "-o", str(out))[1]


def test_two_bare_logs_with_the_same_name(fleet, reference, tmp_path):
    ref, _, _ = reference
    out = tmp_path / "out"
    assert _cli(str(fleet / GOOD[0]), str(fleet / GOOD[1]), "-o", str(out), "-q") == (0, "")
    snap = _snapshot(out)
    assert set(snap) == _expected_files("drone1/00000001") | _expected_files("drone2/00000001")
    assert snap == {k: v for k, v in _snapshot(ref).items() if k in snap}
    assert set(_batch_rows(out)) == {"drone1/00000001", "drone2/00000001"}


@pytest.mark.slow  # a two-process dask cluster and a run of the fleet
def test_dask_gives_the_same_outputs(fleet, reference, tmp_path):
    distributed = pytest.importorskip("distributed")
    ref, ref_code, _ = reference
    out = tmp_path / "out"
    with distributed.LocalCluster(
        n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None
    ) as cluster:
        code, err = _cli(str(fleet), "-o", str(out), "--dask", cluster.scheduler_address)
    assert code == ref_code == 1, err
    assert _snapshot(out) == _snapshot(ref)
    rows, ref_rows = _batch_rows(out), _batch_rows(ref)
    for k in ref_rows:
        rows[k].pop("time_s")
        ref_rows[k].pop("time_s")
    assert rows == ref_rows


def test_dask_unreachable_scheduler(tmp_path, fleet):
    dask = pytest.importorskip("dask")
    pytest.importorskip("distributed")
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        code, err = _cli(
            str(fleet / GOOD[0]), "-o", str(tmp_path / "o"), "--dask", "tcp://127.0.0.1:9"
        )
    assert code == 1 and "cannot connect to the Dask scheduler at tcp://127.0.0.1:9" in err
