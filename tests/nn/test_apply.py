"""The network in use: the signals checked against truth, the heading correction, process --nn
(outputs, summary, no torch), train-nn on logs, process outputs and the bundled samples."""

from __future__ import annotations

import importlib.util
import json
import math
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from sinsnav.cli.main import main
from sinsnav.geo import earth
from sinsnav.geo.rotations import euler_to_mat, rotvec_to_mat
from sinsnav.nn.apply import RAD_TO_ARCMIN, apply_network
from sinsnav.nn.model import NNModel
from sinsnav.outputs.csv import EXTRA_COLUMNS, STATES_COLUMNS, TRAJECTORY_COLUMNS
from sinsnav.sim import simulate_flight
from sinsnav.training.data import (
    MAX_HEADING_SD_DEG,
    load_input,
    signals_from_simulation,
    training_segments,
    true_dphi,
)

ROOT = Path(__file__).resolve().parents[2]
SAMPLES = ROOT / "sample_logs"
SHORT = SAMPLES / "short.bin"


# --------------------------------------------------------------------------------------------
# 1. The signals: the pipeline's dphi against an independent free-running integration and truth


def _prefix(m: np.ndarray, left: bool) -> np.ndarray:
    """Running products of (n, 3, 3) matrices: m_k ... m_1 (left) or m_1 ... m_k (right)."""
    p = m.copy()
    k = 1
    while k < p.shape[0]:
        p[k:] = p[k:] @ p[:-k] if left else p[:-k] @ p[k:]
        k *= 2
    return p


@pytest.fixture(scope="module")
def paper_flight():
    sim = simulate_flight("paper", 3, duration_s=600.0, imu_rate_hz=100.0)
    return sim, signals_from_simulation(sim)


def test_free_running_error_matches_an_independent_integration_and_truth(paper_flight):
    sim, fs = paper_flight
    tr, imu = sim.truth, sim.stream.imus[0]
    t = imu.t
    # the free-running attitude at the first output: exactly from dphi and the smoothed one
    d0 = fs.dphi[0]
    c_s0 = euler_to_mat(*np.radians(fs.rpy_deg[0]))
    n0 = np.linalg.norm(d0)
    c_free0 = rotvec_to_mat(d0 * math.asin(n0) / n0) @ c_s0
    i0 = int(np.searchsorted(t, fs.t[0] - 1e-9))
    i1 = int(np.searchsorted(t, fs.t[-1] + 1e-9))
    ts = t[i0:i1]
    lat, h, v = np.radians(tr.lat_deg[i0:i1]), tr.height_m[i0:i1], tr.vel_ned[i0:i1]
    rm, rn = earth.radii(lat)
    w_in = np.stack(
        [
            earth.OMEGA_IE * np.cos(lat) + v[:, 1] / (rn + h),
            -v[:, 0] / (rm + h),
            -earth.OMEGA_IE * np.sin(lat) - v[:, 1] * np.tan(lat) / (rn + h),
        ],
        1,
    )
    dt = np.diff(ts)[:, None]
    body = rotvec_to_mat(0.5 * (imu.gyro[i0 : i1 - 1] + imu.gyro[i0 + 1 : i1]) * dt)
    nav = rotvec_to_mat(-0.5 * (w_in[:-1] + w_in[1:]) * dt)
    c_free = np.concatenate([[c_free0], _prefix(nav, True) @ c_free0 @ _prefix(body, False)])
    k = np.clip(np.searchsorted(ts, fs.t - 1e-9), 0, ts.size - 1)
    nd = np.linalg.norm(fs.dphi, axis=1)
    rv = fs.dphi * (np.arcsin(nd) / nd)[:, None]
    c_pipe = rotvec_to_mat(rv) @ euler_to_mat(*np.radians(fs.rpy_deg).T)
    diff = c_free[k] @ np.transpose(c_pipe, (0, 2, 1))
    ang = np.arccos(np.clip((np.trace(diff, axis1=1, axis2=2) - 1) / 2, -1, 1)) * RAD_TO_ARCMIN
    # the pipeline integrates with its own (second-order) increments and its own nav rate
    assert ang.max() < 1.0, ang.max()

    # against truth: dphi_true - dphi is the smoothed attitude error, inside its sd
    d_true = true_dphi(fs.dphi, fs.rpy_deg, fs.rpy_true_deg)
    z = (d_true - fs.dphi) / fs.sd_dphi
    obs = ~fs.unobservable()
    for axis, sel in ((0, slice(None)), (1, slice(None)), (2, obs)):
        r = float(np.sqrt(np.mean(z[sel, axis] ** 2)))
        inside3 = float(np.mean(np.abs(z[sel, axis]) < 3))
        # within its sd; the heading sd is conservative here (RMS 0.48: the sensor model
        # folds the warm-up into a larger gyro drift sd), which is the estimator's business
        assert r < 1.5 and inside3 > 0.95, (axis, r, inside3)
    # the paper's dphi_z is -psi_D: the true one equals yaw_true - yaw_free
    yaw_free = fs.rpy_deg[:, 2] - np.degrees(fs.dphi_z_filter)
    dz = (fs.rpy_true_deg[:, 2] - yaw_free + 180) % 360 - 180
    level = np.all(np.abs(fs.rpy_true_deg[:, :2]) < 3.0, axis=1)
    np.testing.assert_allclose(
        dz[level] / 60 / 60, np.degrees(fs.dphi_z_true[level]) / 60 / 60, atol=0.3 / 3600
    )  # 0.3 arcmin


