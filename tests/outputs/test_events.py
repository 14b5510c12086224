"""Camera events (issue 8): the smoothed camera position and attitude at every trigger.

One simulated survey flight with triggers every 2 s on the legs, a lever arm and a tilted,
turned camera, written as a DataFlash log and read back, is shared by the tests that compare
with the truth. Exact tests (signs of the lever arm and mount, the composition at the trigger
instants, round trips) use small hand-made inputs or the ``short`` flight.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from sinsnav.cli.main import main
from sinsnav.config import resolve
from sinsnav.geo.earth import ned_difference
from sinsnav.options import ProcessOptions
from sinsnav.outputs import events, write_all
from sinsnav.outputs.csv import read_csv
from sinsnav.outputs.exif import capture_time, minimal_jpeg
from sinsnav.pipeline import process_file, process_stream, resolve_config
from sinsnav.readers import read_log
from sinsnav.sim import simulate_flight, write_simulation
from sinsnav.types import CameraEvents
from sinsnav.writers.ulog import write_ulog

LEVER = (0.4, -0.15, 0.3)
MOUNT = (2.0, 15.0, 90.0)
SURVEY = {
    "duration_s": 700.0,
    "imu_rate_hz": 400.0,
    "camera_interval_s": 2.0,
    "camera_lever_arm_m": LEVER,
    "camera_mount_rpy_deg": MOUNT,
}


@pytest.fixture(scope="module")
def survey(tmp_path_factory):
    """The survey flight: simulated, written, read back, processed with its OUT.toml."""
    d = tmp_path_factory.mktemp("events")
    sim = simulate_flight("survey", 1, **SURVEY)
    paths = write_simulation(sim, d / "survey.bin", truth_rate_hz=10.0)
    stream = read_log(paths["bin"])
    cfg = resolve_config(stream, ProcessOptions(config_file=paths["toml"]))
    res = process_stream(stream, cfg)
    out = d / "out"
    write_all(res, out, "survey")
    return {"sim": sim, "paths": paths, "stream": stream, "res": res, "out": out, "dir": d}


def _errors(est: dict, tru: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    d_pos = ned_difference(
        np.radians(est["lat_deg"]),
        np.radians(est["lon_deg"]),
        est["alt_m"],
        np.radians(tru["lat_deg"]),
        np.radians(tru["lon_deg"]),
        tru["alt_m"],
    )
    sd_pos = np.column_stack([est["sd_n_m"], est["sd_e_m"], est["sd_d_m"]])
    d_att = np.column_stack([est[f"{k}_deg"] - tru[f"{k}_deg"] for k in ("roll", "pitch", "yaw")])
    d_att = (d_att + 180.0) % 360.0 - 180.0
    sd_att = np.column_stack([est[f"sd_{k}_deg"] for k in ("roll", "pitch", "yaw")])
    return d_pos, sd_pos, d_att, sd_att


# ---- the simulator's triggers -----------------------------------------------------------------


def test_simulated_cam_records_read_back_exactly(survey):
    sim, stream = survey["sim"], survey["stream"]
    cam = stream.camera
    assert cam is not None and cam.name == "CAM"
    ref = sim.stream.camera
    for k in ("time_us", "seq", "lat_deg", "lon_deg", "alt_m", "roll_deg", "pitch_deg", "yaw_deg"):
        assert np.array_equal(getattr(cam, k), getattr(ref, k)), k
    truth = read_csv(survey["paths"]["events_truth"])
    assert len(cam) == truth["seq"].size > 100
    assert np.array_equal(truth["seq"], cam.seq)
    np.testing.assert_allclose(truth["time_s"], cam.t, atol=1e-6)
    # every trigger on a survey leg, every 2 s, off the IMU sample grid
    lines = [s for s in sim.segments if s.kind == "line"]
    t = cam.t
    assert all(any(s.t_start_s < x < s.t_end_s for s in lines) for x in t)
    assert np.all(np.isin(np.round(np.diff(t), 6), [2.0]) | (np.diff(t) > 2.5))
    assert np.all((cam.time_us % 2500) != 0)
    # the config written for process carries the camera
    text = Path(survey["paths"]["toml"]).read_text()
    assert "[camera]" in text


def test_no_camera_option_writes_no_cam(tmp_path):
    sim = simulate_flight(
        "short", 3, duration_s=115.0, ground_s=5.0, altitude_m=5.0, imu_rate_hz=100.0
    )
    assert sim.stream.camera is None and sim.camera_truth is None
    stale = tmp_path / "f.events.truth.csv"
    stale.write_text("old")
    paths = write_simulation(sim, tmp_path / "f.bin")
    assert "events_truth" not in paths and not stale.exists()
    assert read_log(paths["bin"]).camera is None


def test_px4_camera_capture_round_trip(tmp_path):
    """PX4: the stream's events written as camera_capture and read back by the ULog reader."""
    sim = simulate_flight("survey", 2, duration_s=400.0, imu_rate_hz=100.0, camera_interval_s=2.0)
    p = write_ulog(sim.stream, tmp_path / "f.ulg")
    cam = read_log(p).camera
    ref = sim.stream.camera
    assert cam is not None and cam.name == "camera_capture" and len(cam) == len(ref) > 10
    assert np.array_equal(cam.time_us, ref.time_us) and np.array_equal(cam.seq, ref.seq)
    np.testing.assert_allclose(cam.lat_deg, ref.lat_deg, atol=1e-12)
    np.testing.assert_allclose(cam.alt_m, ref.alt_m, atol=1e-4)  # float32 in camera_capture
    np.testing.assert_allclose(cam.yaw_deg, ref.yaw_deg, atol=1e-5)


