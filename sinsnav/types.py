"""The common stream: the one set of types every stage speaks.

Every reader turns its format into a :class:`LogStream`; everything downstream (alignment,
strapdown, filter, smoother, writers, report) reads only these types. Each record type is a
frozen dataclass of numpy arrays, one array per field, SI units, explicit frames (see the
package docstring), integer microsecond stamps on the log clock. Each is validated when it is
built: strictly increasing time, finite values where values are required, consistent shapes.
A violation raises :class:`~sinsnav.errors.StreamError` naming the file and the time.

Optional per-sample quantities that a log does not carry are arrays of NaN (floats) or -1
(integers), never missing attributes, so that code downstream need not branch on the format.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from enum import Enum
from typing import TYPE_CHECKING, Any, ClassVar, Generic, Self, TypeVar

import numpy as np
import numpy.typing as npt

from .errors import StreamError

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

_T = TypeVar("_T")

if TYPE_CHECKING:

    class _Filled(Generic[_T]):
        """For the type checker only: an optional per-sample field. The constructor takes the
        array or None (not logged); __post_init__ replaces None by an array of NaN or -1, so the
        attribute is always the array (a dataclass field typed by a descriptor: the __init__
        argument has __set__'s type, the attribute __get__'s)."""

        def __get__(self, obj: object, owner: Any) -> _T: ...
        def __set__(self, obj: object, value: _T | None) -> None: ...


# the default of an optional per-sample field: not logged (see _Filled)
_NOT_LOGGED: Any = None


class ImuKind(str, Enum):  # noqa: UP042 (StrEnum changes str() and format() of members)
    """What a logged IMU value represents."""

    SAMPLE = "sample"  # instantaneous (filtered) value at the stamp (ArduPilot IMU)
    AVERAGE = "average"  # mean over the interval ending at the stamp (PX4 sensor_combined,
    #                       delta angle / delta velocity divided by their dt)


class HeightDatum(str, Enum):  # noqa: UP042 (as ImuKind)
    MSL = "msl"  # above mean sea level (geoid), ArduPilot GPS.Alt, PX4 alt/altitude_msl_m
    ELLIPSOID = "ellipsoid"  # above the WGS-84 ellipsoid (ROS NavSatFix by spec)


def _fail(source: str, message: str, time_us: int | None = None) -> StreamError:
    t = None if time_us is None else float(time_us) * 1e-6
    return StreamError(message, source, t)


def _check_time(source: str, what: str, time_us: IntArray) -> None:
    if time_us.ndim != 1:
        raise _fail(source, f"{what}: time must be one-dimensional, got shape {time_us.shape}")
    if time_us.size > 1:
        d = np.diff(time_us)
        bad = np.flatnonzero(d <= 0)
        if bad.size:
            i = int(bad[0])
            raise _fail(
                source,
                f"{what}: time not strictly increasing ({int(time_us[i])} us then "
                f"{int(time_us[i + 1])} us)",
                int(time_us[i + 1]),
            )


def _check_shape(
    source: str, what: str, name: str, a: np.ndarray, n: int, width: int | None
) -> None:
    want = (n,) if width is None else (n, width)
    if a.shape != want:
        raise _fail(source, f"{what}.{name}: shape {a.shape}, expected {want}")


def _check_finite(source: str, what: str, name: str, a: np.ndarray, time_us: IntArray) -> None:
    ok = np.isfinite(a)
    if ok.all():  # over all elements at once: a fraction of the time of one test per row
        return
    if ok.ndim > 1:
        ok = ok.all(axis=1)
    if not ok.all():
        i = int(np.flatnonzero(~ok)[0])
        raise _fail(source, f"{what}.{name}: non-finite value", int(time_us[i]))


def _as_f(a: Any, n: int | None = None, width: int | None = None) -> FloatArray:
    if a is None:
        assert n is not None
        shape = (n,) if width is None else (n, width)
        return np.full(shape, np.nan)
    return np.ascontiguousarray(a, dtype=np.float64)


def _as_i(a: Any, n: int | None = None, width: int | None = None) -> IntArray:
    if a is None:
        assert n is not None
        return np.full(n, -1, dtype=np.int64)
    return np.ascontiguousarray(a, dtype=np.int64)


def _as_b(a: Any, n: int | None = None, width: int | None = None) -> BoolArray:
    return np.ascontiguousarray(a, dtype=bool)


# a record field's annotation -> its conversion (value, N where optional, width)
_CONVERT: dict[str, Any] = {
    "FloatArray": _as_f,
    "IntArray": _as_i,
    "BoolArray": _as_b,
    "ImuKind": lambda a, n, width: ImuKind(a),
    "HeightDatum": lambda a, n, width: HeightDatum(a),
}


class _Series:
    """Shared behaviour of the time-series record types, and their one validation.

    A record's fields say what each holds by their annotation (``FloatArray``, ``IntArray``,
    ``BoolArray``, ``_Filled[...]`` for an optional per-sample one, or an enum); a class adds
    ``_vectors`` (its (N, 3) fields) and ``_finite`` (the fields that must be finite, each with
    the name of the boolean attribute that says where, or None for everywhere). ``__post_init__``
    converts every field by its annotation (a field of another type is left as given), then
    checks the time, every per-sample shape and the finite fields, in that order.
    """

    time_us: IntArray
    source: str
    name: str
    _vectors: ClassVar[tuple[str, ...]] = ()
    _finite: ClassVar[tuple[tuple[str, str | None], ...]] = ()

    def __post_init__(self) -> None:
        n = int(np.size(self.time_us))
        arrays = []
        for f in fields(self):  # type: ignore[arg-type]
            kind = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", "")
            filled = kind.startswith("_Filled[")
            kind = kind.removeprefix("_Filled[").removesuffix("]")
            if kind not in _CONVERT:
                continue
            width = 3 if f.name in self._vectors else None
            v = _CONVERT[kind](getattr(self, f.name), n if filled else None, width)
            object.__setattr__(self, f.name, v)
            if isinstance(v, np.ndarray) and f.name != "time_us":
                arrays.append((f.name, v, width))
        what = getattr(self, "name", type(self).__name__)
        _check_time(self.source, what, self.time_us)
        n = self.time_us.size
        for k, v, width in arrays:
            _check_shape(self.source, what, k, v, n, width)
        for k, where in self._finite:
            a, t = getattr(self, k), self.time_us
            if where is not None:
                a, t = a[getattr(self, where)], t[getattr(self, where)]
            _check_finite(self.source, what, k, a, t)

    @property
    def t(self) -> FloatArray:
        """Time in seconds on the log clock."""
        return self.time_us.astype(np.float64) * 1e-6

    def __len__(self) -> int:
        return int(self.time_us.size)

    def select(self, mask: BoolArray | IntArray) -> Self:
        """A copy holding only the samples picked by a boolean mask or index array."""
        kw: dict[str, Any] = {}
        n = len(self)
        for f in fields(self):  # type: ignore[arg-type]
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray) and v.shape[:1] == (n,):
                v = v[mask]
            kw[f.name] = v
        return type(self)(**kw)


@dataclass(frozen=True, eq=False)
class ImuData(_Series):
    """One IMU instance.

    time_us : (N,) int64, log clock. For AVERAGE data, the end of the averaging interval.
    gyro : (N, 3) rad/s, body FRD.   accel : (N, 3) m/s^2 specific force, body FRD.
    kind : ImuKind.   temperature_c : (N,) deg C, NaN where not logged.
    instance : the number the log gives it (IMU[0] -> 0, ArduPilot IMU2 -> 1).
    """

    time_us: IntArray
    gyro: FloatArray
    accel: FloatArray
    kind: ImuKind = ImuKind.SAMPLE
    temperature_c: _Filled[FloatArray] = _NOT_LOGGED
    instance: int = 0
    name: str = "IMU"
    source: str = ""
    _vectors = ("gyro", "accel")
    _finite = (("gyro", None), ("accel", None))

    @property
    def rate_hz(self) -> float:
        """Median sample rate."""
        if self.time_us.size < 2:
            return float("nan")
        return 1e6 / float(np.median(np.diff(self.time_us)))


@dataclass(frozen=True, eq=False)
class _Positions(_Series):
    """The fields of a position series: lat_deg, lon_deg (N,) WGS-84, height_m (N,) above
    the subclass's ``height_datum``."""

    time_us: IntArray
    lat_deg: FloatArray
    lon_deg: FloatArray
    height_m: FloatArray


