"""Observability of the paper's model: the pinned ranks and null spaces (PAPER.md), the NED
form against the paper's, the per-window analysis of a flight, and the command."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner

from sinsnav.analysis.observability import (
    G0,
    R_EARTH,
    TRAJECTORY_COLUMNS,
    heading_observability,
    ned_model,
    observability_rank,
    paper_case,
    paper_model,
    read_trajectory,
    unobservable_mask,
)
from sinsnav.cli.main import main
from sinsnav.errors import MissingDataError
from sinsnav.geo.rotations import euler_to_mat
from sinsnav.nav import states
from sinsnav.nav.states import PAPER_STATE_NAMES, STATE_NAMES

G = G0
LEVEL = (0.0, 0.0, G)
ALONG_X = (2.0, 0.0, G)
ALONG_Y = (0.0, 2.0, G)

# (segments' specific force, tau_a, tau_w, rank): PAPER.md's checked cases
PINNED = [
    ([LEVEL], 100, 3600, 13),
    ([LEVEL], 300, 300, 11),
    ([LEVEL, ALONG_X], 100, 3600, 15),
    ([LEVEL, ALONG_X], 300, 300, 14),
    ([LEVEL, ALONG_X, ALONG_Y], 300, 300, 15),
    ([ALONG_X], 100, 3600, 13),
    ([ALONG_X], 300, 300, 11),
]


@pytest.mark.parametrize("accels, tau_a, tau_w, rank", PINNED)
def test_pinned_ranks(accels, tau_a, tau_w, rank):
    res = paper_case(accels, tau_a=tau_a, tau_w=tau_w)
    assert res.rank == rank
    assert res.null_space.shape == (15, 15 - rank)
    # the decision is not marginal: observable and zero singular values decades apart
    sv = res.singular_values
    assert sv[rank - 1] > 1e-3
    if rank < 15:
        assert sv[rank] < 1e-14


def test_level_flight_null_space_is_heading_and_vertical_drift():
    res = paper_case()
    assert res.rank == 13
    assert res.spans_exactly(["dphi_z", "m_wz"])
    assert res.unobservable == ["dphi_z", "m_wz"]
    assert not res.spans_exactly(["dphi_z", "m_wy"])


def test_equal_taus_mix_tilt_bias_and_drift():
    res = paper_case(tau_a=300, tau_w=300)
    assert "dphi_z" in res.unobservable and "m_wz" in res.unobservable
    # the two extra directions: tilt x with accelerometer bias y and gyro drift x (and y/x)
    extra = [d for d in res.unobservable if d not in ("dphi_z", "m_wz")]
    assert sorted(extra) == sorted(
        ["dphi_x + 9.80665 m_ay - 0.00333333 m_wx", "dphi_y - 9.80665 m_ax - 0.00333333 m_wy"]
    )
    null = res.null_space
    a, _ = paper_model(LEVEL, 300, 300)
    # unobservable subspace: A-invariant and invisible to C
    coef, *_ = np.linalg.lstsq(null, a @ null, rcond=None)
    assert np.allclose(null @ coef, a @ null, atol=1e-12)


def test_constant_horizontal_acceleration_rotation_about_f_unobservable():
    res = paper_case([ALONG_X])
    assert res.rank == 13
    # heading about the specific-force direction: dphi_z + (a_x / g) dphi_x
    assert res.unobservable[0] == f"dphi_z + {2 / G:.6g} dphi_x"


def _exact_paper(accel, tau_a, tau_w):
    sp = pytest.importorskip("sympy", reason="sympy gives the exact rational check")
    g = sp.Rational(980665, 100000)
    r = sp.Integer(6371000)
    nu2 = g / r
    eps = 3 * nu2 / r**2
    a = sp.zeros(15, 15)
    for i in range(3):
        a[i, 3 + i] = 1
        a[3 + i, 9 + i] = 1
        a[6 + i, 12 + i] = 1
        a[9 + i, 9 + i] = -sp.Integer(1) / tau_a
        a[12 + i, 12 + i] = -sp.Integer(1) / tau_w
    rv = sp.Matrix([0, 0, r])
    a[3:6, 0:3] = eps * rv * rv.T - nu2 * sp.eye(3)
    ax, ay, az = (sp.nsimplify(v) if not isinstance(v, sp.Basic) else v for v in accel)
    a[3:6, 6:9] = sp.Matrix([[0, az, -ay], [-az, 0, ax], [ay, -ax, 0]])
    c = sp.zeros(6, 15)
    c[:, :6] = sp.eye(6)
    return a, c


@pytest.mark.parametrize("accels, tau_a, tau_w, rank", PINNED)
def test_pinned_ranks_exact_rational(accels, tau_a, tau_w, rank):
    """PAPER.md's check in exact arithmetic (sympy, rationals): rank and null space."""
    sp = pytest.importorskip("sympy")
    from sympy import QQ
    from sympy.polys.matrices import DomainMatrix

    g = sp.Rational(980665, 100000)
    blocks = []
    for acc in accels:
        exact_acc = [g if v == G else sp.Rational(str(v)) for v in acc]
        a, c = _exact_paper(exact_acc, tau_a, tau_w)
        ad = DomainMatrix.from_Matrix(a).convert_to(QQ)
        m = DomainMatrix.from_Matrix(c).convert_to(QQ)
        for _ in range(15):
            blocks.append(m)
            m = m * ad
    o = DomainMatrix.vstack(*blocks)
    assert o.rank() == rank
    if rank < 15:
        exact_null = np.array(o.nullspace().to_Matrix().T.evalf(), dtype=float)
        numeric = paper_case(accels, tau_a=tau_a, tau_w=tau_w)
        # same subspace (compare projectors in the scaled coordinates)
        s = numeric.scale[:, None]
        q1, _ = np.linalg.qr(exact_null / s)
        q2, _ = np.linalg.qr(numeric.null_space / s)
        assert np.allclose(q1 @ q1.T, q2 @ q2.T, atol=1e-9)
    if accels == [LEVEL] and tau_a != tau_w:
        null = o.nullspace().to_Matrix()
        # exactly span{dphi_z, m_wz}: rows 8 and 14 only
        nonzero_rows = sorted({i for i in range(15) for j in range(null.rows) if null[j, i] != 0})
        assert [PAPER_STATE_NAMES[i] for i in nonzero_rows] == ["dphi_z", "m_wz"]