# ---- accuracy against the truth ------------------------------------------------------------------


def test_events_agree_with_truth_at_the_camera(survey):
    """Error inside 3 sd for >= 98 % of the triggers, per component, and the sds are not
    inflated (RMS of error / sd near 1): both sides of consistency."""
    est = read_csv(survey["out"] / "survey.events.csv")
    tru = read_csv(survey["paths"]["events_truth"])
    assert np.array_equal(est["seq"], tru["seq"])
    d_pos, sd_pos, d_att, sd_att = _errors(est, tru)
    for name, d, sd in (("position", d_pos, sd_pos), ("attitude", d_att, sd_att)):
        z = d / sd
        inside = np.mean(np.abs(z) <= 3.0, axis=0)
        assert np.all(inside >= 0.98), (name, inside)
        rms = np.sqrt(np.mean(z**2, axis=0))
        assert np.all((rms > 0.4) & (rms < 1.6)), (name, rms)
    # the lever arm (0.5 m) and the mount matter at this accuracy: at the IMU point and with
    # the vehicle's attitude the same triggers are clearly off
    cs0 = events.with_camera(survey["res"].camera, (0, 0, 0), (0, 0, 0))
    imu = {"lat_deg": cs0.lat_deg, "lon_deg": cs0.lon_deg, "alt_m": cs0.alt_m}
    d0 = ned_difference(
        np.radians(imu["lat_deg"]),
        np.radians(imu["lon_deg"]),
        imu["alt_m"],
        np.radians(tru["lat_deg"]),
        np.radians(tru["lon_deg"]),
        tru["alt_m"],
    )
    chi2 = np.mean(np.sum((d_pos / sd_pos) ** 2, axis=1))
    chi2_imu = np.mean(np.sum((d0 / sd_pos) ** 2, axis=1))
    assert chi2 < 4.5 and chi2_imu > 3 * chi2, (chi2, chi2_imu)
    assert np.median(np.abs((cs0.rpy_deg[:, 2] - tru["yaw_deg"] + 180) % 360 - 180)) > 80


