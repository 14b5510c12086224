"""Camera events: the smoothed position and attitude of the camera at every trigger.

Where the numbers come from
    The trigger instants (``LogStream.camera``: ArduPilot ``CAM``/``TRIG``, PX4
    ``camera_capture``) are passed to the forward filter as extra output times, merged into
    the regular output grid (:func:`sinsnav.nav.solution.merge_output_times`), so the
    strapdown kernel records the nominal state at each exact trigger instant on the full-rate
    (IMU) solution, not on the decimated trajectory CSV. They are split off again after the
    forward run (:func:`~sinsnav.nav.solution.split_outputs`), and
    :func:`sinsnav.nav.solution.event_part` composes the smoothed state and covariance there
    exactly as it composes the output rows (the smoothed error interpolated between the two
    filter epochs around the instant, the same correction of the nominal). This module then
    moves that IMU-point solution to the camera.

The camera (``[camera]`` of the sensor config, :mod:`sinsnav.config`)
    ``lever_arm_m`` l: IMU to camera (its perspective centre), body FRD of the vehicle, m.
    ``mount_rpy_deg``: Z-Y-X Euler angles (roll, pitch, yaw, deg) of the camera frame against
    the body frame, ``mat_nc = mat_nv @ mat_vc``. The camera frame is x = the top of the image,
    y = the image's right side, z = the optical axis (the direction the camera looks): mount
    (0, 0, 0) is a nadir camera with the image top towards the nose, (0, 90, 0) a camera
    looking forward, (0, 0, 90) a nadir camera with the image top towards the right wing.
    The vehicle frame v is the one whose attitude the outputs report (the IMU frame turned by
    ArduPilot's ``AHRS_TRIM``, or the IMU frame itself).

    position   p_cam = p_imu + mat_nv l          (through the WGS-84 radii of curvature)
    velocity   v_cam = v_imu + w_eb x (mat_nv l)  (w_eb: the body's rate against the Earth,
               NED, from the bias-corrected gyro at the trigger)
    covariance the attitude error psi (NED) moves the arm: d p_cam = d p - [mat_nv l x] psi,
               so cov(p_cam) = J P J^T with J = [I, 0, -[mat_nv l x]] over (pos, vel, att)
               of the smoothed covariance at the instant (cross terms included). Velocity sds
               are the IMU point's. Attitude sds: the smoothed psi covariance through the
               Euler-angle Jacobian of the camera's angles.

``DIR/<name>.events.csv`` (:data:`EVENTS_COLUMNS`; one row per trigger, in log order)
    ``seq``           the log's image number (CAM ``Img``, PX4 ``seq``)
    ``time_s``        the trigger instant, log clock, s
    ``lat_deg, lon_deg``  the camera, WGS-84
    ``alt_m``         the camera, height in the log's GNSS datum (ArduPilot: above mean sea
                      level; the summary's ``height_datum`` says which)
    ``height_m``      the camera above the WGS-84 ellipsoid (= alt_m + the log's geoid
                      undulation; equal to alt_m where the log gives none)
    ``vn_mps, ve_mps, vd_mps``  the camera's velocity, NED
    ``roll_deg, pitch_deg, yaw_deg``  the camera's attitude: Z-Y-X Euler angles of the camera
                      frame against NED, yaw 0-360 clockwise from true north. This is Pix4D's
                      and OpenDroneMap's camera yaw/pitch/roll: (0, 0, 0) = looking straight
                      down with the image top to the north; pitch 90 = looking forward.
                      Undefined (gimbal lock) at pitch +-90: use omega/phi/kappa there.
    ``sd_n_m, sd_e_m, sd_d_m, sd_vn_mps, sd_ve_mps, sd_vd_mps, sd_roll_deg, sd_pitch_deg,
    sd_yaw_deg``      1 sigma of the above (smoothed)
    ``omega_deg, phi_deg, kappa_deg``  the same attitude as photogrammetric angles:
                      R = Rx(omega) Ry(phi) Rz(kappa) takes the image frame (x right, y up
                      towards the image top, z backwards, out of the lens) to the local
                      east-north-up frame at the camera (true north): Pix4D's / PATB's
                      definition. A projected grid (UTM) differs from true north by the
                      meridian convergence (up to about 2 deg at a zone's edge); tools that
                      want omega/phi/kappa in a grid need that rotation added to kappa.
    ``vehicle_roll_deg, vehicle_pitch_deg, vehicle_yaw_deg``  the vehicle's smoothed attitude
                      (as in the trajectory), comparable with the onboard values
    ``onboard_lat_deg, onboard_lon_deg, onboard_alt_m, onboard_roll_deg, onboard_pitch_deg,
    onboard_yaw_deg`` what the autopilot logged with the trigger (its estimate of the
                      *vehicle's* position and attitude, not the camera's; empty where absent)
    ``onboard_dn_m, onboard_de_m, onboard_dd_m``  onboard minus smoothed position of the
                      vehicle (IMU point), NED, m
    ``gps_week, gps_tow_s``  GPS time of the trigger, where the log gives GPS time
    ``image``         the photo matched to the trigger (``process --images``), else absent
    Empty fields: a trigger outside the solved time span (before the first GNSS fix, in a
    recording gap) has only its seq, time and onboard values.

``DIR/<name>.geotags.csv`` (:data:`GEOTAGS_COLUMNS`; one row per solved trigger, or per matched
photo with ``--images``)
    ``image``         the photo's file name with ``--images``, else the trigger's seq
    ``latitude, longitude``  degrees, WGS-84;  ``altitude``  m, the log's GNSS datum (as
                      ``alt_m``: above mean sea level, the receiver's geoid, for ArduPilot;
                      declare it as such in the tool, or take ``height_m`` of the events
                      file where the tool wants ellipsoidal heights)
    ``yaw, pitch, roll``  degrees, the camera's angles as above (Pix4D / ODM convention)
    ``horizontal_accuracy``  m, 1 sigma per horizontal axis: sqrt((sd_n^2 + sd_e^2) / 2)
    ``vertical_accuracy``    m, 1 sigma (sd_d)
    ``omega, phi, kappa``    degrees, as ``omega_deg, phi_deg, kappa_deg`` above
    A plain comma-separated file with a header line, for the reference / geolocation import
    of photogrammetry tools (Agisoft Metashape, Pix4D: map the columns in the import dialog;
    angles either as yaw/pitch/roll or as omega/phi/kappa). With ``--images`` also
    ``DIR/<name>.geo.txt``: OpenDroneMap's image geolocation file (first line ``EPSG:4326``,
    then ``image lon lat alt yaw pitch roll hacc vacc``, space-separated; a photo whose name
    contains a space is left out of it).

Matching photos (``process --images DIR [--match order|exif]``)
    The photos are the files in DIR (not its subfolders) with a photo suffix
    (:data:`IMAGE_SUFFIXES`), in natural name order (IMG_9 before IMG_10).
    ``order`` (default): the k-th photo is the k-th trigger. When the counts differ (a missed
    trigger, a photo not logged) the first min(n) are paired and a warning says so: use
    ``exif`` then.
    ``exif``: by capture time (:mod:`sinsnav.outputs.exif`: DateTimeOriginal with its sub-seconds,
    JPEG and TIFF-based raw files). The camera clock is never trusted to agree with the log:
    its offset (time zone, clock error) is estimated as the one that pairs the most photos
    with triggers (the densest cluster of all photo-minus-trigger time differences, then the
    median of the paired differences), each photo is paired with the nearest trigger within
    half the median trigger interval (at most 1 s), one photo per trigger. Trigger times are
    UTC from the log's GPS time (GPS minus leap seconds), or the log clock where the log has
    no GPS time (the offset then absorbs the boot time). The estimated offset, the residual
    spread and the unmatched photos and triggers are in the summary (``camera.images``). A
    camera clock that drifts by more than the tolerance over the flight, or EXIF times
    without sub-seconds at a trigger interval of 1 s or less, cannot be matched: use ``order``.
"""

