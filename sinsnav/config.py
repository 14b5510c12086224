"""The sensor-model configuration: one TOML schema, written by ``simulate`` and read by ``process``.

Schema (every key optional)::

    [imu]
    gyro_arw_deg_rt_h = 0.05       # angle random walk, deg/sqrt(h)
    gyro_bias_sd_deg_h = 1.0       # Gauss-Markov stationary sd, deg/h
    gyro_bias_tau_s = 3600.0
    gyro_turn_on_sd_deg_h = 0.5    # random constant at switch-on
    accel_vrw_m_s_rt_h = 0.03      # velocity random walk, m/s/sqrt(h)
    accel_bias_sd_mg = 0.3
    accel_bias_tau_s = 600.0
    accel_turn_on_sd_mg = 0.5
    [gnss]
    pos_sd_m = [6.0, 5.0, 10.0]    # north, east, down; used where the log has no accuracy fields
    vel_sd_m_s = 0.05
    lever_arm_m = [0.0, 0.0, 0.0]  # IMU to antenna, body FRD; overrides the log's parameters
    delay_s = 0.0                  # overrides the log's parameters
    [camera]
    lever_arm_m = [0.0, 0.0, 0.0]  # IMU to camera, body FRD
    mount_rpy_deg = [0.0, 0.0, 0.0]  # camera mounting rotation (roll, pitch, yaw) from body
    [mag]
    use = true                     # magnetometer heading aiding where the log has one
    heading_sd_deg = 5.0           # its heading error (declination, soft iron, currents), deg

``[imu] mount_rpy_deg`` (no default): the IMU-to-vehicle rotation (Z-Y-X roll, pitch, yaw,
deg) of a ground vehicle's constraints; without it the log's, else estimated from the motion.

Unknown keys are an error, except inside a ``[truth]`` table (the simulator's true error
sources), which ``process`` ignores.

Precedence for each key: a command-line option; else the config file; else, for the lever arm
and the delay, the log's parameters; else the named preset (``--preset``); else the defaults
(:data:`DEFAULTS`, the ``paper`` preset's IMU with a consumer receiver's GNSS).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .errors import ConfigError

if TYPE_CHECKING:
    from .types import LogStream

SCHEMA: dict[str, dict[str, str]] = {
    "imu": {
        "gyro_arw_deg_rt_h": "float",
        "gyro_bias_sd_deg_h": "float",
        "gyro_bias_tau_s": "float",
        "gyro_turn_on_sd_deg_h": "float",
        "accel_vrw_m_s_rt_h": "float",
        "accel_bias_sd_mg": "float",
        "accel_bias_tau_s": "float",
        "accel_turn_on_sd_mg": "float",
        "mount_rpy_deg": "vec3",
    },
    "gnss": {
        "pos_sd_m": "vec3",
        "vel_sd_m_s": "float",
        "lever_arm_m": "vec3",
        "delay_s": "float",
    },
    "camera": {
        "lever_arm_m": "vec3",
        "mount_rpy_deg": "vec3",
    },
    "mag": {
        "use": "bool",
        "heading_sd_deg": "float",
    },
}

# Values that must be strictly positive (standard deviations may be zero, times may not).
_POSITIVE = {"gyro_bias_tau_s", "accel_bias_tau_s"}
#: The [imu] noise and bias standard deviations (the simulator's scenarios take them by the
#: same names).
IMU_SD_KEYS = (
    "gyro_arw_deg_rt_h",
    "gyro_bias_sd_deg_h",
    "gyro_turn_on_sd_deg_h",
    "accel_vrw_m_s_rt_h",
    "accel_bias_sd_mg",
    "accel_turn_on_sd_mg",
)
_NONNEGATIVE = {*IMU_SD_KEYS, "vel_sd_m_s", "delay_s", "pos_sd_m", "heading_sd_deg"}

PRESETS: dict[str, dict[str, dict[str, Any]]] = {
    # The paper's simulated conditions (tactical-grade gyros, 1 Hz GNSS of 5-10 m).
    "paper": {
        "imu": {
            "gyro_arw_deg_rt_h": 0.05,
            "gyro_bias_sd_deg_h": 1.0,
            "gyro_bias_tau_s": 3600.0,
            "gyro_turn_on_sd_deg_h": 0.5,
            "accel_vrw_m_s_rt_h": 0.03,
            "accel_bias_sd_mg": 0.3,
            "accel_bias_tau_s": 600.0,
            "accel_turn_on_sd_mg": 0.5,
        },
        "gnss": {"pos_sd_m": [6.0, 5.0, 10.0], "vel_sd_m_s": 0.05},
    },
    # Consumer MEMS IMU of a hobby or survey drone (ICM-42688 / BMI088 class), u-blox M8/M9.
    "mems": {
        "imu": {
            "gyro_arw_deg_rt_h": 0.3,
            "gyro_bias_sd_deg_h": 20.0,
            "gyro_bias_tau_s": 300.0,
            "gyro_turn_on_sd_deg_h": 50.0,
            "accel_vrw_m_s_rt_h": 0.1,
            "accel_bias_sd_mg": 2.0,
            "accel_bias_tau_s": 300.0,
            "accel_turn_on_sd_mg": 20.0,
        },
        "gnss": {"pos_sd_m": [1.5, 1.5, 3.0], "vel_sd_m_s": 0.1},
    },
    # What a flight controller's MEMS IMU logged at 25-50 Hz needs: vibration and the filtering
    # of the logged values make the effective noise far larger than the datasheet's.
    "autopilot": {
        # Residual gyro offsets of up to ~0.3 deg/s and accelerometer offsets of tens of mg
        # are seen in real ArduPilot logs (e.g. the erle PXF logs); vibration and the logged
        # values' filtering make the effective white noise far above a datasheet's.
        "imu": {
            "gyro_arw_deg_rt_h": 6.0,
            "gyro_bias_sd_deg_h": 300.0,
            "gyro_bias_tau_s": 300.0,
            "gyro_turn_on_sd_deg_h": 1000.0,
            "accel_vrw_m_s_rt_h": 1.5,
            "accel_bias_sd_mg": 20.0,
            "accel_bias_tau_s": 300.0,
            "accel_turn_on_sd_mg": 50.0,
        },
        "gnss": {"pos_sd_m": [2.0, 2.0, 4.0], "vel_sd_m_s": 0.2},
    },
}

DEFAULTS: dict[str, dict[str, Any]] = {
    "imu": dict(PRESETS["autopilot"]["imu"]),
    "gnss": {
        "pos_sd_m": [2.0, 2.0, 4.0],
        "vel_sd_m_s": 0.2,
        "lever_arm_m": [0.0, 0.0, 0.0],
        "delay_s": 0.0,
    },
    "camera": {"lever_arm_m": [0.0, 0.0, 0.0], "mount_rpy_deg": [0.0, 0.0, 0.0]},
    # a calibrated small-drone compass is good to a few degrees (motor currents, soft iron)
    "mag": {"use": True, "heading_sd_deg": 5.0},
}


@dataclass(frozen=True)
class ImuModel:
    gyro_arw_deg_rt_h: float
    gyro_bias_sd_deg_h: float
    gyro_bias_tau_s: float
    gyro_turn_on_sd_deg_h: float
    accel_vrw_m_s_rt_h: float
    accel_bias_sd_mg: float
    accel_bias_tau_s: float
    accel_turn_on_sd_mg: float

    # SI views used by the estimator
    @property
    def gyro_psd(self) -> float:
        """Gyro white-noise PSD, rad^2/s."""
        return (math.radians(self.gyro_arw_deg_rt_h) / 60.0) ** 2

    @property
    def accel_psd(self) -> float:
        """Accelerometer white-noise PSD, (m/s^2)^2/Hz = m^2/s^3."""
        return (self.accel_vrw_m_s_rt_h / 60.0) ** 2

    @property
    def gyro_bias_sd(self) -> float:
        return math.radians(self.gyro_bias_sd_deg_h) / 3600.0

    @property
    def gyro_turn_on_sd(self) -> float:
        return math.radians(self.gyro_turn_on_sd_deg_h) / 3600.0

    @property
    def accel_bias_sd(self) -> float:
        return self.accel_bias_sd_mg * 1e-3 * 9.80665

    # The filter's one Gauss-Markov state per bias carries both the turn-on constant and the
    # Gauss-Markov part: same driving noise (2 sd^2 / tau), stationary variance sd^2 + turn-on^2,
    # so the correlation time becomes tau (1 + turn-on^2 / sd^2). With the plain tau the model
    # would have the turn-on bias decay, and the smoother would "un-decay" it backwards,
    # over-estimating the bias (and so the tilt) at the start of a flight.
    @staticmethod
    def _tau_eff(tau: float, sd: float, turn_on: float) -> float:
        if sd <= 0.0:
            return 1e12 if turn_on > 0.0 else tau  # a random constant
        return tau * (1.0 + (turn_on / sd) ** 2)

    @property
    def accel_bias_tau_eff_s(self) -> float:
        return self._tau_eff(self.accel_bias_tau_s, self.accel_bias_sd, self.accel_turn_on_sd)

    @property
    def gyro_bias_tau_eff_s(self) -> float:
        return self._tau_eff(self.gyro_bias_tau_s, self.gyro_bias_sd, self.gyro_turn_on_sd)

    @property
    def accel_turn_on_sd(self) -> float:
        return self.accel_turn_on_sd_mg * 1e-3 * 9.80665


@dataclass(frozen=True)
class GnssModel:
    pos_sd_m: tuple[float, float, float]
    vel_sd_m_s: float
    lever_arm_m: tuple[float, float, float]
    delay_s: float


@dataclass(frozen=True)
class CameraModel:
    lever_arm_m: tuple[float, float, float]
    mount_rpy_deg: tuple[float, float, float]


@dataclass(frozen=True)
class MagModel:
    use: bool = True
    heading_sd_deg: float = 5.0


@dataclass(frozen=True)
class SensorConfig:
    """The resolved configuration, and where each value came from; ``learned``: what the log's
    data said (raw figures), whether or not used."""

    imu: ImuModel
    gnss: GnssModel
    camera: CameraModel
    sources: dict[str, str] = field(default_factory=dict)
    learned: dict[str, Any] = field(default_factory=dict)
    mag: MagModel = field(default_factory=MagModel)
    # IMU to vehicle rotation (Z-Y-X roll, pitch, yaw, deg) for ground-vehicle constraints;
    # None: the log's, else estimated from the motion
    imu_mount_rpy_deg: tuple[float, float, float] | None = None

    def to_dict(self) -> dict[str, dict[str, Any]]:
        out = {"imu": asdict(self.imu), "gnss": asdict(self.gnss), "camera": asdict(self.camera)}
        out["mag"] = asdict(self.mag)
        if self.imu_mount_rpy_deg is not None:
            out["imu"]["mount_rpy_deg"] = list(self.imu_mount_rpy_deg)
        for sec in ("gnss", "camera"):
            for k, v in out[sec].items():
                if isinstance(v, tuple):
                    out[sec][k] = list(v)
        return out

    def hash(self) -> str:
        """sha256 of the canonical JSON of the values (sources excluded)."""
        blob = json.dumps(self.to_dict(), sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()


def _check_value(path: str | None, section: str, key: str, value: Any) -> Any:
    kind = SCHEMA[section][key]
    where = f"[{section}] {key}"
    if kind == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"{where} must be true or false, got {value!r}", path)
        return value
    if kind == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where} must be a number, got {value!r}", path)
        value = float(value)
        vals = [value]
    else:
        if (
            not isinstance(value, (list, tuple))
            or len(value) != 3
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value)
        ):
            raise ConfigError(f"{where} must be a list of three numbers, got {value!r}", path)
        value = [float(v) for v in value]
        vals = value
    for v in vals:
        if not math.isfinite(v):
            raise ConfigError(f"{where} must be finite, got {value!r}", path)
        if key in _POSITIVE and v <= 0:
            raise ConfigError(f"{where} must be positive, got {value!r}", path)
        if key in _NONNEGATIVE and v < 0:
            raise ConfigError(f"{where} must not be negative, got {value!r}", path)
    return value


def validate(data: dict[str, Any], path: str | None = None) -> dict[str, dict[str, Any]]:
    """Check a parsed config against the schema; return it without the ``[truth]`` table."""
    out: dict[str, dict[str, Any]] = {}
    for section, table in data.items():
        if section == "truth":
            continue
        if section not in SCHEMA:
            known = ", ".join(f"[{s}]" for s in [*SCHEMA, "truth"])
            raise ConfigError(f"unknown table [{section}] (known: {known})", path)
        if not isinstance(table, dict):
            raise ConfigError(f"[{section}] must be a table", path)
        out[section] = {}
        for key, value in table.items():
            if key not in SCHEMA[section]:
                known = ", ".join(SCHEMA[section])
                raise ConfigError(f"unknown key [{section}] {key} (known: {known})", path)
            out[section][key] = _check_value(path, section, key, value)
    return out


def load_toml(path: str | Path) -> dict[str, dict[str, Any]]:
    """Read and validate a config file."""
    from .files import read_regular
    from .limits import MAX_TEXT_FILE_BYTES

    p = Path(path)
    try:
        # a regular file of bounded size: not a FIFO (blocks), not /dev/zero (never ends)
        text = read_regular(p, MAX_TEXT_FILE_BYTES, ConfigError, "config file").decode("utf-8")
    except UnicodeDecodeError as err:
        raise ConfigError(f"cannot read config file: {err}", p) from err
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"not valid TOML: {err}", p) from err
    return validate(data, str(p))


def dump_toml(config: dict[str, dict[str, Any]], truth: dict[str, Any] | None = None) -> str:
    """TOML text of a config (and an optional ``[truth]`` table)."""
    import tomli_w

    doc: dict[str, Any] = {k: v for k, v in config.items() if v}
    if truth:
        doc["truth"] = truth
    return tomli_w.dumps(doc)


def resolve(
    file_config: dict[str, dict[str, Any]] | None = None,
    log_params: dict[str, Any] | None = None,
    preset: str | None = None,
    overrides: dict[str, dict[str, Any]] | None = None,
    learned: dict[str, dict[str, Any]] | None = None,
) -> SensorConfig:
    """Resolve every key by the precedence in the module docstring.

    log_params : the values the log's parameters give, in schema form, e.g.
        ``{"gnss": {"lever_arm_m": [...], "delay_s": 0.2}}`` (readers' job to translate).
    learned : values learned from the log's data (:mod:`sinsnav.analysis.
        sensor_model`), in schema form; below the log's parameters, above the preset
        (source ``learned``).
    """
    if preset is not None and preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r} (known: {', '.join(PRESETS)})")
    layers: list[tuple[str, dict[str, dict[str, Any]]]] = [
        ("option", overrides or {}),
        ("config", file_config or {}),
        ("log", log_params or {}),
        ("learned", learned or {}),
    ]
    if preset is not None:
        layers.append((f"preset:{preset}", PRESETS[preset]))
    layers.append(("default", DEFAULTS))
    resolved: dict[str, dict[str, Any]] = {}
    sources: dict[str, str] = {}
    for section, keys in SCHEMA.items():
        resolved[section] = {}
        for key in keys:
            for name, layer in layers:
                if key in layer.get(section, {}):
                    resolved[section][key] = _check_value(None, section, key, layer[section][key])
                    sources[f"{section}.{key}"] = name
                    break
    g = resolved["gnss"]
    c = resolved["camera"]
    mount = resolved["imu"].pop("mount_rpy_deg", None)
    return SensorConfig(
        imu=ImuModel(**resolved["imu"]),
        gnss=GnssModel(
            tuple(g["pos_sd_m"]), g["vel_sd_m_s"], tuple(g["lever_arm_m"]), g["delay_s"]
        ),
        camera=CameraModel(tuple(c["lever_arm_m"]), tuple(c["mount_rpy_deg"])),
        sources=sources,
        mag=MagModel(**resolved["mag"]),
        imu_mount_rpy_deg=None if mount is None else (mount[0], mount[1], mount[2]),
    )


def resolve_config(
    stream: LogStream,
    config_file: str | Path | None,
    preset: str | None,
    overrides: dict | None = None,
    learned: dict | None = None,
) -> SensorConfig:
    """The configuration of a log: :func:`resolve` with the config file, the log's own
    parameters (its reader's ``log_config``), the values learned from its data (``learned``:
    :func:`sinsnav.analysis.sensor_model.learn`'s result), the preset and the options."""
    from .readers import REGISTRY

    file_cfg = load_toml(config_file) if config_file else None
    log_cfg: dict = {}
    for spec in REGISTRY:
        if spec.name == stream.format:
            mod = spec.load()
            if hasattr(mod, "log_config"):
                log_cfg = mod.log_config(stream)
    learned = learned or {}
    cfg = resolve(file_cfg, log_cfg, preset, overrides, learned.get("values"))
    return dataclasses.replace(cfg, learned=learned.get("raw", {}))