def test_onboard_values_kept_for_comparison(survey):
    est = read_csv(survey["out"] / "survey.events.csv")
    cam = survey["stream"].camera
    np.testing.assert_allclose(est["onboard_lat_deg"], cam.lat_deg, atol=1e-8)
    np.testing.assert_allclose(est["onboard_yaw_deg"], cam.yaw_deg, atol=1e-3)
    # the simulated onboard errors: 0.8 m horizontal, 1.5 m vertical (white)
    rms = np.sqrt(
        np.nanmean(
            np.column_stack([est["onboard_dn_m"], est["onboard_de_m"], est["onboard_dd_m"]]) ** 2,
            axis=0,
        )
    )
    assert np.all((rms > [0.5, 0.5, 1.0]) & (rms < [1.2, 1.2, 2.2])), rms
    s = survey["res"].summary["camera"]
    assert s["triggers"] == s["solved"] == len(cam) and s["outside_solution"] == 0
    assert s["lever_arm_m"] == list(LEVER) and s["mount_rpy_deg"] == list(MOUNT)


# ---- exact tests -----------------------------------------------------------------------------


def _level_east(k: int = 1, pitch_deg: float = 0.0):
    rpy = np.tile([0.0, pitch_deg, 90.0], (k, 1))
    return {
        "lat_deg": np.full(k, 50.45),
        "lon_deg": np.full(k, 30.52),
        "height_m": np.full(k, 200.0),
        "vel": np.tile([0.0, 6.0, 0.0], (k, 1)),
        "vehicle_rpy_deg": rpy,
        "cov9": np.tile(np.eye(9) * 1e-4, (k, 1, 1)),
        "omega_n": np.zeros((k, 3)),
    }


def test_lever_arm_and_mount_signs():
    """Heading east, a lever arm of 1 m forward moves the camera 1 m east; 1 m right moves
    it 1 m south; 1 m down lowers it; a mount yaw of 90 deg adds 90 deg to the camera yaw;
    a mount pitch of 90 deg makes a forward-looking camera (pitch 90)."""
    base = _level_east()
    ref = events.camera_state(**base, lever_arm_m=(0, 0, 0), mount_rpy_deg=(0, 0, 0))
    for lever, want in (((1, 0, 0), (0, 1, 0)), ((0, 1, 0), (-1, 0, 0)), ((0, 0, 1), (0, 0, 1))):
        c = events.camera_state(**base, lever_arm_m=lever, mount_rpy_deg=(0, 0, 0))
        d = ned_difference(
            np.radians(c["lat_deg"]),
            np.radians(c["lon_deg"]),
            c["height_m"],
            np.radians(ref["lat_deg"]),
            np.radians(ref["lon_deg"]),
            ref["height_m"],
        )
        np.testing.assert_allclose(d[0], want, atol=1e-6)
    np.testing.assert_allclose(ref["rpy_deg"][0], [0, 0, 90], atol=1e-9)
    c = events.camera_state(**base, lever_arm_m=(0, 0, 0), mount_rpy_deg=(0, 0, 90))
    np.testing.assert_allclose(c["rpy_deg"][0], [0, 0, 180], atol=1e-9)
    c = events.camera_state(**base, lever_arm_m=(0, 0, 0), mount_rpy_deg=(0, 90 - 1e-7, 0))
    np.testing.assert_allclose(c["rpy_deg"][0, 1:], [90, 90], atol=1e-4)
    # a nose-up vehicle tilts a nadir camera the same way
    c = events.camera_state(
        **_level_east(pitch_deg=5.0), lever_arm_m=(0, 0, 0), mount_rpy_deg=(0, 0, 0)
    )
    np.testing.assert_allclose(c["rpy_deg"][0], [0, 5, 90], atol=1e-9)
    # the lever arm's velocity: turning right at 0.2 rad/s, a 1 m forward arm moves south
    b = _level_east()
    b["omega_n"] = np.array([[0.0, 0.0, 0.2]])
    c = events.camera_state(**b, lever_arm_m=(1, 0, 0), mount_rpy_deg=(0, 0, 0))
    np.testing.assert_allclose(c["vel"][0], [-0.2, 6.0, 0.0], atol=1e-12)