from __future__ import annotations

import dataclasses
import math
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import SinsnavError
from ..geo import earth
from ..geo.rotations import euler_error_jacobian, euler_to_mat, mat_to_euler, skew
from ..nav.inputs import NavInputs
from ..nav.segments import Solved
from ..nav.solution import EventPart, event_part
from ..types import CameraEvents

EVENTS_COLUMNS: tuple[str, ...] = (
    "seq", "time_s", "lat_deg", "lon_deg", "alt_m", "height_m", "vn_mps", "ve_mps", "vd_mps",
    "roll_deg", "pitch_deg", "yaw_deg",
    "sd_n_m", "sd_e_m", "sd_d_m", "sd_vn_mps", "sd_ve_mps", "sd_vd_mps",
    "sd_roll_deg", "sd_pitch_deg", "sd_yaw_deg",
    "omega_deg", "phi_deg", "kappa_deg",
    "vehicle_roll_deg", "vehicle_pitch_deg", "vehicle_yaw_deg",
    "onboard_lat_deg", "onboard_lon_deg", "onboard_alt_m",
    "onboard_roll_deg", "onboard_pitch_deg", "onboard_yaw_deg",
    "onboard_dn_m", "onboard_de_m", "onboard_dd_m",
)  # fmt: skip
GPS_TIME_COLUMNS = ("gps_week", "gps_tow_s")
IMAGE_COLUMN = "image"
GEOTAGS_COLUMNS: tuple[str, ...] = (
    "image", "latitude", "longitude", "altitude", "yaw", "pitch", "roll",
    "horizontal_accuracy", "vertical_accuracy", "omega", "phi", "kappa",
)  # fmt: skip

