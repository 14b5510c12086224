"""The ULog writer's topic layouts, written in ULog's own notation, become the (type, name,
count) fields ulog_bytes takes, and the format message pyulog reads back names them so."""

from __future__ import annotations

import io

import numpy as np
from pyulog import ULog

from sinsnav.writers import ulog as wul


def test_layout_notation_gives_the_fields():
    got = wul._fields("uint64_t timestamp; float[3] gyro_rad; uint8_t fix_type; int8_t result")
    assert got == [
        ("uint64_t", "timestamp", 0),
        ("float", "gyro_rad", 3),
        ("uint8_t", "fix_type", 0),
        ("int8_t", "result", 0),
    ]


def test_sampled_topic_reads_back_in_pyulog():
    t = np.array([1000, 2000, 3000], np.int64)
    q = {f"q[{i}]": np.full(3, 0.5) for i in range(4)}
    topic = wul._sampled_topic("vehicle_attitude", t, "float[4] q", q)
    log = ULog(io.BytesIO(wul.ulog_bytes([topic])))
    (d,) = log.data_list
    assert d.name == "vehicle_attitude"
    # pyulog's fields: (type, array length, name)
    assert log.message_formats["vehicle_attitude"].fields == [
        ("uint64_t", 0, "timestamp"),
        ("uint64_t", 0, "timestamp_sample"),
        ("float", 4, "q"),
    ]
    np.testing.assert_array_equal(d.data["timestamp_sample"], t)
    np.testing.assert_array_equal(d.data["q[3]"], 0.5)
