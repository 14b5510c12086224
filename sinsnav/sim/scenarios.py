"""Scenarios: a flight pattern plus a sensor model, everything a seed needs to make a flight.

A :class:`Scenario` is a frozen dataclass; :func:`resolve_scenario` applies overrides (any
field, by name) and validates them. The flight patterns (:func:`build_trajectory`):

``mission``  ground (>= 60 s), lift-off, climb, then racetrack loops: accelerate, long
             straight leg, 90 deg turn, cross leg, slow down, turn back, speed up, leg back,
             slow down, sideways move (course changes, yaw kept), leg, stop, long hover,
             rest-to-rest return to the loop's start with a yaw turn; each loop turned by
             70 deg from the last. The last loop is shortened to fit the duration (or, if
             none fits, the ``short`` moves are flown, and what is left is hovered); then
             descent, touchdown, at least 20 s on the ground.
``short``    ground, lift-off, climb, one leg with a turn and a sideways move, stop, hover,
             return, land, ground: 2-3 minutes.
``survey``   lawnmower: parallel lines at constant speed joined by U-turns (two 90 deg turns
             and a short cross leg), then return and land.

The trajectory is the same for every seed unless ``track_seed`` is set, which varies the
loops' directions, leg lengths and turn directions (for flights "not used in training").
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config import IMU_SD_KEYS, PRESETS
from ..errors import ConfigError
from .trajectory import Planner, Trajectory


@dataclass(frozen=True)
class Scenario:
    """A simulated flight's parameters. Units are in the names; times on the log clock (s)
    unless said otherwise. Tuples of three are per body axis (x, y, z) or per NED axis."""

    name: str
    description: str = ""
    # --- time base and rates
    duration_s: float = 1500.0  # from the first IMU sample to the end
    log_start_s: float = 5.0  # boot clock time of the first IMU sample
    imu_rate_hz: float = 200.0
    gnss_rate_hz: float = 1.0
    att_rate_hz: float = 10.0
    mag_rate_hz: float = 10.0
    gps_week: int = 2410
    gps_tow_at_boot_s: float = 302_417.3735  # GPS time of week at boot (s): not on any grid
    # --- site (a field near Kyiv); height datum of alt0_m: mean sea level
    lat0_deg: float = 50.4500
    lon0_deg: float = 30.5200
    alt0_m: float = 170.0
    undulation_m: float = 27.0  # geoid height N: ellipsoidal = MSL + N (GPA.AEl - GPS.Alt)
    # --- trajectory
    trajectory: str = "mission"  # mission | short | survey
    ground_s: float = 60.0  # stationary start (the end holds at least 20 s)
    altitude_m: float = 50.0  # flight height above the take-off point
    cruise_speed_mps: float = 10.0
    start_yaw_deg: float = 30.0  # heading on the ground
    course_deg: float = 0.0  # course of the first leg
    ground_tilt_deg: tuple[float, float] = (1.2, -0.7)  # roll, pitch standing at the start
    end_tilt_deg: tuple[float, float] = (-0.5, 0.9)  # roll, pitch standing after landing
    track_seed: int | None = None
    # --- IMU (the true model; names as in sinsnav.config [imu])
    gyro_arw_deg_rt_h: float = 0.05
    gyro_bias_sd_deg_h: float = 1.0  # Gauss-Markov stationary sd
    gyro_bias_tau_s: float = 3600.0
    gyro_turn_on_sd_deg_h: float = 0.5
    accel_vrw_m_s_rt_h: float = 0.03
    accel_bias_sd_mg: float = 0.3
    accel_bias_tau_s: float = 600.0
    accel_turn_on_sd_mg: float = 0.5
    # --- temperature (one warm-up profile for the three gyro axes)
    temp_start_c: float = 15.0  # at power-on (boot time 0)
    temp_rise_c: float = 20.0  # T(t) = start + rise (1 - exp(-t / tau)), t from boot
    temp_tau_s: float = 600.0
    temp_coef_deg_h_c: tuple[float, float, float] = (0.04, -0.05, 0.06)  # drift_i = k_i (T - T0)
    temp_ratio: float | None = None  # if set: scale the independent drift to give this ratio
    temp_noise_c: float = 0.01  # white noise of the logged temperature (truth is noise-free)
    # --- GNSS
    gnss_pos_sd_m: tuple[float, float, float] = (6.0, 5.0, 10.0)  # white, N E D
    gnss_vel_sd_m_s: float = 0.05  # white, each NED axis
    gnss_corr_sd_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # first-order GM, N E D
    gnss_corr_tau_s: float = 300.0
    lever_arm_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # IMU -> antenna, body FRD
    delay_s: float = 0.1  # GPS stamp = measurement time + delay (GPS1_DELAY_MS)
    outages: tuple[tuple[float, float], ...] = ()  # (start_s on the log clock, duration_s)
    gnss_start_s: float = 1.0  # first fix this long after the first IMU sample
    # --- magnetometer and onboard attitude estimate
    mag: bool = True
    mag_field_ut: float = 50.5  # Earth field near Kyiv: total, inclination, declination
    mag_inclination_deg: float = 66.5
    mag_declination_deg: float = 8.0
    mag_noise_ut: float = 0.3
    att: bool = True
    att_tilt_sd_deg: float = 0.5  # Gauss-Markov errors of the onboard roll and pitch
    att_tilt_tau_s: float = 30.0
    att_yaw_sd_deg: float = 3.0  # Gauss-Markov error of the onboard yaw (slowly wandering)
    att_yaw_tau_s: float = 600.0
    # --- camera triggers (sinsnav.sim.camera): CAM records every camera_interval_s
    # on the survey legs (0 = none), the camera at camera_lever_arm_m (body FRD, from the IMU)
    # turned by camera_mount_rpy_deg (Z-Y-X, camera frame against body: x image top,
    # y image right, z optical axis; (0, 0, 0) = nadir, image top to the nose)
    camera_interval_s: float = 0.0
    camera_lever_arm_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    camera_mount_rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)

    # --- derived quantities
    @property
    def temp_drift_rms_deg_h(self) -> float:
        """RMS over the axes of the full temperature-driven drift, |k| dT, deg/h."""
        k = np.asarray(self.temp_coef_deg_h_c, dtype=float)
        return float(np.sqrt(np.mean(k * k)) * abs(self.temp_rise_c))

    @property
    def independent_drift_sd_deg_h(self) -> float:
        """sd of the independent drift per axis (Gauss-Markov and turn-on), deg/h."""
        return float(math.hypot(self.gyro_bias_sd_deg_h, self.gyro_turn_on_sd_deg_h))

    @property
    def effective_temp_ratio(self) -> float:
        """temperature-driven : independent drift, as defined in the package docstring."""
        ind = self.independent_drift_sd_deg_h
        return math.inf if ind == 0 else self.temp_drift_rms_deg_h / ind


_VEC3 = {
    "temp_coef_deg_h_c",
    "gnss_pos_sd_m",
    "gnss_corr_sd_m",
    "lever_arm_m",
    "camera_lever_arm_m",
    "camera_mount_rpy_deg",
}
_VEC2 = {"ground_tilt_deg", "end_tilt_deg"}
_POSITIVE = {
    "duration_s",
    "imu_rate_hz",
    "gnss_rate_hz",
    "att_rate_hz",
    "mag_rate_hz",
    "gyro_bias_tau_s",
    "accel_bias_tau_s",
    "temp_tau_s",
    "gnss_corr_tau_s",
    "att_tilt_tau_s",
    "att_yaw_tau_s",
    "cruise_speed_mps",
    "altitude_m",
    "mag_field_ut",
}
_NONNEG = {
    "log_start_s",
    *IMU_SD_KEYS,
    "temp_noise_c",
    "gnss_vel_sd_m_s",
    "delay_s",
    "mag_noise_ut",
    "att_tilt_sd_deg",
    "att_yaw_sd_deg",
    "ground_s",
    "gnss_start_s",
    "gnss_pos_sd_m",
    "gnss_corr_sd_m",
    "camera_interval_s",
}


def _check(name: str, value: Any) -> Any:
    fields_ = {f.name: f for f in dataclasses.fields(Scenario)}
    if name not in fields_ or name == "name":
        known = ", ".join(k for k in fields_ if k != "name")
        raise ConfigError(f"unknown scenario parameter {name!r} (known: {known})")

    def num(v: Any) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
            raise ConfigError(f"scenario parameter {name} must be a number, got {v!r}")
        v = float(v)
        if not math.isfinite(v):
            raise ConfigError(f"scenario parameter {name} must be finite, got {v!r}")
        return v

    if name in _VEC3 or name in _VEC2:
        n = 3 if name in _VEC3 else 2
        if not isinstance(value, (list, tuple, np.ndarray)) or len(value) != n:
            raise ConfigError(f"scenario parameter {name} must be {n} numbers, got {value!r}")
        value = tuple(num(v) for v in value)
        vals = list(value)
    elif name == "outages":
        try:
            value = tuple((num(a), num(b)) for a, b in value)
        except (TypeError, ValueError):
            raise ConfigError(
                f"scenario parameter outages must be pairs (start_s, duration_s), got {value!r}"
            ) from None
        if any(b <= 0 for _, b in value):
            raise ConfigError(f"outage durations must be positive, got {value!r}")
        return value
    elif name in ("mag", "att"):
        if not isinstance(value, bool):
            raise ConfigError(f"scenario parameter {name} must be true or false, got {value!r}")
        return value
    elif name in ("trajectory", "description"):
        if not isinstance(value, str):
            raise ConfigError(f"scenario parameter {name} must be a string, got {value!r}")
        if name == "trajectory" and value not in TRAJECTORIES:
            raise ConfigError(f"unknown trajectory {value!r} (known: {', '.join(TRAJECTORIES)})")
        return value
    elif name in ("track_seed", "gps_week"):
        if value is None and name == "track_seed":
            return None
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise ConfigError(
                f"scenario parameter {name} must be a non-negative integer, got {value!r}"
            )
        return int(value)
    elif name == "temp_ratio":
        if value is None:
            return None
        value = num(value)
        if value <= 0:
            raise ConfigError(f"temp_ratio must be positive, got {value!r}")
        return value
    else:
        value = num(value)
        vals = [value]
    for v in vals:
        if name in _POSITIVE and v <= 0:
            raise ConfigError(f"scenario parameter {name} must be positive, got {value!r}")
        if name in _NONNEG and v < 0:
            raise ConfigError(f"scenario parameter {name} must not be negative, got {value!r}")
    return value


def resolve_scenario(
    scenario: str | Scenario, duration_s: float | None = None, **overrides: Any
) -> Scenario:
    """The scenario with overrides applied and checked; the temperature ratio applied.

    ``temp_ratio`` (if set, by the scenario or an override) rescales the gyro's independent
    drift (Gauss-Markov sd and turn-on sd by one factor) so that
    ``temp_drift_rms_deg_h / independent_drift_sd_deg_h`` equals it, keeping the
    temperature-driven drift (a property of the gyro and of the warm-up) unchanged.
    """
    if isinstance(scenario, str):
        if scenario not in SCENARIOS:
            raise ConfigError(f"unknown scenario {scenario!r} (known: {', '.join(SCENARIOS)})")
        sc = SCENARIOS[scenario]
    elif isinstance(scenario, Scenario):
        sc = scenario
    else:
        raise ConfigError(f"scenario must be a name or a Scenario, got {scenario!r}")
    if duration_s is not None:
        overrides["duration_s"] = duration_s
    checked = {k: _check(k, v) for k, v in overrides.items()}
    sc = dataclasses.replace(sc, **checked)
    for k in ("duration_s",):
        _check(k, getattr(sc, k))
    # integer-microsecond IMU interval, integer-millisecond GNSS interval
    dt_us = 1e6 / sc.imu_rate_hz
    if abs(dt_us - round(dt_us)) > 1e-9:
        raise ConfigError(
            f"imu_rate_hz {sc.imu_rate_hz:g} does not give a whole number of "
            f"microseconds per sample"
        )
    dt_ms = 1e3 / sc.gnss_rate_hz
    if abs(dt_ms - round(dt_ms)) > 1e-9:
        raise ConfigError(
            f"gnss_rate_hz {sc.gnss_rate_hz:g} does not give a whole number of milliseconds per fix"
        )
    if abs(sc.delay_s * 1e3 - round(sc.delay_s * 1e3)) > 1e-9:
        raise ConfigError(
            f"delay_s {sc.delay_s:g} must be a whole number of milliseconds (GPS1_DELAY_MS)"
        )
    if sc.delay_s > 0.25:
        raise ConfigError(f"delay_s {sc.delay_s:g} exceeds ArduPilot's 250 ms limit")
    if sc.temp_ratio is not None:
        ind = sc.independent_drift_sd_deg_h
        temp = sc.temp_drift_rms_deg_h
        if ind == 0 or temp == 0:
            raise ConfigError(
                "temp_ratio needs non-zero temperature coefficients, temperature "
                "rise and independent gyro drift"
            )
        f = temp / sc.temp_ratio / ind
        sc = dataclasses.replace(
            sc,
            gyro_bias_sd_deg_h=sc.gyro_bias_sd_deg_h * f,
            gyro_turn_on_sd_deg_h=sc.gyro_turn_on_sd_deg_h * f,
        )
    return sc


# --- flight patterns ----------------------------------------------------------------------

_END_GROUND_S = 20.0  # patterns of loops keep at least this long on the ground at the end
_MIN_END_GROUND_S = 10.0  # any pattern: at least this long
_LIFT_S = 4.0  # lift-off to 0.5 m, levelling off the ground tilt
_CLIMB_V = 3.0  # peak vertical speed, m/s
_GOTO_V = 8.0  # peak speed of rest-to-rest moves, m/s


def _landing_time(p: np.ndarray, sc: Scenario) -> float:
    """Time from rest at grid point ``p`` to the end of touchdown."""
    probe = Planner(0.0, 0.0)
    probe.p = np.asarray(p, dtype=float)
    home = np.array([0.0, 0.0, -sc.altitude_m])
    t = probe.goto_duration(home, _GOTO_V) if np.linalg.norm(probe.p - home) > 0.01 else 0.0
    probe.p = home
    return t + probe.goto_duration([0.0, 0.0, -0.5], _CLIMB_V, 8.0) + _LIFT_S


def _take_off(pl: Planner, sc: Scenario, hover_s: float = 5.0) -> None:
    pl.hold(sc.ground_s, kind="ground")
    pl.goto([0.0, 0.0, -0.5], 0.5, kind="liftoff", min_duration=_LIFT_S, off_deg=(0.0, 0.0))
    pl.goto(
        [0.0, 0.0, -sc.altitude_m], _CLIMB_V, kind="climb", min_duration=8.0, yaw_deg=sc.course_deg
    )
    pl.hold(hover_s, kind="hover")


def _land_and_wait(pl: Planner, sc: Scenario, t_end: float) -> None:
    """From rest anywhere: back above home, descend, touch down, ground until t_end."""
    home = np.array([0.0, 0.0, -sc.altitude_m])
    if np.linalg.norm(pl.p - home) > 0.01:
        pl.goto(home, _GOTO_V, kind="goto")
    pl.goto([0.0, 0.0, -0.5], _CLIMB_V, kind="descent", min_duration=8.0)
    pl.goto([0.0, 0.0, 0.0], 0.5, kind="touchdown", min_duration=_LIFT_S, off_deg=sc.end_tilt_deg)
    rest = t_end - pl.t
    if rest < _MIN_END_GROUND_S:
        need = pl.t + _MIN_END_GROUND_S - sc.log_start_s
        raise ConfigError(
            f"duration {sc.duration_s:g} s is too short for the "
            f"{sc.trajectory!r} pattern of scenario {sc.name!r} with ground_s "
            f"{sc.ground_s:g} and altitude_m {sc.altitude_m:g} (needs at least "
            f"{math.ceil(need)} s)"
        )
    pl.hold(rest, kind="ground")


class _Budget:
    """Adds manoeuvres while they leave time to stop, return, land and wait at the end."""

    MARGIN_S = 10.0  # the stop moves the vehicle a little: the return takes a little longer

    def __init__(self, pl: Planner, sc: Scenario, t_end: float) -> None:
        self.pl, self.sc, self.t_end = pl, sc, t_end

    def fits(self, duration: float, end_p=None, moving: bool = True) -> bool:
        p = self.pl.p if end_p is None else end_p
        need = (8.0 if moving else 0.0) + _landing_time(p, self.sc) + _END_GROUND_S
        return self.pl.t + duration + need + self.MARGIN_S <= self.t_end

    def stop(self, duration: float = 8.0) -> None:
        pl = self.pl
        if pl.speed > 1e-9:
            pl.change_velocity(duration, math.degrees(pl.course), 0.0, yaw="keep", kind="accel")


def _loop(
    pl: Planner, course: float, next_course: float, v: float, turn: float, legs: np.ndarray
) -> None:
    """One racetrack loop of the mission pattern, ending at rest at its start point.

    Out along ``course``, turn, across, slow down, turn back, speed up, back until about level
    with the start, slow down, sideways (course changes, yaw kept), stop, hover, return to the
    start turning to ``next_course``. legs : (4,) durations of the out leg, the cross leg, the
    sideways leg and the hover, s.
    """
    start = pl.p.copy()
    c = course
    u = np.array([math.cos(math.radians(c)), math.sin(math.radians(c)), 0.0])
    pl.change_velocity(10.0, c, v, kind="accel")
    pl.cruise(legs[0])
    pl.change_velocity(12.0, c + turn, v, kind="turn")
    pl.cruise(legs[1])
    pl.change_velocity(6.0, c + turn, 0.6 * v, kind="accel")
    pl.change_velocity(10.0, c + 2 * turn, 0.6 * v, kind="turn")
    pl.change_velocity(6.0, c + 2 * turn, v, kind="accel")
    # the slow-down and the sideways move still carry the vehicle about 5.4 v back
    along = float(np.dot(pl.p - start, u)) - 5.4 * v
    pl.cruise(max(along / v, 2.0))
    pl.change_velocity(6.0, c + 2 * turn, 0.6 * v, kind="accel")
    pl.change_velocity(8.0, c + 3 * turn, 0.6 * v, yaw="keep", kind="sideways")
    pl.cruise(legs[2])
    pl.change_velocity(8.0, c + 3 * turn, 0.0, yaw="keep", kind="accel")
    pl.hold(legs[3], kind="hover")
    pl.goto(start, _GOTO_V, kind="goto", yaw_deg=next_course)
    pl.hold(10.0, kind="hover")


def _mission(pl: Planner, sc: Scenario, t_end: float, rng: np.random.Generator | None) -> None:
    """Loops until the time is spent; the last loop is shortened to fit (its legs scaled),
    and what a shortened loop cannot fill is hovered."""
    _take_off(pl, sc)
    v = sc.cruise_speed_mps
    course = sc.course_deg
    nominal = np.array([60.0, 10.0, 20.0, 40.0])
    while True:
        if rng is None:
            legs, turn, step = nominal, 90.0, 70.0
        else:
            legs = nominal * rng.uniform(0.7, 1.3, size=4)
            turn = float(rng.choice([-90.0, 90.0]))
            step = float(rng.uniform(40.0, 140.0))
        flown = False
        for scale in (1.0, 0.8, 0.6, 0.45, 0.3, 0.2):
            trial = copy.deepcopy(pl)
            _loop(trial, course, course + step, v, turn, legs * scale)
            if trial.t + _landing_time(trial.p, sc) + _END_GROUND_S <= t_end:
                _loop(pl, course, course + step, v, turn, legs * scale)
                flown = True
                break
        if not flown:
            # no loop fits: the short pattern's moves if they do, then hover what is left
            for scale in (1.0, 0.5):
                trial = copy.deepcopy(pl)
                _short_moves(trial, 0.6 * v, course, turn, scale)
                if trial.t + _landing_time(trial.p, sc) + _END_GROUND_S <= t_end:
                    _short_moves(pl, 0.6 * v, course, turn, scale)
                    break
            spare = t_end - pl.t - _landing_time(pl.p, sc) - _END_GROUND_S
            if spare > 5.0:
                pl.hold(spare, kind="hover")
            break
        course += step
    _land_and_wait(pl, sc, t_end)


def _short_moves(pl: Planner, v: float, course: float, turn: float, scale: float = 1.0) -> None:
    """The short pattern's manoeuvres from a hover: accelerate, leg, two turns, sideways
    move, stop; ends at rest (not at its start)."""
    c = course
    pl.change_velocity(6.0, c, v, kind="accel")
    pl.cruise(8.0 * scale)
    pl.change_velocity(8.0, c + turn, v, kind="turn")
    pl.cruise(4.0 * scale)
    pl.change_velocity(8.0, c + 2 * turn, v, kind="turn")
    pl.change_velocity(6.0, c + 3 * turn, v, yaw="keep", kind="sideways")
    pl.cruise(6.0 * scale)
    pl.change_velocity(6.0, c + 3 * turn, 0.0, yaw="keep", kind="accel")


def _short(pl: Planner, sc: Scenario, t_end: float, rng: np.random.Generator | None) -> None:
    _take_off(pl, sc, hover_s=3.0)
    turn = 90.0 if rng is None else float(rng.choice([-90.0, 90.0]))
    _short_moves(pl, sc.cruise_speed_mps, sc.course_deg, turn)
    _land_and_wait(pl, sc, t_end)


def _survey(pl: Planner, sc: Scenario, t_end: float, rng: np.random.Generator | None) -> None:
    _take_off(pl, sc)
    b = _Budget(pl, sc, t_end)
    v = sc.cruise_speed_mps
    line_m = 400.0 if rng is None else float(rng.uniform(300.0, 500.0))
    spacing = 50.0
    turn_s = 7.0  # each 90 deg turn shifts v * turn_s / 2 across the lines
    cross_s = max(spacing - v * turn_s, 0.0) / v
    c = sc.course_deg
    side = 90.0 if rng is None else float(rng.choice([-90.0, 90.0]))
    pl.change_velocity(8.0, c, v, kind="accel")
    heading = c
    while True:
        dur = line_m / v
        if not b.fits(dur + 2 * turn_s + cross_s, pl.p + pl.v * dur):
            # a shorter last line, if a useful one fits (the return is then shorter too)
            for frac in (0.75, 0.5, 0.3):
                if b.fits(frac * dur, pl.p + pl.v * frac * dur):
                    pl.cruise(frac * dur, kind="line")
                    break
            break
        pl.cruise(dur, kind="line")
        pl.change_velocity(turn_s, heading + side, v, kind="turn")
        if cross_s > 0:
            pl.cruise(cross_s)
        heading += 2 * side
        pl.change_velocity(turn_s, heading, v, kind="turn")
        side = -side
    b.stop(8.0)
    _land_and_wait(pl, sc, t_end)


TRAJECTORIES = {"mission": _mission, "short": _short, "survey": _survey}


def build_trajectory(sc: Scenario) -> Trajectory:
    """The scenario's analytic trajectory, from the first IMU sample to the end."""
    t0 = sc.log_start_s
    t_end = t0 + sc.duration_s
    rng = None if sc.track_seed is None else np.random.default_rng([sc.track_seed, 7919])
    pl = Planner(t0, sc.start_yaw_deg, sc.ground_tilt_deg)
    TRAJECTORIES[sc.trajectory](pl, sc, t_end, rng)
    h0 = sc.alt0_m + sc.undulation_m
    return pl.build(sc.lat0_deg, sc.lon0_deg, h0)