IMAGE_SUFFIXES = (
    ".jpg",
    ".jpeg",
    ".tif",
    ".tiff",
    ".dng",
    ".png",
    ".nef",
    ".cr2",
    ".cr3",
    ".arw",
    ".orf",
    ".rw2",
    ".pef",
    ".raf",
    ".srw",
    ".x3f",
    ".iiq",
    ".3fr",
)
MATCH_METHODS = ("order", "exif")
EXIF_TOL_MAX_S = 1.0  # pairing tolerance: half the trigger interval, at most this
EXIF_TOL_MIN_S = 0.05

# NED <-> ENU, and the camera frame (x image top, y image right, z optical axis) <-> the
# photogrammetric image frame (x right, y image top, z backwards): the same swap-and-flip.
_SWAP = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


# --------------------------------------------------------------------------------------------
# The camera
# --------------------------------------------------------------------------------------------


def camera_state(
    lat_deg, lon_deg, height_m, vel, vehicle_rpy_deg, cov9, omega_n, lever_arm_m, mount_rpy_deg
) -> dict[str, np.ndarray]:
    """Move a solution from the IMU to the camera (module docstring).

    lat_deg, lon_deg, height_m : (k,).  vel : (k, 3) NED.  vehicle_rpy_deg : (k, 3).
    cov9 : (k, 9, 9) covariance of the (pos NED, vel NED, psi NED) errors.  omega_n : (k, 3).
    lever_arm_m, mount_rpy_deg : (3,).
    Returns lat_deg, lon_deg, height_m, vel, rpy_deg (camera Euler, yaw 0-360), opk_deg,
    sd_pos, sd_vel, sd_rpy_deg.
    """
    lat = np.radians(np.asarray(lat_deg, float))
    lon = np.radians(np.asarray(lon_deg, float))
    h = np.asarray(height_m, float)
    rpy = np.radians(np.asarray(vehicle_rpy_deg, float))
    c_nv = euler_to_mat(rpy[:, 0], rpy[:, 1], rpy[:, 2])
    off = c_nv @ np.asarray(lever_arm_m, float)
    rm, rn = earth.radii(lat)
    lat_c = lat + off[:, 0] / (rm + h)
    lon_c = lon + off[:, 1] / ((rn + h) * np.cos(lat))
    h_c = h - off[:, 2]
    vel_c = np.asarray(vel, float) + np.cross(omega_n, off)
    k = lat.size
    J = np.zeros((k, 3, 9))
    J[:, :, 0:3] = np.eye(3)
    J[:, :, 6:9] = -skew(off)
    p_pos = J @ cov9 @ np.transpose(J, (0, 2, 1))
    m = np.radians(np.asarray(mount_rpy_deg, float))
    c_nc = c_nv @ euler_to_mat(m[0], m[1], m[2])
    r, p, y = mat_to_euler(c_nc)
    M = euler_error_jacobian(r, p, y)
    p_rpy = M @ cov9[:, 6:9, 6:9] @ np.transpose(M, (0, 2, 1))
    R = _SWAP @ c_nc @ _SWAP  # image (x right, y up, z back) -> ENU
    omega = np.arctan2(-R[:, 1, 2], R[:, 2, 2])
    phi = np.arcsin(np.clip(R[:, 0, 2], -1.0, 1.0))
    kappa = np.arctan2(-R[:, 0, 1], R[:, 0, 0])

    def sd(a: np.ndarray) -> np.ndarray:
        return np.sqrt(np.maximum(np.diagonal(a, axis1=1, axis2=2), 0.0))

    return {
        "lat_deg": np.degrees(lat_c),
        "lon_deg": np.degrees(lon_c),
        "height_m": h_c,
        "vel": vel_c,
        "rpy_deg": np.column_stack([np.degrees(r), np.degrees(p), np.mod(np.degrees(y), 360.0)]),
        "opk_deg": np.degrees(np.column_stack([omega, phi, kappa])),
        "sd_pos": sd(p_pos),
        "sd_vel": sd(cov9[:, 3:6, 3:6]),
        "sd_rpy_deg": np.degrees(sd(p_rpy)),
    }


