"""The analytic trajectory and its inverse kinematics: exact derivatives, continuity, rest."""

from __future__ import annotations

import numpy as np
import pytest

from sinsnav.geo import earth
from sinsnav.geo.rotations import euler_to_mat
from sinsnav.sim import simulate_flight, trajectory
from sinsnav.sim.scenarios import SCENARIOS, build_trajectory, resolve_scenario
from sinsnav.sim.trajectory import Planner, hermite_coefficients


def _d4(y: np.ndarray, dt: float) -> np.ndarray:
    """Fourth-order central first derivative of samples (interior points 2..n-3)."""
    return (y[:-4] - 8 * y[1:-3] + 8 * y[3:-1] - y[4:]) / (12 * dt)


def test_hermite_segment_meets_its_end_conditions():
    start = np.array([1.0, 2.0, -0.5, 0.3, 0.1])
    end = np.array([-4.0, 0.5, 0.2, -0.1, 0.05])
    T = 7.5
    c = hermite_coefficients(start, end, T)
    p = np.polynomial.Polynomial(c)
    for k in range(5):
        d = p.deriv(k) if k else p
        assert d(0.0) / T**k == pytest.approx(start[k], abs=1e-12)
        assert d(1.0) / T**k == pytest.approx(end[k], abs=1e-12)


@pytest.fixture(scope="module")
def traj():
    return build_trajectory(resolve_scenario("short"))


def test_rate_differences_converge(traj, monkeypatch):
    """The central difference of roll and pitch: halving or doubling its step changes the
    angular rate by less than 1e-10 rad/s (the half step's round-off, ~3e-11, dominates)."""
    t = np.linspace(traj.t_start, traj.t_end, 20001)
    ref = traj.evaluate(t).gyro
    for step in (trajectory.DIFF_STEP_S / 2, trajectory.DIFF_STEP_S * 2):
        monkeypatch.setattr(trajectory, "DIFF_STEP_S", step)
        assert np.abs(traj.evaluate(t).gyro - ref).max() < 1e-10


def test_rates_match_a_dense_difference(traj):
    """An independent check of the Euler rates: Richardson-extrapolated differences of the
    evaluated Euler angles at +-1 ms and +-2 ms, away from the segment knots."""
    t = np.linspace(traj.t_start + 1, traj.t_end - 1, 3001)
    knots = np.array([s.t_start_s for s in traj.segments])
    t = t[np.min(np.abs(t[:, None] - knots[None, :]), axis=1) > 0.01]
    k = traj.evaluate(t)
    h = 1e-3
    e = {o: traj.evaluate(t + o * h) for o in (-2, -1, 1, 2)}
    for i, name in enumerate(("roll", "pitch", "yaw")):
        ang = {o: getattr(e[o], name) for o in e}
        d = (ang[-2] - 8 * ang[-1] + 8 * ang[1] - ang[2]) / (12 * h)
        assert np.abs(d - k.euler_rates[:, i]).max() < 1e-9


def test_continuity_at_knots(traj):
    """Position C^4: state, specific force and angular rate are continuous at every knot."""
    knots = np.array([s.t_start_s for s in traj.segments[1:]])
    eps = 1e-7
    a, b = traj.evaluate(knots - eps), traj.evaluate(knots + eps)
    assert np.abs(a.vel_ned - b.vel_ned).max() < 1e-6
    assert np.abs(a.acc_ned - b.acc_ned).max() < 1e-6
    assert np.abs(a.accel - b.accel).max() < 1e-6
    assert np.abs(a.gyro - b.gyro).max() < 1e-8
    # and the angular acceleration (the rate is C^1): one-sided slopes agree
    h = 1e-3
    sa = (traj.evaluate(knots).gyro - traj.evaluate(knots - h).gyro) / h
    sb = (traj.evaluate(knots + h).gyro - traj.evaluate(knots).gyro) / h
    assert np.abs(sa - sb).max() < 1e-3


def test_truth_velocity_is_the_derivative_of_truth_position(short_flight):
    tr = short_flight.truth
    dt = 1.0 / short_flight.scenario.imu_rate_hz
    lat, lon = np.radians(tr.lat_deg), np.radians(tr.lon_deg)
    h = tr.height_m
    rm, rn = earth.radii(lat[2:-2])
    vn = (rm + h[2:-2]) * _d4(lat, dt)
    ve = (rn + h[2:-2]) * np.cos(lat[2:-2]) * _d4(lon, dt)
    vd = -_d4(h, dt)
    err = np.column_stack([vn, ve, vd]) - tr.vel_ned[2:-2]
    assert np.abs(err).max() < 2e-5  # m/s; round-off of 1e-14 deg over 5 ms and dt^4 terms
    # and the truth's alt is MSL: ellipsoidal minus the undulation
    assert np.allclose(tr.height_m - tr.alt_m, short_flight.scenario.undulation_m)