def test_photogrammetric_angles():
    """omega/phi/kappa (Pix4D, PATB: image x right, y up, z back -> local ENU): a nadir
    camera with the image top north is (0, 0, 0), top east is kappa = -90."""
    b = _level_east()
    b["vehicle_rpy_deg"] = np.array([[0.0, 0.0, 0.0]])
    c = events.camera_state(**b, lever_arm_m=(0, 0, 0), mount_rpy_deg=(0, 0, 0))
    np.testing.assert_allclose(c["opk_deg"][0], [0, 0, 0], atol=1e-9)
    b["vehicle_rpy_deg"] = np.array([[0.0, 0.0, 90.0]])
    c = events.camera_state(**b, lever_arm_m=(0, 0, 0), mount_rpy_deg=(0, 0, 0))
    np.testing.assert_allclose(c["opk_deg"][0], [0, 0, -90], atol=1e-9)
    # roll right 10 deg heading north: the view swings to the east (image x): phi = +10
    b["vehicle_rpy_deg"] = np.array([[10.0, 0.0, 0.0]])
    c = events.camera_state(**b, lever_arm_m=(0, 0, 0), mount_rpy_deg=(0, 0, 0))
    np.testing.assert_allclose(c["opk_deg"][0], [0, 10, 0], atol=1e-9)


def test_lever_arm_covariance_includes_the_attitude_term():
    """d p_cam = d p - [mat_nv l x] psi: heading east with a 1 m forward arm, a yaw error
    psi_D moves the camera by -psi_D north."""
    b = _level_east()
    cov = np.zeros((9, 9))
    cov[0, 0], cov[8, 8], cov[0, 8] = 0.04, 0.01, 0.012
    cov[8, 0] = cov[0, 8]
    cov[1, 1] = cov[2, 2] = 0.04
    cov[6, 6] = cov[7, 7] = 1e-6
    b["cov9"] = cov[None]
    c = events.camera_state(**b, lever_arm_m=(1, 0, 0), mount_rpy_deg=(0, 0, 0))
    assert c["sd_pos"][0, 0] == pytest.approx(math.sqrt(0.04 - 2 * 0.012 + 0.01), rel=1e-9)
    assert c["sd_pos"][0, 1] == pytest.approx(0.2, rel=1e-9)
    assert c["sd_rpy_deg"][0, 2] == pytest.approx(math.degrees(0.1), rel=1e-9)


def test_with_camera_on_the_solution_moves_by_the_arm(survey):
    """On the processed flight: a 1 m forward arm moves every event by the vehicle's forward
    axis (east on an eastbound leg); a mount yaw of 90 deg adds 90 deg to the camera yaw."""
    cs = survey["res"].camera
    a = events.with_camera(cs, (0, 0, 0), (0, 0, 0))
    b = events.with_camera(cs, (1, 0, 0), (0, 0, 90))
    d = ned_difference(
        np.radians(b.lat_deg),
        np.radians(b.lon_deg),
        b.height_m,
        np.radians(a.lat_deg),
        np.radians(a.lon_deg),
        a.height_m,
    )
    _, p, y = np.radians(a.vehicle_rpy_deg).T
    fwd = np.column_stack([np.cos(p) * np.cos(y), np.cos(p) * np.sin(y), -np.sin(p)])
    np.testing.assert_allclose(d, fwd, atol=1e-6)
    np.testing.assert_allclose((b.rpy_deg[:, 2] - a.rpy_deg[:, 2]) % 360.0, 90.0, atol=0.05)
    np.testing.assert_allclose(a.rpy_deg, a.vehicle_rpy_deg, atol=1e-9)


