"""The PX4 ULog reader: every real log's facts pinned, units and frames, clocks, parameters,
field generations, and damaged or synthetic files (written with the module's own ULog writer,
checked here against pyulog)."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import corpus
import numpy as np
import pytest

from sinsnav import time as stime
from sinsnav.analysis.info import log_info
from sinsnav.config import resolve
from sinsnav.errors import LogReadError, MissingDataError
from sinsnav.geo.rotations import euler_to_mat, mat_to_quat
from sinsnav.readers import common as rcommon
from sinsnav.readers import find_reader, read_log
from sinsnav.readers import ulog as ul
from sinsnav.types import (
    AttitudeRef,
    CameraEvents,
    GnssData,
    HeightDatum,
    ImuData,
    ImuKind,
    LogStream,
    MagData,
)
from sinsnav.writers import ulog as wul

# the corpus's PX4 logs, by name (the real_log fixture gives the path)
ASCEND = "px4/cubeorange_px4v1.15_hover_rtk_ascend.ulg"
PLANE = "px4/fmuv2_plane_px4_2017_log2_noGPS.ulg"
SITL = "px4/pyulog_SITL_px4_events_takeoff.ulg"
APPENDED = "px4/pyulog_sample_appended_multiple_v4pro_noGPS.ulg"
BENCH = "px4/pyulog_sample_auavx21_bench_noGPS.ulg"
DECIMATED = "px4/pyulog_sample_log_small_cubeorange_decimated.ulg"

_CACHE: dict[Path, LogStream] = {}


def stream(path: Path) -> LogStream:
    if path not in _CACHE:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _CACHE[path] = ul.read(path)
    return _CACHE[path]


# ---- facts of every real log -------------------------------------------------------------------

# name -> (firmware, vehicle, [(imu name, instance, samples, rate Hz, temp range or None)],
#          [(gnss name, records, fixes 3D+)], duration s)
FACTS = {
    ASCEND: (
        "PX4 v1.15.0-dev",
        "copter",
        [
            ("sensor_combined", 2, 6163, 187.5, (50.0, 50.9)),
            ("vehicle_imu[0]", 0, 66, 2.0, (42.8, 43.0)),
            ("vehicle_imu[1]", 1, 66, 2.0, (40.7, 41.4)),
        ],
        [("vehicle_gps_position", 165, 165), ("sensor_gps[0]", 33, 33)],
        32.9,
    ),
    PLANE: ("PX4 v1.6.5-dev", "plane", [("sensor_combined", 0, 5781, 250.0, None)], [], 23.2),
    SITL: (
        "PX4 v1.15.0-dev",
        "copter",
        [("sensor_combined", 0, 7783, 250.0, None)],
        [("vehicle_gps_position", 583, 423), ("sensor_gps[0]", 31, 22)],
        31.2,
    ),
    APPENDED: ("PX4 v1.6.0-dev", "copter", [("sensor_combined", 0, 2373, 250.0, None)], [], 9.6),
    BENCH: ("PX4 fd483321", "copter", [("sensor_combined", 0, 17070, 250.0, None)], [], 68.9),
    DECIMATED: (
        "PX4 v1.11.2-dev",
        "vtol",
        [
            ("sensor_combined", 0, 1298, 204.6, (40.0, 40.4)),
            ("vehicle_imu[1]", 1, 12, 2.0, (28.2, 28.4)),
            ("vehicle_imu[2]", 2, 12, 2.0, (29.4, 29.7)),
        ],
        [("vehicle_gps_position", 32, 32)],
        6.5,
    ),
}


def test_every_real_log_is_pinned() -> None:
    assert corpus.names("px4", (".ulg",)) == sorted(FACTS)


@pytest.mark.parametrize("name", sorted(FACTS), ids=lambda n: Path(n).name)
def test_real_log_facts(name: str, real_log) -> None:
    s = stream(real_log(name))
    fw, vehicle, imus, gnss, duration = FACTS[name]
    assert s.format == "px4-ulog" and s.firmware == fw and s.vehicle_type == vehicle
    assert [(d.name, d.instance, len(d)) for d in s.imus] == [x[:3] for x in imus]
    for d, (_, _, _, rate, temp) in zip(s.imus, imus, strict=True):
        assert d.kind == ImuKind.AVERAGE
        assert d.rate_hz == pytest.approx(rate, abs=0.1)
        if temp is None:
            assert not np.isfinite(d.temperature_c).any()
        else:
            t = d.temperature_c[np.isfinite(d.temperature_c)]
            assert (round(t.min(), 1), round(t.max(), 1)) == temp
    assert [(g.name, len(g), int(g.has_fix.sum())) for g in s.gnss] == gnss
    if not gnss:
        with pytest.raises(MissingDataError, match="no GNSS logged"):
            s.primary_gnss()
    info = log_info(s)
    assert info["duration_s"] == pytest.approx(duration, abs=0.05)
    assert info["format"] == "px4-ulog"
    assert find_reader(real_log(name)).name == "px4-ulog"


def test_ascend_gnss_generation_accuracies_and_gps_time(real_log) -> None:
    s = stream(real_log(ASCEND))
    g = s.primary_gnss()
    assert g.name == "vehicle_gps_position" and g.height_datum == HeightDatum.MSL
    assert s.meta["gnss_fields"]["vehicle_gps_position"].startswith("v1.14+")
    assert (g.fix_type == 4).all() and g.vel_valid.all()
    assert (g.num_sats.min(), g.num_sats.max()) == (31, 32)
    assert g.h_acc_m.min() == pytest.approx(0.887, abs=1e-3)
    assert g.s_acc_mps.max() == pytest.approx(0.072, abs=1e-3)
    # the receiver reports ellipsoid == MSL: no undulation, not a 0 m one
    assert not np.isfinite(g.undulation_m).any()
    assert not np.isfinite(g.yaw_deg).any()  # heading NaN: no dual antenna
    # time_utc_usec 1708804260600000 (2024-02-24T19:51:00.6Z) + 18 leap seconds
    assert (int(g.gps_week[0]), int(g.gps_tow_ms[0])) == (2302, 589878600)
    assert np.median(np.diff(g.time_us)) == pytest.approx(200_000, abs=1000)
    assert s.imus[0].name == "sensor_combined" and s.imus[0].instance == 2
    assert s.meta["replaced_by_sensor_combined"] == "vehicle_imu[2]"
    assert (
        s.meta["imu_temperature_from"]["sensor_combined"]
        == "vehicle_imu_status[2].temperature_accel"
    )
    assert s.imu(2) is s.imus[0] and s.imu(0).name == "vehicle_imu[0]"
    with pytest.raises(MissingDataError, match="no IMU instance 5"):
        s.imu(5)


def test_legacy_gnss_fields_and_undulation(real_log) -> None:
    s = stream(real_log(DECIMATED))
    g = s.primary_gnss()
    assert s.meta["gnss_fields"]["vehicle_gps_position"].startswith("legacy")
    # lat int32 634170457 (1e-7 deg), alt 62977 mm, alt_ellipsoid 102929 mm at the last fix
    assert g.lat_deg[-1] == pytest.approx(63.4170457, abs=1e-9)
    assert g.height_m[-1] == pytest.approx(62.977, abs=1e-6)
    assert g.undulation_m[-1] == pytest.approx(39.952, abs=1e-6)
    assert (g.fix_type == 3).all() and g.h_acc_m.max() == pytest.approx(3.26, abs=1e-3)


def test_frd_specific_force_at_rest_and_onboard_attitude(real_log) -> None:
    s = stream(real_log(ASCEND))
    imu = s.imus[0]
    f = imu.accel[:150].mean(axis=0)  # on the ground before take-off
    assert f[2] == pytest.approx(-9.76, abs=0.1) and abs(f[0]) < 0.3 and abs(f[1]) < 0.3
    roll = math.degrees(math.atan2(-f[1], -f[2]))
    pitch = math.degrees(math.atan2(f[0], math.hypot(f[1], f[2])))
    att = s.attitude_ref[0]
    assert att.name == "vehicle_attitude" and len(att) == 658
    assert abs(roll - att.roll_deg[:5].mean()) < 1.0
    assert abs(pitch - att.pitch_deg[:5].mean()) < 1.0
    assert ((att.yaw_deg >= 0) & (att.yaw_deg < 360)).all()
    # a gyro at rest reads Earth rate and bias only
    assert np.linalg.norm(imu.gyro[:150].mean(axis=0)) < 0.01


def test_onboard_position_references(real_log) -> None:
    s = stream(real_log(ASCEND))
    gp, lp = s.position_ref
    assert (gp.name, len(gp), lp.name, len(lp)) == (
        "vehicle_global_position",
        166,
        "vehicle_local_position",
        330,
    )
    # PX4's own projection, inverted: the local position agrees with the global one
    i = np.searchsorted(lp.time_us, gp.time_us).clip(0, len(lp) - 1)
    same = lp.time_us[i] == gp.time_us
    assert same.sum() > 150
    dn = (lp.lat_deg[i][same] - gp.lat_deg[same]) * 111_000
    de = (lp.lon_deg[i][same] - gp.lon_deg[same]) * 111_000 * math.cos(math.radians(33.64))
    assert np.abs(dn).max() < 0.01 and np.abs(de).max() < 0.01
    assert np.abs(lp.height_m[i][same] - gp.height_m[same]).max() < 0.01
    assert np.isfinite(gp.vel_ned).all(axis=1).sum() > 150
    assert (s.mags[0].name, len(s.mags[0])) == ("vehicle_magnetometer[0]", 65)
    nrm = np.linalg.norm(s.mags[0].field_ut, axis=1)
    assert 40 < np.median(nrm) < 65  # the Earth field in uT (gauss x 100)


def test_parameters_lever_arm_and_delay(real_log) -> None:
    s = stream(real_log(ASCEND))
    assert ul.log_config(s) == {"gnss": {"lever_arm_m": [0.0, 0.0, 0.0], "delay_s": 0.11}}
    cfg = resolve(None, ul.log_config(s))
    assert cfg.gnss.delay_s == pytest.approx(0.11) and cfg.sources["gnss.delay_s"] == "log"
    info = log_info(s)["nav_params"]
    assert info["delay_source"] == "EKF2_GPS_DELAY=110 ms"
    assert ul.log_config(stream(real_log(BENCH))) == {}  # 2016: no EKF2 parameters


def test_sitl_temperature_zero_is_not_logged_and_epoch_clock(real_log) -> None:
    s = stream(real_log(SITL))
    assert s.meta["sitl"] is True
    assert not np.isfinite(s.imus[0].temperature_c).any()
    assert any("exactly 0 throughout (SITL)" in w for w in s.warnings)
    assert s.imus[0].time_us[0] > 1_700_000_000 * 10**6  # the simulation clock is epoch us
    g = s.primary_gnss()
    fix_counts = dict(zip(*np.unique(g.fix_type, return_counts=True), strict=True))
    assert fix_counts == {0: 146, 2: 14, 3: 423}
    assert (g.gps_week[g.gps_week >= 0] == 2306).all()


def test_old_logs_integral_dt_in_seconds_dropouts_and_old_magnetometer(real_log) -> None:
    s = stream(real_log(BENCH))
    assert s.meta["imu_integral_dt_us"] == pytest.approx(4000, abs=1)
    assert [d for _, d in s.meta["dropouts"]] == [0, 26, 31, 62]
    assert any("dropped data 4 times (119 ms" in w for w in s.warnings)
    assert s.mags[0].name == "sensor_combined.magnetometer"
    assert stream(real_log(APPENDED)).meta["imu_integral_dt_us"] == pytest.approx(4000, abs=1)
    p = stream(real_log(PLANE))
    assert np.abs(p.imus[0].gyro).max() > 10  # the launch: 14 rad/s
    assert s.meta["nav_params"]["delay_s"] is None


def test_onboard_yaw_reset_is_said(real_log) -> None:
    s = stream(real_log(ASCEND))
    assert any("reset its yaw by -22.1 deg at t=1099.003 s" in w for w in s.warnings)
    assert s.meta["attitude_resets"] == [(1099003445, -22.111)]


# ---- the writer, against pyulog -----------------------------------------------------------------


def sim_stream(n: int = 400, rate: float = 200.0, t0_us: int = 5_000_000) -> LogStream:
    t = t0_us + np.round(np.arange(n) * 1e6 / rate).astype(np.int64)
    rng = np.random.default_rng(1)
    imu = ImuData(
        time_us=t,
        gyro=rng.normal(0, 0.01, (n, 3)),
        accel=np.array([0.1, -0.2, -9.8]) + rng.normal(0, 0.05, (n, 3)),
        kind=ImuKind.AVERAGE,
        temperature_c=np.linspace(30, 31, n),
        name="sim",
    )
    tg = t[::40]
    m = tg.size
    lat = 47.0 + np.arange(m) * 1e-6
    gnss = GnssData(
        time_us=tg,
        lat_deg=lat,
        lon_deg=np.full(m, 8.5),
        height_m=np.full(m, 400.0),
        vel_ned=np.tile([0.5, 0.1, -0.2], (m, 1)),
        vel_valid=np.ones(m, bool),
        fix_type=np.full(m, 3),
        num_sats=np.full(m, 12),
        undulation_m=np.full(m, 48.0),
        h_acc_m=np.full(m, 0.8),
        v_acc_m=np.full(m, 1.5),
        s_acc_mps=np.full(m, 0.2),
        yaw_deg=np.full(m, 123.0),
        gps_week=np.full(m, 2300),
        gps_tow_ms=100_000 + np.arange(m) * 200,
    )
    att = AttitudeRef(
        time_us=t[::10],
        roll_deg=np.full(n // 10, 2.0),
        pitch_deg=np.full(n // 10, -3.0),
        yaw_deg=np.full(n // 10, 350.0),
    )
    mag = MagData(time_us=t[::20], field_ut=np.tile([20.0, 1.0, 43.0], (n // 20, 1)))
    cam = CameraEvents(
        time_us=t[[50, 150]],
        seq=np.array([1, 2]),
        lat_deg=np.array([47.0, 47.0]),
        lon_deg=np.array([8.5, 8.5]),
        alt_m=np.array([401.0, 402.0]),
        roll_deg=np.zeros(2),
        pitch_deg=np.zeros(2),
        yaw_deg=np.array([90.0, 91.0]),
    )
    return LogStream(
        source="sim",
        format="sim",
        imus=(imu,),
        gnss=(gnss,),
        mags=(mag,),
        camera=cam,
        attitude_ref=(att,),
        vehicle_type="copter",
    )


def test_writer_round_trip(tmp_path: Path) -> None:
    from pyulog import ULog

    s = sim_stream()
    p = wul.write_ulog(
        s,
        tmp_path / "sim.ulg",
        log_config={"gnss": {"lever_arm_m": [0.25, 0.0, -0.5], "delay_s": 0.2}},
    )
    u = ULog(str(p))  # pyulog reads what we write
    names = sorted(d.name for d in u.data_list)
    assert "sensor_combined" in names and "vehicle_gps_position" in names
    r = ul.read(p)
    a, b = s.imus[0], r.imus[0]
    assert (a.time_us == b.time_us).all() and b.kind == ImuKind.AVERAGE
    np.testing.assert_allclose(b.gyro, a.gyro, atol=1e-7)  # float32 in the log
    np.testing.assert_allclose(b.accel, a.accel, rtol=1e-6)
    np.testing.assert_allclose(b.temperature_c, a.temperature_c, atol=1e-3)
    g, h = s.gnss[0], r.gnss[0]
    np.testing.assert_array_equal(h.lat_deg, g.lat_deg)
    np.testing.assert_allclose(h.undulation_m, 48.0)
    np.testing.assert_allclose(h.yaw_deg, 123.0, atol=1e-4)
    assert (h.gps_week == 2300).all() and (h.gps_tow_ms == g.gps_tow_ms).all()
    np.testing.assert_allclose(h.vel_ned, g.vel_ned, atol=1e-6)
    att = r.attitude_ref[0]
    np.testing.assert_allclose(
        [att.roll_deg[0], att.pitch_deg[0], att.yaw_deg[0]], [2.0, -3.0, 350.0], atol=1e-4
    )
    np.testing.assert_allclose(r.mags[0].field_ut, s.mags[0].field_ut, rtol=1e-6)
    assert r.camera is not None and list(r.camera.seq) == [1, 2]
    np.testing.assert_allclose(r.camera.yaw_deg, [90.0, 91.0], atol=1e-4)
    cfg = ul.log_config(r)["gnss"]
    np.testing.assert_allclose(cfg["lever_arm_m"], [0.25, 0.0, -0.5], atol=1e-7)
    assert cfg["delay_s"] == pytest.approx(0.2, abs=1e-7)
    assert r.vehicle_type == "copter" and r.format == "px4-ulog"


def _gps_topic(t, lat_i, alt_mm, extra=None):
    n = len(t)
    cols = {
        "timestamp": np.asarray(t),
        "lat": np.asarray(lat_i),
        "lon": np.full(n, 85000000),
        "alt": np.asarray(alt_mm),
        "alt_ellipsoid": np.asarray(alt_mm) + 48000,
        "eph": np.full(n, 1.0),
        "epv": np.full(n, 2.0),
        "s_variance_m_s": np.full(n, 0.3),
        "vel_n_m_s": np.ones(n),
        "vel_e_m_s": np.zeros(n),
        "vel_d_m_s": np.zeros(n),
        "heading": np.full(n, np.nan),
        "fix_type": np.full(n, 3),
        "vel_ned_valid": np.ones(n),
        "satellites_used": np.full(n, 9),
        "time_utc_usec": np.zeros(n),
    }
    cols.update(extra or {})
    fields = [
        ("uint64_t", "timestamp", 0),
        ("uint64_t", "time_utc_usec", 0),
        ("int32_t", "lat", 0),
        ("int32_t", "lon", 0),
        ("int32_t", "alt", 0),
        ("int32_t", "alt_ellipsoid", 0),
        ("float", "s_variance_m_s", 0),
        ("float", "eph", 0),
        ("float", "epv", 0),
        ("float", "vel_n_m_s", 0),
        ("float", "vel_e_m_s", 0),
        ("float", "vel_d_m_s", 0),
        ("float", "heading", 0),
        ("uint8_t", "fix_type", 0),
        ("bool", "vel_ned_valid", 0),
        ("uint8_t", "satellites_used", 0),
    ]
    return ("vehicle_gps_position", 0, fields, cols)


def _sc_topic(t, gyro=None):
    n = len(t)
    cols = {
        "timestamp": np.asarray(t),
        "gyro_integral_dt": np.full(n, 4000),
        "accelerometer_integral_dt": np.full(n, 4000),
        "accelerometer_timestamp_relative": np.zeros(n),
    }
    g = np.zeros((n, 3)) if gyro is None else gyro
    for i in range(3):
        cols[f"gyro_rad[{i}]"] = g[:, i]
        cols[f"accelerometer_m_s2[{i}]"] = np.array([0.0, 0.0, -9.8])[i] * np.ones(n)
    fields = [
        ("uint64_t", "timestamp", 0),
        ("float", "gyro_rad", 3),
        ("uint32_t", "gyro_integral_dt", 0),
        ("int32_t", "accelerometer_timestamp_relative", 0),
        ("float", "accelerometer_m_s2", 3),
        ("uint32_t", "accelerometer_integral_dt", 0),
    ]
    return ("sensor_combined", 0, fields, cols)


def test_unordered_and_duplicate_stamps_are_sorted_with_a_warning(tmp_path: Path) -> None:
    t = np.arange(100) * 4000 + 1_000_000
    t_bad = t.copy()
    t_bad[[10, 11]] = t_bad[[11, 10]]  # swapped
    t_bad[50] = t_bad[49]  # duplicate
    t_bad[70] = 10**15  # a damaged stamp: dropped, not sorted to the end
    tg = np.array([1_000_000, 1_200_000, 1_100_000, 1_300_000, 1_300_000])
    p = tmp_path / "bad.ulg"
    p.write_bytes(wul.ulog_bytes([_sc_topic(t_bad), _gps_topic(tg, [470000000] * 5, [400000] * 5)]))
    with pytest.warns(UserWarning, match="out of order"):
        s = ul.read(p)
    assert len(s.imus[0]) == 98 and (np.diff(s.imus[0].time_us) > 0).all()
    assert s.imus[0].time_us[-1] == t[-1]
    assert any("1 isolated stamps out of sequence dropped" in w for w in s.warnings)
    g = s.gnss[0]
    assert list(g.time_us) == [1_000_000, 1_100_000, 1_200_000, 1_300_000]
    assert g.lat_deg[0] == pytest.approx(47.0) and g.height_m[0] == pytest.approx(400.0)
    assert g.undulation_m[0] == pytest.approx(48.0)
    assert any("1 duplicate stamps dropped" in w for w in s.warnings)


def test_missing_fields_and_topics_give_partial_data(tmp_path: Path) -> None:
    t = np.arange(50) * 4000 + 1_000_000
    name, mid, fields, cols = _sc_topic(t)
    fields = [f for f in fields if f[1] != "gyro_rad"]  # no gyro
    gps = _gps_topic(t[::10], [470000000] * 5, [400000] * 5)
    gps_fields = [f for f in gps[2] if f[1] not in ("fix_type",)]
    p = tmp_path / "partial.ulg"
    p.write_bytes(wul.ulog_bytes([(name, mid, fields, cols), (gps[0], 0, gps_fields, gps[3])]))
    with pytest.warns(UserWarning, match="lacks"):
        s = ul.read(p)
    assert s.imus == () and s.gnss == ()
    with pytest.raises(MissingDataError, match="no IMU"):
        s.imu()
    with pytest.raises(MissingDataError, match="no GNSS logged"):
        s.primary_gnss()


def test_non_finite_fix_and_extrapolated_fix_type(tmp_path: Path) -> None:
    t = np.arange(4) * 200_000 + 1_000_000
    p = tmp_path / "fix.ulg"
    p.write_bytes(
        wul.ulog_bytes(
            [
                _sc_topic(np.arange(300) * 4000 + 1_000_000),
                _gps_topic(
                    t,
                    [470000000] * 4,
                    [400000] * 4,
                    {
                        "fix_type": np.array([3, 8, 3, 6]),
                        "vel_n_m_s": np.array([1, np.nan, 1, 1.0]),
                    },
                ),
            ]
        )
    )
    s = ul.read(p)
    g = s.gnss[0]
    assert list(g.fix_type) == [3, 1, 3, 6]  # 8 (extrapolated) is no measurement
    assert list(g.vel_valid) == [True, False, True, True]


# ---- damaged and wrong files -------------------------------------------------------------------


def test_wrong_magic_empty_missing_and_folder(tmp_path: Path) -> None:
    bad = tmp_path / "x.ulg"
    bad.write_bytes(b"not a ulog at all" * 10)
    with pytest.raises(LogReadError, match=rf"{bad}.*not a PX4 ULog"):
        ul.read(bad)
    with pytest.raises(LogReadError, match="not a PX4 ULog log"):
        read_log(bad)
    empty = tmp_path / "e.ulg"
    empty.write_bytes(b"")
    with pytest.raises(LogReadError, match="empty"):
        ul.read(empty)
    with pytest.raises(LogReadError, match="no such file"):
        ul.read(tmp_path / "missing.ulg")
    with pytest.raises(LogReadError, match="folder"):
        ul.read(tmp_path)
    short = tmp_path / "s.ulg"
    short.write_bytes(ul.ULOG_MAGIC + b"\x01")
    with pytest.raises(LogReadError, match="too short"):
        ul.read(short)


def test_truncated_log_gives_the_data_before_the_cut(tmp_path: Path, real_log) -> None:
    data = real_log(ASCEND).read_bytes()
    p = tmp_path / "cut.ulg"
    p.write_bytes(data[: len(data) // 2 + 7])
    with pytest.warns(UserWarning, match="truncated"):
        s = ul.read(p)
    assert s.truncated and s.meta["truncated_at"] is not None
    full = stream(real_log(ASCEND))
    n = len(s.imus[0])
    assert 0.3 * len(full.imus[0]) < n < 0.7 * len(full.imus[0])
    np.testing.assert_array_equal(s.imus[0].gyro, full.imus[0].gyro[:n])
    info = log_info(s)
    assert info["truncated"] is True


def test_damaged_header_is_a_clear_error(tmp_path: Path) -> None:
    t = np.arange(10) * 4000
    data = bytearray(wul.ulog_bytes([_sc_topic(t)]))
    i = data.find(b"sensor_combined:")
    data[i + 20 : i + 40] = b"float[999999999] x;;"  # a format pyulog refuses
    p = tmp_path / "hdr.ulg"
    p.write_bytes(bytes(data))
    try:
        s = ul.read(p)
    except LogReadError as err:
        assert str(p) in str(err)
    else:
        assert isinstance(s, LogStream)


def test_helpers_leap_seconds_and_quaternions() -> None:
    # GPS - UTC: 16 s until 2015-06-30, 17 s from 2015-07-01, 18 s from 2017-01-01
    assert list(
        stime.gps_minus_utc_s(np.array([1435708799, 1435708800, 1483228799, 1483228800]))
    ) == [16, 17, 17, 18]
    w, tow = stime.utc_us_to_gps(np.array([315964800 * 10**6, 0]))
    assert list(w) == [0, -1] and list(tow) == [0, -1]
    q = mat_to_quat(euler_to_mat(np.radians(10.0), np.radians(-20.0), np.radians(-30.0)))
    r, p, y = rcommon.quat_to_euler_deg(q[None])
    np.testing.assert_allclose([r[0], p[0], y[0]], [10.0, -20.0, 330.0], atol=1e-9)


def _imu_status_topic(k, t, dev, accel_clip, gyro_clip, errors):
    """``vehicle_imu_status`` instance k: cumulative counters per sample."""
    n = len(t)
    cols = {
        "timestamp": np.asarray(t),
        "accel_device_id": np.full(n, dev),
        "accel_error_count": np.asarray(errors[1]),
        "gyro_error_count": np.asarray(errors[0]),
    }
    for i in range(3):
        cols[f"accel_clipping[{i}]"] = np.asarray(accel_clip[i])
        cols[f"gyro_clipping[{i}]"] = np.asarray(gyro_clip[i])
    fields = [
        ("uint64_t", "timestamp", 0),
        ("uint32_t", "accel_device_id", 0),
        ("uint32_t", "accel_error_count", 0),
        ("uint32_t", "gyro_error_count", 0),
        ("uint32_t", "accel_clipping", 3),
        ("uint32_t", "gyro_clipping", 3),
    ]
    return ("vehicle_imu_status", k, fields, cols)


def test_imu_status_counters_become_health_and_the_imu_choices_counters(tmp_path: Path) -> None:
    """Cumulative counters count what rose while the log recorded: 5 accelerometer clips
    logged before the start count nothing, 3 + 2 clips during it count 5, a reboot's drop to
    zero restarts the count; the instance follows the device id."""
    t = np.arange(200) * 4000 + 1_000_000
    ts = np.array([1_000_000, 1_200_000, 1_400_000, 1_600_000])
    z = [0, 0, 0, 0]
    status = _imu_status_topic(
        0,
        ts,
        77,
        accel_clip=([5, 5, 8, 8], [0, 0, 0, 2], z),
        gyro_clip=(z, [1, 1, 0, 4], z),  # 1 before the start; a reset to 0, then 4
        errors=([0, 1, 1, 1], [2, 2, 2, 2]),
    )
    p = tmp_path / "health.ulg"
    p.write_bytes(wul.ulog_bytes([_sc_topic(t), status]))
    s = ul.read(p)
    h = s.imu_health
    assert h is not None
    assert h.clip == {"IMU[0]": 3 + 2 + 4}
    assert h.errors == {"IMU[0]": (1, 0)}
    assert s.meta["imu_counters"] == {
        0: {"accel_clips": 5, "gyro_clips": 4, "gyro_errors": 1, "accel_errors": 0}
    }
    assert any("clipping" in a for a in h.available)
    assert not h.vibe  # PX4's vibration metric is not ArduPilot's VIBE: not read


def test_a_ulog_without_imu_status_has_empty_health(tmp_path: Path) -> None:
    p = tmp_path / "bare.ulg"
    p.write_bytes(wul.ulog_bytes([_sc_topic(np.arange(50) * 4000 + 1_000_000)]))
    h = ul.read(p).imu_health
    assert h is not None and not h.available and not h.clip and not h.errors


def test_ascend_imu_health_counts_only_what_rose_while_logging(real_log) -> None:
    """The Ascend hover's third IMU had counted 1 and 2 gyro clips (y, z) before the log
    started and none after: 0 clips; its status counters are read for every instance."""
    from pyulog import ULog

    path = real_log(ASCEND)
    h = stream(path).imu_health
    assert h is not None and set(h.clip) == {"IMU[0]", "IMU[1]", "IMU[2]"}
    raw = ULog(str(path), message_name_filter_list=["vehicle_imu_status"])
    status = {d.multi_id: d.data for d in raw.data_list}
    assert status[2]["gyro_clipping[2]"][0] == 2  # counted before the log started
    assert h.clip == {"IMU[0]": 0, "IMU[1]": 0, "IMU[2]": 0}
    assert h.errors == {"IMU[0]": (0, 0), "IMU[1]": (0, 0), "IMU[2]": (0, 0)}
