"""The heading aids: the ground vehicle's non-holonomic constraints and wheel-odometry speed,
the magnetometer heading (models, H against the numerical Jacobian, gating), the IMU mount
from the motion, the residual hard-iron fit, the field model and the vehicle detection."""

import math

import numpy as np
import pytest

from sinsnav.config import SensorConfig, resolve
from sinsnav.geo.rotations import euler_to_mat, mat_to_euler
from sinsnav.nav import aiding as aid
from sinsnav.nav import vehicle as veh
from sinsnav.nav.measurements import MagHeading, NonHolonomic, OdometrySpeed
from sinsnav.nav.states import ATT, N_STATES, VEL
from sinsnav.types import GnssData, LogStream, MagData, OdometryData

from .test_measurements import _ctx, _numerical_jacobian

# an IMU mounted rotated in the vehicle (roll, pitch, yaw from the IMU to the vehicle), deg
MOUNT_RPY = (20.0, -10.0, 75.0)


def _mat_vb(rpy=MOUNT_RPY):
    return veh.mount_from_rpy(rpy, "test").mat_vb


def test_nhc_is_the_lateral_and_vertical_vehicle_velocity_and_its_H_is_the_jacobian():
    mat_vb = _mat_vb()
    ctx = _ctx(vel=(4.0, -3.0, 0.5), rpy=(0.1, -0.05, 2.0))
    src = NonHolonomic([ctx.t], mat_vb, 0.3)
    nu, H, R = src.evaluate(0, ctx)
    v_v = mat_vb @ ctx.mat_nb.T @ ctx.nav[3:6]
    np.testing.assert_allclose(nu, v_v[1:], atol=1e-12)
    np.testing.assert_allclose(R, np.eye(2) * 0.09)
    assert np.abs(H[:, ATT]).max() > 0.5  # a velocity off the vehicle's axis tells attitude
    np.testing.assert_allclose(_numerical_jacobian(src, 0, ctx), H, atol=1e-6)


def test_nhc_is_zero_for_a_vehicle_driving_along_its_forward_axis():
    mat_vb = _mat_vb()
    rpy_v = (0.02, 0.03, 1.2)  # the vehicle's attitude
    mat_nb = euler_to_mat(*rpy_v) @ mat_vb  # IMU = vehicle turned by the mount
    fwd = euler_to_mat(*rpy_v)[:, 0]
    ctx = _ctx(vel=tuple(3.0 * fwd))
    ctx.mat_nb = mat_nb
    nu, _, _ = NonHolonomic([ctx.t], mat_vb).evaluate(0, ctx)
    np.testing.assert_allclose(nu, 0.0, atol=1e-12)
    # the odometry says 3 m/s forward: no innovation; 2.5 m/s: INS 0.5 m/s faster
    sp = OdometrySpeed([ctx.t, ctx.t], [3.0, 2.5], [0.1, 0.2], mat_vb)
    assert sp.evaluate(0, ctx)[0] == pytest.approx([0.0], abs=1e-12)
    nu, _, R = sp.evaluate(1, ctx)
    assert nu == pytest.approx([0.5]) and R[0, 0] == pytest.approx(0.04)


def test_odometry_H_is_its_numerical_jacobian():
    ctx = _ctx()
    src = OdometrySpeed([ctx.t], [4.0], [0.1], _mat_vb())
    _, H, _ = src.evaluate(0, ctx)
    assert H.shape == (1, N_STATES) and np.abs(H[0, VEL]).max() > 0.1
    np.testing.assert_allclose(_numerical_jacobian(src, 0, ctx), H, atol=1e-6)


def _field_b(mat_nb, decl_deg=8.0, incl_deg=66.0, total=50.0):
    d, i = math.radians(decl_deg), math.radians(incl_deg)
    m_n = total * np.array([math.cos(i) * math.cos(d), math.cos(i) * math.sin(d), math.sin(i)])
    return mat_nb.T @ m_n


