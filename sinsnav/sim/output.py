"""Writing a simulated flight: ``OUT.bin``, ``OUT.truth.csv`` and ``OUT.toml``, atomically;
``OUT.events.truth.csv`` too when the flight has camera triggers (:mod:`.camera`)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from ..config import dump_toml
from ..errors import ConfigError, SinsnavError
from ..writers import dataflash as df
from .flight import SimResult
from .sensors import DEG_H

#: Columns of the truth CSV, in order (see the package docstring for their meaning).
TRUTH_COLUMNS: tuple[str, ...] = (
    "time_s",
    "lat_deg",
    "lon_deg",
    "alt_m",
    "vn_mps",
    "ve_mps",
    "vd_mps",
    "roll_deg",
    "pitch_deg",
    "yaw_deg",
    "temp_c",
    "accel_bias_x_mps2",
    "accel_bias_y_mps2",
    "accel_bias_z_mps2",
    "gyro_drift_x_deg_h",
    "gyro_drift_y_deg_h",
    "gyro_drift_z_deg_h",
    "gyro_drift_temp_x_deg_h",
    "gyro_drift_temp_y_deg_h",
    "gyro_drift_temp_z_deg_h",
    "gyro_drift_ind_x_deg_h",
    "gyro_drift_ind_y_deg_h",
    "gyro_drift_ind_z_deg_h",
    "gyro_drift_n_deg_h",
    "gyro_drift_e_deg_h",
    "gyro_drift_d_deg_h",
)
_FORMATS = (
    ["%.6f", "%.10f", "%.10f", "%.4f"]
    + ["%.6f"] * 3
    + ["%.8f"] * 3
    + ["%.5f"]
    + ["%.9e"] * 3
    + ["%.8f"] * 12
)


def output_paths(out_path: str | Path) -> dict[str, Path]:
    """The files of ``OUT.bin``: bin, truth (``OUT.truth.csv``), toml (``OUT.toml``), and
    events_truth (``OUT.events.truth.csv``, written only for flights with camera triggers)."""
    p = Path(out_path)
    stem = p.with_suffix("") if p.suffix.lower() in LOG_SUFFIXES else p
    return {
        "bin": p,
        "truth": Path(f"{stem}.truth.csv"),
        "toml": Path(f"{stem}.toml"),
        "events_truth": Path(f"{stem}.events.truth.csv"),
    }


def check_output(out_path: str | Path) -> None:
    """Fail early (before a long simulation) if the outputs cannot be written there."""
    paths = output_paths(out_path)
    folder = paths["bin"].parent
    if not folder.is_dir():
        raise SinsnavError("cannot write here: the folder does not exist", paths["bin"])
    for p in paths.values():
        if p.is_dir():
            raise SinsnavError("cannot write: a folder has that name", p)
    if not os.access(folder, os.W_OK):
        raise SinsnavError("cannot write here: permission denied", paths["bin"])


def log_bytes(result: SimResult) -> bytes:
    """The DataFlash file's bytes: header records, then the timed ones by time."""
    r = result.records
    header = [*r["FMT"], *r["UNIT"], *r["MULT"], *r["FMTU"], *r["VER"], r["MSG"][0], *r["PARM"]]
    timed = [
        *r["IMU"],
        *r["GPS"],
        *r["GPA"],
        *r.get("MAG", []),
        *r.get("ATT", []),
        *r.get("CAM", []),
        *r["MSG"][1:],
    ]
    return df.serialize(header, timed)