def test_ned_model_is_paper_model_in_our_axes():
    rng = np.random.default_rng(3)
    t15 = states.paper_state_transform()
    t = states.MAT_PAPER_OURS
    for _ in range(5):
        f_n = rng.normal(0, 3, 3) + (0, 0, -G)  # noqa: RUF005 (numpy addition)
        c = euler_to_mat(*rng.uniform(-1, 1, 3))
        f_ned, h_ned = ned_model(f_n, 150.0, 2000.0, mat_nb=c)
        f_pap, h_pap = paper_model(t @ f_n, 150.0, 2000.0, mat_nb=t @ c @ t)
        np.testing.assert_allclose(t15 @ f_ned @ t15, f_pap, rtol=0, atol=1e-15)
        # the measurements (position, velocity) turn alike: y_paper = T6 y_ours
        np.testing.assert_allclose(h_pap @ t15, np.kron(np.eye(2), t) @ h_ned, atol=0)
    # G_m of the paper (zeta up) equals ours (down): diag(-nu^2, -nu^2, 2 nu^2)
    f_ned, _ = ned_model()
    nu2 = G / R_EARTH
    np.testing.assert_allclose(np.diag(f_ned[3:6, 0:3]), [-nu2, -nu2, 2 * nu2], rtol=1e-12)


def test_level_flight_any_heading_ned_null_space():
    for yaw in (0.0, 0.7, 2.5):
        seg = ned_model((0, 0, -G), 100, 3600, mat_nb=euler_to_mat(0.0, 0.0, yaw))
        res = observability_rank([seg], names=STATE_NAMES)
        assert res.rank == 13
        assert res.spans_exactly(["psi_d", "bgz"])


def test_paper_axes_mapping():
    dx, dy, dz = states.paper_axes([0.1, 0.2, 0.3])
    assert (dx, dy, dz) == (0.1, -0.2, -0.3)
    psi = np.random.default_rng(0).normal(size=(4, 3))
    np.testing.assert_array_equal(states.psi_from_paper(*states.paper_axes(psi)), psi)
    assert states.STATE_NAMES[states.PSI_D] == "psi_d"
    assert len(states.STATE_NAMES) == states.N_STATES == 15
    x = np.arange(15.0)
    assert list(x[states.ATT]) == [6.0, 7.0, 8.0] and list(x[states.BG]) == [12.0, 13.0, 14.0]


