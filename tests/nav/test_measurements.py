"""The measurement models of sinsnav.nav.measurements: each one's innovation h(x), H, R and
gate, and H (lever arm included) against the numerical Jacobian of its innovation."""

import math

import numpy as np
import pytest
from scipy.stats import chi2

from sinsnav.geo import earth
from sinsnav.geo.rotations import euler_to_mat, rotvec_to_mat
from sinsnav.nav.measurements import (
    GATE_1DOF,
    GATE_3DOF,
    BaroHeight,
    EpochContext,
    GnssPosition,
    GnssVelocity,
    ZeroVelocity,
    baro_offset,
)
from sinsnav.nav.states import ATT, BG, N_STATES, POS, VEL

LAT, LON, H = math.radians(47.0), math.radians(8.0), 500.0
LEVER = np.array([0.3, -0.2, -0.5])  # antenna in the body (FRD), m


def _ctx(
    t=10.0,
    vel=(4.0, -3.0, 0.5),
    rpy=(0.1, -0.05, 2.0),
    omega=(0.2, -0.1, 0.4),
    accel=(0.3, 0.2, -0.1),
):
    nav = np.zeros(10)
    nav[:3] = [LAT, LON, H]
    nav[3:6] = vel
    return EpochContext(
        t=t, nav=nav, mat_nb=euler_to_mat(*rpy), omega_b=np.array(omega), accel_n=np.array(accel)
    )


def _offset(lat, lon, h, d_ned):
    """The point d_ned (small NED metres) from (lat, lon, h), by the radii of curvature."""
    rm, rn = earth.radii(lat)
    return (lat + d_ned[0] / (rm + h), lon + d_ned[1] / ((rn + h) * math.cos(lat)), h - d_ned[2])


def _perturbed(ctx, dx):
    """The context of a nominal state with the error dx (15,) (the filter's definitions: INS
    minus truth; mat_nb_est = (I + [psi x]) mat_nb; the rate carries the gyro drift)."""
    lat, lon, h = _offset(ctx.nav[0], ctx.nav[1], ctx.nav[2], dx[POS])
    nav = ctx.nav.copy()
    nav[:3] = lat, lon, h
    nav[3:6] = ctx.nav[3:6] + dx[VEL]
    return EpochContext(
        t=ctx.t,
        nav=nav,
        mat_nb=rotvec_to_mat(dx[ATT]) @ ctx.mat_nb,
        omega_b=ctx.omega_b + dx[BG],
        accel_n=ctx.accel_n,
    )


def _numerical_jacobian(source, j, ctx):
    eps = np.r_[[1e-3] * 3, [1e-4] * 3, [1e-6] * 3, [1e-5] * 3, [1e-6] * 3]
    cols = []
    for k in range(N_STATES):
        dx = np.zeros(N_STATES)
        dx[k] = eps[k]
        up = source.evaluate(j, _perturbed(ctx, dx))[0]
        down = source.evaluate(j, _perturbed(ctx, -dx))[0]
        cols.append((up - down) / (2 * eps[k]))
    return np.array(cols).T


def _gnss_position(ctx, fix_dt=0.0, d_ned=(0.0, 0.0, 0.0)):
    """A fix fix_dt before the epoch at the antenna of the nominal state plus d_ned."""
    antenna = ctx.mat_nb @ LEVER + np.asarray(d_ned) - ctx.nav[3:6] * fix_dt
    lat, lon, h = _offset(LAT, LON, H, antenna)
    return GnssPosition([ctx.t - fix_dt], [lat], [lon], [h], [[1.5, 1.5, 3.0]], LEVER)


def test_gnss_position_innovation_is_ins_minus_gnss_at_the_antenna():
    ctx = _ctx()
    nu, H_, R = _gnss_position(ctx).evaluate(0, ctx)
    np.testing.assert_allclose(nu, 0.0, atol=1e-6)  # the fix is where the antenna is
    nu, _, _ = _gnss_position(ctx, d_ned=(2.0, -1.0, 0.5)).evaluate(0, ctx)
    np.testing.assert_allclose(nu, [-2.0, 1.0, -0.5], atol=1e-6)  # the INS is behind the fix
    # a fix 0.2 s before the epoch: the INS position is moved back by its velocity
    nu, _, _ = _gnss_position(ctx, fix_dt=0.2).evaluate(0, ctx)
    np.testing.assert_allclose(nu, 0.0, atol=1e-6)
    np.testing.assert_allclose(R, np.diag([1.5**2, 1.5**2, 9.0]))
    assert H_.shape == (3, N_STATES)


def test_gnss_position_H_with_the_lever_arm_against_its_numerical_jacobian():
    ctx = _ctx()
    src = _gnss_position(ctx)
    _, H_, _ = src.evaluate(0, ctx)
    np.testing.assert_allclose(H_[:, POS], np.eye(3))
    assert np.abs(H_[:, ATT]).max() > 0.3  # the lever arm's attitude term is there
    np.testing.assert_allclose(_numerical_jacobian(src, 0, ctx), H_, atol=1e-6)


def test_gnss_position_H_neglects_the_velocity_over_the_fix_delay():
    """With the fix dt before the epoch the innovation also depends on the velocity error
    (-dt per m/s); H leaves that out (dt is at most half a filter interval)."""
    ctx = _ctx()
    src = _gnss_position(ctx, fix_dt=0.1)
    _, H_, _ = src.evaluate(0, ctx)
    expect = H_.copy()
    expect[:, VEL] = -0.1 * np.eye(3)
    np.testing.assert_allclose(_numerical_jacobian(src, 0, ctx), expect, atol=1e-6)


