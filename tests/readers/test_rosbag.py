"""The ROS reader (ROS 1 bags, ROS 2 bags, MCAP with ROS 2 messages): the real Husky bag's facts
pinned, our ROS 1 scanner and vectorised decoders against rosbags, the frame conversions
(REP-103 ENU/FLU -> NED/FRD), clocks, topic selection, the writers' round trips and damaged
input."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from sinsnav.analysis.info import format_info, log_info
from sinsnav.errors import LogReadError, MissingDataError
from sinsnav.geo import frames
from sinsnav.geo.rotations import euler_to_mat, mat_to_euler
from sinsnav.readers import find_reader, read_log
from sinsnav.readers.common import Notes
from sinsnav.readers.ros import decode as rdec
from sinsnav.readers.ros import ros1
from sinsnav.readers.ros import ros2 as mcap_ros2
from sinsnav.readers.ros import stream as rstream
from sinsnav.types import AttitudeRef, GnssData, HeightDatum, ImuData, ImuKind, LogStream, MagData
from sinsnav.writers import ros as wros

HUSKY = "rosbag1/robot_localization_test1_husky_imu_fix_odom.bag"  # of the corpus

_CACHE: dict[str, LogStream] = {}


@pytest.fixture
def bag(real_log) -> Path:
    return real_log(HUSKY)


def husky(bag: Path) -> LogStream:
    if "h" not in _CACHE:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # the real bag reads without a single warning
            _CACHE["h"] = ros1.read(bag)
    return _CACHE["h"]


# ---- the real bag ------------------------------------------------------------------------------


def test_husky_facts(bag: Path) -> None:
    s = husky(bag)
    assert s.format == "ros1-bag" and s.firmware == "ROS 1" and not s.truncated
    assert find_reader(bag).name == "ros1-bag"
    assert s.meta["topics"] == {
        "/fix": {"type": "sensor_msgs/msg/NavSatFix", "count": 989},
        "/husky_velocity_controller/odom": {"type": "nav_msgs/msg/Odometry", "count": 3952},
        "/imu/data": {"type": "sensor_msgs/msg/Imu", "count": 11865},
    }
    assert s.meta["chunks"] == 10 and s.meta["compression"] == {"bz2": 10}
    (imu,) = s.imus
    assert (imu.name, imu.instance, len(imu), imu.kind) == ("/imu/data", 0, 11865, ImuKind.SAMPLE)
    assert imu.rate_hz == pytest.approx(30.0, abs=0.05)
    assert not np.isfinite(imu.temperature_c).any()
    (g,) = s.gnss
    assert (g.name, len(g)) == ("/fix", 989)
    assert (g.fix_type == 4).all()  # NavSatStatus 1 (SBAS fix) throughout
    assert g.height_datum == HeightDatum.ELLIPSOID  # by the message's definition
    assert not g.vel_valid.any() and s.meta["gnss_velocity_topic"] is None
    assert g.h_acc_m[0] == pytest.approx(0.9) and g.v_acc_m[0] == pytest.approx(1.8)
    assert (round(float(g.h_acc_m.min()), 3), round(float(g.h_acc_m.max()), 3)) == (0.8, 1.7)
    assert np.median(np.diff(g.time_us)) == pytest.approx(400_000, abs=2000)
    # 2015-05-21T19:11:38Z: before the leap second of 2015-06-30, GPS - UTC = 16 s
    assert int(g.t[0]) == 1432235498
    assert (int(g.gps_week[0]), int(g.gps_tow_ms[0])) == (1845, 414714039)
    # header stamps, not receive times: the first fix's header is 0.24 ms before its receipt
    assert int(g.time_us[0]) == 1432235498039089
    info = log_info(s)
    assert info["duration_s"] == pytest.approx(395.3, abs=0.05)
    assert info["onboard_estimate"]["attitude"] == ["/imu/data.orientation"]
    text = format_info(info)
    assert "velocity valid 0/989" in text and "ELLIPSOID" in text
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert rstream.log_config(s) == {}


def test_husky_specific_force_in_ned_is_minus_g(bag: Path) -> None:
    """At rest a ROS IMU reads +g on its up axis; after FLU -> FRD the IMU's own orientation
    (ENU/FLU -> NED/FRD) turns its specific force into (0, 0, -g). This checks the accel
    conversion and the quaternion conversion against each other on real data: a sign error in
    either gives +g or a horizontal vector."""
    s = husky(bag)
    imu, att = s.imus[0], s.attitude_ref[0]
    assert (att.time_us == imu.time_us).all()
    c = euler_to_mat(np.radians(att.roll_deg), np.radians(att.pitch_deg), np.radians(att.yaw_deg))
    f_n = np.einsum("kij,kj->ki", c, imu.accel)
    first = f_n[:150].mean(axis=0)  # the first 5 s
    assert first[2] == pytest.approx(-9.80, abs=0.05)
    assert np.hypot(first[0], first[1]) < 0.1
    med = np.median(f_n, axis=0)
    assert med[2] == pytest.approx(-9.80, abs=0.05) and np.hypot(med[0], med[1]) < 0.1
    # The IMU is mounted rotated +90 deg about x (robot_localization's test1 launch file):
    # in FRD its y axis points down, so it reads -g on y and rolls +90 deg.
    assert imu.accel[:150, 1].mean() == pytest.approx(-9.8, abs=0.1)
    assert np.median(att.roll_deg) == pytest.approx(90.0, abs=3.0)


def test_scanner_matches_rosbags_message_for_message(bag: Path) -> None:
    from rosbags.highlevel import AnyReader

    buf = np.fromfile(bag, np.uint8)
    topics, _ = ros1.scan_ros1(bag, buf, Notes(bag))
    with AnyReader([bag]) as r:
        ref: dict[str, list[tuple[int, bytes]]] = {}
        for c, t, raw in r.messages():
            ref.setdefault(c.topic, []).append((t, bytes(raw)))
        for name, msgs in ref.items():
            got = topics[name]
            assert got.count == len(msgs)
            assert list(got.recv_ns) == [t for t, _ in msgs]
            assert all(got.raw(i) == raw for i, (_, raw) in enumerate(msgs))
        # the vectorised decoders agree with rosbags' deserialiser on every message
        for name, typ in (("/imu/data", rdec.IMU_T), ("/fix", rdec.FIX_T)):
            fast = rdec.decode(topics[name], Notes(bag))
            objs = [r.deserialize(raw, typ) for _, raw in ref[name]]
            slow = rdec._obj_columns(typ, objs)
            for k, v in slow.items():
                if k != "frame_id":
                    np.testing.assert_array_equal(fast[k], v)


def test_ros2_storages_give_the_same_stream(tmp_path: Path, bag: Path) -> None:
    from rosbags.convert import convert
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    inc = ["/imu/data", "/fix"]
    convert([bag], tmp_path / "db", "sqlite3", 9, None, "file", None, ts, [], inc, [], [])
    convert([bag], tmp_path / "mc", "mcap", 9, None, "file", None, ts, [], inc, [], [])
    ref = husky(bag)
    for path, fmt in (
        (tmp_path / "db", "ros2-bag"),
        (tmp_path / "db" / "db.db3", "ros2-bag"),
        (tmp_path / "mc", "ros2-bag"),
        (tmp_path / "mc" / "mc.mcap", "ros2-bag"),
        (tmp_path / "db" / "metadata.yaml", "ros2-bag"),
    ):
        assert find_reader(path).name == fmt
        s = read_log(path)
        assert s.format == fmt
        np.testing.assert_array_equal(s.imus[0].time_us, ref.imus[0].time_us)
        np.testing.assert_array_equal(s.imus[0].gyro, ref.imus[0].gyro)
        np.testing.assert_array_equal(s.imus[0].accel, ref.imus[0].accel)
        np.testing.assert_array_equal(s.gnss[0].lat_deg, ref.gnss[0].lat_deg)
        np.testing.assert_array_equal(s.gnss[0].h_acc_m, ref.gnss[0].h_acc_m)
        np.testing.assert_array_equal(s.attitude_ref[0].yaw_deg, ref.attitude_ref[0].yaw_deg)
        assert s.warnings == ()


def test_truncated_bag_gives_the_messages_before_the_cut(tmp_path: Path, bag: Path) -> None:
    data = bag.read_bytes()
    p = tmp_path / "cut.bag"
    p.write_bytes(data[: int(len(data) * 0.6)])
    with pytest.warns(UserWarning, match="truncated"):
        s = ros1.read(p)
    assert s.truncated and s.meta["truncated_at"] is not None
    n = len(s.imus[0])
    assert 0.3 * 11865 < n < 0.9 * 11865  # bz2 chunks: the cut chunk is partly recovered
    np.testing.assert_array_equal(s.imus[0].gyro, husky(bag).imus[0].gyro[:n])
    assert log_info(s)["truncated"] is True


# ---- frames ------------------------------------------------------------------------------------


def _q_enu(rx=0.0, ry=0.0, rz=0.0):
    """Quaternion (x, y, z, w) of the ENU <- FLU rotation Rz(rz) Ry(ry) Rx(rx) (deg)."""
    from sinsnav.geo.rotations import mat_to_quat

    m = euler_to_mat(math.radians(rx), math.radians(ry), math.radians(rz))
    w, x, y, z = mat_to_quat(m)
    return np.array([x, y, z, w])


@pytest.mark.parametrize(
    "q_flu_enu, rpy_ned",
    [
        ((0, 0, 0), (0, 0, 90)),  # FLU x along ENU x: facing east
        ((0, 0, 90), (0, 0, 0)),  # facing north
        ((0, 0, 180), (0, 0, 270)),  # facing west
        ((0, -10, 0), (0, 10, 90)),  # nose up 10 deg (FLU y is left: negative about y)
        ((20, 0, 0), (20, 0, 90)),  # left wing up = right wing down: roll +20 in FRD
        ((20, -10, 45), (20, 10, 45)),
    ],
)
def test_orientation_enu_flu_to_ned_frd(q_flu_enu, rpy_ned) -> None:
    m = frames.ros_quat_to_mat_nb(_q_enu(*q_flu_enu)[None])
    r, p, y = mat_to_euler(m)
    got = np.degrees([r[0], p[0], y[0]])
    got[2] %= 360
    np.testing.assert_allclose(got, rpy_ned, atol=1e-9)
    back = frames.ros_quat_to_mat_nb(frames.mat_nb_to_ros_quat(m))
    np.testing.assert_allclose(back, m, atol=1e-12)


def test_vector_conversions() -> None:
    np.testing.assert_array_equal(frames.flu_to_frd(np.array([[1.0, 2.0, 3.0]])), [[1, -2, -3]])
    np.testing.assert_array_equal(frames.enu_to_ned(np.array([[1.0, 2.0, 3.0]])), [[2, 1, -3]])


# ---- synthetic bags written with rosbags -------------------------------------------------------


def _write(path: Path, msgs, ros2: bool = False, storage: str = "sqlite3") -> Path:
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE if ros2 else Stores.ROS1_NOETIC)
    if ros2:
        from rosbags.rosbag2 import StoragePlugin, Writer

        plugin = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}[storage]
        w = Writer(path, version=9, storage_plugin=plugin)
    else:
        from rosbags.rosbag1 import Writer

        w = Writer(path)
    with w:
        conns = {}
        for topic, typ, recv_ns, build in msgs:
            msg = build(ts.types)
            if topic not in conns:
                conns[topic] = w.add_connection(topic, typ, typestore=ts)
            data = ts.serialize_cdr(msg, typ) if ros2 else ts.serialize_ros1(msg, typ)
            w.write(conns[topic], recv_ns, data)
    return path


def _hdr(T, ns, ros2):
    st = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
    H = T["std_msgs/msg/Header"]
    return H(stamp=st, frame_id="base") if ros2 else H(seq=0, stamp=st, frame_id="base")


def _imu(ns, ros2, gyro=(1.0, 2.0, 3.0), acc=(4.0, 5.0, 6.0), q=(0, 0, 0, 1), ocov0=0.0, gcov0=0.0):
    def build(T):
        V3, Q = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
        z = np.zeros(9)
        return T[rdec.IMU_T](
            header=_hdr(T, ns, ros2),
            orientation=Q(x=q[0], y=q[1], z=q[2], w=q[3]),
            orientation_covariance=np.r_[ocov0, np.zeros(8)],
            angular_velocity=V3(x=gyro[0], y=gyro[1], z=gyro[2]),
            angular_velocity_covariance=np.r_[gcov0, np.zeros(8)],
            linear_acceleration=V3(x=acc[0], y=acc[1], z=acc[2]),
            linear_acceleration_covariance=z,
        )

    return build


def _fix(ns, ros2, status=0, lat=47.0, cov=(1.0, 4.0, 9.0), cov_type=2, alt=400.0):
    def build(T):
        return T[rdec.FIX_T](
            header=_hdr(T, ns, ros2),
            status=T["sensor_msgs/msg/NavSatStatus"](status=status, service=1),
            latitude=lat,
            longitude=8.5,
            altitude=alt,
            position_covariance=np.diag(cov).ravel(),
            position_covariance_type=cov_type,
        )

    return build


def _twist(ns, ros2, lin=(1.0, 2.0, 3.0)):
    def build(T):
        V3 = T["geometry_msgs/msg/Vector3"]
        return T[rdec.TWIST_T](
            header=_hdr(T, ns, ros2),
            twist=T["geometry_msgs/msg/Twist"](
                linear=V3(x=lin[0], y=lin[1], z=lin[2]), angular=V3(x=0.0, y=0.0, z=0.0)
            ),
        )

    return build


def _mag(ns, ros2):
    def build(T):
        V3 = T["geometry_msgs/msg/Vector3"]
        return T[rdec.MAG_T](
            header=_hdr(T, ns, ros2),
            magnetic_field=V3(x=2e-5, y=1e-6, z=-4e-5),
            magnetic_field_covariance=np.zeros(9),
        )

    return build


T0 = 1_700_000_000 * 10**9


@pytest.mark.parametrize("ros2", [False, True], ids=["ros1", "ros2"])
def test_units_frames_and_velocity(tmp_path: Path, ros2: bool) -> None:
    msgs = [
        ("/imu/data", rdec.IMU_T, T0 + k * 10**7, _imu(T0 + k * 10**7, ros2)) for k in range(50)
    ]
    msgs += [("/gps/fix", rdec.FIX_T, T0 + k * 10**8, _fix(T0 + k * 10**8, ros2)) for k in range(5)]
    msgs += [
        ("/gps/vel", rdec.TWIST_T, T0 + k * 10**8 + 10**6, _twist(T0 + k * 10**8, ros2))
        for k in range(5)
    ]
    msgs += [("/cmd_vel", rdec.TWIST_T, T0, _twist(T0, ros2, (9.0, 9.0, 9.0)))]
    msgs += [("/imu/mag", rdec.MAG_T, T0, _mag(T0, ros2))]
    msgs.sort(key=lambda m: m[2])
    p = _write(tmp_path / ("b" if ros2 else "b.bag"), msgs, ros2)
    s = read_log(p)
    imu = s.imus[0]
    np.testing.assert_array_equal(imu.gyro[0], [1, -2, -3])  # FLU -> FRD
    np.testing.assert_array_equal(imu.accel[0], [4, -5, -6])
    assert imu.time_us[0] == T0 // 1000
    g = s.gnss[0]
    assert s.meta["gnss_velocity_topic"] == "/gps/vel"  # never /cmd_vel
    np.testing.assert_array_equal(g.vel_ned[0], [2, 1, -3])  # ENU -> NED
    assert g.vel_valid.all() and (g.fix_type == 3).all()
    assert g.h_acc_m[0] == pytest.approx(math.sqrt(2.5)) and g.v_acc_m[0] == 3.0
    np.testing.assert_allclose(s.mags[0].field_ut[0], [20.0, -1.0, 40.0])  # T -> uT, FRD
    # orientation (0, 0, 0, 1) with covariance 0: valid, facing east
    assert s.attitude_ref[0].yaw_deg[0] == pytest.approx(90.0)


def test_topic_options_and_missing_topics(tmp_path: Path) -> None:
    msgs = [("/imu/a", rdec.IMU_T, T0 + k * 10**7, _imu(T0 + k * 10**7, False)) for k in range(30)]
    msgs += [
        ("/imu/b", rdec.IMU_T, T0 + k * 10**7, _imu(T0 + k * 10**7, False, gyro=(7, 7, 7)))
        for k in range(20)
    ]
    msgs += [
        ("/fix", rdec.FIX_T, T0 + k * 10**8, _fix(T0 + k * 10**8, False, cov_type=0))
        for k in range(3)
    ]
    msgs.sort(key=lambda m: m[2])
    p = _write(tmp_path / "two.bag", msgs)
    s = ros1.read(p)
    assert [d.name for d in s.imus] == ["/imu/a", "/imu/b"]  # most messages first
    assert not np.isfinite(s.gnss[0].h_acc_m).any()  # covariance type 0: unknown
    s = ros1.read(p, imu_topic="/imu/b")
    assert [d.name for d in s.imus] == ["/imu/b"] and s.imus[0].gyro[0, 0] == 7
    with pytest.raises(MissingDataError, match=r"no IMU topic '/nope'.*/imu/a, /imu/b"):
        ros1.read(p, imu_topic="/nope")
    with pytest.raises(MissingDataError, match="it is sensor_msgs/msg/Imu"):
        ros1.read(p, gnss_topic="/imu/a")
    with pytest.raises(MissingDataError, match="no IMU instance 3"):
        ros1.read(p, imu=3)
    s = ros1.read(p, imu_kind="average", gnss_height_datum="msl")
    assert s.imus[0].kind == ImuKind.AVERAGE and s.gnss[0].height_datum == HeightDatum.MSL
    no_imu = _write(tmp_path / "fix_only.bag", [m for m in msgs if m[0] == "/fix"])
    s = ros1.read(no_imu)
    assert s.imus == ()
    with pytest.raises(MissingDataError, match="no IMU"):
        s.imu()
    only_imu = _write(tmp_path / "imu_only.bag", [m for m in msgs if m[0] == "/imu/a"])
    with pytest.raises(MissingDataError, match="no GNSS logged"):
        ros1.read(only_imu).primary_gnss()


def test_zero_and_unordered_header_stamps(tmp_path: Path) -> None:
    stamps = [T0 + k * 10**7 for k in range(20)]
    stamps[5], stamps[6] = stamps[6], stamps[5]
    stamps[10] = stamps[9]
    msgs = [("/imu", rdec.IMU_T, T0 + k * 10**7, _imu(st, False)) for k, st in enumerate(stamps)]
    msgs += [("/imu", rdec.IMU_T, T0 + 25 * 10**7, _imu(0, False))]  # no header stamp
    msgs += [
        ("/fix", rdec.FIX_T, T0, _fix(T0, False, status=-1)),
        ("/fix", rdec.FIX_T, T0 + 10**6, _fix(T0 + 10**6, False, lat=float("nan"))),
    ]
    p = _write(tmp_path / "stamps.bag", msgs)
    with pytest.warns(UserWarning) as rec:
        s = ros1.read(p)
    text = " ".join(str(w.message) for w in rec)
    assert "zero header stamp" in text and "out of order" in text and "duplicate" in text
    imu = s.imus[0]
    assert len(imu) == 20 and (np.diff(imu.time_us) > 0).all()
    assert imu.time_us[-1] == (T0 + 25 * 10**7) // 1000  # the receive time
    assert list(s.gnss[0].fix_type) == [1, 1]  # no fix; NaN position


def test_imu_without_rates_is_not_an_imu_and_orientation_flag(tmp_path: Path) -> None:
    msgs = [
        ("/ahrs", rdec.IMU_T, T0 + k * 10**7, _imu(T0 + k * 10**7, False, gcov0=-1.0))
        for k in range(5)
    ]
    msgs += [
        ("/imu", rdec.IMU_T, T0 + k * 10**7, _imu(T0 + k * 10**7, False, ocov0=-1.0))
        for k in range(4)
    ]
    p = _write(tmp_path / "ahrs.bag", msgs)
    with pytest.warns(UserWarning, match="not an IMU"):
        s = ros1.read(p)
    assert [d.name for d in s.imus] == ["/imu"]
    assert [a.name for a in s.attitude_ref] == ["/ahrs.orientation"]


def test_foreign_mcap_writer_and_damaged_mcap(tmp_path: Path) -> None:
    """A bare MCAP from another producer (mcap-ros2-support's writer), then cut short."""
    Writer = pytest.importorskip("mcap_ros2.writer").Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    p = tmp_path / "foreign.mcap"
    with p.open("wb") as fh:
        w = Writer(fh, chunk_size=4096)
        sch = w.register_msgdef(rdec.IMU_T, ts.generate_msgdef(rdec.IMU_T, ros_version=2)[0])
        fsch = w.register_msgdef(rdec.FIX_T, ts.generate_msgdef(rdec.FIX_T, ros_version=2)[0])
        for k in range(200):
            ns = T0 + k * 5 * 10**6
            w.write_message(
                "/imu/data",
                sch,
                {
                    "header": {
                        "stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9},
                        "frame_id": "imu",
                    },
                    "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
                    "orientation_covariance": [0.0] * 9,
                    "angular_velocity": {"x": 0.1, "y": 0.2, "z": 0.3},
                    "angular_velocity_covariance": [0.0] * 9,
                    "linear_acceleration": {"x": 0.0, "y": 0.0, "z": 9.8},
                    "linear_acceleration_covariance": [0.0] * 9,
                },
                log_time=ns,
                publish_time=ns,
            )
            if k % 20 == 0:
                w.write_message(
                    "/fix",
                    fsch,
                    {
                        "header": {
                            "stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9},
                            "frame_id": "gps",
                        },
                        "status": {"status": 0, "service": 1},
                        "latitude": 47.0,
                        "longitude": 8.5,
                        "altitude": 400.0,
                        "position_covariance": [0.0] * 9,
                        "position_covariance_type": 0,
                    },
                    log_time=ns,
                    publish_time=ns,
                )
        w.finish()
    s = read_log(p)  # not the rosbag2 profile: read with the mcap library, no warning
    assert s.format == "ros2-bag" and s.meta["storage"] == "mcap file" and s.warnings == ()
    assert len(s.imus[0]) == 200 and len(s.gnss[0]) == 10
    np.testing.assert_allclose(s.imus[0].accel[0], [0, 0, -9.8])  # +g up in FLU -> -g in FRD
    data = p.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.warns(UserWarning, match="record by record"):
        s = mcap_ros2.read(cut)
    assert 0 < len(s.imus[0]) < 200 and s.truncated
    # our own output (JSON channels) is not a log, and says so
    from mcap.writer import Writer as McapWriter

    own = tmp_path / "own.mcap"
    with own.open("wb") as fh:
        w = McapWriter(fh)
        w.start()
        sid = w.register_schema("foxglove.LocationFix", "jsonschema", b"{}")
        cid = w.register_channel("/sinsnav/fix", "json", sid)
        w.add_message(cid, log_time=1, data=b"{}", publish_time=1)
        w.finish()
    with pytest.raises(LogReadError, match="a sinsnav output file"):
        read_log(own)


def test_info_command_with_topic_options(tmp_path: Path) -> None:
    from click.testing import CliRunner

    from sinsnav.cli.main import main

    msgs = [
        (t, rdec.IMU_T, T0 + k * 10**7, _imu(T0 + k * 10**7, False))
        for k in range(30)
        for t in ("/imu/a", "/imu/b")
    ]
    msgs += [("/fix", rdec.FIX_T, T0 + k * 10**8, _fix(T0 + k * 10**8, False)) for k in range(3)]
    msgs.sort(key=lambda m: m[2])
    p = _write(tmp_path / "two.bag", msgs)
    res = CliRunner().invoke(main, ["info", str(p), "--imu-topic", "/imu/b", "--json"])
    assert res.exit_code == 0, res.output
    assert res.output.count('"name": "/imu/b"') == 1 and '"/imu/a"' not in res.output
    res = CliRunner().invoke(main, ["info", str(p), "--gnss-topic", "/gps"])
    assert res.exit_code == 1 and "no GNSS topic '/gps'" in res.output


def test_bad_files(tmp_path: Path) -> None:
    bad = tmp_path / "x.bag"
    bad.write_bytes(b"hello, not a bag" * 20)
    with pytest.raises(LogReadError, match=rf"{bad}.*not a ROS 1 bag"):
        read_log(bad)
    with pytest.raises(LogReadError, match="not a ROS bag"):
        ros1.read(bad)
    with pytest.raises(LogReadError, match="not a ROS 2 bag file"):
        mcap_ros2.read(bad)
    old = tmp_path / "old.bag"
    old.write_bytes(b"#ROSBAG V1.2\n" + bytes(100))
    with pytest.raises(LogReadError, match=r"version 1\.2 is not supported"):
        read_log(old)
    head_only = tmp_path / "h.bag"
    head_only.write_bytes(rdec.ROS1_MAGIC + bytes(3))
    with pytest.raises(LogReadError, match="no ROS 1 record"):
        ros1.read(head_only)
    db = tmp_path / "x.db3"
    db.write_bytes(rdec.SQLITE_MAGIC + bytes(200))
    with pytest.raises(LogReadError, match=str(db)):
        read_log(db)
    mc = tmp_path / "x.mcap"
    mc.write_bytes(rdec.MCAP_MAGIC + b"garbage")
    with pytest.raises(LogReadError, match=str(mc)):
        read_log(mc)
    with pytest.raises(LogReadError, match="no such file"):
        ros1.read(tmp_path / "missing.bag")
    empty_dir = tmp_path / "empty_bag"
    empty_dir.mkdir()
    (empty_dir / "metadata.yaml").write_text("not: [valid")
    with pytest.raises(LogReadError, match="empty_bag"):
        read_log(empty_dir)


# ---- the writers: a stream survives every container --------------------------------------------


def sim_stream(n: int = 600) -> LogStream:
    t = 2_000_000 + np.arange(n) * 5000
    rng = np.random.default_rng(3)
    imu = ImuData(
        time_us=t,
        gyro=rng.normal(0, 0.02, (n, 3)),
        accel=np.array([0.2, -0.1, -9.8]) + rng.normal(0, 0.1, (n, 3)),
        kind=ImuKind.AVERAGE,
        temperature_c=np.linspace(25.0, 26.0, n),
        name="sim",
    )
    tg = t[::40]
    m = tg.size
    g = GnssData(
        time_us=tg,
        lat_deg=47 + np.arange(m) * 1e-6,
        lon_deg=np.full(m, 8.5),
        height_m=np.full(m, 500.0),
        vel_ned=np.tile([1.0, 2.0, -0.5], (m, 1)),
        vel_valid=np.arange(m) % 3 != 0,
        fix_type=np.full(m, 3),
        height_datum=HeightDatum.MSL,
        undulation_m=np.full(m, 47.5),
        h_acc_m=np.full(m, 0.7),
        v_acc_m=np.full(m, 1.1),
        s_acc_mps=np.full(m, 0.15),
    )
    att = AttitudeRef(
        time_us=t,
        roll_deg=np.full(n, 5.0),
        pitch_deg=np.full(n, -2.0),
        yaw_deg=np.linspace(10, 20, n),
    )
    mag = MagData(time_us=t[::10], field_ut=np.tile([21.0, -2.0, 43.0], (n // 10, 1)))
    return LogStream(
        source="sim", format="sim", imus=(imu,), gnss=(g,), mags=(mag,), attitude_ref=(att,)
    )


@pytest.mark.parametrize("kind", ["bag", "db3", "ros2-mcap", "mcap"])
def test_writers_round_trip(tmp_path: Path, kind: str) -> None:
    s = sim_stream()
    cfg = {"gnss": {"lever_arm_m": [0.3, -0.1, -0.4], "delay_s": 0.15}}
    if kind == "bag":
        p = wros.write_bag(s, tmp_path / "s.bag", log_config=cfg)
    elif kind == "db3":
        p = wros.write_ros2_bag(s, tmp_path / "s", log_config=cfg)
    elif kind == "ros2-mcap":
        p = wros.write_ros2_bag(s, tmp_path / "s", storage="mcap", log_config=cfg)
    else:
        p = wros.write_mcap_ros2(s, tmp_path / "s.mcap", log_config=cfg)
    r = read_log(p)
    assert r.warnings == ()
    a, b = s.imus[0], r.imus[0]
    np.testing.assert_array_equal(b.time_us, a.time_us)
    np.testing.assert_array_equal(b.gyro, a.gyro)
    np.testing.assert_array_equal(b.accel, a.accel)
    assert b.kind == ImuKind.AVERAGE  # carried by /sinsnav/stream_info
    np.testing.assert_allclose(b.temperature_c, a.temperature_c, atol=1e-9)  # linear: exact
    g, h = s.gnss[0], r.gnss[0]
    np.testing.assert_array_equal(h.lat_deg, g.lat_deg)
    np.testing.assert_array_equal(h.height_m, g.height_m)
    assert h.height_datum == HeightDatum.MSL and (h.undulation_m == 47.5).all()
    np.testing.assert_allclose(h.h_acc_m, 0.7)
    np.testing.assert_allclose(h.v_acc_m, 1.1)
    np.testing.assert_array_equal(h.vel_valid, g.vel_valid)
    np.testing.assert_allclose(h.vel_ned[h.vel_valid], g.vel_ned[g.vel_valid], atol=1e-12)
    np.testing.assert_allclose(h.s_acc_mps[h.vel_valid], 0.15)
    att = r.attitude_ref[0]
    np.testing.assert_allclose(att.roll_deg, 5.0, atol=1e-9)
    np.testing.assert_allclose(att.yaw_deg, s.attitude_ref[0].yaw_deg, atol=1e-9)
    np.testing.assert_allclose(r.mags[0].field_ut, s.mags[0].field_ut, atol=1e-9)
    assert rstream.log_config(r) == cfg
    assert log_info(r)["nav_params"]["lever_arm_m"] == [0.3, -0.1, -0.4]