@dataclass(frozen=True)
class ImuPoint:
    """The IMU-point solution at every trigger, what the camera is placed from (NaN where a
    trigger lies outside the solved time span).

    values : lat_deg, lon_deg, height_m (ellipsoid) (K,), vel, rpy_deg (K, 3).
    cov9 : (K, 9, 9) position, velocity and attitude error covariance.
    omega_n : (K, 3) body rate in the navigation frame, rad/s.
    undulation_m : ellipsoid minus the log's height datum.
    """

    values: dict[str, np.ndarray]
    cov9: np.ndarray
    omega_n: np.ndarray
    undulation_m: float


@dataclass
class CameraSolution:
    """The camera at every trigger (K = all the log's triggers, in log order; NaN where a
    trigger lies outside the solved time span).

    events : the stream's CameraEvents (seq, log-clock time, onboard values).
    solved : (K,) bool.  lat_deg, lon_deg, alt_m (log datum), height_m (ellipsoid) : (K,).
    vel, rpy_deg (camera), opk_deg, sd_pos, sd_vel, sd_rpy_deg, vehicle_rpy_deg : (K, 3).
    onboard_dned : (K, 3) onboard minus smoothed vehicle position, NED m.
    gps_week, gps_tow_s : (K,) or None.  images : (K,) object array of file names (None
    where unmatched), or None.  image_match : what the matching found (summary), or None.
    imu_point : the IMU-point solution the camera was placed from (:class:`ImuPoint`):
    :func:`with_camera` re-places it.  lever_arm_m, mount_rpy_deg : the camera config used.
    """

    events: CameraEvents
    solved: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    alt_m: np.ndarray
    height_m: np.ndarray
    vel: np.ndarray
    rpy_deg: np.ndarray
    opk_deg: np.ndarray
    sd_pos: np.ndarray
    sd_vel: np.ndarray
    sd_rpy_deg: np.ndarray
    vehicle_rpy_deg: np.ndarray
    onboard_dned: np.ndarray
    gps_week: np.ndarray | None
    gps_tow_s: np.ndarray | None
    imu_point: ImuPoint
    lever_arm_m: tuple[float, ...]
    mount_rpy_deg: tuple[float, ...]
    images: np.ndarray | None = None
    image_match: dict[str, Any] | None = field(default=None)

    def __len__(self) -> int:
        return int(self.solved.size)

    @property
    def t(self) -> np.ndarray:
        """Trigger times, log clock, s."""
        return self.events.t


def _place(point: ImuPoint, solved: np.ndarray, lever, mount) -> dict[str, Any]:
    imu, cov9, omega_n, undulation = point.values, point.cov9, point.omega_n, point.undulation_m
    n = solved.size
    out = {k: np.full(n, np.nan) for k in ("lat_deg", "lon_deg", "height_m")}
    out.update(
        {
            k: np.full((n, 3), np.nan)
            for k in ("vel", "rpy_deg", "opk_deg", "sd_pos", "sd_vel", "sd_rpy_deg")
        }
    )
    if solved.any():
        s = solved
        c = camera_state(
            imu["lat_deg"][s],
            imu["lon_deg"][s],
            imu["height_m"][s],
            imu["vel"][s],
            imu["rpy_deg"][s],
            cov9[s],
            omega_n[s],
            lever,
            mount,
        )
        for k, v in c.items():
            out[k][s] = v
    out["alt_m"] = out["height_m"] - undulation
    return out


