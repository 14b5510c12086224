"""``process --format mcap``: the results as one MCAP file for Foxglove, JSON encoding.

Topics (``<name>.mcap``, messages in time order, log and publish time = the output time on the
log clock in nanoseconds, so that the file lines up with the input log in Foxglove):

``/sinsnav/fix``         ``foxglove.LocationFix``: the smoothed trajectory; altitude in the
                         log's GNSS datum (as the CSV); ``position_covariance`` ENU (m^2,
                         row-major) from the smoothed NED sigmas, type 2 (diagonal known).
``/sinsnav/tf``          ``foxglove.FrameTransform``, ``world`` -> ``base_link`` in ROS
                         conventions (REP-103): ``world`` is East-North-Up with its origin at
                         the first smoothed point, translation = the ENU offset of the point
                         (m, exact through ECEF), rotation = the quaternion ENU <- FLU of the
                         smoothed attitude (FRD/NED turned into FLU/ENU), so that the 3D panel
                         shows the vehicle upright.
``/sinsnav/gnss``        ``foxglove.LocationFix``: the raw GNSS fixes used (3D or better),
                         covariance from the receiver's accuracies where it gives them
                         (type 2), else type 0 (unknown).
``/sinsnav/trajectory``  ``sinsnav.Trajectory`` (JSON schema below): every column of
                         ``<name>.trajectory.csv`` (velocity, attitude and their sigmas).
``/sinsnav/states``      ``sinsnav.States``: every column of ``<name>.states.csv`` (sensor
                         errors and attitude-error signals, with sigmas).

Field names of the two own schemas are the CSV column names (``time_s`` becomes
``timestamp``); NaN is written as ``null``. A ``sinsnav`` metadata record carries the version,
the input file and format and the height datum.
"""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..files import atomic_write
from .csv import RAD_H_TO_DEG_H, RAD_TO_ARCMIN, STATES_COLUMNS, TRAJECTORY_COLUMNS

_TIME = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
}
_VEC3 = {
    "type": "object",
    "properties": {k: {"type": "number"} for k in "xyz"},
    "required": list("xyz"),
}
_QUAT = {
    "type": "object",
    "properties": {k: {"type": "number"} for k in "xyzw"},
    "required": list("xyzw"),
}

# Foxglove's well-known schemas (https://github.com/foxglove/foxglove-sdk, schemas/jsonschema),
# the fields this file writes.
LOCATION_FIX_SCHEMA = {
    "title": "foxglove.LocationFix",
    "description": "A navigation satellite fix for any Global Navigation Satellite System",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "frame_id": {"type": "string"},
        "latitude": {"type": "number", "description": "Latitude in degrees"},
        "longitude": {"type": "number", "description": "Longitude in degrees"},
        "altitude": {"type": "number", "description": "Altitude in meters"},
        "position_covariance": {
            "type": "array",
            "items": {"type": "number"},
            "minItems": 9,
            "maxItems": 9,
            "description": "Position covariance (m^2), East, North, Up (ENU), row-major",
        },
        "position_covariance_type": {"type": "integer", "enum": [0, 1, 2, 3]},
    },
    "required": [
        "timestamp",
        "frame_id",
        "latitude",
        "longitude",
        "altitude",
        "position_covariance",
        "position_covariance_type",
    ],
}
FRAME_TRANSFORM_SCHEMA = {
    "title": "foxglove.FrameTransform",
    "description": "A transform between two reference frames in 3D space",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "parent_frame_id": {"type": "string"},
        "child_frame_id": {"type": "string"},
        "translation": {**_VEC3, "title": "foxglove.Vector3"},
        "rotation": {**_QUAT, "title": "foxglove.Quaternion"},
    },
    "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"],
}


def _own_schema(title: str, columns: tuple[str, ...], description: str) -> dict[str, Any]:
    props: dict[str, Any] = {"timestamp": _TIME}
    for c in columns:
        if c != "time_s":
            props[c] = {"type": ["number", "null"]}
    return {
        "title": title,
        "description": description,
        "type": "object",
        "properties": props,
        "required": ["timestamp"],
    }


TRAJECTORY_FIELDS = (*tuple(c for c in TRAJECTORY_COLUMNS if c != "time_s"), "temp_c")
STATES_FIELDS = tuple(c for c in STATES_COLUMNS if c != "time_s")
TRAJECTORY_SCHEMA = _own_schema(
    "sinsnav.Trajectory",
    ("time_s", *TRAJECTORY_FIELDS),
    "The smoothed trajectory: the columns of NAME.trajectory.csv",
)
STATES_SCHEMA = _own_schema(
    "sinsnav.States", STATES_COLUMNS, "Smoothed sensor errors: the columns of NAME.states.csv"
)

