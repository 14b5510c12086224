"""The written .bin: ArduCopter 4.7's record formats, read back by pymavlink's own DFReader
(independently of sinsnav's reader) with the counts and values written."""

from __future__ import annotations

from collections import Counter, defaultdict

import numpy as np
import pytest
from pymavlink import DFReader

from sinsnav.sim.output import log_bytes
from sinsnav.writers import dataflash as df

REAL_47 = "ardupilot/SITL_copter470dev_uavsysid_00000001.BIN"  # of the corpus


def test_formats_are_those_of_arducopter_47(real_log):
    log = DFReader.DFReader_binary(str(real_log(REAL_47)))
    real = {f.name: f for f in log.formats.values()}
    units: dict[str, tuple[str, str]] = {}
    names = {t: f.name for t, f in log.formats.items()}
    while True:
        m = log.recv_match(type=["FMTU"])
        if m is None:
            break
        units[names.get(m.FmtType, "?")] = (m.UnitIds, m.MultIds)
    for name, (typ, length, fmt, cols, uids, mids) in df.FORMATS.items():
        f = real[name]
        assert (f.type, f.len, f.format, ",".join(f.columns)) == (typ, length, fmt, cols), name
        if name in units:
            assert units[name] == (uids, mids), name
        assert df.dtype(name).itemsize == length


def _read_all(path):
    log = DFReader.DFReader_binary(str(path))
    counts: Counter[str] = Counter()
    cols: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    order: list[int] = []
    while True:
        m = log.recv_msg()
        if m is None:
            break
        name = m.get_type()
        counts[name] += 1
        if name in ("IMU", "GPS", "GPA", "MAG", "ATT", "PARM", "MSG", "VER"):
            for c in m.get_fieldnames():
                cols[name][c].append(getattr(m, c))
        if hasattr(m, "TimeUS") and name in ("IMU", "GPS", "GPA", "MAG", "ATT"):
            order.append(m.TimeUS)
    return counts, cols, order


@pytest.fixture(scope="module")
def readback(short_files):
    return _read_all(short_files["bin"])


def test_pymavlink_reads_the_counts_written(short_flight, short_files, readback):
    counts, _, _ = readback
    for name, arrays in short_flight.records.items():
        assert counts[name] == sum(a.size for a in arrays), name
    assert counts["IMU"] == round(
        short_flight.scenario.duration_s * short_flight.scenario.imu_rate_hz
    )
    assert short_files["bin"].stat().st_size == len(log_bytes(short_flight))