def camera_solution(
    events: CameraEvents,
    parts: list[EventPart],
    camera,
    undulation_m: float,
    gps_abs_s: np.ndarray | None,
) -> CameraSolution:
    """Assemble the segments' :class:`EventPart` s and place the camera.

    camera : a :class:`~sinsnav.config.CameraModel` (lever_arm_m, mount_rpy_deg).
    gps_abs_s : (K,) GPS seconds since the GPS epoch of the triggers, or None.
    """
    n = len(events)
    solved = np.zeros(n, bool)
    imu = {k: np.full(n, np.nan) for k in ("lat_deg", "lon_deg", "height_m")}
    imu.update({k: np.full((n, 3), np.nan) for k in ("vel", "rpy_deg")})
    cov9 = np.full((n, 9, 9), np.nan)
    omega_n = np.full((n, 3), np.nan)
    for p in parts:
        i = p.index
        solved[i] = True
        imu["lat_deg"][i] = p.sol.lat_deg
        imu["lon_deg"][i] = p.sol.lon_deg
        imu["height_m"][i] = p.sol.alt_m + undulation_m
        imu["vel"][i] = p.sol.vel
        imu["rpy_deg"][i] = p.sol.rpy_deg
        cov9[i] = p.cov9
        omega_n[i] = p.omega_n
    lever = tuple(float(v) for v in camera.lever_arm_m)
    mount = tuple(float(v) for v in camera.mount_rpy_deg)
    point = ImuPoint(imu, cov9, omega_n, float(undulation_m))
    placed = _place(point, solved, lever, mount)
    dned = np.full((n, 3), np.nan)
    ob_lat, ob_lon, ob_alt = (
        np.asarray(v, float) for v in (events.lat_deg, events.lon_deg, events.alt_m)
    )
    ok = solved & np.isfinite(ob_lat) & np.isfinite(ob_lon)
    if ok.any():
        alt_ok = np.isfinite(ob_alt[ok])
        d = earth.ned_difference(
            np.radians(ob_lat[ok]),
            np.radians(ob_lon[ok]),
            np.where(alt_ok, ob_alt[ok], 0.0),
            np.radians(imu["lat_deg"][ok]),
            np.radians(imu["lon_deg"][ok]),
            imu["height_m"][ok] - undulation_m,
        )
        d[~alt_ok, 2] = np.nan
        dned[ok] = d
    week = tow = None
    if gps_abs_s is not None:
        w = np.floor(gps_abs_s / 604800.0)
        week, tow = w.astype(np.int64), gps_abs_s - w * 604800.0
    return CameraSolution(
        events=events,
        solved=solved,
        vehicle_rpy_deg=imu["rpy_deg"],
        onboard_dned=dned,
        gps_week=week,
        gps_tow_s=tow,
        imu_point=point,
        lever_arm_m=lever,
        mount_rpy_deg=mount,
        **placed,
    )


def camera_at_triggers(
    inp: NavInputs, solved: Solved, camera, gps_offset_s: float | None
) -> CameraSolution | None:
    """The camera at the log's triggers (:func:`camera_solution`), None without any: the
    IMU-point state at each trigger composed as the output rows are
    (:func:`~sinsnav.nav.solution.event_part`, from each segment's record at its triggers),
    moved to the camera (``camera``: the config's :class:`~sinsnav.config.CameraModel`)."""
    if inp.log.camera is None or not inp.cam_t.size:
        return None
    und = inp.aiding.undulation_m
    parts = [
        event_part(sg.cam, sg.hist, sg.xs, sg.ps, inp.imu, und, inp.mat_bv)
        for sg in solved.segments
        if sg.cam is not None
    ]
    gps_abs = None if gps_offset_s is None else inp.cam_t + gps_offset_s
    return camera_solution(inp.log.camera, parts, camera, und, gps_abs)


def with_camera(cs: CameraSolution, lever_arm_m, mount_rpy_deg) -> CameraSolution:
    """The same triggers with another camera lever arm and mounting (the IMU-point solution
    does not depend on them)."""
    lever = tuple(float(v) for v in lever_arm_m)
    mount = tuple(float(v) for v in mount_rpy_deg)
    placed = _place(cs.imu_point, cs.solved, lever, mount)
    return dataclasses.replace(cs, lever_arm_m=lever, mount_rpy_deg=mount, **placed)


def summary(cs: CameraSolution) -> dict[str, Any]:
    """The summary's ``camera`` section."""
    s = cs.solved
    out: dict[str, Any] = {
        "record": cs.events.name,
        "triggers": len(cs),
        "solved": int(s.sum()),
        "outside_solution": int((~s).sum()),
        "lever_arm_m": list(cs.lever_arm_m),
        "mount_rpy_deg": list(cs.mount_rpy_deg),
    }
    if s.any():
        hor = np.hypot(cs.sd_pos[s, 0], cs.sd_pos[s, 1])
        out["median_sd_pos_m"] = np.median(cs.sd_pos[s], axis=0).round(4).tolist()
        out["max_sd_horizontal_m"] = float(np.max(hor).round(4))
        out["median_sd_rpy_deg"] = np.median(cs.sd_rpy_deg[s], axis=0).round(4).tolist()
        d = cs.onboard_dned[s]
        fin = np.isfinite(d)
        if fin.any():
            out["onboard_minus_smoothed_rms_m"] = [
                round(float(np.sqrt(np.mean(d[fin[:, j], j] ** 2))), 3) if fin[:, j].any() else None
                for j in range(3)
            ]
    if cs.image_match is not None:
        out["images"] = cs.image_match
    return out


# --------------------------------------------------------------------------------------------
# Tables
# --------------------------------------------------------------------------------------------


