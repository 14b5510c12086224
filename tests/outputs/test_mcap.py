"""``process --format mcap``: the MCAP read back with the mcap library, every value checked
against the CSV outputs of the same run; frames (ENU world, FLU body) checked by turning them
back into the CSV's NED/FRD attitude."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from sinsnav.geo.earth import ned_offset
from sinsnav.geo.frames import ros_quat_to_mat_nb
from sinsnav.geo.rotations import mat_to_euler
from sinsnav.outputs.csv import STATES_COLUMNS, TRAJECTORY_COLUMNS, read_csv
from sinsnav.readers import read_log

ASCEND = "px4/cubeorange_px4v1.15_hover_rtk_ascend.ulg"  # of the corpus
STEM = Path(ASCEND).stem
pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")  # the log's own notes

_RUN: dict[str, Path] = {}


@pytest.fixture(scope="module")
def run(tmp_path_factory, real_log) -> Path:
    from sinsnav.pipeline import process_file

    out = tmp_path_factory.mktemp("mcap")
    summary = process_file(real_log(ASCEND), out, formats=("csv", "mcap"))
    assert f"{STEM}.mcap" in summary["outputs"]
    return out


def _strict(text: bytes) -> dict:
    def bad(c):
        raise ValueError(f"not JSON: {c}")

    return json.loads(text, parse_constant=bad)


def read_mcap(path: Path):
    from mcap.reader import make_reader

    msgs: dict[str, list[tuple[int, dict]]] = {}
    with path.open("rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        schemas = {s.name: s for s in summary.schemas.values()}
        channels = {c.topic: c for c in summary.channels.values()}
        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            assert message.log_time == message.publish_time
            msgs.setdefault(channel.topic, []).append((message.log_time, _strict(message.data)))
        meta = list(reader.iter_metadata())
    return schemas, channels, msgs, meta


def _stamp_ns(m: dict) -> int:
    return m["timestamp"]["sec"] * 10**9 + m["timestamp"]["nsec"]


def test_topics_schemas_and_clock(run: Path, real_log) -> None:
    schemas, channels, msgs, meta = read_mcap(run / f"{STEM}.mcap")
    assert set(schemas) == {
        "foxglove.LocationFix",
        "foxglove.FrameTransform",
        "sinsnav.Trajectory",
        "sinsnav.States",
    }
    assert all(s.encoding == "jsonschema" for s in schemas.values())
    assert all(c.message_encoding == "json" for c in channels.values())
    assert sorted(channels) == [
        "/sinsnav/fix",
        "/sinsnav/gnss",
        "/sinsnav/states",
        "/sinsnav/tf",
        "/sinsnav/trajectory",
    ]
    tr = read_csv(run / f"{STEM}.trajectory.csv")
    n = tr["time_s"].size
    for topic in ("/sinsnav/fix", "/sinsnav/tf", "/sinsnav/trajectory", "/sinsnav/states"):
        assert len(msgs[topic]) == n
        t = np.array([lt for lt, _ in msgs[topic]])
        assert (np.diff(t) > 0).all()
        # log time = the output time on the log clock (the PX4 boot clock here), in ns
        np.testing.assert_array_equal(t, np.round(tr["time_s"] * 1e6).astype(np.int64) * 1000)
        assert all(_stamp_ns(m) == lt for lt, m in msgs[topic])
    # the raw fixes used: every 3D-or-better fix of the receiver the run used
    g = read_log(real_log(ASCEND)).primary_gnss()
    assert len(msgs["/sinsnav/gnss"]) == int(g.has_fix.sum()) == 165
    assert meta and meta[0].name == "sinsnav"
    assert meta[0].metadata["input_format"] == "px4-ulog"
    assert not [p for p in run.iterdir() if p.name.startswith(".")]  # atomic: no leftovers


def test_location_fix_against_the_csv(run: Path, real_log) -> None:
    _, _, msgs, _ = read_mcap(run / f"{STEM}.mcap")
    tr = read_csv(run / f"{STEM}.trajectory.csv")
    fix = [m for _, m in msgs["/sinsnav/fix"]]
    lat = np.array([m["latitude"] for m in fix])
    lon = np.array([m["longitude"] for m in fix])
    alt = np.array([m["altitude"] for m in fix])
    np.testing.assert_allclose(lat, tr["lat_deg"], atol=1e-9)
    np.testing.assert_allclose(lon, tr["lon_deg"], atol=1e-9)
    np.testing.assert_allclose(alt, tr["alt_m"], atol=1e-4)
    cov = np.array([m["position_covariance"] for m in fix])
    assert cov.shape == (len(fix), 9)
    assert all(m["position_covariance_type"] == 2 for m in fix)
    # ENU: east first (the CSV gives the sigmas to 4 decimals)
    np.testing.assert_allclose(np.sqrt(cov[:, 0]), tr["sd_e_m"], atol=5.1e-5)
    np.testing.assert_allclose(np.sqrt(cov[:, 4]), tr["sd_n_m"], atol=5.1e-5)
    np.testing.assert_allclose(np.sqrt(cov[:, 8]), tr["sd_d_m"], atol=5.1e-5)
    assert (cov[:, [1, 2, 3, 5, 6, 7]] == 0).all()
    g = read_log(real_log(ASCEND)).primary_gnss()
    raw = [m for _, m in msgs["/sinsnav/gnss"]]
    np.testing.assert_allclose([m["latitude"] for m in raw], g.lat_deg[g.has_fix], atol=1e-9)
    np.testing.assert_allclose([m["altitude"] for m in raw], g.height_m[g.has_fix], atol=1e-4)
    np.testing.assert_allclose(
        [m["position_covariance"][0] for m in raw], g.h_acc_m[g.has_fix] ** 2, rtol=1e-5
    )
    np.testing.assert_allclose(
        [m["position_covariance"][8] for m in raw], g.v_acc_m[g.has_fix] ** 2, rtol=1e-5
    )


def test_frame_transform_is_ros_enu_flu(run: Path) -> None:
    _, _, msgs, _ = read_mcap(run / f"{STEM}.mcap")
    tr = read_csv(run / f"{STEM}.trajectory.csv")
    tf = [m for _, m in msgs["/sinsnav/tf"]]
    assert {(m["parent_frame_id"], m["child_frame_id"]) for m in tf} == {("world", "base_link")}
    q = np.array([[m["rotation"][k] for k in "xyzw"] for m in tf])
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-8)
    r, p, y = mat_to_euler(ros_quat_to_mat_nb(q))
    np.testing.assert_allclose(np.degrees(r), tr["roll_deg"], atol=2e-4)
    np.testing.assert_allclose(np.degrees(p), tr["pitch_deg"], atol=2e-4)
    dy = (np.degrees(y) - tr["yaw_deg"] + 180) % 360 - 180
    assert np.abs(dy).max() < 2e-4
    # upright: the body's up axis (FLU z) points up in ENU while hovering nearly level
    from sinsnav.geo.rotations import quat_to_mat

    r_ef = quat_to_mat(np.column_stack([q[:, 3], q[:, :3]]))
    assert (r_ef[:, 2, 2] > math.cos(math.radians(15))).all()
    # yaw about ENU up: heading 90 deg (east) in NED is 0 deg in ENU
    yaw_enu = np.degrees(np.arctan2(r_ef[:, 1, 0], r_ef[:, 0, 0]))
    d = (yaw_enu - (90.0 - tr["yaw_deg"]) + 180) % 360 - 180
    assert np.abs(d).max() < 0.5  # nearly level: the FLU x axis heading is the NED yaw
    xyz = np.array([[m["translation"][k] for k in "xyz"] for m in tf])
    lat, lon, h = np.radians(tr["lat_deg"]), np.radians(tr["lon_deg"]), tr["alt_m"]
    ned = ned_offset(lat, lon, h, lat[0], lon[0], h[0])
    np.testing.assert_allclose(xyz, np.column_stack([ned[:, 1], ned[:, 0], -ned[:, 2]]), atol=2e-3)
    assert xyz[:, 2].max() > 5.0  # it climbed about 10 m: up is +z


def _decimals(path: Path) -> dict[str, int]:
    """Decimals each CSV column is written with (from its first row)."""
    head, row = path.read_text().splitlines()[:2]
    return {
        c: len(v.split(".")[1]) if "." in v else 0
        for c, v in zip(head.split(","), row.split(","), strict=True)
    }


def test_own_schemas_carry_every_csv_column(run: Path) -> None:
    _, _, msgs, _ = read_mcap(run / f"{STEM}.mcap")
    for topic, csv, columns in (
        ("/sinsnav/states", "states", STATES_COLUMNS),
        ("/sinsnav/trajectory", "trajectory", (*TRAJECTORY_COLUMNS, "temp_c")),
    ):
        tab = read_csv(run / f"{STEM}.{csv}.csv")
        dec = _decimals(run / f"{STEM}.{csv}.csv")
        rows = [m for _, m in msgs[topic]]
        for c in columns:
            if c == "time_s":
                continue
            v = np.array([np.nan if m[c] is None else m[c] for m in rows], float)
            ref = tab[c]
            assert np.array_equal(np.isnan(v), np.isnan(ref)), c
            ok = ~np.isnan(ref)
            # the CSV is rounded (2-10 decimals): agree to its last digit
            np.testing.assert_allclose(
                v[ok], ref[ok], atol=0.51 * 10.0 ** -dec[c], rtol=1e-9, err_msg=c
            )


def test_command_line_format_mcap(tmp_path: Path, real_log) -> None:
    from click.testing import CliRunner

    from sinsnav.cli.main import main

    log = real_log(ASCEND)
    res = CliRunner().invoke(
        main, ["process", str(log), "-o", str(tmp_path), "--format", "mcap", "-q"]
    )
    assert res.exit_code == 0, res.output
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == [f"{STEM}.mcap", f"{STEM}.summary.json"]
    summary = json.loads((tmp_path / f"{STEM}.summary.json").read_text())
    assert summary["options"]["formats"] == ["mcap"]
    msgs = read_mcap(tmp_path / f"{STEM}.mcap")[2]
    assert len(msgs["/sinsnav/fix"]) > 1000