# --- the scenarios ------------------------------------------------------------------------

_PAPER = Scenario(
    name="paper",
    description="The paper's conditions: 1 Hz GNSS with 6/5/10 m white noise, 200 Hz "
    "tactical IMU, gyro drift 1 deg/h GM + 0.5 deg/h turn-on, temperature "
    "coefficients ~0.05 deg/h/degC over a 20 degC warm-up; 25 min.",
)

_MEMS_SENSORS: dict[str, Any] = {
    "imu_rate_hz": 400.0,
    "gnss_rate_hz": 5.0,
    **PRESETS["mems"]["imu"],  # the sensor model the estimator is told
    "gnss_pos_sd_m": tuple(PRESETS["mems"]["gnss"]["pos_sd_m"]),
    "gnss_vel_sd_m_s": PRESETS["mems"]["gnss"]["vel_sd_m_s"],
    "temp_start_c": 20.0,
    "temp_rise_c": 15.0,
    "temp_tau_s": 400.0,
    "temp_coef_deg_h_c": (0.4, -0.5, 0.6),
    "lever_arm_m": (0.10, 0.02, -0.15),
    "delay_s": 0.12,
}

_MEMS = Scenario(
    name="mems",
    duration_s=900.0,
    **_MEMS_SENSORS,
    outages=((500.0, 20.0),),
    description="Consumer MEMS IMU at 400 Hz (PRESETS['mems']), 5 Hz GNSS of 1.5 m, "
    "antenna lever arm, 120 ms delay, one 20 s GNSS outage; 15 min.",
)