# --------------------------------------------------------------------------------------------
# A flight, per window


def _flight(duration=600.0, rate=50.0, turn=(300.0, 330.0), speed=10.0, noise=0.0, seed=0):
    t = np.arange(0.0, duration, 1.0 / rate)
    yaw = np.zeros_like(t)
    a, b = turn
    w = np.pi / (b - a)
    m = (t >= a) & (t < b)
    yaw[m] = w * (t[m] - a)
    yaw[t >= b] = np.pi
    f = np.zeros((t.size, 3))
    f[:, 2] = -G
    # centripetal acceleration to the right of the velocity
    f[m, 0] = speed * w * -np.sin(yaw[m])
    f[m, 1] = speed * w * np.cos(yaw[m])
    if noise:
        f += np.random.default_rng(seed).normal(0.0, noise, f.shape)
    c = euler_to_mat(np.zeros_like(t), np.zeros_like(t), yaw)
    return t, f, c


def test_heading_observability_level_then_turn():
    t, f, c = _flight()
    res = heading_observability(t, f, c, 30.0, tau_a=100.0, tau_w=3600.0)
    assert res.t_start.size == 20
    turn = (res.t_start >= 300) & (res.t_start < 360)  # the turn's window and the next
    assert np.all(res.rank[turn] == 15)
    assert np.all(res.rank[~turn] == 13)
    assert np.all(res.heading_degree[turn] > 0.8)
    assert np.all(res.heading_degree[~turn] < 1e-6)
    assert np.all(res.heading_sd_deg[turn] < 2.0)
    np.testing.assert_allclose(res.heading_sd_deg[~turn], 10.0, atol=1e-4)
    np.testing.assert_array_equal(res.unobservable, ~turn)
    d = res.to_dict()
    assert len(d["windows"]) == 20 and d["windows"][10]["rank"] == 15
    json.dumps(d)


def test_heading_observability_equal_taus_rank():
    t, f, c = _flight()
    res = heading_observability(t, f, c, 30.0, tau_a=300.0, tau_w=300.0)
    assert set(res.rank[res.unobservable]) == {11}
    # the turn rotates the body: bias and tilt separate, heading too
    assert set(res.rank[~res.unobservable]) == {15}


def test_vibration_does_not_make_heading_observable():
    t, f, c = _flight(noise=0.5, seed=2)
    res = heading_observability(t, f, c, 30.0)
    level = res.unobservable
    assert level.sum() == 18
    assert np.all(res.rank[level] == 13)
    # f_n is taken as exact: noise left in the 5-s means passes for small manoeuvres and gives
    # a small degree (documented); the manoeuvre stands far above it
    assert np.median(res.heading_degree[level]) < 0.35
    assert np.all(res.heading_degree[~level] > 0.8)
    quiet = heading_observability(t, f - np.random.default_rng(2).normal(0, 0.5, f.shape), c)
    assert np.all(quiet.heading_degree[level] < 1e-6)


def test_unobservable_mask_per_sample():
    t, f, _ = _flight()
    m = unobservable_mask(t, f)
    assert m.shape == t.shape
    assert m[t < 300].all() and m[t >= 360].all() and not m[(t >= 300) & (t < 360)].any()
    # a change below the threshold does not count
    f2 = f.copy()
    f2[(t > 100) & (t < 110), 0] += 0.3
    assert unobservable_mask(t, f2, min_change=0.5)[t < 300].all()
    assert not unobservable_mask(t, f2, min_change=0.2)[(t > 100) & (t < 110)].any()


def test_one_hour_flight_windows():
    # A whole hour at 50 Hz in one call (its speed is measured by
    # benchmarks/bench_observability.py, not here).
    t, f, c = _flight(duration=3600.0, noise=0.3, seed=1)
    res = heading_observability(t, f, c)
    assert res.t_start.size == 120
    assert np.all(np.isfinite(res.heading_sd_deg))


def test_input_checks():
    t, f, c = _flight(duration=60.0)
    with pytest.raises(ValueError, match="f_n must have shape"):
        heading_observability(t, f[:-1], c)
    with pytest.raises(ValueError, match="strictly increasing"):
        heading_observability(t[::-1], f, c)