def test_attitude_rates_match_the_error_free_gyro(short_flight):
    """d(Euler)/dt of the truth angles, mapped to body rates, equal gyro_true minus the Earth
    and transport rates in the body frame."""
    tr = short_flight.truth
    dt = 1.0 / short_flight.scenario.imu_rate_hz
    r, p = np.radians(tr.roll_deg), np.radians(tr.pitch_deg)
    y = np.unwrap(np.radians(tr.yaw_deg))
    dr, dp, dy = _d4(r, dt), _d4(p, dt), _d4(y, dt)
    r, p = r[2:-2], p[2:-2]
    w_nb = np.column_stack(
        [
            dr - dy * np.sin(p),
            dp * np.cos(r) + dy * np.sin(r) * np.cos(p),
            -dp * np.sin(r) + dy * np.cos(r) * np.cos(p),
        ]
    )
    lat = np.radians(tr.lat_deg[2:-2])
    h = tr.height_m[2:-2]
    v = tr.vel_ned[2:-2]
    w_in = earth.earth_rate_n(lat) + earth.transport_rate_n(lat, h, v)
    mat_nb = euler_to_mat(r, p, y[2:-2])
    expected = tr.gyro_true[2:-2] - np.einsum("nji,nj->ni", mat_nb, w_in)
    err = np.abs(w_nb - expected)
    # Sampled differences are exact to dt^4 in the segments; across a knot the attitude is
    # C^2, so a stencil that straddles one errs by ~dt^2 * jump(d3/dt3).
    t = tr.t[2:-2]
    knots = np.array([s.t_start_s for s in short_flight.segments])
    near = np.min(np.abs(t[:, None] - knots[None, :]), axis=1) < 2.5 * dt
    assert err[~near].max() < 2e-8
    assert err.max() < 2e-6


def test_at_rest_the_accelerometer_reads_minus_gravity(short_flight):
    tr = short_flight.truth
    sc = short_flight.scenario
    rest = tr.t < sc.log_start_s + sc.ground_s - 0.5
    assert rest.sum() > 1000
    assert np.abs(tr.vel_ned[rest]).max() == 0.0
    lat = np.radians(tr.lat_deg[rest])
    g = earth.gravity(lat, tr.height_m[rest])
    mat_nb = tr.mat_nb(rest)
    f_n = np.einsum("nij,nj->ni", mat_nb, tr.accel_true[rest])
    assert np.abs(f_n[:, :2]).max() < 1e-12
    assert np.abs(f_n[:, 2] + g).max() < 1e-12
    w_n = np.einsum("nij,nj->ni", mat_nb, tr.gyro_true[rest])
    assert np.abs(w_n - earth.earth_rate_n(lat)).max() < 1e-15  # rad/s, earth rate 7e-5
    # standing "level-ish": the scenario's ground tilt
    assert tr.roll_deg[rest] == pytest.approx(sc.ground_tilt_deg[0], abs=1e-9)
    assert tr.pitch_deg[rest] == pytest.approx(sc.ground_tilt_deg[1], abs=1e-9)


def test_multicopter_attitude_and_sideways_flight(short_flight):
    """In flight (off the ground) body z is along minus the specific force; in the sideways
    segment the course differs from the heading by about 90 deg."""
    tr = short_flight.truth
    air = np.zeros(tr.t.size, bool)
    side = np.zeros(tr.t.size, bool)
    segs = short_flight.segments
    for i, s in enumerate(segs):
        inside = (tr.t > s.t_start_s) & (tr.t < s.t_end_s)
        if s.kind not in ("ground", "liftoff", "touchdown"):
            air |= inside
        if s.kind == "cruise" and segs[i - 1].kind == "sideways":
            side |= inside
    f_n = np.einsum("nij,nj->ni", tr.mat_nb(air), tr.accel_true[air])
    z_n = tr.mat_nb(air)[:, :, 2]
    cosang = -np.einsum("ni,ni->n", f_n, z_n) / np.linalg.norm(f_n, axis=1)
    assert cosang.min() > 1 - 1e-14
    speed = np.hypot(tr.vel_ned[:, 0], tr.vel_ned[:, 1])
    moving = side & (speed > 1.0)
    assert moving.sum() > 100
    course = np.degrees(np.arctan2(tr.vel_ned[moving, 1], tr.vel_ned[moving, 0]))
    diff = (course - tr.yaw_deg[moving] + 180) % 360 - 180
    assert np.abs(np.abs(diff) - 90).max() < 1.0


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_every_scenario_builds_its_pattern(name):
    sc = resolve_scenario(name)
    tr = build_trajectory(sc)
    assert tr.t_start == sc.log_start_s
    assert tr.t_end == pytest.approx(sc.log_start_s + sc.duration_s)
    kinds = [s.kind for s in tr.segments]
    assert kinds[0] == "ground" and tr.segments[0].duration_s >= 60.0
    assert kinds[-1] == "ground" and tr.segments[-1].duration_s >= 10.0
    assert {"liftoff", "climb", "descent", "touchdown", "turn"} <= set(kinds)
    if sc.trajectory == "mission":
        assert {"hover", "cruise", "accel", "sideways", "goto"} <= set(kinds)
    t = np.arange(tr.t_start, tr.t_end, 0.1)
    k = tr.evaluate(t)
    assert np.degrees(np.abs(k.roll)).max() < 25 and np.degrees(np.abs(k.pitch)).max() < 25
    assert np.degrees(np.abs(k.omega_nb_b)).max() < 40  # deg/s


def test_track_seed_varies_the_pattern():
    a = build_trajectory(resolve_scenario("paper", duration_s=900))
    b = build_trajectory(resolve_scenario("paper", duration_s=900, track_seed=4))
    c = build_trajectory(resolve_scenario("paper", duration_s=900, track_seed=4))
    t = np.arange(a.t_start, a.t_end, 1.0)
    assert not np.allclose(a.evaluate(t).lat, b.evaluate(t).lat)
    assert np.array_equal(b.evaluate(t).lat, c.evaluate(t).lat)


def test_planner_refuses_a_hold_in_motion():
    pl = Planner(0.0, 0.0)
    pl.change_velocity(5.0, 0.0, 3.0)
    with pytest.raises(ValueError):
        pl.hold(1.0)


def test_short_patterns_for_quick_tests():
    """Other modules' tests shorten the 'short' pattern (ground 5 s, 5 m up)."""
    r = simulate_flight(
        "short", 1, duration_s=115.0, ground_s=5.0, altitude_m=5.0, imu_rate_hz=100.0
    )
    assert r.truth.time_us.size == 11500