def test_triggers_composed_exactly_as_output_rows():
    """A trigger on the output grid gets exactly the trajectory's row (same nominal, same
    smoothed error, same covariance); the regular rows do not change when triggers are added;
    a trigger before the first GNSS fix is reported unsolved."""
    sim = simulate_flight("short", 5, imu_rate_hz=100.0)
    cfg = resolve(sim.config)
    plain = process_stream(sim.stream, cfg)
    assert plain.camera is None and "camera" not in plain.summary
    grid = plain.smoothed.t
    pick = grid[np.linspace(200, grid.size - 200, 25).astype(int)]
    t_us = np.unique(
        np.concatenate(
            [
                [int(sim.stream.imus[0].time_us[0]) + 20_000],
                np.round(pick * 1e6).astype(np.int64),
                np.round(pick * 1e6).astype(np.int64) + 7_321,
            ]
        )
    )
    cam = CameraEvents(time_us=t_us, seq=np.arange(t_us.size), name="CAM")
    res = process_stream(dataclasses.replace(sim.stream, camera=cam), cfg)
    for f in dataclasses.fields(plain.smoothed):
        assert np.array_equal(getattr(res.smoothed, f.name), getattr(plain.smoothed, f.name)), (
            f.name
        )
    cs = res.camera
    assert not cs.solved[0] and cs.solved[1:].all()
    assert np.isnan(cs.lat_deg[0]) and res.summary["camera"]["outside_solution"] == 1
    on = np.isin(np.round(cs.t * 1e6), np.round(pick * 1e6))
    k = np.searchsorted(grid, cs.t[on] - 1e-9)
    np.testing.assert_allclose(grid[k], cs.t[on], atol=1e-9)
    sm = plain.smoothed
    np.testing.assert_allclose(cs.lat_deg[on], sm.lat_deg[k], rtol=0, atol=1e-12)
    np.testing.assert_allclose(cs.lon_deg[on], sm.lon_deg[k], rtol=0, atol=1e-12)
    np.testing.assert_allclose(cs.alt_m[on], sm.alt_m[k], rtol=0, atol=1e-9)
    np.testing.assert_allclose(cs.vel[on], sm.vel[k], rtol=0, atol=1e-12)
    np.testing.assert_allclose(cs.rpy_deg[on], sm.rpy_deg[k], rtol=0, atol=1e-9)
    np.testing.assert_allclose(cs.sd_pos[on], sm.sd_pos[k], rtol=1e-12)
    np.testing.assert_allclose(cs.sd_rpy_deg[on], sm.sd_rpy_deg[k], rtol=1e-9)
    # off the grid: between the neighbouring rows (7.3 ms after a row, 12.7 ms before the next)
    off = cs.solved & ~on
    k = np.searchsorted(grid, cs.t[off])
    w = (cs.t[off] - grid[k - 1]) / (grid[k] - grid[k - 1])
    lerp = (1 - w) * sm.lat_deg[k - 1] + w * sm.lat_deg[k]
    np.testing.assert_allclose(cs.lat_deg[off], lerp, rtol=0, atol=1e-8)


# ---- exports -----------------------------------------------------------------------------------


def test_events_file_columns(survey):
    text = (survey["out"] / "survey.events.csv").read_text().splitlines()
    head = text[0].split(",")
    assert tuple(head[: len(events.EVENTS_COLUMNS)]) == events.EVENTS_COLUMNS
    assert head[len(events.EVENTS_COLUMNS) :] == ["gps_week", "gps_tow_s"]
    est = read_csv(survey["out"] / "survey.events.csv")
    tru = read_csv(survey["paths"]["events_truth"])
    np.testing.assert_array_equal(est["gps_week"], tru["gps_week"])
    np.testing.assert_allclose(est["gps_tow_s"], tru["gps_tow_s"], atol=2e-6)
    np.testing.assert_allclose(est["height_m"] - est["alt_m"], 27.0, atol=1e-3)


