"""Shared test helpers. Keep it small: helpers and fixtures more than one test module uses."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import corpus
import pytest

from sinsnav import jit

# In-process command tests compare stderr line by line; the one-time "compiling the numerical
# kernels" line (a cold numba cache, as in a fresh clone) would land in whichever of them
# compiles first. That line is tested in subprocesses (tests/test_first_run.py).
jit.suppress_compile_callbacks()


def real_log_path(name: str) -> Path:
    """The real log ``name`` (as in tests/data/corpus.txt), or skip the test saying how to get
    the corpus. With ``SINSNAV_REQUIRE_CORPUS=1`` (CI with its corpus folder) a log that cannot
    be had fails the test instead: there every corpus test must run."""
    try:
        return corpus.fetch(name)
    except corpus.Corrupt as err:
        failure = str(err)
    except corpus.Unavailable as err:
        reason = f"no real-log corpus ({err}): {corpus.HOW_TO}"
        if os.environ.get("SINSNAV_REQUIRE_CORPUS") != "1":
            pytest.skip(reason)
        failure = f"{name}: {reason} [SINSNAV_REQUIRE_CORPUS=1]"
    pytest.fail(failure, pytrace=False)


@pytest.fixture(scope="session")
def real_log() -> Callable[[str], Path]:
    """``real_log("px4/x.ulg")``: the path of a corpus log (see :func:`real_log_path`)."""
    return real_log_path


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    # every test that asks for a corpus log, directly or through another fixture, is marked
    # ``corpus`` (``pytest -m "not corpus"`` leaves them out)
    for item in items:
        if "real_log" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.corpus)


@pytest.fixture(scope="session", autouse=True)
def _kernel_cache_filled(request, tmp_path_factory) -> None:
    """Fill numba's on-disk cache once per run, before the first test: the tests that run the
    command in a subprocess check its stderr line by line and its time, and a subprocess that
    meets a cold cache compiles (a minute on a loaded machine) and says so. Run one after
    another, earlier in-process tests used to fill the cache for them; with pytest-xdist a
    worker may start on those tests first. One simulated flight in every format, smoothed
    in-process (what tests/readers/test_cross_format.py does), reaches every reader's and the
    smoother's kernels: about 5 s of CPU when the cache is warm already, spent only where the
    run holds a test from a module that imports subprocess. Under xdist the first worker does
    it, the others wait on the lock."""
    import warnings

    from filelock import FileLock

    # only a run with such a test pays for it (a one-file run of in-process tests does not)
    if not any(hasattr(getattr(it, "module", None), "subprocess") for it in request.session.items):
        return

    from sinsnav.pipeline import process_file
    from sinsnav.sim import simulate_flight, write_simulation

    base = tmp_path_factory.getbasetemp()
    shared = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base  # one run's
    done = shared / "kernel-cache-filled"
    with FileLock(str(shared / "kernel-cache.lock")):
        if done.exists():
            return
        d = tmp_path_factory.mktemp("kernels")
        # a 50 Hz IMU: what a kernel compiles for is its argument types, not the flight's length
        res = simulate_flight("short", 3, att=False, imu_rate_hz=50.0)
        for fmt in ("bin", "ulg", "bag", "mcap", "db3"):
            name = "f_db3" if fmt == "db3" else f"f.{fmt}"  # a ROS 2 bag is a folder
            paths = write_simulation(res, d / name, truth_rate_hz=10.0, fmt=fmt)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                process_file(paths["bin"], d / "out", config_file=paths["toml"])
        done.touch()


@pytest.fixture(scope="session")
def short_flight():
    """The simulator's ``short`` scenario (3 min, 200 Hz MEMS IMU, 5 Hz GNSS, lever arm,
    delay), shared by the simulator's and the DataFlash writer's tests."""
    from sinsnav.sim import simulate_flight

    return simulate_flight("short", 7)


@pytest.fixture(scope="session")
def short_files(short_flight, tmp_path_factory):
    """``short_flight`` written: dict of paths (bin, truth, toml)."""
    from sinsnav.sim import write_simulation

    out = tmp_path_factory.mktemp("sim") / "short.bin"
    return write_simulation(short_flight, out, truth_rate_hz=50.0)
