"""Composing the outputs: the nominal corrected by the smoothed error as the filter's own
feedback would correct it, covariances interpolated between epochs, the state at a trigger
composed exactly as the output rows."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sinsnav.geo.rotations import euler_to_mat, mat_to_quat, quat_to_mat, rotvec_to_mat
from sinsnav.nav.align import make_nav
from sinsnav.nav.filter import FilterHistory, ImuArrays, apply_correction
from sinsnav.nav.segments import EventRows
from sinsnav.nav.solution import (
    Solution,
    compose,
    event_part,
    forward_and_smoothed,
    interp_cov,
    smoothed_error_at,
)

LAT, LON, H = math.radians(47.4), math.radians(8.5), 480.0


def _nav(n: int, yaw_deg: float = 30.0) -> np.ndarray:
    nav = np.tile(
        make_nav(LAT, LON, H, np.array([5.0, -2.0, 0.3]), 0.02, -0.05, math.radians(yaw_deg)),
        (n, 1),
    )
    nav[:, 0] += np.arange(n) * 1e-7
    return nav


def _x(n: int, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return (
        rng.normal(0, 1, (n, 15)) * np.r_[[2.0] * 3, [0.1] * 3, [0.01] * 3, [1e-3] * 3, [1e-4] * 3]
    )


def test_compose_corrects_as_the_filter_feeds_back():
    """Composing error x on a nominal gives what the filter's own correction of that nominal
    by x gives (position, velocity, attitude, biases)."""
    n = 5
    nav, x = _nav(n), _x(n)
    ba, bg = np.full((n, 3), 0.01), np.full((n, 3), 2e-5)
    pdiag = np.tile(np.arange(1.0, 16.0), (n, 1))
    sol = compose(
        np.arange(n) * 0.1,
        nav,
        x,
        pdiag,
        np.tile(np.eye(3) * 1e-4, (n, 1, 1)),
        ba,
        bg,
        undulation=47.0,
        q_free=nav[:, 6:10],
    )
    for k in range(n):
        nk, bak, bgk = nav[k].copy(), ba[k].copy(), bg[k].copy()
        apply_correction(nk, bak, bgk, x[k])
        assert math.radians(sol.lat_deg[k]) == pytest.approx(nk[0], abs=1e-13)
        assert math.radians(sol.lon_deg[k]) == pytest.approx(nk[1], abs=1e-13)
        assert sol.alt_m[k] == pytest.approx(nk[2] - 47.0, abs=1e-9)  # the datum's undulation
        np.testing.assert_allclose(sol.vel[k], nk[3:6], atol=1e-12)
        r = euler_to_mat(*np.radians(sol.rpy_deg[k]))
        np.testing.assert_allclose(r, quat_to_mat(nk[6:10]), atol=1e-12)
        np.testing.assert_allclose(sol.accel_bias[k], bak, atol=1e-15)
        np.testing.assert_allclose(sol.gyro_drift[k], bgk, atol=1e-15)
    np.testing.assert_allclose(sol.sd_pos, np.sqrt(pdiag[:, :3]))
    np.testing.assert_allclose(sol.sd_gyro_drift, np.sqrt(pdiag[:, 12:15]))
    assert ((sol.rpy_deg[:, 2] >= 0) & (sol.rpy_deg[:, 2] < 360)).all()


def test_compose_vehicle_attitude_and_free_attitude_error():
    n = 3
    nav, zero = _nav(n, yaw_deg=-20.0), np.zeros((n, 15))
    args = (
        np.ones((n, 15)),
        np.tile(np.eye(3) * 1e-6, (n, 1, 1)),
        np.zeros((n, 3)),
        np.zeros((n, 3)),
        0.0,
    )
    plain = compose(np.arange(n), nav, zero, *args, q_free=nav[:, 6:10])
    np.testing.assert_allclose(plain.dphi, 0.0, atol=1e-15)
    assert plain.rpy_deg[0, 2] == pytest.approx(340.0)
    # the board trim turns the reported attitude, not the attitude-error signals
    mat_bv = euler_to_mat(0.01, 0.0, math.radians(10.0))
    trimmed = compose(np.arange(n), nav, zero, *args, q_free=nav[:, 6:10], mat_bv=mat_bv)
    np.testing.assert_allclose(
        euler_to_mat(*np.radians(trimmed.rpy_deg[0])),
        quat_to_mat(nav[0, 6:10]) @ mat_bv,
        atol=1e-12,
    )
    np.testing.assert_allclose(trimmed.dphi, 0.0, atol=1e-15)
    # a free-running attitude 1 mrad off about north: C_free = (I + [dphi x]) C
    eps = 1e-3
    c = quat_to_mat(nav[:, 6:10])
    q_free = mat_to_quat(rotvec_to_mat(np.array([eps, 0.0, 0.0])) @ c)
    off = compose(np.arange(n), nav, zero, *args, q_free=q_free)
    np.testing.assert_allclose(off.dphi, [[eps, 0, 0]] * n, atol=1e-8)


def test_interp_cov_is_the_interpolated_covariance():
    rng = np.random.default_rng(3)
    a_ = rng.normal(size=(4, 15, 15))
    pa = a_ @ np.transpose(a_, (0, 2, 1))
    b_ = rng.normal(size=(4, 15, 15))
    pb = b_ @ np.transpose(b_, (0, 2, 1))
    ia, ib, a = np.array([0, 1, 2]), np.array([1, 2, 3]), np.array([[0.0], [0.25], [1.0]])
    diag, att = interp_cov(pa, pb, ia, ib, a)
    full = (1 - a[:, :, None]) * pa[ia] + a[:, :, None] * pb[ib]
    np.testing.assert_allclose(diag, np.diagonal(full, axis1=1, axis2=2))
    np.testing.assert_allclose(att, full[:, 6:9, 6:9])


def _history(n_ep: int = 4) -> tuple[FilterHistory, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(5)
    ep_t = np.arange(n_ep) * 1.0
    nav = _nav(n_ep)
    p = np.tile(np.eye(15), (n_ep, 1, 1)) * np.arange(1.0, n_ep + 1)[:, None, None]
    out_t = np.array([0.0, 0.5, 1.0, 2.25, 3.0])
    out_epoch = np.array([0, 0, 1, 2, 3])
    out_alpha = np.array([0.0, 0.5, 0.0, 0.25, 0.0])
    hist = FilterHistory(
        ep_t,
        np.arange(n_ep) * 10,
        nav,
        np.full((n_ep, 3), 0.01),
        np.full((n_ep, 3), 1e-5),
        p * 2.0,
        p,
        np.tile(np.eye(15), (n_ep, 1, 1)),
        _x(n_ep, 7),
        out_t,
        _nav(out_t.size),
        out_epoch,
        out_alpha,
    )
    xs = _x(n_ep, 9)
    ps = p * 0.5 + 0.01 * rng.normal(size=(n_ep, 15, 15))
    ps = 0.5 * (ps + np.transpose(ps, (0, 2, 1)))
    return hist, xs, ps


def test_smoothed_error_between_epochs():
    """At an epoch: the smoothed error after its update; between epochs e and e+1: linear
    towards the error before the update at e+1 (the smoothed error plus the correction)."""
    hist, xs, _ = _history()
    e = np.array([1, 1, 3])
    a = np.array([[0.0], [0.5], [0.7]])
    x, e1 = smoothed_error_at(hist, xs, e, a)
    assert e1.tolist() == [2, 2, 3]  # the last epoch has no successor
    np.testing.assert_allclose(x[0], xs[1])
    np.testing.assert_allclose(x[1], 0.5 * xs[1] + 0.5 * (xs[2] + hist.dx[2]))
    np.testing.assert_allclose(x[2], 0.3 * xs[3] + 0.7 * (xs[3] + hist.dx[3]))


def test_forward_is_the_nominal_and_smoothed_adds_the_error():
    hist, xs, ps = _history()
    fwd, smo = forward_and_smoothed(hist, xs, ps, hist.out_nav[:, 6:10], undulation=0.0)
    zero = compose(
        hist.out_t,
        hist.out_nav,
        np.zeros((5, 15)),
        np.ones((5, 15)),
        np.tile(np.eye(3), (5, 1, 1)),
        hist.ba[hist.out_epoch],
        hist.bg[hist.out_epoch],
        0.0,
        hist.out_nav[:, 6:10],
    )
    np.testing.assert_array_equal(fwd.lat_deg, zero.lat_deg)
    np.testing.assert_array_equal(fwd.rpy_deg, zero.rpy_deg)
    # forward sds: between the posterior at e and the prior at e+1 (row 1: half-way in epoch 0)
    np.testing.assert_allclose(fwd.sd_pos[1], np.sqrt(0.5 * 1.0 + 0.5 * 4.0))
    e, a = hist.out_epoch, hist.out_alpha[:, None]
    x, _ = smoothed_error_at(hist, xs, e, a)
    assert np.abs(smo.lat_deg - fwd.lat_deg).max() * 111e3 > 0.5  # metres: x moved it
    want = compose(
        hist.out_t,
        hist.out_nav,
        x,
        *interp_cov(ps, ps, e, np.minimum(e + 1, 3), a),
        hist.ba[e],
        hist.bg[e],
        0.0,
        hist.out_nav[:, 6:10],
    )
    for k in Solution.__dataclass_fields__:
        np.testing.assert_array_equal(getattr(smo, k), getattr(want, k), err_msg=k)


def test_event_part_at_an_output_row_is_that_row():
    """A trigger at the instant of an output row gets exactly the row's smoothed solution."""
    hist, xs, ps = _history()
    rows = EventRows(
        np.array([0, 1]),
        hist.out_t[[1, 3]],
        hist.out_nav[[1, 3]],
        hist.out_epoch[[1, 3]],
        hist.out_alpha[[1, 3]],
        hist.out_nav[[1, 3], 6:10],
    )
    t = np.linspace(-1, 4, 51)
    imu = ImuArrays(t, np.tile([0.01, -0.02, 0.1], (t.size, 1)), np.zeros((t.size, 3)), False)
    part = event_part(rows, hist, xs, ps, imu, 0.0, None)
    _, smo = forward_and_smoothed(hist, xs, ps, hist.out_nav[:, 6:10], 0.0)
    for k in ("lat_deg", "lon_deg", "alt_m", "vel", "rpy_deg", "sd_pos", "sd_rpy_deg"):
        np.testing.assert_allclose(
            getattr(part.sol, k), getattr(smo, k)[[1, 3]], rtol=1e-12, atol=1e-12, err_msg=k
        )
    assert part.cov9.shape == (2, 9, 9) and part.omega_n.shape == (2, 3)
    np.testing.assert_allclose(
        np.sqrt(np.diagonal(part.cov9, axis1=1, axis2=2))[:, :3], part.sol.sd_pos
    )


