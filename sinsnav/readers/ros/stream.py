"""Decoded ROS topics -> the common stream: topic choice, header stamps, frame conversion
(FLU/ENU -> FRD/NED), NavSatFix status and covariance, velocity matching, temperature.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from ...errors import LogReadError, MissingDataError, SinsnavError
from ...geo.frames import enu_to_ned, flu_to_frd, ros_quat_to_mat_nb
from ...geo.rotations import mat_to_euler
from ...time import utc_us_to_gps
from ...types import (
    AttitudeRef,
    Gap,
    GnssData,
    HeightDatum,
    ImuData,
    ImuKind,
    LogStream,
    MagData,
    OdometryData,
    find_gaps,
)
from ..common import Notes, finish_stream, finite_rows, order_by_time
from .decode import (
    DAMAGE_ERRORS,
    EPOCH_2000_NS,
    FIX_T,
    FORMAT_ROS1,
    IMU_T,
    INFO_TOPIC,
    MAG_T,
    ODOM_T,
    STRING_T,
    TEMP_T,
    TESLA_TO_UT,
    TWIST_T,
    TWISTC_T,
    TYPES_READ,
    RawTopic,
    _strings,
    decode,
)

VEL_MATCH_MAX_S = 0.1

_E = TypeVar("_E", ImuKind, HeightDatum)


# NavSatStatus.status -> GnssData.fix_type
_NAVSAT_FIX = {-1: 1, 0: 3, 1: 4, 2: 4}


_VEL_NAME = re.compile(
    r"(gps|gnss|fix|navsat|ublox|nmea|novatel|septentrio|rtk|vel)", re.IGNORECASE
)


def _size(p: Path) -> int:
    if p.is_file():
        return p.stat().st_size
    return sum(f.stat().st_size for f in p.rglob("*") if f.is_file())


def _wanted(options: dict[str, Any]) -> Callable[[str, str], bool]:
    return lambda topic, typ: typ in TYPES_READ or (typ == STRING_T and topic == INFO_TOPIC)


def log_config(stream: LogStream) -> dict[str, dict[str, Any]]:
    """ROS bags carry no lever arm or GNSS delay; a stream written by :func:`write_bag` and
    friends carries them in ``/sinsnav/stream_info`` (returned here in the schema form of
    ``sinsnav.config.resolve(log_params=...)``)."""
    cfg = (stream.meta.get("stream_info") or {}).get("log_config") or {}
    return {k: dict(v) for k, v in cfg.items() if isinstance(v, dict)}


def nav_params(stream: LogStream) -> dict[str, Any]:
    g = log_config(stream).get("gnss", {})
    lever = g.get("lever_arm_m")
    delay = g.get("delay_s")
    src = "/sinsnav/stream_info" if g else None
    return {
        "antenna_pos_m": None,
        "antenna_param": None,
        "imu_pos_m": None,
        "imu_param": None,
        "lever_arm_m": list(lever) if lever is not None else None,
        "delay_s": delay,
        "delay_source": src or "a ROS bag carries no GNSS delay or lever arm: configure them",
    }


def _pick(
    topics: dict[str, RawTopic], types: tuple[str, ...], chosen: str | None, what: str, path: Path
) -> list[RawTopic]:
    """Topics of the given types, most messages first; only ``chosen`` if it is given."""
    have = [t for t in topics.values() if t.msgtype in types]
    if chosen is not None:
        t = topics.get(chosen)
        if t is None or t.msgtype not in types:
            names = ", ".join(sorted(x.topic for x in have)) or "none"
            got = "" if t is None else f" (it is {t.msgtype})"
            raise MissingDataError(
                f"no {what} topic {chosen!r} in the bag{got}; "
                f"{'/'.join(x.rsplit('/', 1)[-1] for x in types)} topics: "
                f"{names}",
                path,
            )
        return [t]
    return sorted(have, key=lambda t: (-t.count, t.topic))


def _times(cols: dict[str, np.ndarray], topic: str, notes: Notes) -> np.ndarray:
    """Header stamps in us; zero stamps take the receive time (said)."""
    st = cols["stamp_ns"].astype(np.int64)
    zero = st <= 0
    if zero.any():
        notes.add(
            f"{topic}: {int(zero.sum())} of {st.size} messages have a zero header stamp: "
            "their receive time is used"
        )
        st = np.where(zero, cols["recv_ns"], st)
    return st // 1000


def _info(topics: dict[str, RawTopic], notes: Notes) -> dict[str, Any]:
    t = topics.get(INFO_TOPIC)
    if t is None or t.msgtype != STRING_T or not t.offs.size:
        return {}
    for text in _strings(t)[::-1]:
        try:
            d = json.loads(text)
        except ValueError:
            continue
        if isinstance(d, dict) and d.get("sinsnav_stream_info"):
            return d
    return {}


def _decoded(chosen: list[RawTopic], notes: Notes):
    """(topic, its decoded columns, their stamps in us) for each chosen topic that has
    messages and decodes; the others are noted."""
    for t in chosen:
        if not t.offs.size:
            notes.add(f"{t.topic}: no messages")
            continue
        c = decode(t, notes)
        if c:
            yield t, c, _times(c, t.topic, notes)


def _setting(
    kind: type[_E],
    names: tuple[str, str, str, str],
    options: dict[str, Any],
    info: dict[str, Any],
    path: Path,
) -> tuple[_E, str | None]:
    """A setting of the bag's stream, ``names`` = (reader option, key of the info topic,
    default, the values allowed in words): the option, else the info topic's value, else the
    default; and where it came from ("option", the info topic, or None for the default)."""
    option, info_key, default, allowed = names
    value = options.get(option) or info.get(info_key) or default
    try:
        chosen = kind(value)
    except ValueError:
        raise MissingDataError(f"{option} must be {allowed}, not {value!r}", path) from None
    source = "option" if options.get(option) else INFO_TOPIC if info.get(info_key) else None
    return chosen, source


def _build_imus(topics, path, notes, options, info, meta):
    imus: list[ImuData] = []
    atts: list[AttitudeRef] = []
    names = ("imu_kind", "imu_kind", "sample", "'sample' or 'average'")
    kind, kind_from = _setting(ImuKind, names, options, info, path)
    temps = [t for t in topics.values() if t.msgtype == TEMP_T]
    chosen = _pick(topics, (IMU_T,), options.get("imu_topic"), "IMU", path)
    frames = {}
    for t, c, tu in _decoded(chosen, notes):
        frames[t.topic] = str(c["frame_id"][0])
        gyro = flu_to_frd(c["gyro"])
        acc = flu_to_frd(c["acc"])
        has = (c["gcov"][:, 0] != -1) & (c["acov"][:, 0] != -1)
        fin = finite_rows(gyro, acc)
        use = has & fin
        if not use.any():
            notes.add(f"{t.topic}: no angular velocity or acceleration (covariance -1): not an IMU")
        else:
            if (~use).any():
                notes.add(
                    f"{t.topic}: dropped {int((~use).sum())} samples without (finite) "
                    "rates or accelerations"
                )
            idx = np.flatnonzero(use)
            idx = idx[order_by_time(tu[idx], t.topic, notes)]
            temp = _temperature_for(t.topic, temps, tu[idx], notes)
            imus.append(
                ImuData(
                    time_us=tu[idx],
                    gyro=gyro[idx],
                    accel=acc[idx],
                    kind=kind,
                    temperature_c=temp,
                    instance=len(imus),
                    name=t.topic,
                    source=str(path),
                )
            )
        q = c["q"]
        qn = np.linalg.norm(q, axis=1)
        ov = (c["ocov"][:, 0] != -1) & np.isfinite(q).all(axis=1) & (np.abs(qn - 1) < 0.01)
        if ov.any():
            idx = np.flatnonzero(ov)
            idx = idx[order_by_time(tu[idx], f"{t.topic}.orientation", Notes(path))]
            r, pch, y = mat_to_euler(ros_quat_to_mat_nb(q[idx]))
            atts.append(
                AttitudeRef(
                    time_us=tu[idx],
                    roll_deg=np.degrees(r),
                    pitch_deg=np.degrees(pch),
                    yaw_deg=np.mod(np.degrees(y), 360.0),
                    name=f"{t.topic}.orientation",
                    source=str(path),
                    heading_valid=False,
                )
            )
    meta["imu_topics"] = [d.name for d in imus]
    meta["imu_kind_from"] = kind_from or "default (sensor_msgs/Imu values are samples)"
    meta["frame_ids"] = frames
    return tuple(imus), tuple(atts)


def _temperature_for(imu_topic: str, temps: list[RawTopic], t_us: np.ndarray, notes: Notes):
    """sensor_msgs/Temperature of the IMU's namespace (e.g. /imu/temperature for
    /imu/data), interpolated onto the IMU stamps."""
    ns = imu_topic.rsplit("/", 1)[0]
    for tt in temps:
        if tt.topic.rsplit("/", 1)[0] != ns or not tt.offs.size:
            continue
        c = decode(tt, notes)
        if not c:
            continue
        tu = _times(c, tt.topic, notes)
        v = c["temp"]
        ok = np.isfinite(v)
        if not ok.any():
            continue
        o = np.argsort(tu[ok], kind="stable")
        return np.interp(t_us.astype(float), tu[ok][o].astype(float), v[ok][o])
    return None


def _vel_topic(
    topics: dict[str, RawTopic], fix_topic: str | None, chosen: str | None, path: Path
) -> RawTopic | None:
    if chosen is not None:
        return _pick(topics, (TWIST_T, TWISTC_T), chosen, "GNSS velocity", path)[0]
    cands = [
        t
        for t in topics.values()
        if t.msgtype in (TWIST_T, TWISTC_T)
        and "cmd" not in t.topic.lower()
        and _VEL_NAME.search(t.topic)
    ]
    if not cands:
        return None
    ns = fix_topic.rsplit("/", 1)[0] if fix_topic else None
    cands.sort(key=lambda t: (t.topic.rsplit("/", 1)[0] != ns, -t.count, t.topic))
    return cands[0]


def _navsat_fix_type(status: np.ndarray, lat, lon, alt) -> np.ndarray:
    """GnssData.fix_type from NavSatStatus.status, lowered where the position cannot carry
    it: no fix without a valid horizontal position, 2D without a finite altitude."""
    fix = np.full(status.size, 1, np.int64)
    for s, f in _NAVSAT_FIX.items():
        fix[status == s] = f
    hpos = np.isfinite(lat) & np.isfinite(lon) & (np.abs(lat) <= 90) & (np.abs(lon) <= 360)
    fix = np.where(~hpos, np.minimum(fix, 1), fix)
    return np.where(hpos & (fix >= 3) & ~np.isfinite(alt), 2, fix)


def _position_accuracy(c: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal and vertical 1-sigma from the NavSatFix covariance, NaN where its type is
    unknown or the value not positive."""
    cov = c["cov"]
    known = c["cov_type"] != 0
    with np.errstate(invalid="ignore"):
        h = np.sqrt(0.5 * (cov[:, 0] + cov[:, 4]))
        v = np.sqrt(cov[:, 8])
    h_acc = np.where(known & np.isfinite(h) & (h > 0), h, np.nan)
    v_acc = np.where(known & np.isfinite(v) & (v > 0), v, np.nan)
    return h_acc, v_acc