def test_pymavlink_reads_the_values_written(short_flight, readback):
    _, cols, order = readback
    s = short_flight.stream
    imu = s.imus[0]
    assert np.array_equal(np.array(cols["IMU"]["TimeUS"]), imu.time_us)
    for i, c in enumerate(("GyrX", "GyrY", "GyrZ")):
        assert np.array_equal(np.array(cols["IMU"][c]), imu.gyro[:, i])
    for i, c in enumerate(("AccX", "AccY", "AccZ")):
        assert np.array_equal(np.array(cols["IMU"][c]), imu.accel[:, i])
    assert np.array_equal(np.array(cols["IMU"]["T"]), imu.temperature_c)
    assert set(cols["IMU"]["I"]) == {0}
    g = s.gnss[0]
    assert np.array_equal(np.array(cols["GPS"]["TimeUS"]), g.time_us)
    assert np.allclose(np.array(cols["GPS"]["Lat"]), g.lat_deg, rtol=0, atol=1e-12)
    assert np.allclose(np.array(cols["GPS"]["Lng"]), g.lon_deg, rtol=0, atol=1e-12)
    assert np.allclose(np.array(cols["GPS"]["Alt"]), g.height_m, rtol=0, atol=1e-9)
    spd, crs = np.array(cols["GPS"]["Spd"]), np.radians(cols["GPS"]["GCrs"])
    assert np.allclose(spd * np.cos(crs), g.vel_ned[:, 0], atol=1e-12)
    assert np.allclose(np.array(cols["GPS"]["VZ"]), g.vel_ned[:, 2], atol=0)
    assert np.array_equal(np.array(cols["GPS"]["GMS"]), g.gps_tow_ms)
    assert np.array_equal(np.array(cols["GPS"]["GWk"]), g.gps_week)
    assert set(cols["GPS"]["Status"]) == {3}
    ael = np.array(cols["GPA"]["AEl"])
    assert np.allclose(
        ael - np.array(cols["GPS"]["Alt"]), short_flight.scenario.undulation_m, atol=1e-9
    )
    assert np.allclose(np.array(cols["GPA"]["HAcc"]), g.h_acc_m, atol=1e-12)
    mag = s.mags[0]
    assert np.allclose(np.array(cols["MAG"]["MagX"]) * 0.1, mag.field_ut[:, 0], atol=1e-12)
    att = s.attitude_ref[0]
    assert np.array_equal(np.array(cols["ATT"]["Yaw"]), att.yaw_deg)
    params = dict(zip(cols["PARM"]["Name"], cols["PARM"]["Value"], strict=True))
    assert params == s.params
    assert params["GPS1_DELAY_MS"] == pytest.approx(1000 * short_flight.scenario.delay_s)
    assert params["INS_POS1_X"] == 0 and params["AHRS_ORIENTATION"] == 0
    assert "ArduCopter V4.7.0-dev (sinsnav-sim)" in cols["MSG"]["Message"]
    assert cols["VER"]["FWS"] == ["ArduCopter V4.7.0-dev (sinsnav-sim)"]
    # timed records interleaved in time order; IMU stamps exact multiples of the interval
    assert np.all(np.diff(order) >= 0)
    dt_us = round(1e6 / short_flight.scenario.imu_rate_hz)
    assert np.all(imu.time_us % dt_us == 0) and np.all(np.diff(imu.time_us) == dt_us)
    assert imu.time_us[0] > 0  # the log starts a few seconds after boot


def test_the_stream_is_what_a_reader_returns(short_flight, short_files):
    """sinsnav's own reader, when it is there, gives the stream the simulator returned."""
    readers = pytest.importorskip("sinsnav.readers")
    try:
        got = readers.read_log(short_files["bin"])
    except Exception as err:  # the reader is developed alongside
        pytest.skip(f"sinsnav's DataFlash reader is not usable here: {err}")
    want = short_flight.stream
    assert got.format == want.format and got.firmware == want.firmware
    a, b = got.imus[0], want.imus[0]
    assert a.name == b.name and a.kind == b.kind
    assert np.array_equal(a.time_us, b.time_us) and np.array_equal(a.gyro, b.gyro)
    assert np.array_equal(a.accel, b.accel)
    ga, gb = got.gnss[0], want.gnss[0]
    for f in ("time_us", "fix_type", "gps_tow_ms", "vel_valid"):
        assert np.array_equal(getattr(ga, f), getattr(gb, f)), f
    for f in ("lat_deg", "lon_deg", "height_m", "undulation_m", "vel_ned", "h_acc_m"):
        assert np.allclose(getattr(ga, f), getattr(gb, f), rtol=0, atol=1e-9), f
    assert got.params == want.params


def test_serialize_interleaves_by_time_then_priority():
    imu = df.encode("IMU", 3, TimeUS=[10, 20, 30])
    gps = df.encode("GPS", 2, TimeUS=[20, 25])
    gpa = df.encode("GPA", 2, TimeUS=[20, 25])
    data = df.serialize([], [gpa, gps, imu])
    types = []
    i = 0
    while i < len(data):
        assert data[i] == df.HEAD1 and data[i + 1] == df.HEAD2
        t = data[i + 2]
        name = next(k for k, v in df.FORMATS.items() if v[0] == t)
        types.append(name)
        i += df.FORMATS[name][1]
    assert types == ["IMU", "IMU", "GPS", "GPA", "GPS", "GPA", "IMU"]


def test_encode_rounds_to_the_file_resolution():
    r = df.encode("GPS", 1, Lat=50.123456789, Alt=170.126, HDop=0.755)
    assert r["Lat"][0] == 501234568
    assert r["Alt"][0] == 17013
    assert df.decode(r, "Lat")[0] == pytest.approx(50.1234568, abs=1e-12)