def truth_table(result: SimResult, truth_rate_hz: float = 50.0) -> np.ndarray:
    """The truth CSV's rows, (n, len(TRUTH_COLUMNS)).

    truth_rate_hz : rows per second, the IMU rate divided by a whole number (the nearest);
    0 = every IMU sample.
    """
    tr = result.truth
    rate = result.scenario.imu_rate_hz
    if truth_rate_hz < 0 or not np.isfinite(truth_rate_hz):
        raise ConfigError(f"truth rate must be a non-negative number of Hz, got {truth_rate_hz}")
    step = 1 if truth_rate_hz == 0 else max(1, round(rate / truth_rate_hz))
    ix = np.arange(0, tr.time_us.size, step)
    drift_ned = tr.gyro_drift_ned(ix)
    cols = [
        tr.t[ix],
        tr.lat_deg[ix],
        tr.lon_deg[ix],
        tr.alt_m[ix],
        *tr.vel_ned[ix].T,
        tr.roll_deg[ix],
        tr.pitch_deg[ix],
        tr.yaw_deg[ix],
        tr.temp_c[ix],
        *tr.accel_bias[ix].T,
        *(tr.gyro_drift[ix] / DEG_H).T,
        *(tr.gyro_drift_temp[ix] / DEG_H).T,
        *(tr.gyro_drift_ind[ix] / DEG_H).T,
        *(drift_ned / DEG_H).T,
    ]
    return np.column_stack(cols)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _atomic_write(path: Path, write) -> None:
    """Write through a temporary file in the same folder, then rename over ``path``."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    except OSError as err:
        raise SinsnavError(f"cannot write here: {err.strerror}", path) from err
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; a plain file would not be
        os.replace(tmp, path)
    except OSError as err:
        raise SinsnavError(f"cannot write: {err.strerror}", path) from err
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


#: Formats the simulator writes (``--format``) and their file suffixes; ``db3`` is a ROS 2
#: bag folder (sqlite3 storage) named OUT.
FORMATS = {"bin": ".bin", "ulg": ".ulg", "bag": ".bag", "db3": "", "mcap": ".mcap"}
LOG_SUFFIXES = (".bin", ".ulg", ".bag", ".mcap")


def write_log(result: SimResult, path: Path, fmt: str = "bin") -> None:
    """Write the simulated flight's log in one format: ArduPilot DataFlash (our writer) or,
    through the readers' own writers, PX4 ULog, ROS 1 bag, ROS 2 bag (sqlite3) or MCAP."""
    if fmt == "bin":
        data = log_bytes(result)
        _atomic_write(path, lambda fh: fh.write(data))
        return
    cfg = {"gnss": dict(result.config.get("gnss", {}))}
    if fmt == "ulg":
        from ..writers.ulog import write_ulog

        write_ulog(result.stream, path, cfg)
    elif fmt == "bag":
        from ..writers.ros import write_bag

        write_bag(result.stream, path, cfg)
    elif fmt == "db3":
        from ..writers.ros import write_ros2_bag

        write_ros2_bag(result.stream, path, storage="sqlite3", log_config=cfg)
    elif fmt == "mcap":
        from ..writers.ros import write_mcap_ros2

        write_mcap_ros2(result.stream, path, cfg)
    else:
        raise SinsnavError(f"unknown format {fmt!r} (known: {', '.join(FORMATS)})")


def write_simulation(
    result: SimResult, out_path: str | Path, truth_rate_hz: float = 50.0, fmt: str = "bin"
) -> dict[str, Path]:
    """Write ``OUT.bin``, ``OUT.truth.csv`` (rows at ``truth_rate_hz``, 0 = every IMU sample)
    and ``OUT.toml``, and ``OUT.events.truth.csv`` for a flight with camera triggers (a stale
    one from an earlier run is removed otherwise); each atomically. Returns the paths written
    (keys bin, truth, toml, and events_truth when written)."""
    paths = output_paths(out_path)
    table = truth_table(result, truth_rate_hz)  # checks the rate before anything is written
    write_log(result, paths["bin"], fmt)

    def csv(fh) -> None:
        fh.write((",".join(TRUTH_COLUMNS) + "\n").encode())
        np.savetxt(fh, table, fmt=_FORMATS, delimiter=",")

    _atomic_write(paths["truth"], csv)
    text = (
        "# sinsnav simulated flight: the sensor model a filter should use ([imu], [gnss])\n"
        "# and the true error sources ([truth], ignored by `sinsnav process`).\n"
        + dump_toml(result.config, result.truth_params)
    )
    _atomic_write(paths["toml"], lambda fh: fh.write(text.encode()))
    if result.camera_truth is not None:
        from .camera import events_truth_table

        ev = events_truth_table(result.camera_truth).encode()
        _atomic_write(paths["events_truth"], lambda fh: fh.write(ev))
    else:
        try:
            paths.pop("events_truth").unlink()
        except FileNotFoundError:
            pass
        except OSError as err:
            raise SinsnavError(
                f"cannot remove a stale file: {err.strerror}",
                output_paths(out_path)["events_truth"],
            ) from err
    return paths