def _matched_velocity(
    vt: RawTopic, tu: np.ndarray, fix: np.ndarray, notes: Notes
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(NED velocity, valid, speed 1-sigma) at the fix stamps ``tu``: the velocity topic's
    nearest message within half the fix interval (at most VEL_MATCH_MAX_S); None where the
    topic does not decode."""
    vc = decode(vt, notes)
    if not vc:
        return None
    n = tu.size
    vel = np.full((n, 3), np.nan)
    s_acc = np.full(n, np.nan)
    tv = _times(vc, vt.topic, notes)
    o = order_by_time(tv, vt.topic, notes)
    tv = tv[o]
    lin = enu_to_ned(vc["lin"][o])
    tol = VEL_MATCH_MAX_S * 1e6
    if n > 1:
        tol = min(tol, 0.5 * float(np.median(np.diff(tu))))
    j = np.clip(np.searchsorted(tv, tu), 1, max(tv.size - 1, 1))
    if tv.size > 1:
        j = np.where(np.abs(tv[j - 1] - tu) <= np.abs(tv[j] - tu), j - 1, j)
    else:
        j = np.zeros(n, np.int64)
    near = np.abs(tv[j] - tu) <= tol
    vel[near] = lin[j[near]]
    vvalid = near & (fix >= 3) & np.isfinite(vel).all(axis=1)
    if "cov" in vc:
        cv = vc["cov"][o][j]
        with np.errstate(invalid="ignore"):
            s = np.sqrt(0.5 * (cv[:, 0] + cv[:, 7]))
        s_acc = np.where(near & np.isfinite(s) & (s > 0), s, np.nan)
    if not vvalid.any():
        notes.add(f"{vt.topic}: no velocity message matches a fix stamp: position-only updates")
    return vel, vvalid, s_acc


def _gps_week_tow(tu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """GPS week and time of week (ms) of header stamps taken as UTC; -1 before 2000 (a
    stamp on a clock that is not UTC)."""
    week, tow = utc_us_to_gps(tu)
    epoch_ok = tu * 1000 > EPOCH_2000_NS
    return np.where(epoch_ok, week, -1), np.where(epoch_ok, tow, -1)


def _build_gnss(topics, path, notes, options, info, meta) -> tuple[GnssData, ...]:
    chosen = _pick(topics, (FIX_T,), options.get("gnss_topic"), "GNSS", path)
    names = ("gnss_height_datum", "height_datum", "ellipsoid", "'ellipsoid' or 'msl'")
    datum, datum_from = _setting(HeightDatum, names, options, info, path)
    out: list[GnssData] = []
    vel_used = None
    for t, c, tu in _decoded(chosen, notes):
        idx = order_by_time(tu, t.topic, notes)
        tu = tu[idx]
        c = {k: (v[idx] if k != "frame_id" else v) for k, v in c.items()}
        n = tu.size
        lat, lon, alt = c["lla"][:, 0], c["lla"][:, 1], c["lla"][:, 2]
        fix = _navsat_fix_type(c["status"], lat, lon, alt)
        h_acc, v_acc = _position_accuracy(c)
        vel, vvalid, s_acc = np.full((n, 3), np.nan), np.zeros(n, bool), np.full(n, np.nan)
        vt = _vel_topic(topics, t.topic, options.get("gnss_vel_topic"), path) if not out else None
        if vt is not None and vt.offs.size:
            matched = _matched_velocity(vt, tu, fix, notes)
            if matched is not None:
                vel, vvalid, s_acc = matched
                vel_used = vt.topic
        week, tow = _gps_week_tow(tu)
        und = info.get("undulation_m")
        out.append(
            GnssData(
                time_us=tu,
                lat_deg=lat,
                lon_deg=lon,
                height_m=alt,
                vel_ned=vel,
                vel_valid=vvalid,
                fix_type=fix,
                height_datum=datum,
                undulation_m=None if und is None else np.full(n, float(und)),
                h_acc_m=h_acc,
                v_acc_m=v_acc,
                s_acc_mps=s_acc,
                gps_week=week,
                gps_tow_ms=tow,
                instance=len(out),
                name=t.topic,
                source=str(path),
            )
        )
    meta["gnss_topics"] = [g.name for g in out]
    meta["gnss_velocity_topic"] = vel_used
    meta["gnss_height_datum_from"] = datum_from or "NavSatFix definition (ellipsoid)"
    if out and any(g.gps_week[0] >= 0 for g in out if len(g)):
        meta["gps_time_from"] = "NavSatFix header stamps taken as UTC (leap seconds by date)"
    if out and vel_used is None:
        meta["gnss_velocity"] = "none in the bag: position-only GNSS updates"
    return tuple(out)


def _build_mags(topics, path, notes, options) -> tuple[MagData, ...]:
    out: list[MagData] = []
    for t in _pick(topics, (MAG_T,), options.get("mag_topic"), "magnetometer", path):
        if not t.offs.size:
            continue
        c = decode(t, notes)
        if not c:
            continue
        tu = _times(c, t.topic, notes)
        f = flu_to_frd(c["field"]) * TESLA_TO_UT
        ok = np.isfinite(f).all(axis=1)
        idx = np.flatnonzero(ok)
        idx = idx[order_by_time(tu[idx], t.topic, notes)]
        if idx.size:
            out.append(
                MagData(
                    time_us=tu[idx],
                    field_ut=f[idx],
                    instance=len(out),
                    name=t.topic,
                    source=str(path),
                )
            )
    return tuple(out)


def _build_odometry(
    topics: dict[str, RawTopic], path: Path, notes: Notes
) -> tuple[OdometryData, ...]:
    """nav_msgs/Odometry: the forward speed (twist.linear.x, of the child frame) and the yaw
    rate (FLU to FRD: minus twist.angular.z), most messages first."""
    out: list[OdometryData] = []
    for t in _pick(topics, (ODOM_T,), None, "odometry", path):
        c = decode(t, notes) if t.offs.size else {}
        if not c:
            continue
        tu = _times(c, t.topic, notes)
        v = c["lin"][:, 0]
        w = -c["ang"][:, 2]
        idx = np.flatnonzero(np.isfinite(v) & np.isfinite(w))
        idx = idx[order_by_time(tu[idx], t.topic, notes)]
        if idx.size:
            out.append(OdometryData(tu[idx], v[idx], w[idx], name=t.topic, source=str(path)))
    return tuple(out)


def build_stream(
    path: Path,
    fmt: str,
    topics: dict[str, RawTopic],
    meta: dict,
    notes: Notes,
    imu: int | None,
    options: dict[str, Any],
) -> LogStream:
    try:
        info = _info(topics, notes)
        imus, atts = _build_imus(topics, path, notes, options, info, meta)
        gnss = _build_gnss(topics, path, notes, options, info, meta)
        mags = _build_mags(topics, path, notes, options)
        odometry = _build_odometry(topics, path, notes)
    except SinsnavError:
        raise
    except DAMAGE_ERRORS as err:
        raise LogReadError(
            f"the bag holds damaged data ({type(err).__name__}: {err})", path
        ) from err
    if not topics:
        notes.add("the bag holds no messages")
    gaps: list[Gap] = []
    for d in (*imus, *gnss):
        gaps.extend(find_gaps(d.name, d.time_us))
    meta["topics"] = {
        t.topic: {"type": t.msgtype, "count": t.count}
        for t in sorted(topics.values(), key=lambda x: x.topic)
    }
    meta["time_source"] = "header stamps (us since the Unix epoch)"
    meta.pop("connections", None)
    if info:
        meta["stream_info"] = info
    distro = meta.get("ros_distro")
    firmware = info.get("firmware") or (
        "ROS 1" if fmt == FORMAT_ROS1 else f"ROS 2 {distro}" if distro else "ROS 2"
    )
    stream = LogStream(
        source=str(path),
        format=fmt,
        imus=imus,
        gnss=gnss,
        mags=mags,
        odometry=odometry,
        attitude_ref=atts,
        params={},
        firmware=firmware,
        vehicle_type=str(info.get("vehicle_type", "")),
        gaps=tuple(gaps),
        warnings=notes.prefixed(),
        truncated=bool(meta.get("truncated")),
        meta=meta,
    )
    return finish_stream(stream, notes, nav_params, imu)
