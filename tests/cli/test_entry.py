"""The console script (``sinsnav.cli.main:run``): the command's status and every line of its
output, the atexit handlers run, and the normal exit where another thread is still alive."""

from __future__ import annotations

import subprocess
import sys
import threading
from pathlib import Path

import pytest
from click.testing import CliRunner

from sinsnav.cli import main as entry

ROOT = Path(__file__).resolve().parents[2]
SHORT = ROOT / "sample_logs" / "short.bin"


def _script(argv: list[str], before: str = "") -> subprocess.CompletedProcess:
    code = f"import sys\n{before}\nsys.argv = ['sinsnav', *{argv!r}]\n"
    code += "from sinsnav.cli.main import run\nrun()\n"
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)


def test_the_script_prints_what_the_command_prints_and_exits_with_its_status():
    done = _script(["info", str(SHORT)])
    assert done.returncode == 0, done.stderr
    in_process = CliRunner().invoke(entry.main, ["info", str(SHORT)])
    assert in_process.exit_code == 0
    assert done.stdout == in_process.output  # nothing lost to the quick exit


def test_a_usage_error_keeps_its_status_and_message():
    done = _script(["process", str(SHORT), "--imu", "-1", "-o", "unused"])
    assert done.returncode == 2
    assert "--imu" in done.stderr and "Traceback" not in done.stderr


def test_atexit_handlers_still_run():
    before = "import atexit\natexit.register(lambda: print('handler ran', flush=True))"
    done = _script(["--version"], before)
    assert done.returncode == 0
    assert done.stdout.splitlines() == ["sinsnav, version " + _version(), "handler ran"]


def _version() -> str:
    from sinsnav import __version__

    return __version__


def test_with_another_thread_alive_it_exits_the_normal_way(monkeypatch):
    """A thread still at work is joined by Python's own exit: run() raises SystemExit with
    the command's status instead of ending the process (which would end this test run)."""

    def command() -> None:
        raise SystemExit(3)

    monkeypatch.setattr(entry, "main", command)
    stop = threading.Event()
    worker = threading.Thread(target=stop.wait)
    worker.start()
    try:
        with pytest.raises(SystemExit) as leaving:
            entry.run()
        assert leaving.value.code == 3
    finally:
        stop.set()
        worker.join()
