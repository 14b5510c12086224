"""Camera trigger events for simulated flights, with their truth at the camera.

Enabled by the scenario parameter ``camera_interval_s`` (0, the default, writes none), e.g.
``sinsnav simulate out.bin -s survey --set camera_interval_s=2``.

Trigger times
    Every ``camera_interval_s`` along each ``line`` segment of the trajectory (the survey
    legs; flights without ``line`` segments use their ``cruise`` segments), from 0.5 s after
    the segment's start to 0.5 s before its end, shifted by 3.217 ms so that the triggers
    fall between IMU samples (the estimator must interpolate to the exact instant). Stamped in
    whole microseconds on the boot clock, as ArduPilot stamps ``CAM.TimeUS``.

The camera
    At ``camera_lever_arm_m`` from the IMU (body FRD), mounted with the rotation
    ``camera_mount_rpy_deg`` (Z-Y-X Euler angles, degrees, of the camera frame against the
    body frame: ``mat_nc = mat_nb @ mat_bc``). The camera frame is x = the top of the image,
    y = its right side, z = the optical axis (the direction it looks); mount (0, 0, 0) is a
    nadir camera whose image top points to the nose, (0, 90, 0) looks forward. These are the
    ``[camera] lever_arm_m`` / ``mount_rpy_deg`` of :mod:`sinsnav.config`, written to
    ``OUT.toml`` so that ``process --config OUT.toml`` uses them.

    Camera position = IMU position + mat_nb l (through the radii of curvature, as the antenna
    is placed); velocity = IMU velocity + mat_nb (w_eb_b x l).

CAM records (ArduCopter 4.7's format, :data:`.dataflash.FORMATS`)
    ``TimeUS`` the trigger, ``I`` 0, ``Img`` the image number (from 1), ``GPSTime`` (ms of
    the GPS week) and ``GPSWeek`` of the trigger, and what the autopilot logs with it: its
    onboard estimate of the *vehicle's* position (``Lat``, ``Lng``, ``Alt`` above mean sea
    level, ``RelAlt`` above home, ``GPSAlt``) and attitude (``R``, ``P``, ``Y``). The onboard
    estimate here is the truth at the IMU plus white errors (0.8 m horizontal, 1.5 m
    vertical, 0.4 deg roll and pitch, 2 deg yaw) from its own random stream
    (:data:`S_CAMERA`): the onboard numbers are for comparison only, never used.

Truth (``OUT.events.truth.csv``, :data:`EVENTS_TRUTH_COLUMNS`, one row per trigger)
    ``seq`` (= ``CAM.Img``), ``time_s`` (log clock), the camera's ``lat_deg, lon_deg`` (WGS-84),
    ``alt_m`` (above mean sea level, the log's GPS datum), ``height_m`` (above the ellipsoid),
    ``vn_mps, ve_mps, vd_mps``, the camera's ``roll_deg, pitch_deg, yaw_deg`` (Z-Y-X Euler of
    the camera frame against NED, yaw in [0, 360)), the vehicle's (IMU's)
    ``vehicle_roll_deg, vehicle_pitch_deg, vehicle_yaw_deg``, and ``gps_week, gps_tow_s``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..geo import earth
from ..geo.rotations import euler_to_mat, mat_to_euler
from ..types import CameraEvents
from ..writers import dataflash as df
from . import sensors as sn

# Random stream of the onboard estimate logged with the triggers (sensors.py numbers 1-11).
S_CAMERA = 12

TRIGGER_SHIFT_S = 0.003217  # keeps the triggers off the IMU sample grid
EDGE_S = 0.5  # no trigger closer than this to a segment's ends
ONBOARD_SD = {"h_m": 0.8, "v_m": 1.5, "tilt_deg": 0.4, "yaw_deg": 2.0}

EVENTS_TRUTH_COLUMNS: tuple[str, ...] = (
    "seq", "time_s", "lat_deg", "lon_deg", "alt_m", "height_m", "vn_mps", "ve_mps", "vd_mps",
    "roll_deg", "pitch_deg", "yaw_deg", "vehicle_roll_deg", "vehicle_pitch_deg",
    "vehicle_yaw_deg", "gps_week", "gps_tow_s",
)  # fmt: skip
_FORMATS = (
    ["%d", "%.6f", "%.10f", "%.10f", "%.4f", "%.4f"] + ["%.6f"] * 3 + ["%.6f"] * 6 + ["%d", "%.6f"]
)


def trigger_times_us(sc, segments) -> np.ndarray:
    """Trigger instants (us, boot clock) every ``sc.camera_interval_s`` on the survey legs."""
    dt = float(sc.camera_interval_s)
    if not dt > 0:
        return np.zeros(0, np.int64)
    legs = [s for s in segments if s.kind == "line"] or [s for s in segments if s.kind == "cruise"]
    out = []
    for s in legs:
        t = np.arange(s.t_start_s + EDGE_S, s.t_end_s - EDGE_S + 1e-9, dt) + TRIGGER_SHIFT_S
        out.append(t[t <= s.t_end_s - EDGE_S])
    if not out:
        return np.zeros(0, np.int64)
    return np.unique(np.round(np.concatenate(out) * 1e6).astype(np.int64))


def camera_truth(sc, traj, time_us: np.ndarray) -> dict[str, np.ndarray]:
    """The camera's true state at the trigger instants (see the module docstring)."""
    t = time_us * 1e-6
    kin = traj.evaluate(t)
    lever = np.asarray(sc.camera_lever_arm_m, dtype=float)
    m = np.radians(np.asarray(sc.camera_mount_rpy_deg, dtype=float))
    mat_bc = euler_to_mat(m[0], m[1], m[2])
    mat_nb = kin.mat_nb
    off = mat_nb @ lever
    rm, rn = earth.radii(kin.lat)
    lat = kin.lat + off[:, 0] / (rm + kin.h)
    lon = kin.lon + off[:, 1] / ((rn + kin.h) * np.cos(kin.lat))
    h = kin.h - off[:, 2]
    vel = kin.vel_ned + np.einsum("nij,nj->ni", mat_nb, np.cross(kin.omega_eb_b, lever))
    roll, pitch, yaw = mat_to_euler(mat_nb @ mat_bc)
    gps = sc.gps_tow_at_boot_s + t
    week = sc.gps_week + np.floor(gps / 604800.0)
    return {
        "time_us": time_us,
        "seq": np.arange(1, time_us.size + 1, dtype=np.int64),
        "lat_deg": np.degrees(lat),
        "lon_deg": np.degrees(lon),
        "height_m": h,
        "alt_m": h - sc.undulation_m,
        "vel_ned": vel,
        "roll_deg": np.degrees(roll),
        "pitch_deg": np.degrees(pitch),
        "yaw_deg": np.mod(np.degrees(yaw), 360.0),
        "vehicle_roll_deg": np.degrees(kin.roll),
        "vehicle_pitch_deg": np.degrees(kin.pitch),
        "vehicle_yaw_deg": np.mod(np.degrees(kin.yaw), 360.0),
        "gps_week": week.astype(np.int64),
        "gps_tow_s": gps - (week - sc.gps_week) * 604800.0,
        # the vehicle (IMU point), for the onboard estimate
        "_imu_lat": kin.lat,
        "_imu_lon": kin.lon,
        "_imu_h": kin.h,
    }