def test_concat_keeps_every_field():
    hist, xs, ps = _history()
    _, smo = forward_and_smoothed(hist, xs, ps, hist.out_nav[:, 6:10], 0.0)
    both = Solution.concat([smo, smo])
    for k in Solution.__dataclass_fields__:
        assert getattr(both, k).shape[0] == 2 * getattr(smo, k).shape[0], k


def test_rows_composed_in_blocks_and_history_without_smoother_terms(monkeypatch):
    """Composing the rows in blocks, from a history whose smoother-only arrays were dropped,
    gives exactly the solutions of one block from the full history."""
    from sinsnav.nav import solution as sol_mod

    hist, xs, ps = _history()
    q_free = hist.out_nav[:, 6:10]
    want = forward_and_smoothed(hist, xs, ps, q_free, 0.0)
    small = hist.without_smoother_terms()
    assert small.p_prior.shape == small.p_post.shape == small.phi.shape == (0, 15, 15)
    monkeypatch.setattr(sol_mod, "COMPOSE_ROWS", 2)  # 5 rows: blocks of 2, 2, 1
    got = forward_and_smoothed(small, xs, ps, q_free, 0.0)
    for w, g in zip(want, got, strict=True):
        for k in Solution.__dataclass_fields__:
            np.testing.assert_array_equal(getattr(g, k), getattr(w, k), err_msg=k)