# --------------------------------------------------------------------------------------------
# 2. The correction, on a synthetic flight where the answer is known


def _linear_model(slope: float, lo: float, hi: float) -> NNModel:
    # slope * x to 1e-10 relative for |x| < 0.1: tanh of a tiny argument
    return NNModel(
        w1=[1e-5], b1=[0.0], w2=[slope * 1e5], b2=0.0, metadata={"input_range_rad": [lo, hi]}
    )


def _synthetic(n=3001, dt=0.2, b_y_deg_h=2.0, slope=-1.2, z0=0.02, yaw0_deg=30.0):
    b_y = math.radians(b_y_deg_h) / 3600
    t = np.arange(n) * dt
    x = b_y * t * -1.0  # dphi_y_body = -int b_y
    z_true = z0 + slope * x  # the free-running heading error (paper up axis)
    unobs = (t > 150) & (t < 450)
    err = np.where(unobs, 3e-3 * np.sin(t / 50.0), 0.0)  # the smoother's error: 10 arcmin
    z_f = z_true + err
    yaw_true = yaw0_deg + 0.01 * t
    yaw_free = yaw_true - np.degrees(z_true)
    yaw_s = yaw_free + np.degrees(z_f)
    dphi = np.zeros((n, 3))
    dphi[:, 2] = -z_f  # psi_D
    drift = np.zeros((n, 3))
    drift[:, 1] = b_y
    rpy = np.stack([np.zeros(n), np.zeros(n), np.mod(yaw_s, 360)], 1)
    return {
        "t": t,
        "x": x,
        "z_true": z_true,
        "unobs": unobs,
        "dphi": dphi,
        "drift": drift,
        "rpy": rpy,
        "yaw_true": yaw_true,
        "vel": np.zeros((n, 3)),
        "lat": np.full(n, 50.0),
        "alt": np.full(n, 100.0),
    }