def events_table(cs: CameraSolution) -> str:
    """The text of ``<name>.events.csv``."""
    from .csv import format_table

    ev = cs.events
    data = [
        ev.seq,
        ev.t,
        cs.lat_deg,
        cs.lon_deg,
        cs.alt_m,
        cs.height_m,
        *cs.vel.T,
        *cs.rpy_deg.T,
        *cs.sd_pos.T,
        *cs.sd_vel.T,
        *cs.sd_rpy_deg.T,
        *cs.opk_deg.T,
        *cs.vehicle_rpy_deg.T,
        ev.lat_deg,
        ev.lon_deg,
        ev.alt_m,
        ev.roll_deg,
        ev.pitch_deg,
        ev.yaw_deg,
        *cs.onboard_dned.T,
    ]
    fmts = (
        ["%d", "%.6f", "%.10f", "%.10f", "%.4f", "%.4f"]
        + ["%.5f"] * 3
        + ["%.5f"] * 3
        + ["%.5f"] * 3
        + ["%.5f"] * 3
        + ["%.5f"] * 3
        + ["%.5f"] * 3
        + ["%.5f"] * 3
        + ["%.8f", "%.8f", "%.3f"]
        + ["%.3f"] * 3
        + ["%.3f"] * 3
    )
    cols = list(EVENTS_COLUMNS)
    if cs.gps_week is not None and cs.gps_tow_s is not None:
        cols += list(GPS_TIME_COLUMNS)
        data += [cs.gps_week, cs.gps_tow_s]
        fmts += ["%d", "%.6f"]
    if cs.images is not None:
        cols.append(IMAGE_COLUMN)
        data.append(cs.images)
        fmts.append("")
    return format_table(cols, data, fmts)


def _geotag_rows(cs: CameraSolution) -> tuple[np.ndarray, np.ndarray]:
    """(indices of the rows, their image labels)."""
    if cs.images is not None:
        ok = cs.solved & np.array([x is not None for x in cs.images], bool)
        idx = np.flatnonzero(ok)
        return idx, np.array([cs.images[i] for i in idx], dtype=object)
    idx = np.flatnonzero(cs.solved)
    return idx, np.array([str(int(s)) for s in cs.events.seq[idx]], dtype=object)


def horizontal_accuracy(sd_pos: np.ndarray) -> np.ndarray:
    """1 sigma per horizontal axis: sqrt((sd_n^2 + sd_e^2) / 2)."""
    return np.sqrt(0.5 * (sd_pos[:, 0] ** 2 + sd_pos[:, 1] ** 2))


def geotags_table(cs: CameraSolution) -> str:
    """The text of ``<name>.geotags.csv``."""
    from .csv import format_table

    idx, names = _geotag_rows(cs)
    data = [
        cs.lat_deg[idx],
        cs.lon_deg[idx],
        cs.alt_m[idx],
        cs.rpy_deg[idx, 2],
        cs.rpy_deg[idx, 1],
        cs.rpy_deg[idx, 0],
        horizontal_accuracy(cs.sd_pos[idx]),
        cs.sd_pos[idx, 2],
        *cs.opk_deg[idx].T,
    ]
    fmts = ["", "%.10f", "%.10f", "%.4f"] + ["%.5f"] * 3 + ["%.4f"] * 2 + ["%.5f"] * 3
    return format_table(list(GEOTAGS_COLUMNS), [names, *data], fmts)


def odm_geo_table(cs: CameraSolution) -> str:
    """The text of OpenDroneMap's ``geo.txt`` (only meaningful with image names)."""
    idx, names = _geotag_rows(cs)
    hacc = horizontal_accuracy(cs.sd_pos[idx])
    lines = ["EPSG:4326"]
    for j, i in enumerate(idx.tolist()):
        if any(c.isspace() for c in str(names[j])):
            continue  # geo.txt is space-separated: such a name cannot be written
        lines.append(
            f"{names[j]} {cs.lon_deg[i]:.10f} {cs.lat_deg[i]:.10f} {cs.alt_m[i]:.4f} "
            f"{cs.rpy_deg[i, 2]:.5f} {cs.rpy_deg[i, 1]:.5f} {cs.rpy_deg[i, 0]:.5f} "
            f"{hacc[j]:.4f} {cs.sd_pos[i, 2]:.4f}"
        )
    return "\n".join(lines) + "\n"


def write_event_files(
    cs: CameraSolution, out_dir: Path, stem: str, done: list[Path] | None = None
) -> list[Path]:
    """Write ``<stem>.events.csv``, ``<stem>.geotags.csv`` (and ``<stem>.geo.txt`` when photos
    were matched), atomically; returns their paths. ``done``: each file is appended to it as
    soon as it is complete (so that a caller interrupted half way knows what to remove)."""
    from ..files import atomic_write

    files = {f"{stem}.events.csv": events_table(cs), f"{stem}.geotags.csv": geotags_table(cs)}
    if cs.images is not None:
        files[f"{stem}.geo.txt"] = odm_geo_table(cs)
    out = []
    for name, text in files.items():
        atomic_write(Path(out_dir) / name, text)
        out.append(Path(out_dir) / name)
        if done is not None:
            done.append(out[-1])
    return out


