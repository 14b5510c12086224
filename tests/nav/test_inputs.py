"""What a log is solved from (nav.inputs.prepare): the chosen IMU, every series on the solve
clock where the log clock runs off GPS time, the triggers moved exactly, the heading resets
moved too; one-line errors for what is missing."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sinsnav.config import resolve
from sinsnav.errors import MissingDataError
from sinsnav.nav.inputs import prepare
from sinsnav.types import BaroData, CameraEvents, GnssData, ImuData, LogStream

CFG = resolve()
RATE = 1.0832


def _stream(rate=None, n_imu: int = 2000) -> LogStream:
    t_imu = 50_000_000 + 5000 * np.arange(n_imu, dtype=np.int64)
    f = np.tile([0.0, 0.0, -9.80665], (n_imu, 1))
    imus = (
        ImuData(t_imu, np.zeros((n_imu, 3)), f, name="IMU"),
        ImuData(
            t_imu + 1000,
            np.zeros((n_imu, 3)),
            f,
            instance=1,
            name="IMU2",
            temperature_c=np.full(n_imu, 31.0),
        ),
    )
    n = 50
    g = GnssData(
        50_000_000 + 200_000 * np.arange(n, dtype=np.int64),
        np.full(n, 47.0),
        np.full(n, 8.0),
        np.full(n, 400.0),
        np.zeros((n, 3)),
        np.ones(n, bool),
        np.full(n, 3),
    )
    baro = BaroData(50_000_000 + 100_000 * np.arange(100, dtype=np.int64), np.full(100, 20.0))
    cam = CameraEvents(np.array([52_000_001, 55_000_003], np.int64), np.array([1, 2]))
    meta = {"attitude_resets": [(55_000_000, 3.0)]}
    if rate is not None:
        meta["clock_rate_vs_gps"] = rate
    return LogStream(
        "x.bin",
        "test",
        imus,
        gnss=(g,),
        baros=(baro,),
        camera=cam,
        meta=meta,
        imu_to_vehicle_rpy_deg=(0.0, 0.0, 90.0),
    )


def test_the_chosen_imu_on_the_log_clock_as_it_is():
    s = _stream()
    inp = prepare(s, CFG, imu_instance=1)
    assert inp.imu_log is s.imus[1] and not inp.clock.corrected and inp.stream is s
    np.testing.assert_array_equal(inp.imu.t, s.imus[1].t)
    assert inp.rate_hz == 50.0 and inp.imu_rate_hz == pytest.approx(200.0)
    assert prepare(s, CFG, rate_hz=10.0).rate_hz == 10.0
    np.testing.assert_allclose(inp.mat_bv @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)
    np.testing.assert_array_equal(inp.cam_t, s.camera.t)
    assert inp.heading_resets == [(55.0, 3.0)]
    assert inp.rest.all() and inp.aiding.baro is not None


def test_a_slow_log_clock_puts_every_input_on_gps_time():
    s = _stream(RATE)
    inp = prepare(s, CFG, imu_instance=1)
    c = inp.clock
    assert c.corrected and c.rate == RATE and c.ref_us == s.imus[1].time_us[0]
    assert inp.imu_log is s.imus[1]  # as read: for the temperature and the summary
    np.testing.assert_allclose(inp.imu.t, c.to_gps(s.imus[1].t), atol=1e-6)
    assert inp.imu_rate_hz == pytest.approx(200.0 / RATE, rel=1e-4)
    assert inp.rate_hz == 50.0  # output rows per log-clock second
    g, b = s.gnss[0], s.baros[0]
    np.testing.assert_allclose(inp.aiding.position.times, c.to_gps(g.t), atol=1e-6)
    np.testing.assert_allclose(inp.stream.baros[0].t, c.to_gps(b.t), atol=1e-6)
    np.testing.assert_array_equal(inp.cam_t, c.to_gps(s.camera.t))  # exact, not rounded
    assert inp.heading_resets == [(pytest.approx(c.to_gps(55.0)), 3.0)]


def test_what_is_missing_is_said():
    s = _stream()
    with pytest.raises(MissingDataError, match=r"x\.bin: IMU has only 5 samples"):
        prepare(dataclasses.replace(s, imus=(s.imus[0].select(np.arange(5)),)), CFG)
    with pytest.raises(MissingDataError, match="no IMU instance 4"):
        prepare(s, CFG, imu_instance=4)
    with pytest.raises(MissingDataError, match="no GNSS logged"):
        prepare(dataclasses.replace(s, gnss=()), CFG)
