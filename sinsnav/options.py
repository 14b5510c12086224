"""The options of processing one log: ``sinsnav process``'s per-log options as one typed value
that passes through the stages (:func:`sinsnav.pipeline.process_file`, its configuration and
:func:`sinsnav.outputs.summary.run_options`, which records them in the summary).

A new per-log option is one field here, one ``click.option`` in ``cli/process.py`` (named as
the field) and, where it changes the outputs, a line in ``run_options``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .nav.passes import LEARN_IMU_DEFAULT, PASSES_DEFAULT


@dataclass(frozen=True)
class ProcessOptions:
    """What to do with one log besides its sensor model (``--config`` names that)."""

    config_file: str | Path | None = None  # sensor-model TOML
    preset: str | None = None  # named sensor model for what neither config nor log gives
    imu_instance: int | None = None  # the IMU by the log's numbering (None: the best scored)
    rate_hz: float | None = None  # output rate (None: min(50, IMU rate))
    formats: tuple[str, ...] = ("csv",)  # "csv" and/or "mcap"
    imu_topic: str | None = None  # ROS bags: the sensor_msgs/Imu topic (None: most messages)
    gnss_topic: str | None = None  # ROS bags: the NavSatFix topic (None: most messages)
    nn_model: str | Path | None = None  # a network model file or built-in name (--nn)
    images: str | Path | None = None  # the flight's photos, named in the camera exports
    match: str = "order"  # how photos pair with triggers: "order" or "exif"
    passes: int = PASSES_DEFAULT  # forward filter and smoother this many times
    reader: str = "sinsnav"  # the DataFlash decoder: "sinsnav" or "pymavlink"
    vehicle: str = "auto"  # "auto", "air" or "ground"
    # the IMU noise learned from the GNSS innovations where the config does not set it
    # (sinsnav.nav.imu_noise)
    learn_imu: bool = LEARN_IMU_DEFAULT

    def read_options(self) -> dict[str, str]:
        """The keyword arguments of :func:`sinsnav.readers.read_log` besides ``reader``: the
        ROS topics given."""
        topics = (("imu_topic", self.imu_topic), ("gnss_topic", self.gnss_topic))
        return {k: v for k, v in topics if v}

    @property
    def nn_label(self) -> str | None:
        """The network's name in the summary: its model file or built-in name as given."""
        return None if self.nn_model is None else str(self.nn_model)


# every option at its default (frozen, so one value serves as every function's default)
DEFAULT_OPTIONS = ProcessOptions()