# --------------------------------------------------------------------------------------------
# The command


def test_command_prints_the_papers_case():
    r = CliRunner().invoke(main, ["observability"])
    assert r.exit_code == 0, r.output
    out = r.output
    assert "Rank: 13 of 15" in out
    assert "tau_a = 100 s, tau_w = 3600 s" in out
    assert "Unobservable directions" in out and "\n  dphi_z\n  m_wz\n" in out
    assert "time unit T = 30 s" in out and "below 1e-08 of the largest" in out
    assert "Singular values" in out


def test_command_json_and_segments():
    r = CliRunner().invoke(main, ["observability", "--json"])
    d = json.loads(r.output)
    assert d["rank"] == 13 and d["unobservable"] == ["dphi_z", "m_wz"]
    assert len(d["singular_values_relative"]) == 15
    args = ["observability", "--tau-a", "300", "--tau-w", "300", "--accel", "0", "0", str(G),
            "--accel", "2", "0", str(G)]  # fmt: skip
    r = CliRunner().invoke(main, [*args, "--json"])
    assert json.loads(r.output)["rank"] == 14
    r = CliRunner().invoke(main, [*args, "--accel", "0", "2", str(G)])
    assert "Rank: 15 of 15" in r.output and "none (fully observable)" in r.output


def _write_trajectory(path, t, f, yaw_deg):
    """A trajectory CSV (process's columns) whose velocity integrates the given f_n + g."""
    from sinsnav.geo.earth import gravity

    g = gravity(np.radians(47.0), 500.0)
    acc = f + np.array([0.0, 0.0, g])
    dt = np.diff(t, prepend=t[0])
    v = np.array([10.0, 0.0, 0.0]) + np.cumsum(acc * dt[:, None], axis=0)
    cols = {
        "time_s": t + 1000.0, "lat_deg": np.full_like(t, 47.0), "lon_deg": np.full_like(t, 8.0),
        "alt_m": np.full_like(t, 500.0), "vn_mps": v[:, 0], "ve_mps": v[:, 1],
        "vd_mps": v[:, 2], "roll_deg": np.zeros_like(t), "pitch_deg": np.zeros_like(t),
        "yaw_deg": yaw_deg, "sd_n_m": np.full_like(t, 0.3),
    }  # fmt: skip
    with open(path, "w") as fh:
        fh.write(",".join(cols) + "\n")
        np.savetxt(fh, np.stack(list(cols.values()), 1), delimiter=",", fmt="%.12g")


def test_command_on_a_flight(tmp_path):
    t, f, c = _flight()
    yaw = np.degrees(np.arctan2(c[:, 1, 0], c[:, 0, 0])) % 360
    _write_trajectory(tmp_path / "f1.trajectory.csv", t, f, yaw)
    prefix = str(tmp_path / "f1")
    traj = read_trajectory(prefix + ".trajectory.csv")
    assert traj["time_s"].size == t.size
    r = CliRunner().invoke(main, ["observability", prefix, "--tau-a", "100", "--tau-w", "3600"])
    assert r.exit_code == 0, r.output
    assert "Heading unobservable in 18 of 20 windows (90 %)" in r.output
    r = CliRunner().invoke(main, ["observability", prefix, "--json", "--tau-a", "100",
                                  "--tau-w", "3600"])  # fmt: skip
    d = json.loads(r.output)
    ranks = [w["rank"] for w in d["windows"]]
    assert ranks[10:12] == [15, 15] and set(ranks[:10] + ranks[12:]) == {13}
    assert d["params"]["tau_w_s"] == 3600.0
    # without options: the correlation times of the config process used (its summary)
    (tmp_path / "f1.summary.json").write_text(
        json.dumps({"config": {"imu": {"accel_bias_tau_s": 300.0, "gyro_bias_tau_s": 300.0}}})
    )
    d = json.loads(CliRunner().invoke(main, ["observability", prefix, "--json"]).output)
    assert d["params"]["tau_a_s"] == 300.0 and {w["rank"] for w in d["windows"]} == {11, 15}


