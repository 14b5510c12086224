"""The simulator's core: a scenario and a seed in, a flight (stream, records, truth) out."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from .. import __version__
from ..errors import ConfigError
from ..geo import earth
from ..geo.rotations import euler_to_mat
from ..types import AttitudeRef, GnssData, HeightDatum, ImuData, ImuKind, LogStream, MagData
from ..writers import dataflash as df
from . import camera as _camera
from . import sensors as sn
from .scenarios import Scenario, build_trajectory, resolve_scenario
from .trajectory import UNOBSERVABLE_KINDS, Segment, Trajectory

FIRMWARE = "ArduCopter V4.7.0-dev (sinsnav-sim)"
FRAME = "QUAD/X"
_OUTAGE_ACC_M = 99.99  # accuracies logged while the receiver has no fix
#: The fields of the VER record (the firmware's version and build).
_VERSION: dict[str, Any] = {
    "BT": 3, "BST": 65535, "Maj": 4, "Min": 7, "Pat": 0, "FWT": 0, "GH": 0, "FWS": FIRMWARE,
    "APJ": 0, "BU": 2, "FV": 2, "IMI": 0, "ICI": 0,
}  # fmt: skip


@dataclass(frozen=True, eq=False)
class Truth:
    """The true state and sensor errors at every IMU sample (at the IMU point).

    time_us : (N,) log clock.  lat_deg, lon_deg : (N,) WGS-84.  alt_m : (N,) above mean sea
    level (the datum of the log's GPS Alt).  height_m : (N,) above the ellipsoid
    (= alt_m + undulation_m).  vel_ned : (N, 3) m/s.  roll_deg, pitch_deg, yaw_deg : (N,)
    Z-Y-X Euler of body FRD against NED, yaw in [0, 360).  temp_c : (N,) true IMU temperature.
    accel_bias : (N, 3) m/s^2, total accelerometer bias (turn-on + Gauss-Markov).
    gyro_drift : (N, 3) rad/s, total gyro drift (turn-on + Gauss-Markov + temperature).
    gyro_drift_temp : (N, 3) rad/s, its temperature-driven part.
    gyro_true, accel_true : (N, 3) the error-free IMU (w_ib_b rad/s, f_b m/s^2).
    The white noise is the measured IMU minus these and the biases.
    """

    time_us: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    alt_m: np.ndarray
    height_m: np.ndarray
    vel_ned: np.ndarray
    roll_deg: np.ndarray
    pitch_deg: np.ndarray
    yaw_deg: np.ndarray
    temp_c: np.ndarray
    accel_bias: np.ndarray
    gyro_drift: np.ndarray
    gyro_drift_temp: np.ndarray
    gyro_true: np.ndarray
    accel_true: np.ndarray
    undulation_m: float = 0.0

    @property
    def t(self) -> np.ndarray:
        """Time in seconds on the log clock."""
        return self.time_us.astype(np.float64) * 1e-6

    @property
    def gyro_drift_ind(self) -> np.ndarray:
        """(N, 3) rad/s, the independent part of the drift (turn-on + Gauss-Markov)."""
        return self.gyro_drift - self.gyro_drift_temp

    def mat_nb(self, index: np.ndarray | slice | None = None) -> np.ndarray:
        """Body-to-NED rotation matrices of the samples picked by ``index``, (n, 3, 3)."""
        ix = slice(None) if index is None else index
        return euler_to_mat(
            np.radians(self.roll_deg[ix]),
            np.radians(self.pitch_deg[ix]),
            np.radians(self.yaw_deg[ix]),
        )

    def gyro_drift_ned(self, index: np.ndarray | slice | None = None) -> np.ndarray:
        """The total drift in NED, rad/s (n, 3): its down component is the rate at which the
        heading error of an uncorrected INS grows (the source of the paper's dphi_z)."""
        ix = slice(None) if index is None else index
        return np.einsum("nij,nj->ni", self.mat_nb(ix), self.gyro_drift[ix])


@dataclass(frozen=True, eq=False)
class SimResult:
    """A simulated flight.

    stream : the data the .bin carries, as a reader returns it.
    truth : per-IMU-sample truth.   config : the sensor model, schema tables ([imu], [gnss]).
    truth_params : the true parameters (the TOML's [truth] table).
    scenario : the resolved scenario.  seed : the seed.  segments : the trajectory's pieces.
    records : message name -> list of structured arrays of the DataFlash records written
        (see :mod:`.dataflash`); ``records["MSG"][0]`` holds the header messages, the rest
        are timed.
    gnss_truth : at each GNSS epoch: ``t_meas_us`` (measurement instant), ``lat_deg``,
        ``lon_deg``, ``alt_m`` (MSL), ``vel_ned`` of the antenna, ``err_white_ned`` and
        ``err_corr_ned`` (m), ``valid`` (not in an outage).
    trajectory : the analytic trajectory (``evaluate(t)`` gives the exact state at any t).
    camera_truth : the camera's true state at each trigger (:mod:`.camera`), or None when
        the scenario has no triggers (``camera_interval_s`` 0).
    """

    stream: LogStream
    truth: Truth
    config: dict[str, dict[str, Any]]
    truth_params: dict[str, Any]
    scenario: Scenario
    seed: int
    segments: tuple[Segment, ...]
    records: dict[str, list[np.ndarray]] = field(repr=False)
    gnss_truth: dict[str, np.ndarray] = field(repr=False)
    trajectory: Trajectory = field(repr=False)
    camera_truth: dict[str, np.ndarray] | None = field(default=None, repr=False)


def _filter_config(sc: Scenario) -> dict[str, dict[str, Any]]:
    """The [imu] and [gnss] values a filter should use to stay consistent with the truth.

    The temperature-driven drift k_i (T(t) - T0) is not a Gauss-Markov process: it is a
    deterministic warm-up of size D = rms(k) dT spread over about tau_T. A filter that models
    the drift as Gauss-Markov (sd, tau) lets it wander by sd sqrt(2 dt / tau) over dt, so to
    cover D over tau_T the stationary sd is inflated to sqrt(sd_GM^2 + D^2 tau / (2 tau_T))
    with tau kept. GNSS: pos_sd_m is the total per-axis sd (white and correlated combined),
    as a filter that treats the errors as white must assume.
    """
    d = sc.temp_drift_rms_deg_h
    bias_sd = math.sqrt(
        sc.gyro_bias_sd_deg_h**2 + d * d * sc.gyro_bias_tau_s / (2.0 * sc.temp_tau_s)
    )
    pos = np.hypot(sc.gnss_pos_sd_m, sc.gnss_corr_sd_m)
    return {
        "imu": {
            "gyro_arw_deg_rt_h": float(sc.gyro_arw_deg_rt_h),
            "gyro_bias_sd_deg_h": round(float(bias_sd), 6),
            "gyro_bias_tau_s": float(sc.gyro_bias_tau_s),
            "gyro_turn_on_sd_deg_h": float(sc.gyro_turn_on_sd_deg_h),
            "accel_vrw_m_s_rt_h": float(sc.accel_vrw_m_s_rt_h),
            "accel_bias_sd_mg": float(sc.accel_bias_sd_mg),
            "accel_bias_tau_s": float(sc.accel_bias_tau_s),
            "accel_turn_on_sd_mg": float(sc.accel_turn_on_sd_mg),
        },
        "gnss": {
            "pos_sd_m": [round(float(v), 6) for v in pos],
            "vel_sd_m_s": float(sc.gnss_vel_sd_m_s),
            "lever_arm_m": [float(v) for v in sc.lever_arm_m],
            "delay_s": float(sc.delay_s),
        },
    }


def _accuracies(sc: Scenario) -> tuple[float, float, float]:
    """GPA HAcc, VAcc, SAcc: HAcc is the RMS of the north and east total sds (a receiver
    reports one horizontal figure; a filter takes it as the sd of each horizontal axis)."""
    pos = np.hypot(sc.gnss_pos_sd_m, sc.gnss_corr_sd_m)
    return (
        float(math.sqrt(0.5 * (pos[0] ** 2 + pos[1] ** 2))),
        float(pos[2]),
        float(sc.gnss_vel_sd_m_s),
    )


def _params(sc: Scenario) -> list[tuple[str, float, float]]:
    """(name, value, default) of the PARM records, ArduCopter 4.7 names."""
    lever = sc.lever_arm_m
    mag = int(sc.mag)
    return [
        ("FORMAT_VERSION", 120, 120), ("SYSID_THISMAV", 1, 1),
        ("FRAME_CLASS", 1, 0), ("FRAME_TYPE", 1, 1), ("SCHED_LOOP_RATE", 400, 400),
        ("AHRS_EKF_TYPE", 3, 3), ("AHRS_ORIENTATION", 0, 0),
        ("INS_FAST_SAMPLE", 1, 1), ("INS_GYRO_FILTER", 20, 20), ("INS_ACCEL_FILTER", 20, 20),
        ("INS_POS1_X", 0, 0), ("INS_POS1_Y", 0, 0), ("INS_POS1_Z", 0, 0),
        ("COMPASS_ENABLE", mag, 1), ("COMPASS_USE", mag, 1), ("EK3_SRC1_YAW", mag, 1),
        ("GPS_AUTO_SWITCH", 1, 1), ("GPS_PRIMARY", 0, 0), ("GPS1_TYPE", 1, 1),
        ("GPS1_RATE_MS", round(1000.0 / sc.gnss_rate_hz), 200),
        ("GPS1_POS_X", lever[0], 0), ("GPS1_POS_Y", lever[1], 0), ("GPS1_POS_Z", lever[2], 0),
        ("GPS1_DELAY_MS", round(sc.delay_s * 1000.0), 0),
        ("LOG_BITMASK", 180222, 180222),
    ]  # fmt: skip


def _imu(sc: Scenario, seed: int, kin, t: np.ndarray):
    """IMU errors and measurements at the IMU samples."""
    n = t.size
    dt = 1.0 / sc.imu_rate_hz
    temp = sn.temperature(t, sc.temp_start_c, sc.temp_rise_c, sc.temp_tau_s)
    k = np.asarray(sc.temp_coef_deg_h_c) * sn.DEG_H
    drift_temp = (temp - sc.temp_start_c)[:, None] * k
    r = sn.rng_for(seed, sn.S_TURN_ON)
    gyro_on = r.standard_normal(3) * sc.gyro_turn_on_sd_deg_h * sn.DEG_H
    accel_on = r.standard_normal(3) * sc.accel_turn_on_sd_mg * 1e-3 * sn.G0
    gyro_gm = sn.gauss_markov(
        sn.rng_for(seed, sn.S_GYRO_GM), n, dt, sc.gyro_bias_sd_deg_h * sn.DEG_H, sc.gyro_bias_tau_s
    )
    accel_gm = sn.gauss_markov(
        sn.rng_for(seed, sn.S_ACCEL_GM),
        n,
        dt,
        sc.accel_bias_sd_mg * 1e-3 * sn.G0,
        sc.accel_bias_tau_s,
    )
    gyro_drift = gyro_gm + gyro_on + drift_temp
    accel_bias = accel_gm + accel_on
    g_sd = sn.white_sd(sc.gyro_arw_deg_rt_h, sc.imu_rate_hz, math.pi / 180.0)
    a_sd = sn.white_sd(sc.accel_vrw_m_s_rt_h, sc.imu_rate_hz, 1.0)
    gyro = kin.gyro + gyro_drift + sn.rng_for(seed, sn.S_GYRO_WHITE).standard_normal((n, 3)) * g_sd
    accel = (
        kin.accel + accel_bias + (sn.rng_for(seed, sn.S_ACCEL_WHITE).standard_normal((n, 3)) * a_sd)
    )
    temp_log = temp + sn.rng_for(seed, sn.S_TEMP).standard_normal(n) * sc.temp_noise_c
    return {
        "temp": temp,
        "temp_log": temp_log,
        "gyro": gyro,
        "accel": accel,
        "gyro_drift": gyro_drift,
        "drift_temp": drift_temp,
        "accel_bias": accel_bias,
        "gyro_on": gyro_on,
        "accel_on": accel_on,
    }


def _gnss(sc: Scenario, seed: int, traj: Trajectory, t_first_us: int, t_last_us: int):
    """GNSS epochs: true antenna state, errors, measurements, GPS/GPA records."""
    interval_ms = round(1000.0 / sc.gnss_rate_hz)
    tow_boot_us = round(sc.gps_tow_at_boot_s * 1e6)
    delay_us = round(sc.delay_s * 1e6)
    first_ms = math.ceil((tow_boot_us + t_first_us + sc.gnss_start_s * 1e6) / 1000.0 / interval_ms)
    last_ms = math.floor((tow_boot_us + t_last_us - delay_us) / 1000.0 / interval_ms)
    tow_ms = np.arange(first_ms, last_ms + 1, dtype=np.int64) * interval_ms
    t_meas_us = tow_ms * 1000 - tow_boot_us
    stamp_us = t_meas_us + delay_us
    n = tow_ms.size
    kin = traj.evaluate(t_meas_us * 1e-6)
    lever = np.asarray(sc.lever_arm_m, dtype=float)
    mat_nb = kin.mat_nb
    off_n = mat_nb @ lever
    v_ant = kin.vel_ned + np.einsum("nij,nj->ni", mat_nb, np.cross(kin.omega_eb_b, lever))
    rm, rn = earth.radii(kin.lat)
    lat_a = kin.lat + off_n[:, 0] / (rm + kin.h)
    lon_a = kin.lon + off_n[:, 1] / ((rn + kin.h) * np.cos(kin.lat))
    h_a = kin.h - off_n[:, 2]
    dt = interval_ms * 1e-3
    white = sn.rng_for(seed, sn.S_GNSS_WHITE).standard_normal((n, 3)) * np.asarray(sc.gnss_pos_sd_m)
    corr = sn.gauss_markov(
        sn.rng_for(seed, sn.S_GNSS_CORR), n, dt, sc.gnss_corr_sd_m, sc.gnss_corr_tau_s
    )
    err = white + corr
    vel_err = sn.rng_for(seed, sn.S_GNSS_VEL).standard_normal((n, 3)) * sc.gnss_vel_sd_m_s
    lat_m = lat_a + err[:, 0] / (rm + h_a)
    lon_m = lon_a + err[:, 1] / ((rn + h_a) * np.cos(lat_a))
    alt_m = h_a - err[:, 2] - sc.undulation_m  # MSL
    vel = v_ant + vel_err
    valid = np.ones(n, dtype=bool)
    t_meas_s = t_meas_us * 1e-6
    for start, dur in sc.outages:
        valid &= ~((t_meas_s >= start) & (t_meas_s < start + dur))
    # During an outage the receiver reports no fix and repeats its last position.
    last = np.maximum.accumulate(np.where(valid, np.arange(n), -1))
    held = np.where(last >= 0, last, 0)
    lat_deg = np.degrees(lat_m)[held]
    lon_deg = np.degrees(lon_m)[held]
    alt_out = alt_m[held]
    vel = np.where(valid[:, None], vel, 0.0)
    spd = np.hypot(vel[:, 0], vel[:, 1])
    crs = np.mod(np.degrees(np.arctan2(vel[:, 1], vel[:, 0])), 360.0)
    # a few satellites more or less over the flight, fewer without a fix
    sats = np.where(valid, np.rint(15.0 + 2.0 * np.sin(2 * math.pi * t_meas_s / 900.0)), 4)
    hdop = np.where(valid, 0.7 + 0.05 * (16 - sats), 99.99)
    h_acc, v_acc, s_acc = _accuracies(sc)
    gps = df.encode(
        "GPS",
        n,
        TimeUS=stamp_us,
        I=0,
        Status=np.where(valid, 3, 1),
        GMS=tow_ms % 604_800_000,
        GWk=sc.gps_week + tow_ms // 604_800_000,
        NSats=sats,
        HDop=hdop,
        Lat=lat_deg,
        Lng=lon_deg,
        Alt=alt_out,
        Spd=spd,
        GCrs=crs,
        VZ=vel[:, 2],
        Yaw=0.0,
        U=1,
    )
    alt_cm = gps["Alt"].astype(np.int64)
    gpa = df.encode(
        "GPA",
        n,
        TimeUS=stamp_us,
        I=0,
        VDop=np.where(valid, 1.2, 99.99),
        HAcc=np.where(valid, h_acc, _OUTAGE_ACC_M),
        VAcc=np.where(valid, v_acc, _OUTAGE_ACC_M),
        SAcc=np.where(valid, s_acc, 9.99),
        YAcc=0.0,
        VV=valid.astype(np.uint8),
        SMS=(stamp_us // 1000) % (1 << 32),
        Delta=interval_ms,
        AEl=(alt_cm + round(sc.undulation_m * 100.0)) * 0.01,
        RTCMFU=0,
        RTCMFD=0,
    )
    truth = {
        "t_meas_us": t_meas_us,
        "lat_deg": np.degrees(lat_a),
        "lon_deg": np.degrees(lon_a),
        "alt_m": h_a - sc.undulation_m,
        "vel_ned": v_ant,
        "err_white_ned": white,
        "err_corr_ned": corr,
        "valid": valid,
    }
    return gps, gpa, truth


def _times(t0_us: int, t_end_us: int, rate_hz: float, offset_us: int = 0) -> np.ndarray:
    step = round(1e6 / rate_hz)
    return np.arange(t0_us + offset_us, t_end_us + 1, step, dtype=np.int64)


def _mag(sc: Scenario, seed: int, traj: Trajectory, t0_us: int, t_end_us: int) -> np.ndarray:
    t_us = _times(t0_us, t_end_us, sc.mag_rate_hz, offset_us=20_000)
    kin = traj.evaluate(t_us * 1e-6)
    inc, dec = math.radians(sc.mag_inclination_deg), math.radians(sc.mag_declination_deg)
    b_n = sc.mag_field_ut * np.array(
        [math.cos(inc) * math.cos(dec), math.cos(inc) * math.sin(dec), math.sin(inc)]
    )
    b_b = np.einsum("nji,j->ni", kin.mat_nb, b_n)
    b_b += sn.rng_for(seed, sn.S_MAG).standard_normal(b_b.shape) * sc.mag_noise_ut
    mg = np.rint(b_b * 10.0)  # 1 mGauss = 0.1 uT
    return df.encode(
        "MAG",
        t_us.size,
        TimeUS=t_us,
        I=0,
        MagX=mg[:, 0],
        MagY=mg[:, 1],
        MagZ=mg[:, 2],
        OfsX=-12,
        OfsY=25,
        OfsZ=-40,
        Health=1,
        S=t_us % (1 << 32),
    )


def _att(sc: Scenario, seed: int, traj: Trajectory, t0_us: int, t_end_us: int) -> np.ndarray:
    """The onboard estimate: truth plus Gauss-Markov errors (tilt ~ att_tilt_sd_deg, yaw a
    slowly wandering att_yaw_sd_deg)."""
    t_us = _times(t0_us, t_end_us, sc.att_rate_hz)
    kin = traj.evaluate(t_us * 1e-6)
    dt = 1.0 / sc.att_rate_hz
    r = sn.rng_for(seed, sn.S_ATT)
    tilt = sn.gauss_markov(r, t_us.size, dt, sc.att_tilt_sd_deg, sc.att_tilt_tau_s, width=2)
    yaw_e = sn.gauss_markov(r, t_us.size, dt, sc.att_yaw_sd_deg, sc.att_yaw_tau_s, width=1)
    roll = np.degrees(kin.roll) + tilt[:, 0]
    pitch = np.degrees(kin.pitch) + tilt[:, 1]
    yaw = np.mod(np.degrees(kin.yaw) + yaw_e[:, 0], 360.0)
    return df.encode(
        "ATT",
        t_us.size,
        TimeUS=t_us,
        DesRoll=roll,
        Roll=roll,
        DesPitch=pitch,
        Pitch=pitch,
        DesYaw=yaw,
        Yaw=yaw,
        AEKF=3,
    )


def _time_us(record: np.ndarray) -> np.ndarray:
    return record["TimeUS"].astype(np.int64)


def _stream_imus(records: dict[str, list[np.ndarray]], source: str) -> tuple[ImuData, ...]:
    imu = records["IMU"][0]
    d = df.decode
    return (
        ImuData(
            time_us=_time_us(imu),
            gyro=np.column_stack([d(imu, c) for c in ("GyrX", "GyrY", "GyrZ")]),
            accel=np.column_stack([d(imu, c) for c in ("AccX", "AccY", "AccZ")]),
            kind=ImuKind.SAMPLE,
            temperature_c=d(imu, "T"),
            instance=0,
            name="IMU[0]",
            source=source,
        ),
    )


def _stream_gnss(records: dict[str, list[np.ndarray]], source: str) -> tuple[GnssData, ...]:
    gps, gpa = records["GPS"][0], records["GPA"][0]
    d = df.decode
    fix = gps["Status"].astype(np.int64)
    crs = np.radians(d(gps, "GCrs"))
    spd = d(gps, "Spd")
    vel = np.column_stack([spd * np.cos(crs), spd * np.sin(crs), d(gps, "VZ")])
    alt = d(gps, "Alt")
    sacc = d(gpa, "SAcc")
    return (
        GnssData(
            time_us=_time_us(gps),
            lat_deg=d(gps, "Lat"),
            lon_deg=d(gps, "Lng"),
            height_m=alt,
            vel_ned=vel,
            vel_valid=(fix >= 3) & (gpa["VV"] == 1),
            fix_type=fix,
            num_sats=gps["NSats"].astype(np.int64),
            height_datum=HeightDatum.MSL,
            undulation_m=d(gpa, "AEl") - alt,
            h_acc_m=d(gpa, "HAcc"),
            v_acc_m=d(gpa, "VAcc"),
            s_acc_mps=np.where(sacc > 0, sacc, np.nan),
            yaw_deg=None,
            gps_week=gps["GWk"].astype(np.int64),
            gps_tow_ms=gps["GMS"].astype(np.int64),
            instance=0,
            name="GPS[0]",
            source=source,
        ),
    )


def _stream_mags(records: dict[str, list[np.ndarray]], source: str) -> tuple[MagData, ...]:
    if not records.get("MAG"):
        return ()
    m = records["MAG"][0]
    field_ut = np.column_stack([df.decode(m, c) for c in ("MagX", "MagY", "MagZ")]) * 0.1
    return (
        MagData(time_us=_time_us(m), field_ut=field_ut, instance=0, name="MAG[0]", source=source),
    )


def _stream_attitude(records: dict[str, list[np.ndarray]], source: str) -> tuple[AttitudeRef, ...]:
    if not records.get("ATT"):
        return ()
    a = records["ATT"][0]
    roll, pitch, yaw = (df.decode(a, c) for c in ("Roll", "Pitch", "Yaw"))
    return (AttitudeRef(_time_us(a), roll, pitch, yaw, name="ATT", source=source),)


def _stream(
    records: dict[str, list[np.ndarray]], source: str, sc: Scenario, seed: int
) -> LogStream:
    """The common stream decoded from the records exactly as a reader decodes the file."""
    parm = records["PARM"][0]
    names, values = df.decode(parm, "Name").tolist(), df.decode(parm, "Value").tolist()
    params = dict(zip(names, values, strict=True))
    return LogStream(
        source=source,
        format="ardupilot-dataflash",
        firmware=FIRMWARE,
        vehicle_type="copter",
        params=params,
        imus=_stream_imus(records, source),
        gnss=_stream_gnss(records, source),
        mags=_stream_mags(records, source),
        attitude_ref=_stream_attitude(records, source),
        meta={
            "firmware_full": FIRMWARE,
            "frame": FRAME,
            "simulator": {"scenario": sc.name, "seed": seed, "version": __version__},
        },
    )


def simulate_flight(
    scenario: str | Scenario, seed: int, duration_s: float | None = None, **overrides: Any
) -> SimResult:
    """Simulate one flight.

    scenario : a name in :data:`SCENARIOS` or a :class:`Scenario`.
    seed : non-negative integer; the flight is a pure function of (scenario, seed, overrides).
    duration_s : overrides the scenario's duration (s, from the first IMU sample).
    overrides : any :class:`Scenario` field by name (e.g. ``imu_rate_hz=400``,
        ``temp_ratio=5``, ``mag=False``, ``outages=((300, 20),)``).
    Raises :class:`~sinsnav.errors.ConfigError` for an unknown scenario or a bad value.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"seed must be a non-negative integer, got {seed!r}")
    seed = int(seed)
    sc = resolve_scenario(scenario, duration_s, **overrides)
    traj = build_trajectory(sc)
    time_us = _imu_times(sc)
    t = time_us * 1e-6
    t0_us, t_end_us = int(time_us[0]), int(time_us[-1])
    kin = traj.evaluate(t)
    e = _imu(sc, seed, kin, t)
    gps, gpa, gnss_truth = _gnss(sc, seed, traj, t0_us, t_end_us)
    names = ["FMT", "UNIT", "MULT", "FMTU", "PARM", "MSG", "VER", "IMU", "GPS", "GPA"]
    imu = _imu_record(sc, time_us, e)
    records: dict[str, list[np.ndarray]] = {"IMU": [imu], "GPS": [gps], "GPA": [gpa]}
    if sc.mag:
        names.append("MAG")
        records["MAG"] = [_mag(sc, seed, traj, t0_us, t_end_us)]
    if sc.att:
        names.append("ATT")
        records["ATT"] = [_att(sc, seed, traj, t0_us, t_end_us)]
    # camera triggers: CAM records on the survey legs, truth at the camera
    cam = _camera.simulate_camera(sc, seed, traj, traj.segments, f"simulated:{sc.name}:seed={seed}")
    if cam is not None:
        names.append("CAM")
        records["CAM"] = [cam[0]]
    hdr_us = max(t0_us - 500_000, 0)
    records.update(_header_records(sc, seed, hdr_us, int(gps["TimeUS"][0])))
    records["FMT"] = df.format_records(names)
    records["UNIT"], records["MULT"], records["FMTU"] = (
        [r] for r in df.unit_records(names, hdr_us)
    )
    source = f"simulated:{sc.name}:seed={seed}"
    stream = _stream(records, source, sc, seed)
    if cam is not None:
        stream = replace(stream, camera=cam[1])
    segments = traj.segments
    config = _filter_config(sc)
    if cam is not None:
        config["camera"] = _camera.camera_config(sc)
    return SimResult(
        stream=stream,
        truth=_truth(sc, time_us, kin, e),
        config=config,
        truth_params=_truth_params(sc, seed, e, segments),
        scenario=sc,
        seed=seed,
        segments=segments,
        records=records,
        gnss_truth=gnss_truth,
        trajectory=traj,
        camera_truth=None if cam is None else cam[2],
    )


def _imu_times(sc: Scenario) -> np.ndarray:
    """The IMU sample times, us: a whole number of us apart, from about ``log_start_s``."""
    dt_us = round(1e6 / sc.imu_rate_hz)
    t0_us = round(sc.log_start_s * 1e6 / dt_us) * dt_us
    n = round(sc.duration_s * sc.imu_rate_hz)
    return t0_us + np.arange(n, dtype=np.int64) * dt_us


def _imu_record(sc: Scenario, time_us: np.ndarray, e: dict) -> np.ndarray:
    """The IMU records of the samples ``e`` (from :func:`_imu`)."""
    rate = round(sc.imu_rate_hz)
    return df.encode(
        "IMU",
        time_us.size,
        TimeUS=time_us,
        I=0,
        GyrX=e["gyro"][:, 0],
        GyrY=e["gyro"][:, 1],
        GyrZ=e["gyro"][:, 2],
        AccX=e["accel"][:, 0],
        AccY=e["accel"][:, 1],
        AccZ=e["accel"][:, 2],
        EG=0,
        EA=0,
        T=e["temp_log"],
        GH=1,
        AH=1,
        GHz=rate,
        AHz=rate,
    )


def _header_records(
    sc: Scenario, seed: int, hdr_us: int, first_fix_us: int
) -> dict[str, list[np.ndarray]]:
    """The PARM, MSG and VER records: parameters and firmware at ``hdr_us``, the EKF's
    message at the first fix."""
    prm = _params(sc)
    parm = df.encode(
        "PARM",
        len(prm),
        TimeUS=hdr_us,
        Name=[p[0] for p in prm],
        Value=[float(p[1]) for p in prm],
        Default=[float(p[2]) for p in prm],
    )
    msgs = [FIRMWARE, f"Frame: {FRAME}", f"sinsnav simulate {sc.name} seed {seed}"[:64]]
    msg = [
        df.encode("MSG", len(msgs), TimeUS=hdr_us, Message=msgs),
        df.encode("MSG", 1, TimeUS=first_fix_us, Message="EKF3 IMU0 is using GPS"),
    ]
    ver = df.encode("VER", 1, TimeUS=hdr_us, **_VERSION)
    return {"PARM": [parm], "MSG": msg, "VER": [ver]}


def _truth(sc: Scenario, time_us: np.ndarray, kin, e: dict) -> Truth:
    """The truth at the IMU samples: the trajectory ``kin`` and the sensor errors ``e``."""
    return Truth(
        time_us=time_us,
        lat_deg=np.degrees(kin.lat),
        lon_deg=np.degrees(kin.lon),
        alt_m=kin.h - sc.undulation_m,
        height_m=kin.h,
        vel_ned=kin.vel_ned,
        roll_deg=np.degrees(kin.roll),
        pitch_deg=np.degrees(kin.pitch),
        yaw_deg=np.mod(np.degrees(kin.yaw), 360.0),
        temp_c=e["temp"],
        accel_bias=e["accel_bias"],
        gyro_drift=e["gyro_drift"],
        gyro_drift_temp=e["drift_temp"],
        gyro_true=kin.gyro,
        accel_true=kin.accel,
        undulation_m=float(sc.undulation_m),
    )


def _truth_params(sc: Scenario, seed: int, e: dict, segments) -> dict[str, Any]:
    """The TOML [truth] table: scenario, seed, the true error parameters and realised
    constants, the trajectory's segments."""
    h_acc, v_acc, s_acc = _accuracies(sc)
    skip = {"name", "description", "outages", "track_seed", "temp_ratio"}
    scen = {
        k: (list(v) if isinstance(v, tuple) else v)
        for k, v in asdict(sc).items()
        if k not in skip and v is not None
    }
    out: dict[str, Any] = {
        "simulator": f"sinsnav {__version__}",
        "scenario": sc.name,
        "description": sc.description,
        "seed": seed,
        "temp_ratio": float(sc.effective_temp_ratio),
        "temp_drift_rms_deg_h": float(sc.temp_drift_rms_deg_h),
        "independent_drift_sd_deg_h": float(sc.independent_drift_sd_deg_h),
        "gyro_turn_on_deg_h": [float(v) for v in e["gyro_on"] / sn.DEG_H],
        "accel_turn_on_mg": [float(v) for v in e["accel_on"] / (1e-3 * sn.G0)],
        "gpa_hacc_m": h_acc,
        "gpa_vacc_m": v_acc,
        "gpa_sacc_mps": s_acc,
        "outages": [[float(a), float(b)] for a, b in sc.outages],
        "parameters": scen,
        "segments": {
            "start_s": [round(s.t_start_s, 6) for s in segments],
            "end_s": [round(s.t_end_s, 6) for s in segments],
            "kind": [s.kind for s in segments],
            "heading_unobservable": [s.kind in UNOBSERVABLE_KINDS for s in segments],
        },
    }
    if sc.track_seed is not None:
        out["track_seed"] = sc.track_seed
    return out