SCENARIOS: dict[str, Scenario] = {
    "paper": _PAPER,
    "paper-temp": dataclasses.replace(
        _PAPER,
        name="paper-temp",
        temp_ratio=10.0,
        description="The paper's conditions with the temperature-driven gyro drift ten times "
        "the independent drift (temp_ratio = 10: GM and turn-on sds scaled down).",
    ),
    "mems": _MEMS,
    "gnss-correlated": dataclasses.replace(
        _MEMS,
        name="gnss-correlated",
        outages=(),
        gnss_pos_sd_m=(0.5, 0.5, 1.0),
        gnss_corr_sd_m=(1.4, 1.4, 2.8),
        gnss_corr_tau_s=120.0,
        description="The mems scenario with time-correlated GNSS position errors: white "
        "0.5/0.5/1.0 m plus first-order GM 1.4/1.4/2.8 m, tau 120 s; no outage.",
    ),
    "short": Scenario(
        name="short",
        duration_s=180.0,
        trajectory="short",
        cruise_speed_mps=6.0,
        altitude_m=15.0,
        **{**_MEMS_SENSORS, "imu_rate_hz": 200.0},
        description="3 minutes: 60 s on the ground, one leg with a turn and a sideways move, "
        "hover, landing; MEMS IMU at 200 Hz, 5 Hz GNSS.",
    ),
    "bench-1h": dataclasses.replace(
        _MEMS,
        name="bench-1h",
        duration_s=3600.0,
        outages=((1800.0, 30.0),),
        description="One hour of the mission pattern, 400 Hz MEMS IMU, 5 Hz GNSS, one 30 s "
        "outage: the benchmark.",
    ),
    "survey": dataclasses.replace(
        _MEMS,
        name="survey",
        trajectory="survey",
        duration_s=1200.0,
        outages=(),
        cruise_speed_mps=6.0,
        altitude_m=60.0,
        course_deg=0.0,
        description="Lawnmower survey: 400 m lines 50 m apart at 6 m/s, U-turns; MEMS IMU "
        "400 Hz, 5 Hz GNSS; 20 min.",
    ),
}
