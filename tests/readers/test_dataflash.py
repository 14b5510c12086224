"""The DataFlash reader: record for record against pymavlink's DFReader on every real log, the
common stream it builds (instances, units, frames), and damaged files (truncated, corrupt,
not a log, empty)."""

from __future__ import annotations

import array
import math
import struct
import warnings
from pathlib import Path

import corpus
import numpy as np
import pytest
from pymavlink import DFReader

from sinsnav.config import resolve
from sinsnav.errors import LogReadError, MissingDataError
from sinsnav.readers import dataflash as df
from sinsnav.readers import find_reader, read_log
from sinsnav.types import HeightDatum, ImuKind, LogStream

# the corpus's ArduPilot logs, by name (the real_log fixture gives the path)
LOGS = corpus.names("ardupilot", (".bin",))
LOG_IDS = [Path(n).name for n in LOGS]
SITL = "ardupilot/SITL_copter470dev_uavsysid_00000001.BIN"
TRUNC = "ardupilot/copter462_pixhawk4_truncated80k.bin"
C344 = "ardupilot/discuss_copter344rc1_pixhawk_log0036.bin"
LOITER = "ardupilot/erle_pxf_copter33dev_2014-11-06_Loiter_RTL.bin"
DUAL33 = "ardupilot/erle_pxf_copter33dev_2014-12-22_37_dualIMU.BIN"


@pytest.fixture
def path(request, real_log) -> Path:
    """The corpus log a test is parametrised with (indirect), by name."""
    return real_log(request.param)


# ---- pymavlink reference ---------------------------------------------------------------------

_REF: dict[Path, tuple[dict[str, int], dict[str, list[str]], dict[str, list[list]]]] = {}


def reference(path: Path):
    """(counts per type, columns per type, values per type) as pymavlink's DFReader reads them,
    record by record in file order (cached: every test of a log shares one pass)."""
    if path not in _REF:
        r = DFReader.DFReader_binary(str(path))
        counts: dict[str, int] = {}
        columns: dict[str, list[str]] = {}
        values: dict[str, list[list]] = {}
        while True:
            m = r.recv_msg()
            if m is None:
                break
            t = m.get_type()
            counts[t] = counts.get(t, 0) + 1
            if t not in columns:
                columns[t] = list(m._fieldnames)
                values[t] = []
            values[t].append([getattr(m, c) for c in columns[t]])
        r.close()
        _REF[path] = (counts, columns, values)
    return _REF[path]


def _same(ours: np.ndarray, ref: list) -> bool:
    if ours.dtype == object:
        return list(ours) == ref
    if ref and isinstance(ref[0], array.array):
        return np.array_equal(ours, np.array([list(v) for v in ref], dtype=ours.dtype))
    if ours.dtype.kind == "f":
        return np.array_equal(
            ours.astype(np.float64), np.array(ref, dtype=np.float64), equal_nan=True
        )
    return [int(x) for x in ours.tolist()] == [int(x) for x in ref]


@pytest.mark.parametrize("path", LOGS, ids=LOG_IDS, indirect=True)
def test_record_counts_match_pymavlink(path: Path) -> None:
    counts, _, _ = reference(path)
    log = df.index_log(path)
    assert log.counts() == counts
    assert log.record_count == sum(counts.values())


@pytest.mark.parametrize("path", LOGS, ids=LOG_IDS, indirect=True)
def test_values_match_pymavlink_record_for_record(path: Path) -> None:
    """Every column of every message type, every record, equal to pymavlink's value (exact
    for floats: same scaling arithmetic; strings by pymavlink's decoding rule)."""
    _, columns, values = reference(path)
    log = df.index_log(path)
    bad = []
    for name, cols in columns.items():
        rows = values[name]
        for i, col in enumerate(cols):
            ref = [row[i] for row in rows]
            if not _same(log.column(name, col), ref):
                bad.append(f"{name}.{col}")
    assert not bad, f"columns differing from pymavlink: {bad}"
    # the types the stream is built from are all there and were all compared
    used = {"IMU", "GPS", "PARM", "MSG"} & set(columns)
    assert used == {"IMU", "GPS", "PARM", "MSG"}