@dataclass(frozen=True, eq=False)
class GnssData(_Positions):
    """GNSS fixes of one receiver.

    time_us : (N,) log clock stamp of the fix as logged (receiver latency not removed).
    lat_deg, lon_deg : (N,) WGS-84.   height_m : (N,) above ``height_datum``.
    undulation_m : (N,) geoid height above the ellipsoid where logged (ellipsoid = MSL + N).
    vel_ned : (N, 3) m/s.   vel_valid : (N,) bool.
    fix_type : (N,) 0 none, 1 no fix, 2 2D, 3 3D, 4 DGPS, 5 RTK float, 6 RTK fixed.
    num_sats : (N,).   h_acc_m, v_acc_m, s_acc_mps : receiver 1-sigma accuracies, NaN if absent.
    yaw_deg : dual-antenna GNSS yaw, NaN where absent.
    gps_week, gps_tow_ms : GPS time where logged, -1 where not.
    """

    vel_ned: FloatArray
    vel_valid: BoolArray
    fix_type: IntArray
    num_sats: _Filled[IntArray] = _NOT_LOGGED
    height_datum: HeightDatum = HeightDatum.MSL
    undulation_m: _Filled[FloatArray] = _NOT_LOGGED
    h_acc_m: _Filled[FloatArray] = _NOT_LOGGED
    v_acc_m: _Filled[FloatArray] = _NOT_LOGGED
    s_acc_mps: _Filled[FloatArray] = _NOT_LOGGED
    yaw_deg: _Filled[FloatArray] = _NOT_LOGGED
    gps_week: _Filled[IntArray] = _NOT_LOGGED
    gps_tow_ms: _Filled[IntArray] = _NOT_LOGGED
    instance: int = 0
    name: str = "GPS"
    source: str = ""
    _vectors = ("vel_ned",)
    _finite = (
        ("lat_deg", "has_fix"),
        ("lon_deg", "has_fix"),
        ("height_m", "has_fix"),
        ("vel_ned", "vel_valid"),
    )

    @property
    def has_fix(self) -> BoolArray:
        """Fixes usable for navigation: 3D fix or better."""
        return self.fix_type >= 3


