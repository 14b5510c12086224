"""The readers' shared helpers, and the format tables built from compact specs."""

from __future__ import annotations

import struct

import numpy as np
from pymavlink import DFReader

from sinsnav.readers import dataflash as df
from sinsnav.readers.common import take
from sinsnav.readers.ros.decode import _LAYOUTS, _TWIST_COV, FIX_T, IMU_T, ODOM_T, _layout
from sinsnav.types import BaroData


def test_take_selects_every_column_and_keeps_none() -> None:
    t = np.array([10, 20, 30, 40], np.int64)
    alt = np.array([1.0, 2.0, 3.0, 4.0])
    mask = np.array([True, False, True, True])
    got = take(mask, time_us=t, alt_m=alt, pressure_pa=None)
    assert set(got) == {"time_us", "alt_m", "pressure_pa"}
    assert got["time_us"].tolist() == [10, 30, 40]
    assert got["alt_m"].tolist() == [1.0, 3.0, 4.0]
    assert got["pressure_pa"] is None
    by_index = take(np.array([3, 0]), time_us=t, alt_m=alt)
    assert by_index["time_us"].tolist() == [40, 10] and by_index["alt_m"].tolist() == [4.0, 1.0]
    # as a record's keyword arguments: the field that was None is filled (not logged)
    b = BaroData(**take(mask, time_us=t, alt_m=alt, pressure_pa=None), name="BARO")
    assert b.time_us.tolist() == [10, 30, 40] and np.isnan(b.pressure_pa).all()


def test_format_chars_match_pymavlink() -> None:
    ref = DFReader.FORMAT_TO_STRUCT
    assert set(df.FORMAT_CHARS) == set(ref)
    for ch, (fmt, mult, _) in ref.items():
        dtype, scale = df.FORMAT_CHARS[ch]
        assert np.dtype(dtype).itemsize == struct.calcsize("<" + fmt), ch
        assert scale == mult, ch
        if ch != "a":  # pymavlink reads "a" as 64 bytes, we as 32 int16
            want = "S" + fmt[:-1] if fmt.endswith("s") else "<" + fmt
            assert np.dtype(dtype) == np.dtype(want), ch


def test_ros_layout_specs() -> None:
    assert _layout("lla 3f8, status i1, child str, cov 36f8") == [
        ("lla", "f8", 3),
        ("status", "i1", 1),
        ("child", "str", 1),
        ("cov", "f8", 36),
    ]
    # sensor_msgs/Imu after its header: orientation (4) and angular velocity and linear
    # acceleration (3 each), each with a 3x3 covariance, all float64
    imu = _LAYOUTS[IMU_T]
    assert [k for _, k, _ in imu] == ["f8"] * 6 and sum(c for *_, c in imu) == 4 + 3 + 3 + 3 * 9
    # NavSatFix: status (int8, uint16), latitude/longitude/altitude, covariance, its type
    assert [(k, c) for _, k, c in _LAYOUTS[FIX_T]] == [
        ("i1", 1),
        ("u2", 1),
        ("f8", 3),
        ("f8", 9),
        ("u1", 1),
    ]
    # Odometry: child frame id, pose with covariance, then the twist with covariance
    assert _LAYOUTS[ODOM_T][0] == ("child", "str", 1)
    assert _LAYOUTS[ODOM_T][-3:] == _TWIST_COV == _layout("lin 3f8, ang 3f8, cov 36f8")


def test_implausible_imu_rows_with_the_whole_array_checked_first():
    from sinsnav.readers.common import MAX_GYRO_RAD_S, _beyond

    rng = np.random.default_rng(3)
    v = rng.normal(size=(50_000, 3))
    assert not _beyond(v, MAX_GYRO_RAD_S).any()  # the fast path: nothing beyond
    v[[10, 20, 30]] = [[MAX_GYRO_RAD_S * 1.01, 0, 0], [0, -MAX_GYRO_RAD_S * 2, 0], [np.nan, 0, 0]]
    want = np.abs(v).max(axis=1) > MAX_GYRO_RAD_S  # the per-row test it replaces
    assert np.array_equal(_beyond(v, MAX_GYRO_RAD_S), want)
    assert np.flatnonzero(want).tolist() == [10, 20]  # NaN is not "beyond" (refused elsewhere)
    assert _beyond(np.empty((0, 3)), 1.0).shape == (0,)
