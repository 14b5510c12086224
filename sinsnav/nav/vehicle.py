"""Ground vehicles: whether a log is one, the IMU-to-vehicle rotation, and the sources that
hold its heading: non-holonomic constraints (no lateral or vertical velocity in the vehicle
frame) and the wheel odometry's forward speed.

The rotation comes from ``[imu] mount_rpy_deg``, else the log's, else the motion: the vehicle's
down axis is the mean specific force while driving (slopes average out), its forward axis the
horizontal direction along which the IMU's specific force follows the vehicle's own
acceleration (forward: the change of speed; right: speed times yaw rate), both high-passed so
that the slow gravity leak of sloping ground drops out.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..geo.rotations import euler_to_mat, mat_to_euler
from ..types import FloatArray, GnssData, LogStream, OdometryData
from .measurements import NonHolonomic, OdometrySpeed

# The constraints' errors are time-correlated (a skid-steered robot's slip in a turn, its
# wheels spinning on soft ground: on the Husky bag the odometry says 1.0 m/s for 12 s while
# the fixes move at 0.4 m/s). Independent updates at the odometry's rate would average such
# errors away and make the track and heading far too confident; so each source is sampled
# every *_DT_S and each update trusted sqrt(*_CORR_S / *_DT_S) times less than the error's sd,
# so that the updates of one correlation time together say that sd, not far less.
NHC_DT_S = 0.5
NHC_SD_MPS = 0.1  # skid-steering slip, suspension
NHC_CORR_S = 20.0
# in a turn the IMU's lateral velocity is not zero (the IMU away from the point the vehicle
# turns about, a skid-steered vehicle's sideways slip): this much more sd per rad/s of the
# yaw rate (a lever of up to a metre)
NHC_SD_TURN_M = 1.0
ODO_DT_S = 1.0
ODO_SD_MPS = 0.05  # plus ODO_SD_FRAC of the speed (wheel slip, tyre radius)
ODO_SD_FRAC = 0.1
# a skid-steered vehicle's wheels slip in a turn: its odometry over-reads there (on the Husky
# bag by about 20 % through a 90-deg turn at 1 m/s): this much more sd per rad/s of yaw rate
ODO_SD_TURN_M = 1.0
ODO_CORR_S = 10.0
MOVING_MPS = 0.3
MIN_DRIVE_S = 20.0  # the least driving a mount is estimated from
# A mount estimated from the motion is trusted only where the IMU's horizontal accelerations
# follow a wheeled vehicle's (along-track and v * yaw rate) at least this well: an aircraft
# in level flight or a multirotor (thrust along its own axis) gives a mount that is noise
# (0.03 on the simulated `paper` flight, 15 deg off), the Husky bag 0.54, a clean drive > 0.8.
MIN_MOUNT_COHERENCE = 0.3
# ArduPilot / PX4 / ROS vehicle types that drive, and those that fly
GROUND_TYPES = ("rover", "boat", "ground", "car", "ugv")
AIR_TYPES = ("copter", "plane", "heli", "vtol", "quadrotor", "fixed_wing", "air")


@dataclass
class Mount:
    """The IMU-to-vehicle rotation (``mat_vb``: vehicle = mat_vb @ IMU), its Z-Y-X angles
    from the IMU to the vehicle, where it is from, and (estimated) how well the IMU's
    horizontal specific force follows the vehicle's acceleration once rotated (0..1)."""

    mat_vb: FloatArray
    rpy_deg: tuple[float, float, float]
    source: str
    coherence: float | None = None


def detect(stream: LogStream, gnss: GnssData, option: str = "auto") -> tuple[str, str]:
    """("air" | "ground", why): the option; else the log's vehicle type; else a log with
    wheel odometry is a ground vehicle; else the motion: GNSS velocity whose vertical part
    stays under 0.3 m/s (95th percentile) over a drive of at least 20 s above 1 m/s."""
    if option in ("air", "ground"):
        return option, "--vehicle"
    vt = (stream.vehicle_type or "").lower()
    if any(k in vt for k in GROUND_TYPES):
        return "ground", f"log vehicle type {stream.vehicle_type!r}"
    if any(k in vt for k in AIR_TYPES):
        return "air", f"log vehicle type {stream.vehicle_type!r}"
    if stream.odometry and len(stream.odometry[0]) > 10:
        return "ground", f"wheel odometry ({stream.odometry[0].name})"
    ok = gnss.has_fix & gnss.vel_valid
    if ok.sum() > 20:
        v = gnss.vel_ned[ok]
        dt = float(np.median(np.diff(gnss.t[ok])))
        moving = np.hypot(v[:, 0], v[:, 1]) > 1.0
        if moving.sum() * dt >= MIN_DRIVE_S and np.percentile(np.abs(v[:, 2]), 95) < 0.3:
            return "ground", "motion (no vertical velocity while driving)"
    return "air", "default (no ground-vehicle evidence)"


