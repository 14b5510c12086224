"""The first run on a machine: where the compiled kernels are cached, and the one line that says
they are being compiled (a cold numba cache), from a single log and from batch workers."""

from __future__ import annotations

import itertools
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from sinsnav import jit
from sinsnav.nav import first_run

ROOT = Path(__file__).resolve().parents[1]
SHORT = ROOT / "sample_logs" / "short.bin"
SINSNAV = shutil.which("sinsnav") or str(Path(sys.executable).parent / "sinsnav")
NOTICE = "sinsnav: compiling the numerical kernels (first run only)"


def test_cache_folder_choice(tmp_path):
    pkg = tmp_path / "sinsnav"
    home = Path.home()
    # the user's choice always stands
    assert jit.cache_dir_for({"NUMBA_CACHE_DIR": "/x"}, pkg, lambda p: False) is None
    # a writable package: numba's own __pycache__ folders
    assert jit.cache_dir_for({}, pkg, lambda p: True) is None
    # one kernel folder not writable: the user cache folder, XDG first
    only_nav = lambda p: p.name != "nav"  # noqa: E731
    assert jit.cache_dir_for({"XDG_CACHE_HOME": str(tmp_path / "xdg")}, pkg, only_nav) == str(
        tmp_path / "xdg" / "sinsnav" / "numba"
    )
    assert jit.cache_dir_for({}, pkg, only_nav) == str(home / ".cache" / "sinsnav" / "numba")
    assert jit.user_cache_dir({}, "darwin") == home / "Library" / "Caches" / "sinsnav"
    assert jit.user_cache_dir({"LOCALAPPDATA": "C:/u"}, "win32") == Path("C:/u") / "sinsnav"


def test_configure_cache_reaches_numba(monkeypatch, tmp_path):
    import numba

    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(jit, "_writable", lambda p: False)
    monkeypatch.setattr(numba.config, "CACHE_DIR", numba.config.CACHE_DIR)
    jit.configure_cache()
    want = str(tmp_path / "sinsnav" / "numba")
    assert os.environ["NUMBA_CACHE_DIR"] == want and want == numba.config.CACHE_DIR
    # set by the user: kept
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "mine"))
    jit.configure_cache()
    assert os.environ["NUMBA_CACHE_DIR"] == str(tmp_path / "mine")


def test_package_folders_are_writable_here():
    """In a checkout the cache stays beside the sources (numba's default)."""
    assert jit.cache_dir_for({}) is None


def _process(cache: Path, out: Path, *logs: Path, jobs: int | None = None, helper: bool = True):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    if not helper:
        env[jit.HELPER_ENV] = "0"
    cmd = [SINSNAV, "process", *map(str, logs), "-o", str(out), "--force"]
    if jobs:
        cmd += ["-j", str(jobs)]
    return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=900)


