"""The user's install: a wheel built from this checkout, installed non-editable into a fresh
virtual environment without any extra, runs ``--help``, ``info`` and ``process``.

The editable install the other tests use can hide packaging faults (a module missing from the
wheel, an import that only works because the test tools loaded it first); this test sees what
``pip install .`` gives a user. It needs the package index for the core dependencies and skips,
saying so, when the index cannot be reached.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHORT = ROOT / "sample_logs" / "short.bin"
OUTPUTS = ("trajectory.csv", "forward.csv", "states.csv", "innovations.csv", "summary.json")
# what the extras bring; none may be importable in the user's environment
EXTRAS = ("torch", "matplotlib", "dask", "pytest")

pytestmark = pytest.mark.slow


def _run(cmd: list[str], cwd: Path, timeout: float = 900) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


def _ok(r: subprocess.CompletedProcess, what: str) -> None:
    assert r.returncode == 0, f"{what}: exit {r.returncode}\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"


def test_wheel_installs_without_extras_and_runs_help_info_process(tmp_path: Path) -> None:
    venv = tmp_path / "venv"
    _ok(_run([sys.executable, "-m", "venv", str(venv)], cwd=tmp_path), "python -m venv")
    py, exe = venv / "bin" / "python", venv / "bin" / "sinsnav"
    probe = _run(
        [
            str(py),
            "-m",
            "pip",
            "download",
            "--no-deps",
            "-q",
            "-d",
            str(tmp_path / "probe"),
            "click",
        ],
        cwd=tmp_path,
        timeout=300,
    )
    if probe.returncode != 0:
        pytest.skip(
            "the package index is not reachable: the wheel's dependencies cannot be installed"
        )

    # sdist, then the wheel from the unpacked sdist (python -m build): also proves the sdist
    # is complete, and leaves no build/ folder in the checkout to go stale
    dist = tmp_path / "dist"
    _ok(
        _run([sys.executable, "-m", "build", "-o", str(dist), str(ROOT)], cwd=tmp_path),
        "python -m build",
    )
    (wheel,) = dist.glob("sinsnav-*.whl")
    _ok(_run([str(py), "-m", "pip", "install", "-q", str(wheel)], cwd=tmp_path), "pip install")

    # the installed package, not this checkout (run from tmp_path: nothing here to shadow it)
    r = _run(
        [
            str(py),
            "-c",
            "import sinsnav, importlib.util as u; print(sinsnav.__file__); "
            f"print([m for m in {EXTRAS!r} if u.find_spec(m)])",
        ],
        cwd=tmp_path,
    )
    _ok(r, "import sinsnav")
    where, extras = r.stdout.splitlines()
    assert Path(where).is_relative_to(venv), where
    assert extras == "[]", f"extras installed without being asked for: {extras}"

    r = _run([str(exe), "--help"], cwd=tmp_path)
    _ok(r, "sinsnav --help")
    for name in ("info", "process", "simulate", "observability", "report", "train-nn"):
        assert name in r.stdout

    r = _run([str(exe), "info", str(SHORT)], cwd=tmp_path)
    _ok(r, "sinsnav info")
    assert "ardupilot-dataflash" in r.stdout and "IMU[0]" in r.stdout, r.stdout

    out = tmp_path / "out"
    r = _run([str(exe), "process", str(SHORT), "-o", str(out), "-q"], cwd=tmp_path)
    _ok(r, "sinsnav process")
    for suffix in OUTPUTS:
        f = out / f"{SHORT.stem}.{suffix}"
        assert f.is_file() and f.stat().st_size > 0, f"missing or empty: {f}"
    rows = (out / f"{SHORT.stem}.trajectory.csv").read_text().splitlines()
    assert rows[0].startswith("time_s,lat_deg,lon_deg,alt_m") and len(rows) > 1000