def _gnss_velocity(ctx, fix_dt=0.0, d_ned=(0.0, 0.0, 0.0)):
    antenna_v = (
        ctx.nav[3:6]
        - ctx.accel_n * fix_dt
        + ctx.mat_nb @ np.cross(ctx.omega_b, LEVER)
        + np.asarray(d_ned)
    )
    return GnssVelocity([ctx.t - fix_dt], [antenna_v], [[0.1, 0.1, 0.2]], LEVER)


def test_gnss_velocity_innovation_and_lever_arm_rate():
    ctx = _ctx(omega=(0.0, 0.0, 1.0), rpy=(0.0, 0.0, 0.0))
    # turning at 1 rad/s about down, an antenna 1 m forward moves 1 m/s to the right (east)
    src = GnssVelocity(
        [ctx.t],
        [ctx.nav[3:6] + [0.0, 1.0, 0.0]],  # noqa: RUF005 (numpy addition)
        [[0.1, 0.1, 0.2]],
        [1.0, 0.0, 0.0],
    )
    nu, _, R = src.evaluate(0, ctx)
    np.testing.assert_allclose(nu, 0.0, atol=1e-12)
    np.testing.assert_allclose(R, np.diag([0.01, 0.01, 0.04]))
    ctx = _ctx()
    nu, _, _ = _gnss_velocity(ctx, fix_dt=0.15, d_ned=(0.2, 0.0, -0.1)).evaluate(0, ctx)
    np.testing.assert_allclose(nu, [-0.2, 0.0, 0.1], atol=1e-12)


def test_gnss_velocity_H_with_the_lever_arm_against_its_numerical_jacobian():
    ctx = _ctx()
    src = _gnss_velocity(ctx)
    _, H_, _ = src.evaluate(0, ctx)
    assert np.abs(H_[:, BG]).max() > 0.3 and np.abs(H_[:, ATT]).max() > 0.05
    np.testing.assert_allclose(_numerical_jacobian(src, 0, ctx), H_, atol=1e-7)


def test_zero_velocity():
    ctx = _ctx()
    src = ZeroVelocity([ctx.t], sd_mps=0.05)
    nu, H_, R = src.evaluate(0, ctx)
    np.testing.assert_array_equal(nu, ctx.nav[3:6])
    np.testing.assert_allclose(R, np.eye(3) * 0.05**2)
    np.testing.assert_allclose(_numerical_jacobian(src, 0, ctx), H_, atol=1e-9)
    assert src.gate == GATE_3DOF


def test_baro_height():
    ctx = _ctx(vel=(0.0, 0.0, -2.0))  # climbing at 2 m/s
    src = BaroHeight([ctx.t - 0.5], [H - 1.0 + 3.0], sd_m=1.5)  # a sample half a second ago
    nu, H_, R = src.evaluate(0, ctx)
    # the INS back at the sample's instant: 1 m lower, H - 1; 3 m below the baro: a down
    # error of +3 m
    np.testing.assert_allclose(nu, [3.0])
    np.testing.assert_allclose(R, [[2.25]])
    assert H_.shape == (1, N_STATES) and H_[0, POS.start + 2] == 1.0 and H_.sum() == 1.0
    assert src.gate == math.inf  # never rejected: it holds the vertical when GNSS is rejected


def test_gates_are_the_chi_square_quantiles():
    assert GATE_3DOF == pytest.approx(chi2.isf(1e-4, 3), abs=0.01)  # noqa: SIM300 (pytest's form)
    assert GATE_1DOF == pytest.approx(chi2.isf(1e-4, 1), abs=0.01)  # noqa: SIM300 (pytest's form)
    # a 50 m glitch against a 1.5 / 1.5 / 3 m fix is rejected; a 3-sigma one is not
    ctx = _ctx()
    src = _gnss_position(ctx, d_ned=(50.0, 0.0, 0.0))
    nu, _, R = src.evaluate(0, ctx)
    assert nu @ np.linalg.solve(R, nu) > src.gate
    nu, _, R = _gnss_position(ctx, d_ned=(3 * 1.5, 0.0, 0.0)).evaluate(0, ctx)
    assert nu @ np.linalg.solve(R, nu) < src.gate
    # used as the filter uses it: Gaussian innovations exceed it once in 10^4
    rng = np.random.default_rng(0)
    z = rng.standard_normal((400_000, 3))
    assert np.mean(np.sum(z**2, axis=1) > GATE_3DOF) == pytest.approx(1e-4, abs=5e-5)


def test_baro_offset_is_a_robust_median():
    rng = np.random.default_rng(1)
    t = np.arange(60.0)
    baro = 100.0 + 0.1 * t
    h = baro + 48.0 + rng.normal(0, 0.5, t.size)
    v_acc = np.full(t.size, 2.0)
    h[10:20] += 40.0  # glitching fixes, and they say so
    v_acc[10:20] = 30.0
    assert baro_offset(t, h, v_acc, t, baro) == pytest.approx(48.0, abs=0.3)
    assert baro_offset(t[:4], h[:4], v_acc[:4], t, baro) is None  # too few fixes
    assert baro_offset(t, h, np.full(t.size, np.nan), t, baro) == pytest.approx(48.0, abs=0.5)