def test_geotags_round_trip(survey, tmp_path):
    cs = survey["res"].camera
    names = np.array([f"DSC{k:05d}.JPG" for k in range(len(cs))], dtype=object)
    names[3] = "banana, nan.jpg"  # a comma and a "nan" survive
    names[5] = None  # no photo for this trigger
    named = dataclasses.replace(cs, images=names)
    paths = events.write_event_files(named, tmp_path, "f")
    assert [p.name for p in paths] == ["f.events.csv", "f.geotags.csv", "f.geo.txt"]
    g = events.read_geotags(tmp_path / "f.geotags.csv")
    keep = np.array([n is not None for n in names])
    assert list(g["image"]) == list(names[keep])
    np.testing.assert_allclose(g["latitude"], cs.lat_deg[keep], atol=1e-10)
    np.testing.assert_allclose(g["longitude"], cs.lon_deg[keep], atol=1e-10)
    np.testing.assert_allclose(g["altitude"], cs.alt_m[keep], atol=1e-4)
    np.testing.assert_allclose(g["yaw"], cs.rpy_deg[keep, 2], atol=1e-5)
    np.testing.assert_allclose(g["pitch"], cs.rpy_deg[keep, 1], atol=1e-5)
    np.testing.assert_allclose(g["roll"], cs.rpy_deg[keep, 0], atol=1e-5)
    np.testing.assert_allclose(
        g["horizontal_accuracy"],
        np.hypot(cs.sd_pos[keep, 0], cs.sd_pos[keep, 1]) / math.sqrt(2),
        atol=1e-4,
    )
    np.testing.assert_allclose(g["vertical_accuracy"], cs.sd_pos[keep, 2], atol=1e-4)
    np.testing.assert_allclose(g["kappa"], cs.opk_deg[keep, 2], atol=1e-5)
    geo = (tmp_path / "f.geo.txt").read_text().splitlines()
    assert geo[0] == "EPSG:4326" and len(geo) == 1 + keep.sum() - 1  # the name with a space
    first = geo[1].split()
    assert first[0] == names[0]
    np.testing.assert_allclose(
        [float(v) for v in first[1:4]], [cs.lon_deg[0], cs.lat_deg[0], cs.alt_m[0]], atol=1e-4
    )
    ev = read_csv(tmp_path / "f.events.csv")
    assert ev["image"][0] == "DSC00000.JPG" and ev["seq"].size == len(cs)
    assert ev["image"][3] == "banana, nan.jpg" and ev["image"][5] == ""  # quoted, read back
    # without photos: the trigger's seq names the row
    g = events.read_geotags(survey["out"] / "survey.geotags.csv")
    assert list(g["image"]) == [str(s) for s in cs.events.seq]


def _photos(folder: Path, utc_s: np.ndarray, offset_s: float, subsec: bool) -> list[str]:
    from datetime import UTC, datetime

    folder.mkdir()
    names = []
    for k, t in enumerate(utc_s):
        cam = t + offset_s
        wall = datetime.fromtimestamp(math.floor(cam), tz=UTC)
        ss = f"{int((cam % 1) * 100):02d}" if subsec else None
        name = f"IMG_{k + 1}.JPG"
        (folder / name).write_bytes(minimal_jpeg(wall.strftime("%Y:%m:%d %H:%M:%S"), ss))
        names.append(name)
    return names


@pytest.mark.parametrize("subsec", [False, True])
def test_photos_matched_by_exif_time(survey, tmp_path, subsec):
    """The camera clock 2 h (time zone) + 3.4 s off, EXIF times in whole seconds or with
    sub-seconds, two triggers without a photo, one photo from before the flight."""
    cs = survey["res"].camera
    utc, base = events.trigger_utc_s(cs)
    assert base == "utc"
    skip = {10, 57}
    shoot = np.array([t for k, t in enumerate(utc) if k not in skip] + [utc[0] - 300.0])
    names = _photos(tmp_path / "photos", shoot, 7203.4, subsec)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        m = events.match_images(cs, tmp_path / "photos", "exif")
    info = m.image_match
    assert info["matched"] == len(cs) - 2 and info["unmatched_triggers"] == 2
    assert info["unmatched_photos"] == [names[-1]]
    assert info["camera_clock_offset_s"] == pytest.approx(7203.4, abs=0.06 if subsec else 0.6)
    want = [n for n in names[:-1]]
    got = [m.images[k] for k in range(len(cs)) if k not in skip]
    assert got == want
    assert all(m.images[k] is None for k in skip)
    assert any("no trigger within" in str(x.message) for x in w)


