"""The log's own records in the report: copied by ``process`` into its outputs (onboard
attitude, vibration, IMU health counters) and read back without the log; outputs written
before the copies existed fall back to reading the log again."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from sinsnav.outputs.csv import table_chunks, vibration_spec
from sinsnav.outputs.summary import logged
from sinsnav.report.build import read_and_analyse
from sinsnav.report.data import _read_vibration
from sinsnav.types import AttitudeRef, ImuHealth


def test_vibration_table_round_trip_keeps_series_and_numbers(tmp_path) -> None:
    t0, t1 = np.arange(5) * 0.1, np.arange(3) * 0.2 + 0.05
    v0 = np.column_stack([np.linspace(1, 2, 5), np.full(5, 3.25), np.arange(5.0)])
    v1 = np.array([[10.0, 20.0, 30.0], [11.0, np.nan, 31.0], [12.0, 22.0, 32.0]])
    h = ImuHealth(vibe_t={"IMU[0]": t0, "IMU[1]": t1}, vibe={"IMU[0]": v0, "IMU[1]": v1})
    p = tmp_path / "x.vibration.csv"
    p.write_bytes(b"".join(table_chunks(*vibration_spec(h))))
    back = _read_vibration(p)
    assert list(back["imu"]) == ["IMU[0]"] * 5 + ["IMU[1]"] * 3
    assert np.allclose(back["time_s"], np.concatenate([t0, t1]))
    assert np.allclose(back["vibe"], np.vstack([v0, v1]), atol=5e-4, equal_nan=True)
    assert np.isnan(back["vibe"][6, 1])  # an empty field stays missing


def test_summary_records_what_was_copied() -> None:
    att = AttitudeRef(
        time_us=np.array([0, 100_000]),
        roll_deg=np.zeros(2),
        pitch_deg=np.zeros(2),
        yaw_deg=np.zeros(2),
        name="ATT",
    )
    h = ImuHealth(clip={"IMU[0]": 3}, errors={"IMU[0]": (1, 2)}, available=["IMU error counts"])
    d = logged(att, h)
    assert d["onboard_attitude"] == {"name": "ATT", "rows": 2}
    assert d["imu_health"]["clip"] == {"IMU[0]": 3}
    assert d["imu_health"]["errors"] == {"IMU[0]": [1, 2]}
    assert logged(None, None) == {"onboard_attitude": None, "imu_health": None}


@pytest.fixture(scope="module")
def outputs(tmp_path_factory) -> Path:
    from sinsnav.pipeline import process_file

    root = Path(__file__).resolve().parents[2]
    d = tmp_path_factory.mktemp("src")
    process_file(root / "sample_logs" / "short.bin", d, root / "sample_logs" / "short.toml")
    return d / "short"


def test_stored_records_match_the_log_read_again(outputs, tmp_path) -> None:
    """The onboard attitude copied into the outputs is the one the log gives when read
    again (the old path), to the CSV's printed precision."""
    flight, _, _, stored = read_and_analyse(outputs)
    assert stored.attitude_ref is not None and flight.onboard is not None
    # the same outputs as an older version wrote them: no copies, the log read again
    old = tmp_path / "old"
    old.mkdir()
    for f in outputs.parent.glob("short.*"):
        if not f.name.endswith((".onboard.csv", ".vibration.csv")):
            shutil.copy(f, old / f.name)
    sp = old / "short.summary.json"
    s = json.loads(sp.read_text())
    del s["imu_health"], s["onboard_attitude"]
    s["outputs"] = [n for n in s["outputs"] if not n.endswith((".onboard.csv", "vibration.csv"))]
    sp.write_text(json.dumps(s))
    _, _, _, reread = read_and_analyse(old / "short")
    a, b = stored.attitude_ref, reread.attitude_ref
    assert b is not None and a.name == b.name and len(a) == len(b)
    assert np.array_equal(a.time_us, b.time_us)
    for k in ("roll_deg", "pitch_deg", "yaw_deg"):
        assert np.allclose(getattr(a, k), getattr(b, k), atol=5e-5), k
    assert (stored.health is None) == (reread.health is None)
