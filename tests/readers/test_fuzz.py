"""Fuzz every reader (PX4 ULog, ROS 1 bag, ROS 2 sqlite3 and mcap; ArduPilot DataFlash too)
with damaged copies of real logs: random truncation and byte mutation, a fixed number of cases
with fixed seeds. A case passes when the reader returns a stream (that ``sinsnav info`` can
summarise) or raises one of the project's own errors; any other exception, or a case running
past its time limit (a hang), fails. Damaged files go to ``tmp_path``."""

from __future__ import annotations

import shutil
import signal
import warnings
from pathlib import Path

import numpy as np
import pytest

from sinsnav.analysis.info import format_info, log_info
from sinsnav.errors import SinsnavError
from sinsnav.readers import read_log
from sinsnav.readers import ulog as ul
from sinsnav.readers.ros import ros1
from sinsnav.readers.ros import ros2 as mcap_ros2
from sinsnav.writers import ros as wros

# 30 seeded damaged copies per reader and log: the full suite only (not the inner loop)
pytestmark = pytest.mark.slow

CASES = 30
TIME_LIMIT_S = 20
# corpus logs, by name (the real_log fixture gives the path)
ULG = "px4/cubeorange_px4v1.15_hover_rtk_ascend.ulg"
ULG_OLD = "px4/pyulog_sample_appended_multiple_v4pro_noGPS.ulg"
BAG = "rosbag1/robot_localization_test1_husky_imu_fix_odom.bag"
BIN = "ardupilot/discuss_copter344rc1_pixhawk_log0036.bin"


class Hang(BaseException):
    """Not an Exception: no reader's ``except Exception`` may swallow it."""


def _alarm(signum, frame):
    raise Hang(f"no result within {TIME_LIMIT_S} s")


def damage(data: bytes, seed: int) -> bytes:
    """A damaged copy: truncation, scattered byte flips (half of them in the first 64 KiB,
    where the headers and definitions are), a random burst, or burst and truncation."""
    rng = np.random.default_rng(seed)
    buf = np.frombuffer(data, np.uint8).copy()
    kind = seed % 4
    if kind in (1, 3):
        k = int(rng.integers(1, 64))
        head = min(buf.size, 65536)
        pos = np.concatenate([rng.integers(0, head, k // 2 + 1), rng.integers(0, buf.size, k)])
        buf[pos] = rng.integers(0, 256, pos.size, dtype=np.uint8)
    if kind in (2, 3):
        n = int(rng.integers(1, 512))
        at = int(rng.integers(0, max(1, buf.size - n)))
        buf[at : at + n] = rng.integers(0, 256, min(n, buf.size - at), dtype=np.uint8)
    if kind in (0, 3):
        buf = buf[: int(rng.integers(1, buf.size))]
    return buf.tobytes()


def run_case(read, path: Path) -> str:
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, TIME_LIMIT_S)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                s = read(path)
            except SinsnavError:
                return "error"
            format_info(log_info(s))  # `sinsnav info` on whatever was read
            return "read"
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def fuzz(src: bytes, read, tmp_path: Path, name: str, base_seed: int, wrap=None) -> dict:
    outcomes = {"read": 0, "error": 0}
    for case in range(CASES):
        seed = base_seed + case
        target = tmp_path / f"case{case}" / name
        target.parent.mkdir()
        target.write_bytes(damage(src, seed))
        path = wrap(target) if wrap else target
        try:
            outcomes[run_case(read, path)] += 1
        except Hang:
            pytest.fail(f"seed {seed}: {name} hangs")
        except Exception as err:  # the point of the test
            pytest.fail(f"seed {seed}: {name}: {type(err).__name__}: {err}")
        shutil.rmtree(target.parent)
    return outcomes


@pytest.mark.parametrize("src", [ULG, ULG_OLD], ids=["v1.15", "v1.6-appended"])
def test_fuzz_ulog(tmp_path: Path, src: str, real_log) -> None:
    data = real_log(src).read_bytes()
    out = fuzz(data, ul.read, tmp_path, "x.ulg", 1000 + 100 * (src == ULG_OLD))
    assert out["read"] > 0  # truncations keep the data before the cut


def test_pyulog_endless_loop_is_avoided(tmp_path: Path, real_log) -> None:
    """Found by this fuzz test: a cut file whose definitions end in an unknown message made
    pyulog seek back before where it started and loop forever (see ulog._SeekSafeBytes)."""
    p = tmp_path / "x.ulg"
    p.write_bytes(damage(real_log(ULG_OLD).read_bytes(), 50123))
    assert run_case(ul.read, p) in ("read", "error")


def test_fuzz_ros1_bag(tmp_path: Path, real_log) -> None:
    out = fuzz(real_log(BAG).read_bytes(), read_log, tmp_path, "x.bag", 2000)
    assert out["read"] > 0


@pytest.fixture(scope="module")
def small_ros2(tmp_path_factory, real_log) -> dict[str, Path]:
    """The first 60 s of the real bag's IMU and fixes as a ROS 2 sqlite3 bag and as MCAP."""
    bag = real_log(BAG)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = ros1.read(bag)
    from dataclasses import replace

    t_end = s.imus[0].time_us[0] + 60_000_000
    s = replace(
        s,
        imus=(s.imus[0].select(s.imus[0].time_us < t_end),),
        gnss=(s.gnss[0].select(s.gnss[0].time_us < t_end),),
        attitude_ref=(s.attitude_ref[0].select(s.attitude_ref[0].time_us < t_end),),
    )
    d = tmp_path_factory.mktemp("ros2")
    return {"db3": wros.write_ros2_bag(s, d / "db"), "mcap": wros.write_mcap_ros2(s, d / "x.mcap")}


def test_fuzz_ros2_db3(tmp_path: Path, small_ros2) -> None:
    bag = small_ros2["db3"]
    db = next(bag.glob("*.db3"))
    meta = (bag / "metadata.yaml").read_bytes()

    def as_folder(target: Path) -> Path:
        folder = target.parent / "bag"
        folder.mkdir()
        target.rename(folder / db.name)
        (folder / "metadata.yaml").write_bytes(meta)
        return folder

    fuzz(db.read_bytes(), read_log, tmp_path, db.name, 3000, wrap=as_folder)
    bare = tmp_path / "bare"
    bare.mkdir()
    fuzz(db.read_bytes(), mcap_ros2.read, bare, "x.db3", 3500)  # the bare file, too


def test_fuzz_mcap(tmp_path: Path, small_ros2) -> None:
    out = fuzz(small_ros2["mcap"].read_bytes(), read_log, tmp_path, "x.mcap", 4000)
    assert out["read"] > 0


def test_fuzz_dataflash(tmp_path: Path, real_log) -> None:
    out = fuzz(real_log(BIN).read_bytes(), read_log, tmp_path, "x.bin", 5000)
    assert out["read"] > 0
