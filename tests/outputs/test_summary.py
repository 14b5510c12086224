"""The summary's own sections: solution speeds beyond what the vehicle can do flagged, the
options recorded only when given."""

from __future__ import annotations

import numpy as np
import pytest

from sinsnav.nav.solution import Solution
from sinsnav.options import ProcessOptions
from sinsnav.outputs.summary import (
    SPEED_MAX_ANY_MPS,
    VEHICLE_SPEED_MAX_MPS,
    run_options,
    speed_check,
    speed_note,
)


def _solution(speed_mps: np.ndarray) -> Solution:
    n = speed_mps.size
    z3 = np.zeros((n, 3))
    vel = np.column_stack([speed_mps * 0.6, speed_mps * 0.8, np.full(n, 3.0)])  # 3 m/s down
    return Solution(
        np.arange(n) / 10.0,
        np.zeros(n),
        np.zeros(n),
        np.zeros(n),
        vel,
        z3,
        z3,
        z3,
        z3,
        z3,
        z3,
        z3,
        z3,
        z3,
        z3,
    )


def test_speeds_beyond_the_vehicle_are_flagged():
    speed = np.full(1000, 8.0)
    speed[100:137] = 45.0  # 3.7 s at 10 rows/s beyond a copter's 30 m/s
    s = speed_check(_solution(speed), "copter", 10.0)
    assert s["limit_mps"] == VEHICLE_SPEED_MAX_MPS["copter"] == 30.0
    assert s["vehicle"] == "copter" and s["over_limit_s"] == pytest.approx(3.7)
    assert s["horizontal_max_mps"] == pytest.approx(45.0)  # horizontal: the 3 m/s down is not
    assert s["horizontal_p95_mps"] == pytest.approx(8.0)
    note = speed_note(s)
    assert note == (
        "the solution moves faster than a copter can (30 m/s) for 3.7 s (up to "
        "45.0 m/s, p95 8.0 m/s): it is not to be trusted there"
    )
    # a plane may; a vehicle of unknown kind is held to the fastest kind's figure
    assert speed_check(_solution(speed), "plane", 10.0)["over_limit_s"] == 0.0
    u = speed_check(_solution(speed), "", 10.0)
    assert u["vehicle"] == "unknown" and u["limit_mps"] == SPEED_MAX_ANY_MPS
    assert speed_note(u) is None
    assert speed_note(speed_check(_solution(np.full(50, 29.9)), "copter", 10.0)) is None


def test_options_recorded_only_when_given(tmp_path):
    base = run_options()
    assert base == {
        "config_file": None,
        "preset": None,
        "imu": None,
        "rate_hz": None,
        "formats": ["csv"],
        "passes": 1,
    }
    model = tmp_path / "m.json"
    model.write_text("{}")
    full = run_options(
        ProcessOptions(
            "c.toml",
            "mems",
            1,
            25.0,
            ("csv", "mcap"),
            imu_topic="/imu",
            nn_model=model,
            images=tmp_path,
            match="exif",
        )
    )
    assert full["imu_topic"] == "/imu" and "gnss_topic" not in full
    assert full["nn"]["model"] == str(model) and len(full["nn"]["sha256"]) == 64
    assert full["images"] == {"folder": str(tmp_path), "match": "exif"}
    assert run_options(ProcessOptions(nn_model="paper-table1"))["nn"] == {
        "model": "paper-table1",
        "sha256": None,
    }
