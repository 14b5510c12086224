"""Clocks: the log clock against GPS time, and every stamp of a stream moved onto GPS time by
one generic routine (a series the routine does not name is moved too, a new one included)."""

from __future__ import annotations

import dataclasses
import typing

import numpy as np
import pytest

from sinsnav import types as st
from sinsnav.time import CLOCK_CORRECT_MIN, LogClock, gps_offset_s, rescale_stamps, week_tow
from sinsnav.types import (
    AttitudeRef,
    BaroData,
    CameraEvents,
    Gap,
    GnssData,
    ImuData,
    LogStream,
    MagData,
    OdometryData,
    PositionRef,
)

RATE = 1.0832  # the erle PXF boards: GPS seconds per log-clock second
T0_US = 35_000_000


def _t(n: int, step_us: int, start_us: int = T0_US) -> np.ndarray:
    return start_us + step_us * np.arange(n, dtype=np.int64)


def _stream() -> LogStream:
    """A stream with every field that holds series (or stamps) populated."""
    n = 50
    imu = ImuData(_t(n, 2500), np.zeros((n, 3)), np.tile([0.0, 0.0, -9.81], (n, 1)))
    imu2 = ImuData(
        _t(n, 2500, T0_US + 1000), np.zeros((n, 3)), np.zeros((n, 3)), instance=1, name="IMU2"
    )
    g = GnssData(
        _t(10, 200_000),
        np.full(10, 47.0),
        np.full(10, 8.0),
        np.full(10, 400.0),
        np.zeros((10, 3)),
        np.ones(10, bool),
        np.full(10, 3),
    )
    return LogStream(
        source="x.bin",
        format="test",
        imus=(imu, imu2),
        gnss=(g,),
        mags=(MagData(_t(20, 10_000), np.ones((20, 3))),),
        baros=(BaroData(_t(20, 10_000, T0_US + 3000), np.arange(20.0)),),
        odometry=(OdometryData(_t(20, 10_000, T0_US + 4000), np.ones(20), np.zeros(20)),),
        camera=CameraEvents(_t(3, 500_000), np.arange(3)),
        attitude_ref=(AttitudeRef(_t(20, 10_000), np.zeros(20), np.zeros(20), np.zeros(20)),),
        position_ref=(
            PositionRef(_t(5, 100_000), np.full(5, 47.0), np.full(5, 8.0), np.full(5, 400.0)),
        ),
        gaps=(Gap("IMU", T0_US + 40_000, T0_US + 900_000),),
    )


def _stamps(obj, path="stream"):
    """(path, value) of every ``*_us`` field reachable through dataclass fields and tuples."""
    if isinstance(obj, tuple):
        for k, x in enumerate(obj):
            yield from _stamps(x, f"{path}[{k}]")
    elif dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if f.name.endswith("_us"):
                yield f"{path}.{f.name}", v
            else:
                yield from _stamps(v, f"{path}.{f.name}")


def _moved(old_us, clock: LogClock):
    return np.round(clock.ref_us + (np.asarray(old_us, float) - clock.ref_us) * clock.rate)


def _series_types(annotation) -> set[type]:
    """The stream record types an annotation holds (through tuples and unions)."""
    args = typing.get_args(annotation)
    found = {a for a in args if isinstance(a, type) and issubclass(a, (st._Series, Gap))}
    if isinstance(annotation, type) and issubclass(annotation, (st._Series, Gap)):
        found.add(annotation)
    for a in args:
        found |= _series_types(a)
    return found


def test_the_fixture_populates_every_series_field_of_the_stream():
    """A new series field of LogStream fails here until the fixture (and so the test of the
    rescaling below) covers it."""
    hints = typing.get_type_hints(LogStream, vars(st))
    s = _stream()
    series_fields = [k for k, a in hints.items() if _series_types(a)]
    assert {
        "imus",
        "gnss",
        "mags",
        "baros",
        "camera",
        "attitude_ref",
        "position_ref",
        "gaps",
    } <= set(series_fields)
    for k in series_fields:
        v = getattr(s, k)
        assert v is not None and (not isinstance(v, tuple) or len(v)), f"fixture lacks {k}"


def test_every_stamp_of_the_stream_moves_onto_gps_time():
    s = _stream()
    clock = LogClock(RATE, int(s.imus[0].time_us[0]))
    new = rescale_stamps(s, clock)
    old_stamps, new_stamps = dict(_stamps(s)), dict(_stamps(new))
    assert old_stamps.keys() == new_stamps.keys()
    assert len(old_stamps) == 11  # 2 IMUs, GNSS, mag, baro, odometry, camera, att, pos, gap x2
    for k, v in old_stamps.items():
        np.testing.assert_array_equal(new_stamps[k], _moved(v, clock), err_msg=k)
        assert not np.array_equal(new_stamps[k], v), k  # every one actually moved
    # the barometer in particular (it used to stay on the log clock: 10 s late on the glitch
    # log, 21 s on Loiter_RTL)
    assert new.baros[0].t[-1] - s.baros[0].t[-1] == pytest.approx(
        (RATE - 1) * (s.baros[0].t[-1] - s.imus[0].t[0]), abs=1e-6
    )
    # values other than stamps are untouched, the series still validated and typed
    np.testing.assert_array_equal(new.baros[0].alt_m, s.baros[0].alt_m)
    assert type(new.camera) is CameraEvents and new.meta is s.meta
    assert new.imus[0].time_us[0] == s.imus[0].time_us[0]  # the shared instant stays