def test_command_flight_errors(tmp_path):
    r = CliRunner().invoke(main, ["observability", str(tmp_path / "nope")])
    assert r.exit_code == 1
    assert "sinsnav: error:" in r.output and "nope.trajectory.csv" in r.output
    bad = tmp_path / "bad.trajectory.csv"
    bad.write_text("time_s,lat_deg\n0,1\n")
    with pytest.raises(MissingDataError, match="lacks columns lon_deg"):
        read_trajectory(bad)
    r = CliRunner().invoke(main, ["observability", str(tmp_path / "bad"), "--accel", "0", "0", "1"])
    assert r.exit_code == 2


def test_command_in_a_subprocess():
    code = "import sys; from sinsnav.cli.main import main; main(prog_name='sinsnav')"
    out = subprocess.run([sys.executable, "-c", code, "observability"], capture_output=True,
                         text=True, timeout=60)  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "Rank: 13 of 15" in out.stdout


def test_the_analysis_starts_no_numba(tmp_path):
    """The paper's case and a flight's timeline are numpy: numba's start-up (about 1 s of CPU,
    scipy.linalg included, which numba imports for its BLAS check) is not paid by the
    ``observability`` command, nor by the report's analysis of a trajectory."""
    t = np.arange(0.0, 120.0, 0.1)
    vn = 5.0 * np.sin(0.05 * t)
    head = ",".join(TRAJECTORY_COLUMNS)
    rows = [
        f"{ti:.2f},47.0,8.0,500.0,{vn:.4f},0.0,0.0,0.0,0.0,{10 * ti % 360:.2f}"
        for ti, vn in zip(t, vn, strict=True)
    ]
    traj = tmp_path / "f.trajectory.csv"
    traj.write_text(head + "\n" + "\n".join(rows) + "\n")
    code = (
        "import sys; from sinsnav.cli.main import main\n"
        "try:\n    main(prog_name='sinsnav')\n"
        "finally:\n    print('numba loaded:', 'numba' in sys.modules)"
    )
    for args in (["observability"], ["observability", str(traj)]):
        out = subprocess.run([sys.executable, "-c", code, *args], capture_output=True,
                             text=True, timeout=60)  # fmt: skip
        assert out.returncode == 0, (args, out.stderr)
        assert "numba loaded: False" in out.stdout, (args, out.stdout, out.stderr)


def test_heading_degree_matches_a_direct_gramian():
    """The vectorised Gramian against a plain loop with scipy's expm, window 1 of a flight."""
    from scipy.linalg import expm

    from sinsnav.analysis.observability import DEFAULT_PRIOR_SD

    t, f, c = _flight(duration=90.0, turn=(40.0, 50.0), noise=0.2, seed=4)
    res = heading_observability(t, f, c, 30.0, tau_a=100.0, tau_w=3600.0)
    # window 1 uses windows 0 and 1: steps of 1 s, conditions = 5-s means, boundary t = 30 s
    p = DEFAULT_PRIOR_SD
    sd0 = np.r_[[p["pos"]] * 3, [p["vel"]] * 3, p["tilt"], p["tilt"], p["heading"],
                [p["accel_bias"]] * 3, [p["gyro_drift"]] * 3]  # fmt: skip
    rinv = np.diag(np.r_[[1 / 2.0**2] * 3, [1 / 0.2**2] * 3])
    h = np.zeros((6, 15))
    h[:, :6] = np.eye(6)

    def step_phi(k):  # transition over step k ([k, k+1) s)
        seg = (t >= 5 * (k // 5)) & (t < 5 * (k // 5) + 5)
        u, _, vt = np.linalg.svd(c[seg].mean(0))
        a, _ = ned_model(f[seg].mean(0), 100.0, 3600.0, mat_nb=u @ vt)
        return expm(a)

    w = h.T @ rinv @ h
    psi = np.eye(15)
    for k in range(30, 60):
        psi = step_phi(k) @ psi
        w += psi.T @ h.T @ rinv @ h @ psi
    psi = np.eye(15)
    for k in range(29, -1, -1):
        psi = np.linalg.inv(step_phi(k)) @ psi
        w += psi.T @ h.T @ rinv @ h @ psi
    s = np.diag(sd0)
    post = np.linalg.inv(np.eye(15) + s @ w @ s)
    expected = 1.0 - np.sqrt(post[8, 8])
    assert res.heading_degree[1] > 0.5
    np.testing.assert_allclose(res.heading_degree[1], expected, rtol=1e-8)