WORLD_FRAME = "world"
BODY_FRAME = "base_link"
GNSS_FRAME = "gnss"


def _ns(t_s: np.ndarray) -> np.ndarray:
    """Seconds on the log clock -> integer nanoseconds (via whole microseconds, the log's own
    resolution, so float rounding cannot reorder messages)."""
    return np.round(np.asarray(t_s, np.float64) * 1e6).astype(np.int64) * 1000


def _json_rows(template: str, cols: list[np.ndarray]) -> list[bytes]:
    """One JSON text per row: ``template % row``; NaN -> null."""
    rows = np.column_stack([np.asarray(c, np.float64) for c in cols]).tolist() if cols else []
    return [(template % tuple(r)).replace("nan", "null").encode() for r in rows]


def _stamp_fields(ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ns = np.maximum(ns, 0)
    return ns // 10**9, ns % 10**9


def _location_fixes(ns, lat, lon, alt, cov_enu_diag, cov_type, frame: str) -> list[bytes]:
    sec, nsec = _stamp_fields(ns)
    ce, cn, cu = (cov_enu_diag[:, k] for k in range(3))
    tmpl = (
        '{"timestamp":{"sec":%d,"nsec":%d},"frame_id":"' + frame + '",'
        '"latitude":%.10f,"longitude":%.10f,"altitude":%.4f,'
        '"position_covariance":[%.6g,0,0,0,%.6g,0,0,0,%.6g],'
        '"position_covariance_type":%d}'
    )
    return _json_rows(tmpl, [sec, nsec, lat, lon, alt, ce, cn, cu, cov_type])


def _frame_transforms(ns, sol) -> list[bytes]:
    from ..geo.earth import ned_offset
    from ..geo.frames import mat_nb_to_ros_quat
    from ..geo.rotations import euler_to_mat

    lat = np.radians(sol.lat_deg)
    lon = np.radians(sol.lon_deg)
    h = sol.alt_m
    ned = ned_offset(lat, lon, h, lat[0], lon[0], h[0])
    r, p, y = (np.radians(sol.rpy_deg[:, k]) for k in range(3))
    q = mat_nb_to_ros_quat(euler_to_mat(r, p, y))
    sec, nsec = _stamp_fields(ns)
    tmpl = (
        '{"timestamp":{"sec":%d,"nsec":%d},"parent_frame_id":"' + WORLD_FRAME + '",'
        '"child_frame_id":"' + BODY_FRAME + '",'
        '"translation":{"x":%.4f,"y":%.4f,"z":%.4f},'
        '"rotation":{"x":%.9f,"y":%.9f,"z":%.9f,"w":%.9f}}'
    )
    return _json_rows(
        tmpl, [sec, nsec, ned[:, 1], ned[:, 0], -ned[:, 2], q[:, 0], q[:, 1], q[:, 2], q[:, 3]]
    )


def _flat(ns, names: tuple[str, ...], cols: list[np.ndarray]) -> list[bytes]:
    sec, nsec = _stamp_fields(ns)
    body = ",".join(f'"{n}":%.12g' for n in names)
    tmpl = '{"timestamp":{"sec":%d,"nsec":%d},' + body + "}"
    return _json_rows(tmpl, [sec, nsec, *cols])


def _trajectory_cols(sol, temp_c) -> list[np.ndarray]:
    return [
        sol.lat_deg,
        sol.lon_deg,
        sol.alt_m,
        *sol.vel.T,
        *sol.rpy_deg.T,
        *sol.sd_pos.T,
        *sol.sd_vel.T,
        *sol.sd_rpy_deg.T,
        temp_c,
    ]


def _states_cols(sol, temp_c) -> list[np.ndarray]:
    from ..nav.states import paper_axes

    _, dphi_y, dphi_z = paper_axes(sol.dphi)
    return [
        *sol.accel_bias.T,
        *sol.sd_accel_bias.T,
        *(sol.gyro_drift.T * RAD_H_TO_DEG_H),
        *(sol.sd_gyro_drift.T * RAD_H_TO_DEG_H),
        *(sol.dphi.T * RAD_TO_ARCMIN),
        *(sol.sd_dphi.T * RAD_TO_ARCMIN),
        dphi_y * RAD_TO_ARCMIN,
        dphi_z * RAD_TO_ARCMIN,
        temp_c,
    ]


def mcap_bytes(result) -> bytes:
    """The MCAP file of a :class:`sinsnav.pipeline.ProcessResult` (see the module docstring)."""
    from mcap.writer import CompressionType, Writer

    sol = result.smoothed
    temp = np.asarray(result.temp_c, np.float64)
    ns = _ns(sol.t)
    out = io.BytesIO()
    w = Writer(out, compression=CompressionType.ZSTD)
    w.start(profile="", library=f"sinsnav {__version__}")
    ids = {}
    for name, schema in (
        ("foxglove.LocationFix", LOCATION_FIX_SCHEMA),
        ("foxglove.FrameTransform", FRAME_TRANSFORM_SCHEMA),
        ("sinsnav.Trajectory", TRAJECTORY_SCHEMA),
        ("sinsnav.States", STATES_SCHEMA),
    ):
        ids[name] = w.register_schema(name, "jsonschema", json.dumps(schema).encode())
    ch = {
        "fix": w.register_channel("/sinsnav/fix", "json", ids["foxglove.LocationFix"]),
        "tf": w.register_channel("/sinsnav/tf", "json", ids["foxglove.FrameTransform"]),
        "gnss": w.register_channel("/sinsnav/gnss", "json", ids["foxglove.LocationFix"]),
        "traj": w.register_channel("/sinsnav/trajectory", "json", ids["sinsnav.Trajectory"]),
        "states": w.register_channel("/sinsnav/states", "json", ids["sinsnav.States"]),
    }
    sd = sol.sd_pos  # NED
    cov = np.column_stack([sd[:, 1] ** 2, sd[:, 0] ** 2, sd[:, 2] ** 2])
    streams: list[tuple[int, np.ndarray, list[bytes]]] = [
        (
            ch["fix"],
            ns,
            _location_fixes(
                ns, sol.lat_deg, sol.lon_deg, sol.alt_m, cov, np.full(ns.size, 2), BODY_FRAME
            ),
        ),
        (ch["tf"], ns, _frame_transforms(ns, sol) if ns.size else []),
        (ch["traj"], ns, _flat(ns, TRAJECTORY_FIELDS, _trajectory_cols(sol, temp))),
        (ch["states"], ns, _flat(ns, STATES_FIELDS, _states_cols(sol, temp))),
    ]
    g = getattr(result, "gnss_fixes", None)
    if g is not None and len(g):
        fix = g.has_fix
        gns = _ns(g.t[fix])
        h, v = g.h_acc_m[fix], g.v_acc_m[fix]
        known = np.isfinite(h) & np.isfinite(v)
        gcov = np.where(known[:, None], np.column_stack([h * h, h * h, v * v]), 0.0)
        streams.append(
            (
                ch["gnss"],
                gns,
                _location_fixes(
                    gns,
                    g.lat_deg[fix],
                    g.lon_deg[fix],
                    g.height_m[fix],
                    gcov,
                    np.where(known, 2, 0),
                    GNSS_FRAME,
                ),
            )
        )
    # all messages in time order (stable: per time, the topic order above)
    chan = np.concatenate([np.full(t.size, c) for c, t, _ in streams])
    times = np.concatenate([t for _, t, _ in streams])
    data = [d for _, _, ds in streams for d in ds]
    for k in np.argsort(times, kind="stable").tolist():
        tk = int(times[k])
        w.add_message(int(chan[k]), log_time=tk, data=data[k], publish_time=tk)
    summ = result.summary or {}
    inp = summ.get("input", {})
    w.add_metadata(
        "sinsnav",
        {
            "sinsnav_version": __version__,
            "input": str(inp.get("path", "")),
            "input_format": str(inp.get("format", "")),
            "height_datum": str(summ.get("height_datum", "")),
            "frames": "world: ENU at the first smoothed point; base_link: FLU (REP-103)",
        },
    )
    w.finish()
    return out.getvalue()


def write_mcap(result, path: str | Path) -> Path:
    """Write ``result`` (a ProcessResult) as an MCAP file at ``path``, atomically (temporary
    file in the same folder, then rename)."""
    p = Path(path)
    atomic_write(p, mcap_bytes(result))
    return p


__all__ = [
    "FRAME_TRANSFORM_SCHEMA",
    "LOCATION_FIX_SCHEMA",
    "STATES_SCHEMA",
    "TRAJECTORY_SCHEMA",
    "mcap_bytes",
    "write_mcap",
]