def test_correction_recovers_the_true_heading_where_applied():
    s = _synthetic()
    m = _linear_model(-1.2, -1.0, 1.0)
    app = apply_network(
        m,
        s["t"],
        s["dphi"],
        s["drift"],
        s["rpy"],
        s["vel"],
        s["lat"],
        s["alt"],
        unobservable=s["unobs"],
        model_label="linear",
    )
    np.testing.assert_allclose(app.x, s["x"], rtol=1e-12, atol=1e-15)
    assert np.array_equal(app.applied, s["unobs"])
    d = (app.yaw_nn_deg - s["yaw_true"] + 180) % 360 - 180
    assert np.max(np.abs(d[s["unobs"]])) * 60 < 1e-6  # arcmin: exact by construction
    # elsewhere the smoothed yaw is kept
    np.testing.assert_array_equal(app.yaw_nn_deg[~s["unobs"]], s["rpy"][~s["unobs"], 2])
    # the one constant (the alignment's heading error) came from the observable samples
    a = app.summary["anchors"][0]
    assert a["offset_from"] == "observable heading"
    assert a["offset_arcmin"] == pytest.approx(0.02 * RAD_TO_ARCMIN, abs=1e-4)
    sm = app.summary
    assert sm["applied_fraction"] == pytest.approx(s["unobs"].mean(), abs=1e-4)
    assert sm["heading_change_arcmin"]["max_abs"] == pytest.approx(10.31, abs=0.05)
    assert sm["agreement_where_observable_arcmin"]["rms"] < 1e-6
    assert [r["start_s"] for r in sm["applied_runs"]] == [pytest.approx(150.2)]


def test_outside_the_training_range_the_network_is_not_applied():
    s = _synthetic()
    # trained on half the input range the flight reaches: later samples are extrapolation
    lo, hi = float(s["x"].min()) / 2, 0.0
    m = _linear_model(-1.2, lo, hi)
    with pytest.warns(UserWarning, match="training range"):
        app = apply_network(
            m,
            s["t"],
            s["dphi"],
            s["drift"],
            s["rpy"],
            s["vel"],
            s["lat"],
            s["alt"],
            unobservable=s["unobs"],
        )
    out = s["x"] < lo
    assert out.any() and np.all(np.isnan(app.dphi_z_nn[out]))
    assert not app.applied[out].any()
    assert app.applied[s["unobs"] & ~out].all()
    np.testing.assert_array_equal(app.yaw_nn_deg[out], s["rpy"][out, 2])


def test_no_observable_heading_anchors_at_the_start():
    s = _synthetic()
    m = _linear_model(-1.2, -1.0, 1.0)
    everywhere = np.ones(s["t"].size, bool)
    app = apply_network(
        m,
        s["t"],
        s["dphi"],
        s["drift"],
        s["rpy"],
        s["vel"],
        s["lat"],
        s["alt"],
        unobservable=everywhere,
    )
    assert app.summary["anchors"][0]["offset_from"].startswith("segment start")
    assert app.applied.all()


# --------------------------------------------------------------------------------------------
# 3. process --nn


@pytest.fixture(scope="module")
def processed_short(tmp_path_factory):
    out = tmp_path_factory.mktemp("short")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = CliRunner().invoke(main, ["process", str(SHORT), "-o", str(out / "plain"), "-q"])
        assert r.exit_code == 0, r.output
        r = CliRunner().invoke(
            main, ["process", str(SHORT), "--nn", "paper-table1", "-o", str(out / "nn")]
        )
    assert r.exit_code == 0, r.output
    return out, r.output


def _header(p: Path) -> list[str]:
    return p.read_text().split("\n", 1)[0].split(",")