@dataclass(frozen=True, eq=False)
class MagData(_Series):
    """Magnetometer. field_ut : (N, 3) microtesla, body FRD (as logged, offsets applied)."""

    time_us: IntArray
    field_ut: FloatArray
    instance: int = 0
    name: str = "MAG"
    source: str = ""
    _vectors = ("field_ut",)


@dataclass(frozen=True, eq=False)
class OdometryData(_Series):
    """Wheel odometry (ROS nav_msgs/Odometry): the vehicle's forward speed over the ground in
    its own (child) frame, m/s (twist.linear.x, ROS x forward), and its yaw rate about the
    vehicle's down axis, rad/s (FRD: minus twist.angular.z)."""

    time_us: IntArray
    speed_mps: FloatArray
    yaw_rate_rps: FloatArray
    name: str = "ODOM"
    source: str = ""


@dataclass(frozen=True, eq=False)
class BaroData(_Series):
    """Barometer. alt_m : (N,) barometric altitude relative to its own zero (as logged);
    pressure_pa and temperature_c NaN where not logged."""

    time_us: IntArray
    alt_m: FloatArray
    pressure_pa: _Filled[FloatArray] = _NOT_LOGGED
    temperature_c: _Filled[FloatArray] = _NOT_LOGGED
    instance: int = 0
    name: str = "BARO"
    source: str = ""


