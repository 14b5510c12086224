"""ROS 1 bags (``.bag``) and the machinery shared with ROS 2 bags (folders with
``metadata.yaml``, ``.db3`` and ``.mcap`` files: :mod:`sinsnav.readers.ros.ros2`, format
``ros2-bag``) -> the common stream.

Sources of messages
    ROS 1 (format 2.0): our own scanner (:func:`~sinsnav.readers.ros.ros1.scan_ros1`), a compiled
    walk over the records
    that does not need the bag's index, so that a bag cut off by a crash (or an unindexed
    ``.bag.active``) still gives everything before the cut; uncompressed, bz2 and lz4 chunks.
    The file is memory-mapped and only the payloads of the types read are kept (a bag full
    of camera images costs no memory). Checked message for message against rosbags' reader.
    ROS 2: rosbags (``AnyReader``: sqlite3 and mcap storage, folders or bare files).
Decoding
    sensor_msgs/Imu, NavSatFix, MagneticField, Temperature, geometry_msgs/TwistStamped and
    TwistWithCovarianceStamped are decoded vectorised from the serialised bytes (ROS 1 and
    little-endian CDR layouts), after checking the layout on the first message against rosbags'
    deserialiser; a topic whose layout differs (another message definition, big-endian CDR)
    falls back to rosbags' deserialiser per message.
Topics
    Detected by message type: every ``sensor_msgs/Imu`` topic is an IMU (the one with most
    messages first), every ``NavSatFix`` topic a receiver. ``imu_topic=`` / ``gnss_topic=``
    choose one (then only that one is read); ``gnss_vel_topic=`` the GNSS velocity
    (auto: a TwistStamped / TwistWithCovarianceStamped topic whose name says GNSS or
    velocity, never a ``cmd_vel``); ``mag_topic=``.
Frames and units (REP-103: ROS is ENU world, FLU body; converted here, once)
    IMU gyro and accel: FLU -> FRD, (x, y, z) -> (x, -y, -z). At rest a ROS IMU reads +g on
    its up axis, so FRD reads (0, 0, -g) when level. Samples (``ImuKind.SAMPLE``) unless
    ``imu_kind="average"``. A covariance element 0 of -1 marks a missing quantity: an IMU
    topic without gyro or accel is not an IMU.
    ``Imu.orientation`` (quaternion ENU <- FLU, valid where covariance[0] != -1 and the norm is
    1) -> AttitudeRef: ``mat_nb = T @ R(q) @ D`` with ``T`` = ENU->NED (swap x/y, negate z) and
    ``D`` = diag(1, -1, -1) (FRD -> FLU), then Z-Y-X Euler.
    NavSatFix: height above the WGS-84 ellipsoid by the message's definition (many drivers put
    MSL there: ``gnss_height_datum="msl"`` says so). Status -1 -> no fix, 0 (fix) -> 3D,
    1 (SBAS) and 2 (GBAS) -> DGPS (NavSatFix cannot say RTK). ``position_covariance`` (ENU,
    m^2) -> h_acc = sqrt((var_E + var_N) / 2), v_acc = sqrt(var_U), where the covariance type
    is not 0 (unknown).
    Velocity: twist.linear ENU -> NED (y, x, -z), matched to the fix of the same stamp (within
    half a fix interval, at most 0.1 s); without a velocity topic every fix has
    ``vel_valid=False`` (position-only updates).
    MagneticField: tesla -> uT, FLU -> FRD. IMU temperature: a sensor_msgs/Temperature topic
    in the IMU topic's namespace (``/imu/temperature`` for ``/imu/data``), interpolated.
    No parameters: lever arm and GNSS delay come from the config (or ``/sinsnav/stream_info``).
Time
    Header stamps (epoch ns) -> integer microseconds since the Unix epoch: the log clock.
    Messages with a zero header stamp take their receive time (with a warning). Stamps are
    sorted and duplicates dropped (warning). GPS week / time of week are derived from the fix
    stamps taken as UTC (GPS = UTC + the leap seconds in force at that date: 16 s before
    2015-07-01, 17 s to 2016-12-31, 18 s since 2017), for stamps after 2000.
Writers (for the simulator's cross-format round trip, :mod:`sinsnav.writers.ros`)
    :func:`write_bag` (ROS 1), :func:`write_ros2_bag` (sqlite3 or mcap storage) and
    :func:`write_mcap_ros2` (a bare ``.mcap``) write a stream as Imu / NavSatFix /
    TwistWithCovarianceStamped / MagneticField topics plus ``/sinsnav/stream_info``
    (std_msgs/String, JSON: IMU kind, height datum, undulation, lever arm and delay), which this
    reader honours, so that a stream survives the trip.
"""