def test_a_new_series_type_and_field_is_moved_without_being_named():
    """A series the rescaling was never told about: a new type with a second stamp field, in
    a new field of an extended stream, alone and in a tuple."""

    @dataclasses.dataclass(frozen=True, eq=False)
    class WindData(st._Series):
        time_us: np.ndarray
        speed_mps: np.ndarray
        gust_end_us: np.ndarray
        source: str = ""

    @dataclasses.dataclass(frozen=True, eq=False)
    class ExtendedStream(LogStream):
        winds: tuple[WindData, ...] = ()
        anemometer: WindData | None = None

    w = WindData(_t(4, 1_000_000), np.arange(4.0), _t(4, 1_000_000, T0_US + 500_000))
    base = _stream()
    s = ExtendedStream(
        **{f.name: getattr(base, f.name) for f in dataclasses.fields(base)},
        winds=(w,),
        anemometer=w,
    )
    clock = LogClock(RATE, T0_US)
    new = rescale_stamps(s, clock)
    assert type(new) is ExtendedStream
    for got in (new.winds[0], new.anemometer):
        np.testing.assert_array_equal(got.time_us, _moved(w.time_us, clock))
        np.testing.assert_array_equal(got.gust_end_us, _moved(w.gust_end_us, clock))
        np.testing.assert_array_equal(got.speed_mps, w.speed_mps)


def test_a_clock_that_is_not_corrected_leaves_the_stream_as_it_is():
    s = _stream()
    assert rescale_stamps(s, LogClock(1.0, T0_US)) is s
    one = dataclasses.replace(s, meta={"clock_rate_vs_gps": 1.0 + CLOCK_CORRECT_MIN / 2})
    assert not LogClock.of(one, T0_US).corrected
    for bad in (None, float("nan"), float("inf")):
        assert not LogClock.of(
            dataclasses.replace(s, meta={"clock_rate_vs_gps": bad}), T0_US
        ).corrected
    off = LogClock.of(dataclasses.replace(s, meta={"clock_rate_vs_gps": RATE}), T0_US)
    assert off.corrected and off.rate == RATE and off.ref_us == T0_US


def test_log_clock_conversions():
    c = LogClock(RATE, T0_US)
    t = np.array([35.0, 100.0, 632.0])
    np.testing.assert_allclose(c.to_gps(t), 35.0 + (t - 35.0) * RATE)
    np.testing.assert_allclose(c.to_log(c.to_gps(t)), t, rtol=0, atol=1e-9)
    assert c.log_s(c.to_gps(100.0)) == 100.0  # to the microsecond
    assert c.solve_s(100_000_000) == pytest.approx(35.0 + 65.0 * RATE)
    rows = [(c.to_gps(50.0), "gnss_pos", "pn", 0.1), (c.to_gps(60.0), "baro", "bd", 0.2)]
    back = c.rows_to_log(rows)
    assert [round(r[0], 9) for r in back] == [50.0, 60.0] and back[1][1:] == rows[1][1:]
    ident = LogClock(1.0, T0_US)
    assert ident.rows_to_log(rows) is rows and ident.log_s(12.3456789) == 12.3456789
    assert ident.solve_s(12_345_678) == 12.345678


def test_gps_offset_and_week_tow():
    n = 10
    t_us = _t(n, 200_000)
    week = np.full(n, 2100)
    tow_ms = 345_600_000 + 200 * np.arange(n)
    g = GnssData(
        t_us,
        np.full(n, 47.0),
        np.full(n, 8.0),
        np.full(n, 400.0),
        np.zeros((n, 3)),
        np.ones(n, bool),
        np.full(n, 3),
        gps_week=week,
        gps_tow_ms=tow_ms,
    )
    off = gps_offset_s(g, delay_s=0.1)
    assert off == pytest.approx(2100 * 604800.0 + 345600.0 - (35.0 - 0.1))
    w, tow = week_tow(np.array([off + 35.0 - 0.1, off + 35.0 - 0.1 + 604800.0]))
    assert w.tolist() == [2100, 2101] and tow == pytest.approx([345600.0, 345600.0])
    no_time = dataclasses.replace(g, gps_week=None, gps_tow_ms=None)
    assert gps_offset_s(no_time, 0.0) is None