@dataclass(frozen=True, eq=False)
class CameraEvents(_Series):
    """Camera trigger events (ArduPilot CAM/TRIG, PX4 camera_capture).

    time_us : (N,) trigger instant on the log clock.   seq : (N,) image sequence number.
    lat_deg, lon_deg, alt_m, roll_deg, pitch_deg, yaw_deg : what the autopilot logged with
    the trigger (its onboard estimate), NaN where absent.
    """

    time_us: IntArray
    seq: IntArray
    lat_deg: _Filled[FloatArray] = _NOT_LOGGED
    lon_deg: _Filled[FloatArray] = _NOT_LOGGED
    alt_m: _Filled[FloatArray] = _NOT_LOGGED
    roll_deg: _Filled[FloatArray] = _NOT_LOGGED
    pitch_deg: _Filled[FloatArray] = _NOT_LOGGED
    yaw_deg: _Filled[FloatArray] = _NOT_LOGGED
    name: str = "CAM"
    source: str = ""


@dataclass(frozen=True, eq=False)
class AttitudeRef(_Series):
    """The onboard estimator's attitude (for alignment and comparison), Z-Y-X Euler angles of
    body FRD against NED, degrees, yaw 0-360 clockwise from north. ``name`` says which
    record (ATT, AHR2, NKF1, XKF1, vehicle_attitude). ``heading_valid`` is False where the
    source's yaw is not to be trusted for alignment (an IMU's own magnetic AHRS output, ROS
    ``sensor_msgs/Imu.orientation``): its tilt is still used."""

    time_us: IntArray
    roll_deg: FloatArray
    pitch_deg: FloatArray
    yaw_deg: FloatArray
    name: str = "ATT"
    source: str = ""
    heading_valid: bool = True


@dataclass(frozen=True, eq=False)
class PositionRef(_Positions):
    """The onboard estimator's position (and velocity where logged); height above
    ``height_datum``; NaN where a field is absent."""

    vel_ned: _Filled[FloatArray] = _NOT_LOGGED
    height_datum: HeightDatum = HeightDatum.MSL
    name: str = "POS"
    source: str = ""
    _vectors = ("vel_ned",)


@dataclass(frozen=True)
class Gap:
    """A recording gap in one series: no sample between start and end (log clock, us)."""

    series: str
    start_us: int
    end_us: int

    @property
    def duration_s(self) -> float:
        return (self.end_us - self.start_us) * 1e-6


@dataclass
class ImuHealth:
    """The IMU health records a log keeps, per IMU instance (``series`` names like
    ``IMU[0]``; ``IMU`` where one vibration record covers every instance), which the series
    above do not carry.

    vibe_t : dict series -> (N,) s on the log clock.   vibe : dict series -> (N, 3) m/s^2
    (VibeX/Y/Z, the autopilot's vibration metric: standard deviation of the high-passed
    acceleration).   clip : dict series -> clipping events over the log (the
    accelerometer's; plus the gyro's where the log counts them: PX4).
    errors : dict series -> (gyro errors, accel errors) over the log.
    available : what was found, one phrase each (for the report's text).
    """

    vibe_t: dict[str, FloatArray] = field(default_factory=dict)
    vibe: dict[str, FloatArray] = field(default_factory=dict)
    clip: dict[str, int] = field(default_factory=dict)
    errors: dict[str, tuple[int, int]] = field(default_factory=dict)
    available: list[str] = field(default_factory=list)