@pytest.mark.slow  # compiles every kernel process needs from cold: minutes on a loaded machine
def test_a_cold_cache_says_once_that_it_compiles(tmp_path):
    cold = tmp_path / "numba"
    cold.mkdir()
    # the compile helper's kernels first (as the helper compiles them), then the run without a
    # helper: it must find them for the argument types it calls them with
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cold), NUMBA_OPT=jit.CLI_OPT_LEVEL)
    code = "from sinsnav.jit import helper_main; helper_main()"
    helper = subprocess.Popen(
        [sys.executable, "-c", code, "sinsnav.nav.first_run"],
        env=env,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    out = helper.stdout.read()  # until the helper exits
    helper.stdin.close()
    assert helper.wait(timeout=60) == 0
    assert out.split() == [name for name, _, _ in first_run.kernels()]
    r = _process(cold, tmp_path / "out", SHORT, helper=False)
    assert r.returncode == 0, r.stderr
    lines = r.stderr.splitlines()
    assert lines.count(NOTICE) == 1, r.stderr
    assert lines.index(NOTICE) < len(lines) - 1  # before the log's own line
    assert any(f.suffix == ".nbi" for f in cold.rglob("*"))  # the cache was filled
    # the helper's kernels compiled once each (a signature that does not match the pipeline's
    # call would have made the run compile a second specialisation)
    for name, disp, _ in first_run.kernels():
        stem = f"{disp.py_func.__module__.rsplit('.', 1)[-1]}.{name}-"
        assert len([f for f in cold.rglob(f"{stem}*.nbc")]) == 1, name
    warm = _process(cold, tmp_path / "out", SHORT)
    assert warm.returncode == 0 and NOTICE not in warm.stderr, warm.stderr
    # Batch workers compile in their own processes; the parent says it once. One kernel
    # dropped from a copy of the warm cache is enough to make both workers compile.
    part = tmp_path / "numba-part"
    shutil.copytree(cold, part)
    dropped = [f for f in part.rglob("strapdown.free_attitude_at-*")]
    assert dropped
    for f in dropped:
        f.unlink()
    logs = tmp_path / "logs"
    logs.mkdir()
    for name in ("a.bin", "b.bin"):
        shutil.copy(SHORT, logs / name)
    b = _process(part, tmp_path / "batch", logs, jobs=2)
    assert b.returncode == 0, b.stderr
    assert b.stderr.splitlines().count(NOTICE) == 1, b.stderr


@pytest.mark.parametrize("quiet", [True, False])
def test_notice_respects_quiet(quiet, capsys):
    from sinsnav.cli.common import TERMINAL, compile_notice

    TERMINAL.__init__()
    TERMINAL.quiet = quiet
    compile_notice()
    compile_notice()
    err = capsys.readouterr().err
    assert err.count("compiling the numerical kernels") == (0 if quiet else 1)
    TERMINAL.__init__()


@pytest.mark.parametrize("given, want", [(None, "1"), ("3", "3")])
def test_command_line_compiles_at_a_cheap_level_unless_told(given, want):
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_OPT"}
    if given:
        env["NUMBA_OPT"] = given
    code = (
        "import os, sys, sinsnav.cli.main; import numba; "
        "print(os.environ['NUMBA_OPT'], int(numba.config.OPT))"
    )
    r = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 0, r.stderr
    level, opt = r.stdout.split()
    assert level == want and opt == want


# ----- the compile helper (a second process compiling into the cache on a cold first run) -----

PLAN = """
import sys, time
from numba import njit, types

@njit(cache=True)
def f(x):
    return x + 1

def kernels():
    # in the helper only (started as `python -c CODE PLAN`): a pytest-xdist worker runs as
    # `python -c ...` too, and slept here through its whole test
    if sys.argv[:2] == ["-c", __name__] and {sleep}:
        time.sleep(60)
    return [("f", f, ({sig},))]
"""


@pytest.fixture
def helper_plan(tmp_path, monkeypatch):
    """Write a plan module (one tiny kernel) importable here and by the helper; returns a
    function that starts the helper on it (as this process's first compilation would)."""
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba"))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(tmp_path), *sys.path]))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(jit, "_helper", jit._Helper())
    monkeypatch.setitem(jit._state, "no_helper", False)
    monkeypatch.delenv(jit.HELPER_ENV, raising=False)
    monkeypatch.setattr(jit, "_cores", lambda: 2)
    monkeypatch.setattr(jit, "_others_busy", lambda: 0.3)  # a core idle beside this one
    import numba

    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path / "numba"))

    def start(name: str, sig: str = "types.int64", sleep: bool = False):
        (tmp_path / f"{name}.py").write_text(PLAN.format(sig=sig, sleep=sleep))
        jit.compile_in_helper(name)
        jit._start_helper()
        assert jit._helper.proc is not None
        return __import__(name), jit._helper.proc

    yield start
    jit.stop_helper()


def test_the_helper_compiles_and_this_process_loads(helper_plan):
    mod, proc = helper_plan("plan_ok")
    assert mod.f(1) == 2
    # loaded from the cache the helper wrote, not compiled here
    assert sum(mod.f.stats.cache_hits.values()) == 1, mod.f.stats
    assert not mod.f.stats.cache_misses
    assert proc.wait(timeout=60) == 0