def box(x: FloatArray, n: int) -> FloatArray:
    """Centred moving average over n samples, per column of a 2-D array."""
    n = max(1, int(n))
    c = np.cumsum(np.vstack([np.zeros((1, x.shape[1])), x]), axis=0)
    lo = np.clip(np.arange(x.shape[0]) - n // 2, 0, x.shape[0])
    hi = np.clip(lo + n, 0, x.shape[0])
    out: FloatArray = (c[hi] - c[lo]) / np.maximum(hi - lo, 1)[:, None]
    return out


def speed_series(odom: OdometryData | None, gnss: GnssData) -> tuple[FloatArray, FloatArray]:
    """(t, forward speed): the odometry's, else the GNSS horizontal speed (velocity where
    logged, else from position differences)."""
    if odom is not None and len(odom) > 10:
        return odom.t, odom.speed_mps
    fix = gnss.has_fix
    t = gnss.t[fix]
    if (gnss.vel_valid & fix).sum() > 10:
        v = gnss.vel_ned[fix]
        return t, np.hypot(v[:, 0], v[:, 1])
    lat, lon = np.radians(gnss.lat_deg[fix]), np.radians(gnss.lon_deg[fix])
    n = (lat - lat[0]) * 6.371e6
    e = (lon - lon[0]) * 6.371e6 * np.cos(lat[0])
    return t, np.hypot(np.gradient(n, t), np.gradient(e, t))


def _high_pass(x: FloatArray, n1: int, n2: int) -> FloatArray:
    x2 = x.reshape(x.shape[0], -1)
    return box(x2, n1) - box(x2, n2)


def mount_from_motion(
    t: FloatArray, gyro: FloatArray, accel: FloatArray, speed_t: FloatArray, speed: FloatArray
) -> Mount | None:
    """The IMU-to-vehicle rotation from the drive (module docstring); None without
    :data:`MIN_DRIVE_S` of driving."""
    v = np.interp(t, speed_t, speed)
    moving = v > MOVING_MPS
    dt = float(np.median(np.diff(t)))
    if moving.sum() * dt < MIN_DRIVE_S:
        return None
    down = -accel[moving].mean(axis=0)
    down /= np.linalg.norm(down)
    # a horizontal reference axis: the IMU axis least aligned with down
    ref = np.eye(3)[int(np.argmin(np.abs(down)))]
    ex = ref - (ref @ down) * down
    ex /= np.linalg.norm(ex)
    ey = np.cross(down, ex)
    n1, n2 = round(1.0 / dt), round(10.0 / dt)
    vs = box(v[:, None], n1)[:, 0]
    yaw_rate = box((gyro @ down)[:, None], n1)[:, 0]
    a_veh = (
        _high_pass(np.gradient(vs, t), n1, n2)[:, 0] + 1j * _high_pass(vs * yaw_rate, n1, n2)[:, 0]
    )
    a = _high_pass(accel, n1, n2)
    a_imu = a @ ex + 1j * (a @ ey)
    z = np.sum(a_imu[moving] * np.conj(a_veh[moving]))
    den = np.sqrt(np.sum(np.abs(a_imu[moving]) ** 2) * np.sum(np.abs(a_veh[moving]) ** 2))
    if not den > 0:
        return None
    alpha = float(np.angle(z))  # vehicle forward is at angle alpha from ex, in (ex, ey)
    fwd = np.cos(alpha) * ex + np.sin(alpha) * ey
    right = np.cross(down, fwd)
    mat_vb = np.vstack([fwd, right, down])  # rows: the vehicle axes in IMU coordinates
    r, p, y = mat_to_euler(mat_vb.T[None])
    rpy = (float(np.degrees(r[0])), float(np.degrees(p[0])), float(np.degrees(y[0])))
    return Mount(mat_vb, rpy, "estimated from the motion", float(abs(z) / den))


def trusted(mount: Mount) -> bool:
    """Whether a mount may carry vehicle constraints: a configured or logged one always; one
    estimated from the motion where its coherence reaches :data:`MIN_MOUNT_COHERENCE`."""
    return mount.coherence is None or mount.coherence >= MIN_MOUNT_COHERENCE


def mount_from_rpy(rpy_deg: Any, source: str) -> Mount:
    """A configured or logged mount: Z-Y-X (roll, pitch, yaw) from the IMU to the vehicle."""
    rpy = np.radians(np.asarray(rpy_deg, float))
    mat_bv = euler_to_mat(rpy[0], rpy[1], rpy[2])
    angles = (float(rpy_deg[0]), float(rpy_deg[1]), float(rpy_deg[2]))
    return Mount(np.asarray(mat_bv, float).T.copy(), angles, source)


def ground_sources(
    t: FloatArray, gyro: FloatArray, mount: Mount, odom: OdometryData | None
) -> list[Any]:
    """Non-holonomic constraints every :data:`NHC_DT_S` over the IMU's span (``t``, its rates
    ``gyro``: the yaw rate widens them), and the odometry's forward speed where the log has
    it."""
    tn = np.arange(t[0], t[-1], NHC_DT_S)
    dt = float(np.median(np.diff(t)))
    rate = box((gyro @ mount.mat_vb[2])[:, None], round(NHC_DT_S / dt))[:, 0]
    w = np.abs(np.interp(tn, t, rate))
    nhc_sd = (NHC_SD_MPS + NHC_SD_TURN_M * w) * np.sqrt(max(NHC_CORR_S / NHC_DT_S, 1.0))
    out: list[Any] = [NonHolonomic(tn, mount.mat_vb, nhc_sd)]
    if odom is not None and len(odom) > 1:
        ts = np.arange(odom.t[0], odom.t[-1], ODO_DT_S)
        sp = np.interp(ts, odom.t, odom.speed_mps)
        w = np.abs(box(np.interp(ts, odom.t, odom.yaw_rate_rps)[:, None], 3)[:, 0])
        sd = ODO_SD_MPS + ODO_SD_FRAC * np.abs(sp) + ODO_SD_TURN_M * w
        sd *= np.sqrt(max(ODO_CORR_S / ODO_DT_S, 1.0))
        out.append(OdometrySpeed(ts, sp, sd, mount.mat_vb))
    return out