@dataclass(frozen=True, eq=False)
class LogStream:
    """Everything a reader got out of one log.

    imus : all IMU instances; the one ``process`` should use by default first (the log's
        first IMU, except where that is a low-rate one: PX4's 2 Hz ``vehicle_imu`` beside a
        full-rate ``sensor_combined``), the rest in the log's order. ``ImuData.instance``
        keeps the log's own number, which ``--imu N`` selects by.
    gnss : all GNSS receivers (usually one).
    odometry : wheel odometry (ROS nav_msgs/Odometry), most messages first; may be empty.
    params : the log's parameters (name -> value), last value logged wins.
    attitude_ref / position_ref : onboard estimates, best first (may be empty).
    imu_health : the IMU health records (vibration, clipping, error counts) where the format
        has them and the reader reads them, else None.
    gaps : recording gaps found by the reader (IMU and GNSS).
    warnings : what the reader had to tell (truncation, dropped records), one line each.
    imu_to_vehicle_rpy_deg : the rotation (Z-Y-X roll, pitch, yaw, deg) from the IMU's axes to
        the vehicle frame the autopilot reports attitude in (ArduPilot's board trim), or None.
        The estimator works in the IMU frame; reported attitudes are the vehicle's.
    """

    source: str
    format: str
    imus: tuple[ImuData, ...]
    gnss: tuple[GnssData, ...] = ()
    mags: tuple[MagData, ...] = ()
    baros: tuple[BaroData, ...] = ()
    odometry: tuple[OdometryData, ...] = ()
    camera: CameraEvents | None = None
    attitude_ref: tuple[AttitudeRef, ...] = ()
    position_ref: tuple[PositionRef, ...] = ()
    params: dict[str, float] = field(default_factory=dict)
    firmware: str = ""
    vehicle_type: str = ""
    gaps: tuple[Gap, ...] = ()
    warnings: tuple[str, ...] = ()
    truncated: bool = False
    meta: dict[str, Any] = field(default_factory=dict)
    imu_to_vehicle_rpy_deg: tuple[float, float, float] | None = None
    imu_health: ImuHealth | None = None

    def imu(self, instance: int | None = None) -> ImuData:
        """The IMU with the given instance number (default: the first in ``imus``)."""
        from .errors import MissingDataError

        if not self.imus:
            raise MissingDataError("the log has no IMU data", self.source)
        if instance is None:
            return self.imus[0]
        for imu in self.imus:
            if imu.instance == instance:
                return imu
        n = len(self.imus)
        have = ", ".join(str(i.instance) for i in self.imus)
        raise MissingDataError(
            f"no IMU instance {instance}: the log has {n} IMU"
            f"{'s' * (n != 1)} (instance{'s' * (n != 1)} {have})",
            self.source,
        )

    def primary_gnss(self) -> GnssData:
        """The receiver with the most 3D (or better) fixes. Raises MissingDataError where the
        log has no GNSS at all, or GNSS records without a 3D fix."""
        from .errors import MissingDataError

        n = sum(len(g) for g in self.gnss)
        if not n:
            raise MissingDataError("no GNSS logged: the log has no receiver records", self.source)
        if not any(g.has_fix.any() for g in self.gnss):
            best = max(int(g.fix_type.max()) for g in self.gnss if len(g))
            what = f"fix type {best} at best" if best >= 0 else "no fix type"
            raise MissingDataError(
                f"no 3D fix in the log's {n} GNSS records ({what}; a 3D fix is type 3)", self.source
            )
        return max(self.gnss, key=lambda g: int(g.has_fix.sum()))


def find_gaps(series: str, time_us: IntArray, factor: float = 5.0, min_s: float = 0.5) -> list[Gap]:
    """Gaps in a series: intervals longer than ``factor`` times the median interval and
    longer than ``min_s`` seconds."""
    if time_us.size < 3:
        return []
    d = np.diff(time_us)
    med = float(np.median(d))
    thr = max(factor * med, min_s * 1e6)
    idx = np.flatnonzero(d > thr)
    return [Gap(series, int(time_us[i]), int(time_us[i + 1])) for i in idx]