def test_process_nn_writes_both_solutions(processed_short):
    out, output = processed_short
    assert "demonstration" in output
    plain, nn = out / "plain", out / "nn"
    pinned_t = [*TRAJECTORY_COLUMNS, "gps_week", "gps_tow_s", *EXTRA_COLUMNS]
    assert _header(plain / "short.trajectory.csv") == pinned_t
    assert _header(nn / "short.trajectory.csv") == [*pinned_t, "yaw_nn_deg", "nn_applied"]
    assert _header(nn / "short.forward.csv") == pinned_t
    assert _header(nn / "short.states.csv") == [
        *STATES_COLUMNS,
        "dphi_y_body_arcmin",
        "dphi_z_nn_arcmin",
        "nn_applied",
    ]
    # the pinned columns are the same as without --nn
    a = np.genfromtxt(plain / "short.trajectory.csv", delimiter=",", skip_header=1)
    b = np.genfromtxt(nn / "short.trajectory.csv", delimiter=",", skip_header=1)
    np.testing.assert_array_equal(a, b[:, : a.shape[1]])
    applied = b[:, -1].astype(bool)
    yaw, yaw_nn = b[:, pinned_t.index("yaw_deg")], b[:, -2]
    assert applied.any() and not applied.all()
    np.testing.assert_allclose(yaw_nn[~applied], yaw[~applied], atol=2e-5)
    s = json.loads((nn / "short.summary.json").read_text())
    assert "nn" not in json.loads((plain / "short.summary.json").read_text())
    n = s["nn"]
    assert n["model"] == "paper-table1" and n["demonstration"] is True
    assert n["applied_fraction"] == pytest.approx(applied.mean(), abs=1e-3)
    assert n["criterion"]["unobservable_mask"]["window_s"] == 30.0
    assert set(n["heading_change_arcmin"]) == {"rms", "mean", "max_abs"}
    assert s["options"]["nn"] == {"model": "paper-table1", "sha256": None}


def test_process_nn_bad_model_is_one_clear_error(tmp_path):
    bad = tmp_path / "m.json"
    bad.write_text('{"format": "pickle"}')
    r = CliRunner().invoke(
        main, ["process", str(SHORT), "--nn", str(bad), "-o", str(tmp_path / "o")]
    )
    assert r.exit_code == 2 and "sinsnav: error:" in r.output and "m.json" in r.output
    assert "'--nn'" in r.output and len(r.stderr.strip().splitlines()) == 1  # a usage error
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


CHECK = """
import sys, warnings
warnings.simplefilter("ignore")
from click.testing import CliRunner
from sinsnav.cli.main import main
r = CliRunner().invoke(main, ["process", sys.argv[1], "--nn", "paper-table1", "-o", sys.argv[2],
                              "-q", "-j", "1"])
assert r.exit_code == 0, r.output
print("torch" in sys.modules)
"""