def test_photos_matched_by_order(survey, tmp_path):
    cs = survey["res"].camera
    d = tmp_path / "p"
    d.mkdir()
    for k in range(len(cs) - 1):  # one photo short; natural order: IMG_2 before IMG_10
        (d / f"IMG_{k + 1}.JPG").write_bytes(b"")
    (d / "notes.txt").write_text("not a photo")
    with pytest.warns(UserWarning, match="paired by order"):
        m = events.match_images(cs, d, "order")
    assert m.images[0] == "IMG_1.JPG" and m.images[9] == "IMG_10.JPG"
    assert m.images[-1] is None and m.image_match["matched"] == len(cs) - 1


def test_exif_capture_time(tmp_path):
    p = tmp_path / "a.jpg"
    p.write_bytes(minimal_jpeg("2026:03:04 12:34:56", "25", "+02:00", big_endian=True))
    t = capture_time(p)
    assert t is not None and t.tag == "DateTimeOriginal" and t.subsec_s == 0.25
    assert t.utc_offset_s == 7200 and t.seconds == pytest.approx(1772627696.25 - 7200, abs=1e-6)
    # damaged or foreign files give None, never an exception
    (tmp_path / "b.jpg").write_bytes(minimal_jpeg("2026:03:04 12:34:56")[:40])
    (tmp_path / "c.jpg").write_bytes(b"\xff\xd8\xff\xe1\xff\xff" + b"\0" * 30)
    (tmp_path / "d.tif").write_bytes(b"II*\0\xff\xff\xff\x7f")
    (tmp_path / "e.png").write_bytes(b"\x89PNG\r\n")
    for n in "bcde":
        assert capture_time(next(tmp_path.glob(f"{n}.*"))) is None


def test_exif_capture_time_of_a_pillow_jpeg(tmp_path):
    """A colour JPEG with IFD0's DateTime and the Exif IFD's DateTimeOriginal: the original
    wins, with its sub-seconds."""
    from PIL import Image as image

    im = image.new("RGB", (8, 8))
    ex = image.Exif()
    ex[0x0132] = "2001:01:01 00:00:00"
    sub = ex.get_ifd(0x8769)
    sub[0x9003] = "2025:07:01 06:05:04"
    sub[0x9291] = "7"
    im.save(tmp_path / "p.jpg", exif=ex)
    t = capture_time(tmp_path / "p.jpg")
    assert t is not None and t.tag == "DateTimeOriginal"
    assert (t.wall.isoformat(), t.subsec_s, t.utc_offset_s) == ("2025-07-01T06:05:04", 0.7, None)


@pytest.mark.parametrize("endian", ["<", ">"])
def test_exif_capture_time_of_a_tiff_structure(tmp_path, endian):
    """TIFF-based files (DNG and raw formats): the IFDs are read from the file whatever its
    pixel data (here none at all)."""
    from PIL import Image

    ex = Image.Exif()
    ex.endian = endian
    ex[0x0132] = "2001:01:01 00:00:00"
    sub = ex.get_ifd(0x8769)
    sub[0x9003] = "2025:07:01 06:05:04"
    sub[0x9291] = "125"
    sub[0x9011] = "-05:30"
    tiff = ex.tobytes()
    assert tiff[:6] == b"Exif\0\0" and tiff[6:8] == (b"II" if endian == "<" else b"MM")
    (tmp_path / "a.dng").write_bytes(tiff[6:] + bytes(64))
    t = capture_time(tmp_path / "a.dng")
    assert t is not None and t.tag == "DateTimeOriginal"
    assert (t.wall.isoformat(), t.subsec_s, t.utc_offset_s) == (
        "2025-07-01T06:05:04",
        0.125,
        -19800,
    )


def test_exif_capture_time_of_a_huge_photo(tmp_path):
    """No pixel is decoded, so no pixel-count limit: a JPEG whose frame says 30000 x 20000
    (600 MP, beyond Pillow's decompression-bomb limit for opening images)."""
    data = bytearray(minimal_jpeg("2026:03:04 12:34:56", "5"))
    sof = data.index(b"\xff\xc0")
    data[sof + 5 : sof + 9] = (20000).to_bytes(2, "big") + (30000).to_bytes(2, "big")
    (tmp_path / "big.jpg").write_bytes(bytes(data))
    t = capture_time(tmp_path / "big.jpg")
    assert t is not None and t.subsec_s == 0.5 and t.wall.isoformat() == "2026-03-04T12:34:56"


