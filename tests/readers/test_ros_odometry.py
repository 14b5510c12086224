"""nav_msgs/Odometry in the ROS reader: the forward speed and the yaw rate (FLU to FRD), decoded
by the vectorised layout (a string, the child frame, before the pose) as rosbags decodes them,
in ROS 1 bags and ROS 2 bags."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from test_rosbag import T0, _fix, _hdr, _imu, _write

from sinsnav.readers import read_log
from sinsnav.readers.common import Notes
from sinsnav.readers.ros import decode as rdec
from sinsnav.readers.ros import ros1


def _odom(ns, ros2, speed, yaw_rate, child="base_link_with_a_long_name"):
    def build(T):
        V3, Q = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
        pose = T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=1.0, y=2.0, z=3.0),
            orientation=Q(x=0.0, y=0.0, z=0.6, w=0.8),
        )
        twist = T["geometry_msgs/msg/Twist"](
            linear=V3(x=speed, y=0.01, z=0.0), angular=V3(x=0.0, y=0.0, z=yaw_rate)
        )
        return T[rdec.ODOM_T](
            header=_hdr(T, ns, ros2),
            child_frame_id=child,
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.arange(36.0)),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)),
        )

    return build


@pytest.mark.parametrize("ros2", [False, True], ids=["ros1", "ros2"])
def test_odometry_speed_and_yaw_rate(tmp_path: Path, ros2: bool) -> None:
    n = 40
    speed = 0.5 + 0.01 * np.arange(n)
    rate = -0.2 + 0.01 * np.arange(n)
    msgs = [
        ("/imu/data", rdec.IMU_T, T0 + k * 10**7, _imu(T0 + k * 10**7, ros2)) for k in range(200)
    ]
    msgs += [("/gps/fix", rdec.FIX_T, T0 + k * 10**8, _fix(T0 + k * 10**8, ros2)) for k in range(5)]
    msgs += [
        (
            "/odom",
            rdec.ODOM_T,
            T0 + k * 5 * 10**7,
            # child frame names of different lengths: each message's layout shifts
            _odom(T0 + k * 5 * 10**7, ros2, speed[k], rate[k], child="b" * (1 + k % 7)),
        )
        for k in range(n)
    ]
    msgs.sort(key=lambda m: m[2])
    p = _write(tmp_path / ("b" if ros2 else "b.bag"), msgs, ros2)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # decoded by the fast path: no note about the layout
        s = read_log(p)
    assert len(s.odometry) == 1
    od = s.odometry[0]
    assert od.name == "/odom" and len(od) == n
    np.testing.assert_allclose(od.speed_mps, speed)
    np.testing.assert_allclose(od.yaw_rate_rps, -rate)  # FLU z up -> FRD z down
    assert od.time_us[0] == T0 // 1000 and np.diff(od.time_us) == pytest.approx(50_000)


def test_odometry_fast_path_matches_rosbags_on_the_husky_bag(real_log) -> None:
    """The Husky bag's odometry decoded by the layout equals rosbags' deserialiser on every
    message, and what the stream carries of it."""
    from rosbags.highlevel import AnyReader

    bag = real_log("rosbag1/robot_localization_test1_husky_imu_fix_odom.bag")
    name = "/husky_velocity_controller/odom"
    buf = np.fromfile(bag, np.uint8)
    notes = Notes(bag)
    topics, _ = ros1.scan_ros1(bag, buf, notes)
    fast = rdec.decode(topics[name], notes)
    with AnyReader([bag]) as r:
        objs = [
            r.deserialize(bytes(raw), rdec.ODOM_T) for c, _, raw in r.messages() if c.topic == name
        ]
    slow = rdec._obj_columns(rdec.ODOM_T, objs)
    for k, v in slow.items():
        if k != "frame_id":
            np.testing.assert_array_equal(fast[k], v)
    assert not notes.prefixed()  # the standard layout: no message-by-message fallback
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        od = ros1.read(bag).odometry[0]
    assert od.name == name and len(od) == len(objs) == 3952
    np.testing.assert_array_equal(od.speed_mps, slow["lin"][:, 0])
    # driving at 1 m/s for most of the bag, turning both ways
    assert np.median(od.speed_mps) == pytest.approx(1.0, abs=0.05)
    assert od.yaw_rate_rps.min() < -0.2 and od.yaw_rate_rps.max() > 0.2