def cam_records(sc, seed: int, truth: dict[str, np.ndarray]) -> np.ndarray:
    """CAM records of the triggers: the onboard estimate of the vehicle's state."""
    n = truth["time_us"].size
    r = sn.rng_for(seed, S_CAMERA)
    e_pos = r.standard_normal((n, 3)) * np.array(
        [ONBOARD_SD["h_m"], ONBOARD_SD["h_m"], ONBOARD_SD["v_m"]]
    )
    e_att = r.standard_normal((n, 3)) * np.array(
        [ONBOARD_SD["tilt_deg"], ONBOARD_SD["tilt_deg"], ONBOARD_SD["yaw_deg"]]
    )
    lat0, lon0, h0 = truth["_imu_lat"], truth["_imu_lon"], truth["_imu_h"]
    rm, rn = earth.radii(lat0)
    lat = np.degrees(lat0 + e_pos[:, 0] / (rm + h0))
    lon = np.degrees(lon0 + e_pos[:, 1] / ((rn + h0) * np.cos(lat0)))
    alt = h0 - e_pos[:, 2] - sc.undulation_m
    gps_ms = np.round((sc.gps_tow_at_boot_s + truth["time_us"] * 1e-6) * 1e3).astype(np.int64)
    return df.encode(
        "CAM",
        n,
        TimeUS=truth["time_us"],
        I=0,
        Img=truth["seq"] % 65536,
        GPSTime=gps_ms % 604_800_000,
        GPSWeek=sc.gps_week + gps_ms // 604_800_000,
        Lat=lat,
        Lng=lon,
        Alt=alt,
        RelAlt=alt - sc.alt0_m,
        GPSAlt=alt,
        R=truth["vehicle_roll_deg"] + e_att[:, 0],
        P=truth["vehicle_pitch_deg"] + e_att[:, 1],
        Y=np.mod(truth["vehicle_yaw_deg"] + e_att[:, 2], 360.0),
    )


