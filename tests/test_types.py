"""The common stream's own checks: what a log lacks is said precisely."""

from __future__ import annotations

import numpy as np
import pytest

from sinsnav.errors import MissingDataError
from sinsnav.types import GnssData, ImuData, LogStream


def _imu() -> ImuData:
    return ImuData(np.arange(10, dtype=np.int64) * 1000, np.zeros((10, 3)), np.zeros((10, 3)))


def _gnss(fix_type) -> GnssData:
    n = len(fix_type)
    return GnssData(
        np.arange(n, dtype=np.int64) * 200_000,
        np.full(n, 47.0),
        np.full(n, 8.0),
        np.full(n, 400.0),
        np.zeros((n, 3)),
        np.ones(n, bool),
        np.asarray(fix_type),
    )


def test_no_gnss_logged_and_no_3d_fix_are_told_apart():
    with pytest.raises(MissingDataError, match=r"x\.bin: no GNSS logged"):
        LogStream("x.bin", "test", (_imu(),)).primary_gnss()
    two_d = LogStream("x.bin", "test", (_imu(),), gnss=(_gnss([0, 1, 2, 2]),))
    with pytest.raises(
        MissingDataError,
        match=r"no 3D fix in the log's 4 GNSS records "
        r"\(fix type 2 at best; a 3D fix is type 3\)",
    ):
        two_d.primary_gnss()
    untyped = LogStream("x.bin", "test", (_imu(),), gnss=(_gnss([-1, -1]),))
    with pytest.raises(MissingDataError, match=r"2 GNSS records \(no fix type;"):
        untyped.primary_gnss()
    best = _gnss([3, 3, 3])
    s = LogStream("x.bin", "test", (_imu(),), gnss=(_gnss([3, 0, 0]), best))
    assert s.primary_gnss() is best