def read_geotags(path: str | Path) -> dict[str, np.ndarray]:
    """``<name>.geotags.csv`` back into columns (``image`` as strings, the rest floats)."""
    import csv

    p = Path(path)
    try:
        with p.open(newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except OSError as err:
        raise SinsnavError(f"cannot read: {err.strerror or err}", p) from err
    if not rows or tuple(rows[0]) != GEOTAGS_COLUMNS:
        raise SinsnavError(f"not a geotags file: the header must be {','.join(GEOTAGS_COLUMNS)}", p)
    body = rows[1:]
    out: dict[str, np.ndarray] = {"image": np.array([r[0] for r in body], dtype=object)}
    for j, name in enumerate(GEOTAGS_COLUMNS[1:], start=1):
        out[name] = np.array([float(r[j]) if r[j] else np.nan for r in body])
    return out


# --------------------------------------------------------------------------------------------
# Photos
# --------------------------------------------------------------------------------------------


def _natural_key(name: str) -> list[Any]:
    return [int(s) if s.isdigit() else s.lower() for s in re.split(r"(\d+)", name)]


def list_images(folder: str | Path) -> list[Path]:
    """The photos in a folder (not its subfolders), in natural name order."""
    d = Path(folder)
    if not d.is_dir():
        raise SinsnavError("not a folder of photos", d)
    files = [
        p
        for p in d.iterdir()
        if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES and not p.name.startswith(".")
    ]
    return sorted(files, key=lambda p: _natural_key(p.name))


def trigger_utc_s(cs: CameraSolution) -> tuple[np.ndarray, str]:
    """Trigger times for photo matching: (POSIX UTC seconds, "utc") from the GPS time, or
    (log clock seconds, "log clock") where the log has none."""
    if cs.gps_week is None or cs.gps_tow_s is None:
        return cs.t.copy(), "log clock"
    from ..time import GPS_EPOCH_UNIX_S, gps_minus_utc_s

    gps_unix = GPS_EPOCH_UNIX_S + cs.gps_week * 604800.0 + cs.gps_tow_s
    leap = gps_minus_utc_s(np.floor(gps_unix).astype(np.int64))
    leap = gps_minus_utc_s(np.floor(gps_unix - leap).astype(np.int64))  # at the UTC instant
    return gps_unix - leap, "utc"


def _pair(photo_t: np.ndarray, trig_t: np.ndarray, offset: float, tol: float) -> np.ndarray:
    """For each photo the trigger nearest to (photo time - offset) within tol, one photo per
    trigger (the closest keeps it); -1 where none."""
    order = np.argsort(trig_t)
    ts = trig_t[order]
    x = photo_t - offset
    j = np.clip(np.searchsorted(ts, x), 1, max(ts.size - 1, 1))
    if ts.size == 1:
        j = np.zeros(x.size, np.int64)
    else:
        j = np.where(np.abs(ts[j - 1] - x) <= np.abs(ts[j] - x), j - 1, j)
    d = np.abs(ts[j] - x)
    ok = np.isfinite(x) & (d <= tol)
    out = np.full(x.size, -1, np.int64)
    best: dict[int, int] = {}
    for i in np.flatnonzero(ok).tolist():
        k = int(j[i])
        if k not in best or d[i] < d[best[k]]:
            best[k] = i
    for k, i in best.items():
        out[i] = order[k]
    return out


def estimate_clock_offset(
    photo_t: np.ndarray, trig_t: np.ndarray, tol: float, max_pairs: int = 4_000_000
) -> tuple[float, int]:
    """(offset, photos paired): the camera clock minus the trigger clock that pairs the most
    photos with triggers within ``tol`` (the densest window of width 2 tol among all the
    photo-minus-trigger differences, refined by the median of its pairs)."""
    p = photo_t[np.isfinite(photo_t)]
    t = trig_t[np.isfinite(trig_t)]
    if not p.size or not t.size:
        return math.nan, 0
    step = max(1, math.ceil(p.size * t.size / max_pairs))
    d = np.sort((p[::step, None] - t[None, :]).ravel())
    hi = np.searchsorted(d, d + 2.0 * tol, side="right")
    k = int(np.argmax(hi - np.arange(d.size)))
    offset = float(np.median(d[k : hi[k]]))
    for _ in range(2):  # refine on the pairs themselves
        pairs = _pair(p, t, offset, tol)
        ok = pairs >= 0
        if not ok.any():
            break
        offset = float(np.median(p[ok] - t[pairs[ok]]))
    return offset, int((_pair(p, t, offset, tol) >= 0).sum())


def attach_images(
    cs: CameraSolution | None, log: str | Path, folder: str | Path, how: str = "order"
) -> CameraSolution | None:
    """:func:`match_images` for a log's camera solution; a log without triggers keeps None,
    with a warning that the photos are not used."""
    if cs is None:
        warnings.warn(
            f"{log}: the log has no camera triggers: the photos in {folder} are not used",
            stacklevel=3,
        )
        return None
    return match_images(cs, folder, how)


def match_images(cs: CameraSolution, folder: str | Path, how: str = "order") -> CameraSolution:
    """Name the triggers' photos (module docstring); returns the solution with ``images``
    and ``image_match`` set. Warnings (``warnings.warn``) for counts that differ, photos
    without a capture time, and unmatched photos."""
    from .exif import capture_time

    if how not in MATCH_METHODS:
        raise SinsnavError(f"unknown photo matching {how!r} (known: {', '.join(MATCH_METHODS)})")
    photos = list_images(folder)
    n_t = len(cs)
    names = np.full(n_t, None, dtype=object)
    info: dict[str, Any] = {
        "folder": str(Path(folder).resolve()),
        "method": how,
        "photos": len(photos),
        "triggers": n_t,
    }
    if not photos:
        warnings.warn(
            f"{folder}: no photos found (suffixes {', '.join(IMAGE_SUFFIXES[:5])}, "
            "...): no image names in the geotags",
            stacklevel=2,
        )
        info["matched"] = 0
        return dataclasses.replace(cs, images=names, image_match=info)
    order = np.argsort(cs.t, kind="stable")
    if how == "order":
        n = min(len(photos), n_t)
        for k in range(n):
            names[order[k]] = photos[k].name
        info["matched"] = n
        if len(photos) != n_t:
            warnings.warn(
                f"{folder}: {len(photos)} photos but {n_t} camera triggers: paired "
                f"by order, the first {n} of each; a missed trigger shifts every "
                "later pair, so check them or use --match exif",
                stacklevel=2,
            )
        return dataclasses.replace(cs, images=names, image_match=info)
    times = [capture_time(p) for p in photos]
    photo_t = np.array([np.nan if x is None else x.seconds for x in times])
    missing = [p.name for p, x in zip(photos, times, strict=True) if x is None]
    trig_t, base = trigger_utc_s(cs)
    gaps = np.diff(np.sort(trig_t))
    interval = float(np.median(gaps)) if gaps.size else 2.0 * EXIF_TOL_MAX_S
    tol = float(np.clip(0.5 * interval, EXIF_TOL_MIN_S, EXIF_TOL_MAX_S))
    offset, _ = estimate_clock_offset(photo_t, trig_t, tol)
    pairs = (
        _pair(photo_t, trig_t, offset, tol)
        if math.isfinite(offset)
        else np.full(len(photos), -1, np.int64)
    )
    ok = pairs >= 0
    for i in np.flatnonzero(ok).tolist():
        names[pairs[i]] = photos[i].name
    resid = photo_t[ok] - offset - trig_t[pairs[ok]]
    info.update(
        {
            "matched": int(ok.sum()),
            "trigger_time_base": base,
            "tolerance_s": tol,
            "camera_clock_offset_s": None if not math.isfinite(offset) else round(offset, 3),
            "residual_rms_s": round(float(np.sqrt(np.mean(resid**2))), 4) if resid.size else None,
            "photos_without_time": missing[:20],
            "photos_without_time_count": len(missing),
            "unmatched_photos": [p.name for p, m in zip(photos, ok, strict=False) if not m][:20],
            "unmatched_triggers": int(n_t - ok.sum()),
        }
    )
    if missing:
        warnings.warn(
            f"{folder}: {len(missing)} photos have no EXIF capture time (e.g. {missing[0]})",
            stacklevel=2,
        )
    if ok.sum() < 0.5 * min(len(photos), n_t):
        warnings.warn(
            f"{folder}: only {int(ok.sum())} of {len(photos)} photos pair with the "
            f"{n_t} triggers by EXIF time (tolerance {tol:.2f} s): is the camera "
            "clock drifting, or are these the flight's photos?",
            stacklevel=2,
        )
    elif ok.sum() < len(photos):
        warnings.warn(
            f"{folder}: {int(len(photos) - ok.sum())} of {len(photos)} photos have "
            "no trigger within the tolerance",
            stacklevel=2,
        )
    return dataclasses.replace(cs, images=names, image_match=info)