def events_from_records(rec: np.ndarray, source: str) -> CameraEvents:
    """The stream's :class:`~sinsnav.types.CameraEvents`, decoded bit for bit as the
    DataFlash reader decodes the file's CAM records (scaled fields divided by 1/mult, as
    pymavlink does)."""
    _, _, fmt, cols, _, _ = df.FORMATS["CAM"]
    code = dict(zip(cols.split(","), fmt, strict=True))

    def d(col: str) -> np.ndarray:
        return rec[col].astype(np.float64) / (1.0 / df._SCALE[code[col]])

    return CameraEvents(
        time_us=rec["TimeUS"].astype(np.int64),
        seq=rec["Img"].astype(np.int64),
        lat_deg=d("Lat"),
        lon_deg=d("Lng"),
        alt_m=d("Alt"),
        roll_deg=d("R"),
        pitch_deg=d("P"),
        yaw_deg=d("Y"),
        name="CAM",
        source=source,
    )


def simulate_camera(
    sc, seed: int, traj, segments, source: str
) -> tuple[np.ndarray, CameraEvents, dict[str, np.ndarray]] | None:
    """(CAM records, stream events, truth) of a scenario's triggers, or None without any."""
    t_us = trigger_times_us(sc, segments)
    if not t_us.size:
        return None
    truth = camera_truth(sc, traj, t_us)
    rec = cam_records(sc, seed, truth)
    return rec, events_from_records(rec, source), truth


def camera_config(sc) -> dict[str, Any]:
    """The ``[camera]`` table of OUT.toml."""
    return {
        "lever_arm_m": [float(v) for v in sc.camera_lever_arm_m],
        "mount_rpy_deg": [float(v) for v in sc.camera_mount_rpy_deg],
    }


def events_truth_table(truth: dict[str, np.ndarray]) -> str:
    """The text of OUT.events.truth.csv."""
    from ..outputs.csv import format_table

    v = truth["vel_ned"]
    cols = [
        truth["seq"],
        truth["time_us"] * 1e-6,
        truth["lat_deg"],
        truth["lon_deg"],
        truth["alt_m"],
        truth["height_m"],
        v[:, 0],
        v[:, 1],
        v[:, 2],
        truth["roll_deg"],
        truth["pitch_deg"],
        truth["yaw_deg"],
        truth["vehicle_roll_deg"],
        truth["vehicle_pitch_deg"],
        truth["vehicle_yaw_deg"],
        truth["gps_week"],
        truth["gps_tow_s"],
    ]
    return format_table(list(EVENTS_TRUTH_COLUMNS), cols, list(_FORMATS))


def read_events_truth(path: str | Path) -> dict[str, np.ndarray]:
    """OUT.events.truth.csv back into columns."""
    from ..outputs.csv import read_csv

    return read_csv(path)


__all__ = [
    "EVENTS_TRUTH_COLUMNS",
    "S_CAMERA",
    "cam_records",
    "camera_config",
    "camera_truth",
    "events_from_records",
    "events_truth_table",
    "read_events_truth",
    "simulate_camera",
    "trigger_times_us",
]