# ---- process and the command line ------------------------------------------------------------


def test_log_without_triggers_writes_no_events_file(tmp_path):
    sim = simulate_flight(
        "short", 4, duration_s=115.0, ground_s=5.0, altitude_m=5.0, imu_rate_hz=100.0
    )
    paths = write_simulation(sim, tmp_path / "n.bin")
    photos = tmp_path / "photos"
    photos.mkdir()
    with pytest.warns(UserWarning, match="no camera triggers"):
        s = process_file(paths["bin"], tmp_path / "out", paths["toml"], images=photos)
    out = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert not any(n.endswith((".events.csv", ".geotags.csv", ".geo.txt")) for n in out)
    assert "camera" not in s and s["options"]["images"]["folder"] == str(photos)


def test_cli_process_with_photos(tmp_path):
    sim = simulate_flight("survey", 3, duration_s=400.0, imu_rate_hz=100.0, camera_interval_s=2.0)
    paths = write_simulation(sim, tmp_path / "s.bin")
    t = sim.camera_truth
    gps = 315964800 + t["gps_week"] * 604800.0 + t["gps_tow_s"] - 18.0  # UTC, 2026
    _photos(tmp_path / "photos", gps, -3600.0, subsec=True)
    r = CliRunner().invoke(
        main,
        [
            "process",
            str(paths["bin"]),
            "-o",
            str(tmp_path / "out"),
            "--config",
            str(paths["toml"]),
            "--images",
            str(tmp_path / "photos"),
            "--match",
            "exif",
            "-q",
        ],
    )
    assert r.exit_code == 0, r.output
    g = events.read_geotags(tmp_path / "out" / "s.geotags.csv")
    assert list(g["image"]) == [f"IMG_{k + 1}.JPG" for k in range(t["seq"].size)]
    assert (tmp_path / "out" / "s.geo.txt").is_file()
    other = tmp_path / "other.bin"
    other.write_bytes(paths["bin"].read_bytes())
    r = CliRunner().invoke(
        main,
        [
            "process",
            str(paths["bin"]),
            str(other),
            "-o",
            str(tmp_path / "o2"),
            "--images",
            str(tmp_path / "photos"),
        ],
    )
    assert r.exit_code == 2 and "one log" in r.output


def test_report_draws_the_events(survey):
    pytest.importorskip("matplotlib")
    from sinsnav.outputs.summary import write_summary
    from sinsnav.report import figures
    from sinsnav.report.data import load_outputs

    write_summary(survey["res"].summary, survey["out"], "survey")
    flight = load_outputs(survey["out"] / "survey")
    assert flight.events is not None and flight.events["time_s"].size == len(
        survey["stream"].camera
    )
    fig = figures.fig_events(flight)
    assert fig.key == "events" and fig.png[:4] == b"\x89PNG"
    figures.fig_track(flight)
    no_events = dataclasses.replace(flight, events=None)
    with pytest.raises(figures.Skip, match="no camera triggers"):
        figures.fig_events(no_events)


def test_an_interrupted_event_write_leaves_no_file_of_the_set(survey, tmp_path, monkeypatch):
    """Interrupted between the camera's files (after events.csv, at geotags.csv): every file
    of the set written so far, the event file included, is removed."""
    import sinsnav.files as files

    real = files.atomic_write

    def stop_at_geotags(path, data, **kw):
        if Path(path).name.endswith(".geotags.csv"):
            raise KeyboardInterrupt
        return real(path, data, **kw)

    monkeypatch.setattr(files, "atomic_write", stop_at_geotags)
    with pytest.raises(KeyboardInterrupt):
        write_all(survey["res"], tmp_path, "survey")
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    monkeypatch.setattr(files, "atomic_write", real)
    names = {p.name for p in write_all(survey["res"], tmp_path, "survey")}
    assert {"survey.events.csv", "survey.geotags.csv"} <= names