@pytest.mark.parametrize("rpy", [(0.1, -0.05, 2.0), (-0.3, 0.2, -2.8), (0.0, 0.0, 0.5)])
def test_mag_heading_innovation_is_the_heading_error_and_H_is_its_jacobian(rpy):
    ctx = _ctx(rpy=rpy)
    true_nb = euler_to_mat(*rpy)
    decl, incl = math.radians(8.0), math.radians(66.0)
    src = MagHeading([ctx.t], [_field_b(true_nb)], [decl], [incl], 0.1, math.radians(8.0))
    nu, H, R = src.evaluate(0, ctx)
    assert nu == pytest.approx([0.0], abs=1e-9) and R[0, 0] == pytest.approx(0.01)
    np.testing.assert_allclose(_numerical_jacobian(src, 0, ctx), H, atol=1e-6)
    # the INS heading 3 deg clockwise of the truth: the innovation says +3 deg
    r, p, y = mat_to_euler(true_nb)
    ctx.mat_nb = euler_to_mat(r, p, y + math.radians(3.0))
    nu, _, _ = src.evaluate(0, ctx)
    assert math.degrees(nu[0]) == pytest.approx(3.0, abs=0.05)


def test_mag_heading_skips_a_field_whose_dip_disagrees():
    ctx = _ctx()
    f = _field_b(ctx.mat_nb, incl_deg=80.0)  # 14 deg steeper than the model's 66
    src = MagHeading([ctx.t], [f], [math.radians(8.0)], [math.radians(66.0)], 0.1, 0.14)
    nu, H, R = src.evaluate(0, ctx)
    assert nu.size == 0 and H.shape == (0, N_STATES) and R.shape == (0, 0)


def test_hard_iron_fit_recovers_the_offset_where_the_field_turns_and_refuses_otherwise():
    rng = np.random.default_rng(3)
    b = np.array([6.0, -4.0, 9.0])
    rpy = rng.uniform(-math.pi, math.pi, (400, 3)) * [1.0, 0.5, 1.0]
    f = np.array([_field_b(euler_to_mat(*a)) for a in rpy]) + b + rng.normal(0, 0.3, (400, 3))
    np.testing.assert_allclose(aid.hard_iron(f, 50.0), b, atol=0.3)
    level = np.array([_field_b(euler_to_mat(0.0, 0.0, y)) for y in np.linspace(0, 1, 50)]) + b
    assert aid.hard_iron(level, 50.0) is None  # a field that hardly turns tells no offset


def test_field_model_is_the_world_magnetic_model():
    # WMM2020 at Kyiv in mid-2024 (NOAA's calculator: declination 8.6 E, inclination 67.6)
    d, i, f, name = aid.field_model(50.45, 30.52, 150.0, 2024.5)
    assert d == pytest.approx(8.5, abs=0.3) and i == pytest.approx(67.6, abs=0.3)
    assert f == pytest.approx(51.0, abs=0.5) and name == "WMM2020"
    assert aid.field_model(50.45, 30.52, 150.0, 2008.0)[3] == "WMM2010 extrapolated to 2008.0"