def test_process_nn_does_not_load_torch(tmp_path):
    out = subprocess.run(
        [sys.executable, "-c", CHECK, str(SHORT), str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False"]
    assert (tmp_path / "short.summary.json").is_file()


# --------------------------------------------------------------------------------------------
# 4. train-nn on logs, process outputs and the bundled samples (the README's quick start)

torch_needed = pytest.mark.skipif(
    importlib.util.find_spec("torch") is None, reason="training needs torch"
)


@torch_needed
def test_quick_start_train_on_sample_logs_then_process(tmp_path):
    logs = sorted(SAMPLES.glob("*.bin"))
    assert len(logs) >= 2
    model = tmp_path / "model.json"
    r = CliRunner().invoke(main, ["train-nn", *map(str, logs), "-o", str(model)])
    assert r.exit_code == 0, r.output
    for log in logs:  # one row each, from the truth beside it
        line = next(ln for ln in r.output.splitlines() if ln.startswith(log.stem + " "))
        assert " truth " in line and "used" in line
    assert "model written to" in r.output
    meta = json.loads(model.read_text())["metadata"]
    lo, hi = meta["input_range_rad"]
    assert lo < hi and meta["dphi_z_from"] == ["truth"]
    files = [f["path"] for i in meta["training_inputs"] for f in i["files"]]
    assert str(logs[0]) in files and str(logs[0].with_suffix(".truth.csv")) in files
    r = CliRunner().invoke(
        main, ["process", str(logs[0]), "--nn", str(model), "-o", str(tmp_path / "out")]
    )
    assert r.exit_code == 0, r.output
    s = json.loads((tmp_path / "out" / f"{logs[0].stem}.summary.json").read_text())
    assert s["nn"]["model"] == str(model) and s["options"]["nn"]["sha256"]
    assert s["nn"]["applied_fraction"] > 0


def test_inputs_process_outputs_with_and_without_truth(processed_short, tmp_path):
    out, _ = processed_short
    prefix = out / "plain" / "short"
    segs, rep = load_input(prefix)  # the summary names the log, the truth lies beside it
    assert rep.kind == "outputs+truth" and len(segs) == 1 and segs[0].kind == "truth"
    segs2, _ = load_input(str(prefix) + ".states.csv")
    np.testing.assert_array_equal(segs2[0].dphi_z, segs[0].dphi_z)
    # the same flight processed in memory gives the same segment (to the CSVs' rounding)
    segs3, rep3 = load_input(SHORT)
    assert rep3.kind == "log+truth"
    np.testing.assert_allclose(segs3[0].dphi_y, segs[0].dphi_y, atol=1e-6)
    np.testing.assert_allclose(segs3[0].dphi_z, segs[0].dphi_z, atol=3e-6)
    # without truth: the filter's heading, which a MEMS flight does not know to 0.1 deg
    copy = tmp_path / "copy"
    copy.mkdir()
    for p in (out / "plain").glob("short.*"):
        shutil.copy(p, copy / p.name)
    s = json.loads((copy / "short.summary.json").read_text())
    s["input"]["path"] = str(tmp_path / "elsewhere" / "short.bin")
    (copy / "short.summary.json").write_text(json.dumps(s))
    segs4, rep4 = load_input(copy / "short")
    assert rep4.kind == "outputs" and not segs4
    assert rep4.rows[0]["status"] == "skipped" and "not known" in rep4.rows[0]["reason"]
    # with a lax threshold the manoeuvres count
    segs5, _ = load_input(copy / "short", max_heading_sd_deg=5.0)
    assert segs5 and all(s.kind == "manoeuvre" for s in segs5)


def test_train_nn_input_errors(tmp_path):
    r = CliRunner().invoke(
        main, ["train-nn", str(SHORT.with_suffix(".truth.csv")), "-o", str(tmp_path / "m.json")]
    )
    assert r.exit_code == 1 and "truth file" in r.output
    r = CliRunner().invoke(
        main, ["train-nn", str(tmp_path / "none.bin"), "-o", str(tmp_path / "m.json")]
    )
    assert r.exit_code == 1 and "none.bin" in r.output


def test_segment_rules_temperature_and_heading(paper_flight):
    _, fs = paper_flight
    segs, rows = training_segments(fs)
    assert len(segs) == 1 and rows[0]["status"] == "used" and rows[0]["dphi_z_from"] == "truth"
    assert rows[0]["temp_rate_c_per_min"] > 0.1
    # a steady temperature: nothing to learn from
    steady = type(fs)(**{**fs.__dict__, "temp_c": np.full(fs.t.size, 30.0)})
    segs, rows = training_segments(steady)
    assert not segs and "temperature steady" in rows[0]["reason"]
    nolog = type(fs)(**{**fs.__dict__, "temp_c": np.full(fs.t.size, np.nan)})
    assert "no IMU temperature" in training_segments(nolog)[1][0]["reason"]
    # without truth, the tactical IMU of the paper scenario knows its heading to 0.1 deg only
    # after manoeuvres; the start (the increments' reference) decides
    manoeuvre = type(fs)(**{**fs.__dict__, "dphi_z_true": None})
    segs, rows = training_segments(manoeuvre)
    sd0 = fs.sd_yaw_deg[0]
    if sd0 <= MAX_HEADING_SD_DEG:
        assert segs and all(s.kind == "manoeuvre" for s in segs)
    else:
        assert not segs and "start" in rows[0]["reason"]