@pytest.mark.parametrize("path", LOGS, ids=LOG_IDS, indirect=True)
def test_stream_imus_and_gnss_are_pymavlinks(path: Path) -> None:
    """The stream's IMU instances and GNSS fixes carry pymavlink's values, numbered as the log
    numbers them, stamped on the boot clock (TimeUS, TimeMS*1000, old GPS T*1000)."""
    _, columns, values = reference(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = df.read(path)
    expect_imus: dict[int, list[list]] = {}
    for name, rows in values.items():
        cols = columns[name]
        if name in ("IMU", "IMU2", "IMU3"):
            for row in rows:
                rec = dict(zip(cols, row, strict=True))
                inst = rec["I"] if "I" in rec else {"IMU": 0, "IMU2": 1, "IMU3": 2}[name]
                t = rec["TimeUS"] if "TimeUS" in rec else rec["TimeMS"] * 1000
                expect_imus.setdefault(inst, []).append(
                    [
                        t,
                        rec["GyrX"],
                        rec["GyrY"],
                        rec["GyrZ"],
                        rec["AccX"],
                        rec["AccY"],
                        rec["AccZ"],
                        rec.get("T", rec.get("Temp", math.nan)),
                    ]
                )
    assert sorted(expect_imus) == [d.instance for d in s.imus]
    for d in s.imus:
        e = np.array(expect_imus[d.instance])
        assert d.kind is ImuKind.SAMPLE
        np.testing.assert_array_equal(d.time_us, e[:, 0].astype(np.int64))
        np.testing.assert_array_equal(d.gyro, e[:, 1:4])
        np.testing.assert_array_equal(d.accel, e[:, 4:7])
        np.testing.assert_array_equal(d.temperature_c, e[:, 7])
    gps = values["GPS"]
    cols = columns["GPS"]
    recs = [dict(zip(cols, r, strict=True)) for r in gps]
    recs = [r for r in recs if r.get("I", 0) == 0]
    g = s.gnss[0]
    t = [r["TimeUS"] if "TimeUS" in r else r["T"] * 1000 for r in recs]
    np.testing.assert_array_equal(g.time_us, t)
    np.testing.assert_array_equal(g.lat_deg, [r["Lat"] for r in recs])
    np.testing.assert_array_equal(g.height_m, [r["Alt"] for r in recs])
    assert g.height_datum is HeightDatum.MSL
    crs = np.radians([r["GCrs"] for r in recs])
    spd = np.array([r["Spd"] for r in recs])
    np.testing.assert_allclose(g.vel_ned[:, 0], spd * np.cos(crs), atol=1e-12)
    np.testing.assert_allclose(g.vel_ned[:, 1], spd * np.sin(crs), atol=1e-12)
    np.testing.assert_array_equal(g.vel_ned[:, 2], [r["VZ"] for r in recs])
    np.testing.assert_array_equal(g.fix_type, [r["Status"] for r in recs])
    np.testing.assert_array_equal(g.vel_valid, np.array([r["Status"] for r in recs]) >= 3)
    week = np.array([r.get("GWk", r.get("Week")) for r in recs])
    tow = np.array([r.get("GMS", r.get("TimeMS")) for r in recs])
    np.testing.assert_array_equal(g.gps_week, np.where(week > 0, week, -1))
    np.testing.assert_array_equal(g.gps_tow_ms, np.where(week > 0, tow, -1))
    # parameters: last value wins
    params = {}
    for row in values.get("PARM", []):
        rec = dict(zip(columns["PARM"], row, strict=True))
        params[rec["Name"]] = rec["Value"]
    assert s.params == params


# ---- units, frames, instances ----------------------------------------------------------------


@pytest.mark.parametrize(
    "path", [SITL, TRUNC, C344, LOITER], ids=lambda n: Path(n).name, indirect=True
)
def test_stationary_start_reads_minus_g_in_frd(path: Path) -> None:
    """Specific force at rest in body FRD is (0, 0, -g): the reader must not flip the sign."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = df.read(path)
    for d in s.imus:
        first = d.t < d.t[0] + 0.4  # the truncated log holds 0.4 s
        f = np.median(d.accel[first], axis=0)
        assert f[2] == pytest.approx(-9.80665, abs=0.3), (d.name, f)
        assert np.hypot(f[0], f[1]) < 1.2, (d.name, f)  # a few degrees of ground tilt
        assert np.linalg.norm(f) == pytest.approx(9.80665, abs=0.3)
        assert np.abs(np.median(d.gyro[first], axis=0)).max() < 0.05  # rad/s, not deg/s


def test_field_versions(real_log) -> None:
    """4.x instance field and T, 3.4 IMU2 with Temp, 3.3 without temperature."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sitl, c344, dual = (df.read(real_log(n)) for n in (SITL, C344, DUAL33))
    assert [(d.name, d.instance) for d in sitl.imus] == [("IMU[0]", 0), ("IMU[1]", 1)]
    assert [(d.name, d.instance) for d in c344.imus] == [("IMU", 0), ("IMU2", 1)]
    assert [(d.name, d.instance) for d in dual.imus] == [("IMU", 0), ("IMU2", 1)]
    assert np.isfinite(sitl.imus[1].temperature_c).all()
    assert 28.0 < np.nanmax(c344.imu(1).temperature_c) < 40.0
    assert np.isnan(dual.imu(1).temperature_c).all()
    assert c344.imu(1) is c344.imus[1]
    with pytest.raises(MissingDataError, match="no IMU instance 3"):
        c344.imu(3)
    with pytest.raises(MissingDataError, match=str(real_log(C344))):
        df.read(real_log(C344), imu=2)
    # old GPS: boot time from T, GPS time of week from TimeMS
    d = dual.gnss[0]
    assert d.time_us[0] == 33528 * 1000 and d.gps_tow_ms[0] == 144730200
    assert d.gps_week[0] == 1824
    # GPA accuracies matched to their GPS record; UBX3 for 3.3
    assert np.isfinite(c344.gnss[0].h_acc_m).all() and np.isfinite(d.h_acc_m).all()
    # GPA AEl gives the undulation (Braunschweig, about 45 m); SITL has none (0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t = df.read(real_log(TRUNC))
    assert t.gnss[0].undulation_m[0] == pytest.approx(45.41, abs=0.01)
    assert np.isnan(c344.gnss[0].undulation_m).all()
    # magnetometer milligauss -> microtesla: Earth's field is 25-65 uT
    for s in (sitl, c344, dual):
        norm = np.linalg.norm(s.mags[0].field_ut, axis=1)
        assert 20 < np.median(norm) < 70
    assert [a.name for a in c344.attitude_ref] == ["ATT", "AHR2", "NKF1"]
    assert [a.name for a in sitl.attitude_ref] == ["ATT", "AHR2", "XKF1"]
    assert [a.name for a in dual.attitude_ref] == ["ATT", "AHR2", "EKF1"]
    assert [p.name for p in c344.position_ref] == ["POS", "AHR2"]
    # XKF1 core 0 only
    assert len(sitl.attitude_ref[2]) == df.index_log(real_log(SITL)).count("XKF1") // 2
    assert sitl.firmware == "ArduCopter V4.7.0-dev" and sitl.vehicle_type == "copter"
    assert c344.firmware == "APM:Copter V3.4.4-rc1"


def test_duplicate_time_stamps_dropped_with_a_count(tmp_path: Path, real_log) -> None:
    """An IMU record written twice is dropped once, with a warning that counts it; the real
    3.3 dual-IMU log repeats ATT stamps."""
    buf = np.fromfile(real_log(C344), np.uint8)
    log = df.index_log(real_log(C344))
    o = int(log.offsets("IMU")[100])
    ln = log.formats["IMU"].length
    dup = np.concatenate([buf[: o + ln], buf[o : o + ln], buf[o + ln :]])
    p = tmp_path / "dup.bin"
    dup.tofile(p)
    with pytest.warns(UserWarning, match=r"IMU: dropped 1 of 3756 samples"):
        s = df.read(p)
    assert len(s.imu(0)) == 3755
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        df.read(real_log(DUAL33))
    assert any("ATT: dropped 375 of 5298" in str(w.message) for w in caught)


def test_gaps_detected(real_log) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = df.read(real_log(LOITER))
    imu_gaps = [g for g in s.gaps if g.series == "IMU"]
    assert len(imu_gaps) == 1 and imu_gaps[0].duration_s == pytest.approx(22.25, abs=0.01)


# ---- damaged and foreign files ---------------------------------------------------------------


def test_truncated_log_yields_data_and_a_warning(real_log) -> None:
    with pytest.warns(UserWarning, match=rf"{real_log(TRUNC)}.*truncated.*byte 81918"):
        s = df.read(real_log(TRUNC))
    assert s.truncated and s.meta["truncated_at"] == 81918
    assert [len(d) for d in s.imus] == [10, 10] and len(s.gnss[0]) == 2
    assert any("truncated" in w and "81918" in w for w in s.warnings)


def test_cut_inside_a_record(tmp_path: Path, real_log) -> None:
    """A log cut at an arbitrary byte keeps every record before the cut."""
    buf = np.fromfile(real_log(C344), np.uint8)
    full = df.index_log(real_log(C344))
    cut = buf.size // 2 + 7
    p = tmp_path / "cut.bin"
    buf[:cut].tofile(p)
    with pytest.warns(UserWarning, match=rf"{p}.*truncated.*at byte \d+"):
        s = df.read(p)
    offs = full.offsets("IMU")
    expect = int(np.sum(offs + full.formats["IMU"].length <= cut))
    assert len(s.imu(0)) == expect
    assert s.truncated and full.truncated_at is None


def test_corrupt_bytes_in_the_middle_resync(tmp_path: Path, real_log) -> None:
    """Garbage overwriting the middle (with a planted fake header) costs only the records it
    touches; the walk resynchronises on the first real record after it."""
    buf = np.fromfile(real_log(C344), np.uint8)
    clean = df.index_log(real_log(C344))
    a, n = buf.size // 2, 300
    rng = np.random.default_rng(1)
    bad = buf.copy()
    bad[a : a + n] = rng.integers(0, 256, n, dtype=np.uint8)
    imu_id = clean.formats["IMU"].type
    bad[a + 50 : a + 53] = [0xA3, 0x95, imu_id]  # a header whose record leads into garbage
    p = tmp_path / "corrupt.bin"
    bad.tofile(p)
    with pytest.warns(UserWarning, match=r"skipped \d+ bytes"):
        s = df.read(p)
    got = df.index_log(p)
    all_clean = np.sort(np.concatenate([clean.offsets(k) for k in clean.names()]))
    expect = all_clean[(all_clean < a) | (all_clean >= a + n)]
    all_got = np.sort(np.concatenate([got.offsets(k) for k in got.names()]))
    np.testing.assert_array_equal(all_got, expect)
    lost = int(np.sum((clean.offsets("IMU") >= a) & (clean.offsets("IMU") < a + n)))
    assert len(s.imu(0)) == 3755 - lost
    assert not s.truncated


def test_inserted_garbage_resyncs(tmp_path: Path, real_log) -> None:
    buf = np.fromfile(real_log(SITL), np.uint8)
    clean = df.index_log(real_log(SITL))
    o = int(clean.offsets("IMU")[400]) + 20  # inside an IMU record
    junk = np.array([0xA3, 0x95, 0x80, 1, 2, 3, 0xA3, 0x95] + [7] * 29, np.uint8)
    p = tmp_path / "inserted.bin"
    np.concatenate([buf[:o], junk, buf[o:]]).tofile(p)
    with pytest.warns(UserWarning, match="skipped"):
        s = df.read(p)
    counts = df.index_log(p).counts()
    # the record cut by the insertion is lost (its tail is taken for garbage), nothing else
    diff = {k: clean.counts()[k] - counts.get(k, 0) for k in clean.counts()}
    assert sum(diff.values()) <= 2 and diff["IMU"] <= 1
    assert len(s.imu(0)) + len(s.imu(1)) >= 2 * 913 - 1


def test_not_a_log_and_empty_file(tmp_path: Path, real_log) -> None:
    text = tmp_path / "notes.bin"
    text.write_text("this is not a flight log\n" * 100)
    with pytest.raises(LogReadError, match=rf"{text}.*not an ArduPilot DataFlash log"):
        read_log(text)
    with pytest.raises(LogReadError, match=rf"{text}.*not an ArduPilot DataFlash log"):
        df.read(text)
    empty = tmp_path / "empty.bin"
    empty.write_bytes(b"")
    with pytest.raises(LogReadError, match=rf"{empty}.*empty"):
        read_log(empty)
    with pytest.raises(LogReadError, match=rf"{empty}.*empty"):
        df.read(empty)
    with pytest.raises(LogReadError, match="no such file"):
        df.read(tmp_path / "missing.bin")
    px4 = real_log("px4/cubeorange_px4v1.15_hover_rtk_ascend.ulg")
    if px4.exists():
        assert not df.sniff(px4, px4.read_bytes()[:4096])
        with pytest.raises(LogReadError, match="not an ArduPilot DataFlash log"):
            df.read(px4)


@pytest.mark.parametrize("path", LOGS, ids=LOG_IDS, indirect=True)
def test_registry_picks_this_reader(path: Path) -> None:
    assert find_reader(path).name == df.FORMAT_NAME


def test_log_without_imu_is_readable(tmp_path: Path, real_log) -> None:
    p = tmp_path / "no_imu.bin"
    strip_types(real_log(C344), p, {"IMU", "IMU2"})
    s = df.read(p)
    assert s.imus == () and len(s.gnss[0]) == 753
    with pytest.raises(MissingDataError, match="no IMU"):
        s.imu()


def strip_types(src: Path, dst: Path, names: set[str]) -> None:
    """Write a copy of a log without the records of some message types."""
    buf = np.fromfile(src, np.uint8)
    log = df.index_log(src)
    keep = np.ones(buf.size, bool)
    for name in names:
        ln = log.formats[name].length
        for o in log.offsets(name).tolist():
            keep[o : o + ln] = False
    buf[keep].tofile(dst)


# ---- navigation parameters -------------------------------------------------------------------


def test_log_config_from_real_logs(real_log) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t, sitl, c344 = (df.read(real_log(n)) for n in (TRUNC, SITL, C344))
    # 4.6 u-blox M8 (HW 00080000), GPS1_DELAY_MS = 0: the driver's 0.12 s
    assert df.log_config(t) == {"gnss": {"lever_arm_m": [0.0, 0.0, 0.0], "delay_s": 0.12}}
    # GPS1_TYPE auto, generation not logged: the driver's unknown-generation 0.22 s
    assert df.log_config(sitl)["gnss"]["delay_s"] == pytest.approx(0.22)
    # 3.4 has neither GPS_POS1 nor GPS_DELAY_MS: the EKF's own EK2_GPS_DELAY
    assert df.log_config(c344) == {"gnss": {"delay_s": 0.22}}
    cfg = resolve(log_params=df.log_config(t))
    assert cfg.gnss.delay_s == pytest.approx(0.12) and cfg.sources["gnss.delay_s"] == "log"


def _stream(params: dict[str, float], messages=()) -> LogStream:
    return LogStream(
        source="x.bin",
        format=df.FORMAT_NAME,
        imus=(),
        params=params,
        meta={"messages": list(messages)},
    )


def test_log_config_lever_arm_and_delay_rules() -> None:
    old = {
        "GPS_POS1_X": 0.10,
        "GPS_POS1_Y": -0.02,
        "GPS_POS1_Z": -0.15,
        "INS_POS1_X": 0.02,
        "INS_POS1_Y": 0.0,
        "INS_POS1_Z": 0.01,
        "GPS_DELAY_MS": 150.0,
        "GPS_TYPE": 2.0,
    }
    c = df.log_config(_stream(old))["gnss"]
    np.testing.assert_allclose(c["lever_arm_m"], [0.08, -0.02, -0.16])
    assert c["delay_s"] == pytest.approx(0.15)
    new = {
        "GPS1_POS_X": 0.3,
        "GPS1_POS_Y": 0.0,
        "GPS1_POS_Z": 0.0,
        "INS_POS1_X": 0.0,
        "INS_POS1_Y": 0.0,
        "INS_POS1_Z": 0.0,
        "GPS1_DELAY_MS": 0.0,
        "GPS1_TYPE": 2.0,
    }
    hw = [(1, "u-blox 1 HW: 00190000 SW: EXT CORE 1.00")]
    c = df.log_config(_stream(new, hw))["gnss"]
    assert c["lever_arm_m"] == [0.3, 0.0, 0.0] and c["delay_s"] == pytest.approx(0.12)
    assert df.log_config(_stream(new))["gnss"]["delay_s"] == pytest.approx(0.22)
    assert df.log_config(_stream({**new, "GPS1_TYPE": 9.0}))["gnss"]["delay_s"] == 0.2
    assert df.log_config(_stream({})) == {}


# ---- synthetic logs: records the real logs lack (CAM, GPA Und, GPS yaw, two receivers) ------


def _struct(fmt: str) -> str:
    return "<" + "".join(DFReader.FORMAT_TO_STRUCT[c][0] for c in fmt)


class LogWriter:
    """A minimal DataFlash writer for tests: FMT records, then records packed as ArduPilot
    packs them (raw integers for scaled characters)."""

    def __init__(self) -> None:
        self.parts = [b""]
        self.types: dict[str, tuple[int, str]] = {}
        self.fmt("FMT", "BBnNZ", "Type,Length,Name,Format,Columns", 0x80)

    def fmt(self, name: str, fmt: str, cols: str, mtype: int | None = None) -> None:
        mtype = mtype if mtype is not None else 60 + len(self.types)
        self.types[name] = (mtype, fmt)
        length = 3 + struct.calcsize(_struct(fmt))
        self.parts.append(
            bytes((0xA3, 0x95, 0x80))
            + struct.pack("<BB4s16s64s", mtype, length, name.encode(), fmt.encode(), cols.encode())
        )

    def rec(self, name: str, *values) -> None:
        mtype, fmt = self.types[name]
        self.parts.append(bytes((0xA3, 0x95, mtype)) + struct.pack(_struct(fmt), *values))

    def write(self, path: Path) -> Path:
        path.write_bytes(b"".join(self.parts))
        return path


def test_camera_gpa_undulation_yaw_and_two_receivers(tmp_path: Path) -> None:
    w = LogWriter()
    w.fmt("IMU", "QBffffffIIfBBHH", "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ,EG,EA,T,GH,AH,GHz,AHz")
    w.fmt(
        "GPS", "QBBIHBcLLeffffB", "TimeUS,I,Status,GMS,GWk,NSats,HDop,Lat,Lng,Alt,Spd,GCrs,VZ,Yaw,U"
    )
    w.fmt("GPA", "QBCCCCfBIHfB", "TimeUS,I,VDop,HAcc,VAcc,SAcc,YAcc,VV,SMS,Delta,Und,cn0")
    w.fmt("CAM", "QBHIHLLeeeccC", "TimeUS,I,Img,GPSTime,GPSWeek,Lat,Lng,Alt,RelAlt,GPSAlt,R,P,Y")
    w.fmt("TRIG", "QBHIHLLeeeccC", "TimeUS,I,Img,GPSTime,GPSWeek,Lat,Lng,Alt,RelAlt,GPSAlt,R,P,Y")
    w.fmt("MSG", "QZ", "TimeUS,Message")
    w.rec("MSG", 1000, b"ArduPlane V4.5.7 (1234abcd)")
    for k in range(50):
        t = 1_000_000 + 20_000 * k
        for i in (0, 1):
            w.rec("IMU", t, i, 0.01, 0.0, 0.0, 0.0, 0.0, -9.8, 0, 0, 40.0 + i, 1, 1, 400, 400)
        if k % 10 == 0:
            for i in (0, 1):  # receiver 1 is a moving-baseline rover with yaw
                w.rec(
                    "GPS",
                    t,
                    i,
                    6,
                    1000 * k,
                    2300,
                    20,
                    70,
                    473977418,
                    85455939,
                    50012,
                    3.0,
                    90.0,
                    -0.5,
                    123.4 if i else 0.0,
                    int(i == 0),
                )
                w.rec(
                    "GPA",
                    t,
                    i,
                    90,
                    2,
                    3,
                    10,
                    0.5 if i else 0.0,
                    1,
                    t // 1000,
                    200,
                    47.5 if i else 0.0,
                    0,
                )
        if k in (5, 25, 45):
            w.rec(
                "CAM",
                t + 7,
                0,
                k,
                1000 * k,
                2300,
                473977418,
                85455939,
                50012,
                1000,
                50100,
                120,
                -230,
                9000,
            )
            w.rec(
                "TRIG",
                t + 5,
                0,
                k,
                1000 * k,
                2300,
                473977418,
                85455939,
                50012,
                1000,
                50100,
                120,
                -230,
                9000,
            )
    p = w.write(tmp_path / "synthetic.bin")
    counts, columns, values = reference(p)  # pymavlink agrees with the writer and with us
    log = df.index_log(p)
    assert log.counts() == counts
    for name, cols in columns.items():
        for i, col in enumerate(cols):
            assert _same(log.column(name, col), [row[i] for row in values[name]]), (name, col)
    s = df.read(p)
    assert s.firmware == "ArduPlane V4.5.7" and s.vehicle_type == "plane"
    assert [g.instance for g in s.gnss] == [0, 1]
    g0, g1 = s.gnss
    np.testing.assert_allclose(g0.vel_ned[0], [0.0, 3.0, -0.5], atol=1e-12)
    assert np.isnan(g0.undulation_m).all() and g1.undulation_m[0] == pytest.approx(47.5)
    assert np.isnan(g0.yaw_deg).all() and g1.yaw_deg[0] == pytest.approx(123.4, abs=1e-4)
    assert g0.h_acc_m[0] == pytest.approx(0.02) and g0.s_acc_mps[0] == pytest.approx(0.1)
    assert g0.lat_deg[0] == pytest.approx(47.3977418) and g0.height_m[0] == pytest.approx(500.12)
    assert g0.gps_week[0] == 2300 and g0.gps_tow_ms[1] == 10000
    cam = s.camera
    assert cam is not None and cam.name == "CAM"  # feedback preferred over the command
    np.testing.assert_array_equal(cam.time_us, [1_100_007, 1_500_007, 1_900_007])
    np.testing.assert_array_equal(cam.seq, [5, 25, 45])
    assert cam.roll_deg[0] == pytest.approx(1.2) and cam.pitch_deg[0] == pytest.approx(-2.3)
    assert cam.yaw_deg[0] == pytest.approx(90.0) and cam.alt_m[0] == pytest.approx(500.12)
    assert [d.temperature_c[0] for d in s.imus] == [40.0, 41.0]


def test_old_camera_records_take_the_file_clock(tmp_path: Path) -> None:
    """3.x CAM records have no boot stamp: they take the last stamped record's time."""
    w = LogWriter()
    w.fmt("IMU", "Iffffff", "TimeMS,GyrX,GyrY,GyrZ,AccX,AccY,AccZ")
    w.fmt("CAM", "IHLLeeccC", "GPSTime,GPSWeek,Lat,Lng,Alt,RelAlt,Roll,Pitch,Yaw")
    w.fmt("GPS", "BIHBcLLeeEefI", "Status,TimeMS,Week,NSats,HDop,Lat,Lng,RelAlt,Alt,Spd,GCrs,VZ,T")
    for k in range(20):
        w.rec("IMU", 1000 + 20 * k, 0.0, 0.0, 0.0, 0.0, 0.0, -9.8)
        if k in (3, 12):
            w.rec("CAM", 5000 + k, 1800, 0, 0, 0, 0, 0, 0, 0)
        if k % 5 == 0:
            w.rec(
                "GPS", 3, 400000 + 200 * k, 1800, 9, 150, 0, 0, 0, 0, 0, 0, 0.0, 1000 + 20 * k + 3
            )
    p = w.write(tmp_path / "old.bin")
    s = df.read(p)
    assert s.camera is not None
    np.testing.assert_array_equal(s.camera.time_us, [1060_000, 1240_000])
    np.testing.assert_array_equal(s.camera.seq, [0, 1])
    np.testing.assert_array_equal(s.gnss[0].time_us, [1003_000, 1103_000, 1203_000, 1303_000])
    assert s.gnss[0].gps_tow_ms[1] == 401000


def test_distinct_instances_and_finite_rows_match_numpy():
    rng = np.random.default_rng(5)
    for v in (
        rng.integers(0, 3, 100_000),
        rng.integers(0, 256, 1000).astype(np.uint8),
        np.array([70000, 3, 3], np.int64),  # beyond the counting range
        np.array([-1, 2, 2]),
        np.array([], np.int64),
    ):
        got = df._distinct(v)
        assert got == np.unique(v).tolist()
        assert all(type(k) is int for k in got)
    from sinsnav.readers.common import finite_rows

    g, a = rng.normal(size=(1000, 3)), rng.normal(size=(1000, 3))
    assert finite_rows(g, a).all()
    g[4, 1], a[9, 2] = np.nan, np.inf
    want = np.isfinite(g).all(axis=1) & np.isfinite(a).all(axis=1)
    assert np.array_equal(finite_rows(g, a), want)
    assert np.flatnonzero(~want).tolist() == [4, 9]