def _drive(mount_rpy, seed=0, n_s=120.0, rate=50.0):
    """A ground vehicle driving with speed changes and turns; (t, gyro, accel, speed) of an
    IMU mounted by ``mount_rpy`` (vehicle = mat_vb @ IMU)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, n_s, 1.0 / rate)
    v = 1.0 + 0.5 * np.sin(2 * math.pi * t / 17.0) + 0.3 * np.sin(2 * math.pi * t / 5.3)
    w = 0.3 * np.sin(2 * math.pi * t / 23.0) + 0.2 * np.sin(2 * math.pi * t / 7.1)
    f_v = np.column_stack([np.gradient(v, t), v * w, -9.81 * np.ones_like(t)])
    g_v = np.column_stack([np.zeros_like(t), np.zeros_like(t), w])
    mat_vb = _mat_vb(mount_rpy)
    accel = f_v @ mat_vb + rng.normal(0, 0.05, f_v.shape)  # IMU = mat_vb.T @ vehicle
    gyro = g_v @ mat_vb + rng.normal(0, 0.002, g_v.shape)
    return t, gyro, accel, v + rng.normal(0, 0.02, v.shape)


@pytest.mark.parametrize("mount", [MOUNT_RPY, (180.0, 0.0, -30.0), (-80.0, -85.0, -12.0)])
def test_mount_from_the_motion_recovers_the_imu_rotation(mount):
    t, gyro, accel, v = _drive(mount)
    m = veh.mount_from_motion(t, gyro, accel, t, v)
    assert m is not None and m.source == "estimated from the motion"
    err = m.mat_vb @ _mat_vb(mount).T  # identity where the estimate is right
    angle = math.degrees(math.acos(np.clip((np.trace(err) - 1.0) / 2.0, -1.0, 1.0)))
    assert angle < 2.0, (mount, m.rpy_deg)
    assert m.coherence is not None and m.coherence > 0.8


def test_a_mount_from_motion_that_does_not_follow_a_wheeled_vehicle_is_not_trusted():
    # a multirotor: its accelerometers feel the thrust along their own axis, not the
    # horizontal accelerations of the track
    t, gyro, _, v = _drive(MOUNT_RPY)
    accel = np.tile([0.0, 0.0, -9.81], (t.size, 1))
    accel += np.random.default_rng(1).normal(0, 0.05, accel.shape)
    m = veh.mount_from_motion(t, gyro, accel, t, v)
    assert m is not None and m.coherence is not None
    assert m.coherence < veh.MIN_MOUNT_COHERENCE and not veh.trusted(m)
    t, gyro, accel, v = _drive(MOUNT_RPY)
    assert veh.trusted(veh.mount_from_motion(t, gyro, accel, t, v))
    assert veh.trusted(veh.mount_from_rpy((0.0, 0.0, 90.0), "config"))


def test_a_level_flight_without_a_vehicle_type_gets_no_ground_constraints():
    """The simulated `paper` flight (level, no vertical velocity) with its vehicle type
    removed looks like a drive to the motion test; its mount from the motion is noise, so no
    vehicle constraint is added."""
    import dataclasses

    from sinsnav.config import resolve
    from sinsnav.nav import inputs
    from sinsnav.sim import simulate_flight

    sim = simulate_flight("paper", 1)
    stream = dataclasses.replace(sim.stream, vehicle_type=None)
    inp = inputs.prepare(stream, resolve(sim.config))
    info = inp.aiding.vehicle
    assert info["type"] == "ground" and info["type_from"].startswith("motion"), info
    assert "not trusted" in info["mount"], info
    assert not any(isinstance(x, veh.NonHolonomic) for x in inp.aiding.extra)


def test_mount_from_the_motion_needs_driving():
    t, gyro, accel, v = _drive(MOUNT_RPY, n_s=15.0)
    assert veh.mount_from_motion(t, gyro, accel, t, v) is None


def _gnss(n=120, vd=0.0, speed=3.0):
    t_us = np.arange(n) * 200_000
    vel = np.tile([speed, 0.0, vd], (n, 1))
    return GnssData(
        time_us=t_us,
        lat_deg=np.full(n, 47.0),
        lon_deg=np.full(n, 8.0),
        height_m=np.full(n, 400.0),
        fix_type=np.full(n, 3),
        vel_ned=vel,
        vel_valid=np.ones(n, bool),
    )


def test_vehicle_detection():
    base = LogStream(source="x", format="test", imus=())
    odo = OdometryData(
        time_us=np.arange(20) * 100_000, speed_mps=np.ones(20), yaw_rate_rps=np.zeros(20)
    )
    g = _gnss()
    assert veh.detect(base, g, "air")[0] == "air"
    assert veh.detect(LogStream("x", "t", (), vehicle_type="Rover"), g)[0] == "ground"
    assert veh.detect(LogStream("x", "t", (), vehicle_type="copter"), g)[0] == "air"
    assert veh.detect(LogStream("x", "t", (), odometry=(odo,)), g)[0] == "ground"
    assert veh.detect(base, g)[0] == "ground"  # 24 s at 3 m/s, never a vertical velocity
    assert veh.detect(base, _gnss(vd=1.0))[0] == "air"  # climbing
    assert veh.detect(base, _gnss(n=50))[0] == "air"  # 10 s of motion is no evidence


def test_ground_sources_widen_the_constraints_in_turns_and_sample_the_odometry():
    t = np.arange(0.0, 60.0, 0.02)
    gyro = np.zeros((t.size, 3))
    gyro[t > 30.0] = _mat_vb()[2] * 0.5  # turning at 0.5 rad/s about the vehicle's down
    m = veh.mount_from_rpy(MOUNT_RPY, "test")
    odo = OdometryData(
        time_us=(t * 1e6).astype(np.int64)[::5],
        speed_mps=np.ones(t.size)[::5],
        yaw_rate_rps=np.where(t > 30.0, 0.5, 0.0)[::5],
    )
    nhc, sp = veh.ground_sources(t, gyro, m, odo)
    scale = math.sqrt(veh.NHC_CORR_S / veh.NHC_DT_S)
    straight, turning = nhc.sd[nhc.times < 29.0], nhc.sd[nhc.times > 31.0]
    np.testing.assert_allclose(straight, veh.NHC_SD_MPS * scale, rtol=1e-6)
    np.testing.assert_allclose(turning, (veh.NHC_SD_MPS + 0.5 * veh.NHC_SD_TURN_M) * scale)
    assert np.diff(sp.times) == pytest.approx(veh.ODO_DT_S)
    assert sp.sd[sp.times < 29.0].min() > veh.ODO_SD_MPS * math.sqrt(veh.ODO_CORR_S)


def _mag_stream(n=200, field=(20.0, 0.0, 45.0)):
    return (MagData(time_us=np.arange(n) * 100_000, field_ut=np.tile(field, (n, 1))),)


def _dated_gnss():
    import dataclasses

    g = _gnss()  # GPS week 2300 (2024)
    return dataclasses.replace(
        g, gps_week=np.full(len(g), 2300), gps_tow_ms=np.arange(len(g)) * 200
    )


def test_mag_source_models_gating_and_off_switch():
    cfg: SensorConfig = resolve()
    src, info = aid.mag_source(_mag_stream(), _dated_gnss(), cfg)
    assert src is not None and info["model"] == "WMM2020"  # GPS week 2300: 2024
    assert np.diff(src.times) == pytest.approx(aid.MAG_DT_S)
    assert src.sd_rad == pytest.approx(math.radians(5.0) * math.sqrt(aid.MAG_CORR_S))
    off = resolve(file_config={"mag": {"use": False}})
    assert aid.mag_source(_mag_stream(), _dated_gnss(), off) == (
        None,
        {"use": False, "reason": "off by [mag] use"},
    )
    # a field twice the model's (motor currents): no heading
    src, info = aid.mag_source(_mag_stream(field=(40.0, 0.0, 90.0)), _dated_gnss(), cfg)
    assert src is None and "interference" in info["reason"]
    src, info = aid.mag_source(_mag_stream(), _gnss(), cfg)  # no GPS time: the newest model
    assert src is not None and info["model"] == "WMM2025" and info["date"].startswith("unknown")


@pytest.mark.parametrize("att", [True, False], ids=["onboard", "no-onboard"])
def test_sim_hover_with_magnetometer_yaw_within_its_accuracy_and_3_sd(att):
    """A 200-s mission of the mems scenario is take-off, hover and landing: no horizontal
    acceleration tells the heading, the magnetometer does (the simulator's field: its own
    declination, 0.5 deg off the World Magnetic Model's at the place)."""
    from sinsnav.pipeline import process_stream
    from sinsnav.sim import simulate_flight
    from sinsnav.sim.evaluate import solution_errors

    sim = simulate_flight("mems", 1, duration_s=200.0, att=att)
    v = sim.truth.vel_ned
    assert np.hypot(v[:, 0], v[:, 1]).max() == 0.0  # no horizontal motion at all
    cfg = resolve(sim.config)
    res = process_stream(sim.stream, cfg)
    assert res.summary["segments"][0]["heading_aided_by"]["magnetometer"] > 150
    _, _, ea = solution_errors(res.smoothed, sim.truth)
    err, sd = np.abs(ea[:, 2]), res.smoothed.sd_rpy_deg[:, 2]
    assert err.max() < cfg.mag.heading_sd_deg  # measured 0.58 deg (onboard start)
    assert np.mean(err <= 3 * sd) == 1.0


def test_config_keys_of_the_heading_aids():
    from sinsnav.config import validate
    from sinsnav.errors import ConfigError

    cfg = resolve(file_config={"imu": {"mount_rpy_deg": [0, 0, 90]}, "mag": {"use": False}})
    assert cfg.imu_mount_rpy_deg == (0.0, 0.0, 90.0) and cfg.mag.use is False
    assert cfg.to_dict()["imu"]["mount_rpy_deg"] == [0.0, 0.0, 90.0]
    assert cfg.to_dict()["mag"] == {"use": False, "heading_sd_deg": 5.0}
    assert resolve().imu_mount_rpy_deg is None and resolve().mag.use is True
    with pytest.raises(ConfigError, match=r"\[mag\] use must be true or false, got 'yes'"):
        validate({"mag": {"use": "yes"}}, "c.toml")
    with pytest.raises(ConfigError, match=r"\[mag\] heading_sd_deg must not be negative"):
        validate({"mag": {"heading_sd_deg": -1.0}}, "c.toml")