def test_a_failed_helper_leaves_the_compiling_here(helper_plan):
    # the helper cannot compile f for a string: it exits without it, and f is compiled here
    mod, proc = helper_plan("plan_bad", sig="types.unicode_type")
    assert mod.f(1) == 2
    assert sum(mod.f.stats.cache_misses.values()) == 1, mod.f.stats
    assert proc.poll() not in (None, 0)
    assert jit._helper.proc is None  # reaped


def test_the_helper_stops_with_this_process(helper_plan):
    _, proc = helper_plan("plan_slow", sleep=True)
    assert proc.poll() is None
    jit.stop_helper()  # as at exit: the helper does not outlive this process
    assert proc.poll() is not None and jit._helper.proc is None


def test_no_helper_when_switched_off(helper_plan, monkeypatch):
    monkeypatch.setenv(jit.HELPER_ENV, "0")
    jit.compile_in_helper("plan_never")
    jit._start_helper()
    assert jit._helper.proc is None


def test_no_helper_without_an_idle_core(helper_plan, monkeypatch):
    monkeypatch.setattr(jit, "_others_busy", lambda: 0.9)  # the second core busy
    jit.compile_in_helper("plan_never")
    jit._start_helper()
    assert jit._helper.proc is None
    monkeypatch.setenv(jit.HELPER_ENV, "1")  # asked for: even so
    assert jit._core_free()
    monkeypatch.setattr(jit, "_cores", lambda: 1)
    monkeypatch.setattr(jit, "_others_busy", lambda: 0.0)
    jit.compile_in_helper("plan_never")
    jit._start_helper()
    assert jit._helper.proc is None


def test_busy_cores_are_measured_now_not_a_minute_ago(monkeypatch):
    """The machine's idle time over a short sample decides, not the lagging load average;
    without /proc/stat the load average less this process does."""

    def counters(*samples):  # each call of _cpu_times takes the next sample, round again
        it = itertools.cycle(samples)
        monkeypatch.setattr(jit, "_cpu_times", lambda: next(it))

    monkeypatch.setattr(jit, "_cores", lambda: 2)
    monkeypatch.setattr(os, "getloadavg", lambda: (1.9, 1.9, 1.9))  # a minute of busy
    # 40 busy jiffies of 200 on 2 cores: 0.4 of a core, the second core free
    counters([100, 0, 50, 1000, 0, 0, 0, 0], [130, 0, 60, 1160, 0, 0, 0, 0])
    assert jit._others_busy() == pytest.approx(0.4)
    assert jit._core_free()
    counters([0, 0, 0, 0, 0, 0, 0, 0], [90, 0, 90, 20, 0, 0, 0, 0])
    assert not jit._core_free()  # 1.8 cores busy now, whatever the load average says
    monkeypatch.setattr(jit, "_cpu_times", lambda: None)  # no /proc/stat
    assert jit._others_busy() == pytest.approx(0.9)
    assert not jit._core_free()
    monkeypatch.setattr(os, "getloadavg", lambda: (0.4, 0.4, 0.4))
    assert jit._core_free()


def test_the_machine_counters_read_where_linux_has_them():
    if not os.path.exists("/proc/stat"):
        pytest.skip("no /proc/stat on this system: the load average decides")
    t = jit._cpu_times()
    assert t is not None and len(t) == 8 and sum(t) > 0


def test_a_share_of_the_cores_caps_what_this_process_plans_by(monkeypatch):
    """A batch worker running beside others plans its threads (the IMU noise search, the
    compile helper) by its share of the cores."""
    monkeypatch.setattr(jit, "_share", [])
    whole = jit.available_cores()
    jit.share_cores(1)
    assert jit.available_cores() == 1
    jit.share_cores(0)  # a share never drops below one core
    assert jit.available_cores() == 1
    jit.share_cores(whole + 5)  # nor above what the process may run on
    assert jit.available_cores() == whole
