"""The 15-state error model against the paper's A (eq. 7) and against finite differences of the
strapdown."""

import math

import numpy as np
from scipy.linalg import expm

from sinsnav.geo import earth
from sinsnav.geo.rotations import euler_to_mat, mat_to_quat, quat_to_mat
from sinsnav.nav import strapdown
from sinsnav.nav.error_model import continuous_f, paper_blocks
from sinsnav.nav.states import ATT, BA, BG, POS, VEL, paper_state_transform


def paper_A(a, B_m, r, g, tau_a, tau_w):
    """A of the paper's eq. 7 exactly as PAPER.md writes it (frame with zeta up)."""
    nu2 = g / r
    rv = np.array([0.0, 0.0, r])
    G_m = 3 * nu2 / r**2 * np.outer(rv, rv) - nu2 * np.eye(3)
    ax, ay, az = a
    A_i = np.array([[0, az, -ay], [-az, 0, ax], [ay, -ax, 0]])
    A = np.zeros((15, 15))
    A[0:3, 3:6] = np.eye(3)
    A[3:6, 0:3] = G_m
    A[3:6, 6:9] = A_i
    A[3:6, 9:12] = B_m
    A[6:9, 12:15] = B_m
    A[9:12, 9:12] = -np.eye(3) / tau_a
    A[12:15, 12:15] = -np.eye(3) / tau_w
    return A


def test_F_reduces_to_paper_A_without_earth_and_transport_rate():
    lat, h = math.radians(50.0), 300.0
    c_nb = euler_to_mat(0.1, -0.2, 2.0)
    f_n = np.array([1.5, -0.7, -9.7])
    tau_a, tau_w = 100.0, 3600.0
    F = continuous_f(lat, h, np.array([10.0, 5.0, -1.0]), c_nb, f_n, tau_a, tau_w, False)
    rm, rn = earth.radii(lat)
    r = math.sqrt(rm * rn) + h
    g = earth.gravity(lat, h)
    T15 = paper_state_transform()
    T = T15[:3, :3]
    A = paper_A(T @ f_n, T @ c_nb @ T, r, g, tau_a, tau_w)
    np.testing.assert_allclose(T15 @ F @ T15, A, atol=1e-15, rtol=1e-12)
    # and block by block, in our own frame
    b = paper_blocks(F)
    np.testing.assert_allclose(
        b["A_i"], -np.array([[0, -f_n[2], f_n[1]], [f_n[2], 0, -f_n[0]], [-f_n[1], f_n[0], 0]])
    )
    np.testing.assert_allclose(b["B_m_a"], c_nb)
    np.testing.assert_allclose(b["B_m_w"], c_nb)


def test_F_with_earth_rate_has_the_coupling_terms():
    lat, h = math.radians(50.0), 0.0
    F = continuous_f(lat, h, np.zeros(3), np.eye(3), np.array([0, 0, -9.81]), 100.0, 3600.0, True)
    w = earth.OMEGA_IE
    # attitude rows: -[w_ie x]; w_ie = (w cos lat, 0, -w sin lat)
    np.testing.assert_allclose(F[ATT, ATT][0, 1], -w * math.sin(lat), rtol=1e-12)
    np.testing.assert_allclose(F[ATT, ATT][1, 0], w * math.sin(lat), rtol=1e-12)
    # Coriolis in the velocity rows: -[2 w_ie x]
    np.testing.assert_allclose(F[VEL, VEL][1, 2], 2 * w * math.cos(lat), rtol=1e-12)
    assert F[POS, VEL].tolist() == np.eye(3).tolist()
    assert np.all(np.diag(F[BA, BA]) == -1 / 100.0)
    assert np.all(np.diag(F[BG, BG]) == -1 / 3600.0)


# ---- F against finite differences of the strapdown -------------------------------------------
#
# Two runs of the nonlinear mechanisation (sinsnav.nav.strapdown.step) with the same IMU data
# for 20 s: one from the nominal state, one from the nominal state with a small error in one
# of the 15 states (a bias error: added to the IMU data the run integrates). The error at the
# end, per unit of the initial error (central differences), is a column of the transition
# matrix; the model's is the product of expm(F dt) along the nominal run (F at each step's
# midpoint). Errors are taken as the psi-angle model defines them: position and velocity in
# the computer frame (the frame at the erroneous position, rotated by d_theta from the true
# one), attitude as psi with mat_nb_est = (I + [psi x]) mat_nb_true in that frame.

FD_T_S, FD_RATE_HZ = 20.0, 100.0
FD_EPS = np.r_[[1.0] * 3, [0.01] * 3, [1e-4] * 3, [1e-3] * 3, [1e-5] * 3]
TAU_NONE = 1e12  # s: the Gauss-Markov decay of the biases is not part of the mechanisation


def _fd_imu():
    n = int(FD_T_S * FD_RATE_HZ) + 1
    t = np.arange(n) / FD_RATE_HZ
    gyro = np.tile([0.03, -0.02, 0.15], (n, 1))  # turning and rolling, rad/s
    accel = np.tile([0.8, 0.4, -9.5], (n, 1))  # accelerating, m/s^2
    nav0 = np.zeros(10)
    nav0[:3] = [math.radians(50.0), math.radians(30.0), 300.0]
    nav0[3:6] = [12.0, -5.0, 0.5]
    nav0[6:] = mat_to_quat(euler_to_mat(0.1, -0.05, 1.0))
    return t, gyro, accel, nav0


def _frame_rotation(nav, dr):
    """d_theta: the rotation of the NED frame at nav + dr (NED metres) against nav's."""
    rm, rn = earth.radii(nav[0])
    return np.array(
        [dr[1] / (rn + nav[2]), -dr[0] / (rm + nav[2]), -dr[1] * math.tan(nav[0]) / (rn + nav[2])]
    )


def _with_error(nav, dx):
    """The nominal state with the psi-angle model's error dx (15,) (biases aside)."""
    rm, rn = earth.radii(nav[0])
    out = nav.copy()
    out[0] += dx[0] / (rm + nav[2])
    out[1] += dx[1] / ((rn + nav[2]) * math.cos(nav[0]))
    out[2] -= dx[2]
    dth = _frame_rotation(nav, dx[POS])
    out[3:6] = nav[3:6] - np.cross(dth, nav[3:6]) + dx[VEL]
    q = strapdown.quat_mult(strapdown.rotvec_quat(-dth), nav[6:])
    out[6:] = strapdown.quat_mult(strapdown.rotvec_quat(dx[ATT]), q)
    return out


def _error(est, ref):
    """The psi-angle model's navigation error (9,) of est against ref."""
    rm, rn = earth.radii(ref[0])
    dr = np.array(
        [
            (est[0] - ref[0]) * (rm + ref[2]),
            (est[1] - ref[1]) * (rn + ref[2]) * math.cos(ref[0]),
            -(est[2] - ref[2]),
        ]
    )
    dth = _frame_rotation(ref, dr)
    m = quat_to_mat(est[6:]) @ quat_to_mat(ref[6:]).T  # = I + [(psi - d_theta) x]
    phi = 0.5 * np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])
    return np.r_[dr, est[3:6] - ref[3:6] + np.cross(dth, ref[3:6]), phi + dth]


def _run(nav, imu, ba, bg, transition=False):
    t, gyro, accel = imu
    nav = nav.copy()
    phi = np.eye(15)
    for i in range(1, t.size):
        before = nav.copy()
        dt, dv_n = strapdown.step(nav, t, gyro, accel, False, i, bg, ba)
        if transition:
            mid = 0.5 * (before + nav)
            mat = quat_to_mat(mid[6:] / np.linalg.norm(mid[6:]))
            F = continuous_f(mid[0], mid[2], mid[3:6], mat, dv_n / dt, TAU_NONE, TAU_NONE, True)
            phi = expm(F * dt) @ phi
    return nav, phi


def test_F_against_finite_differences_of_the_strapdown():
    t, gyro, accel, nav0 = _fd_imu()
    imu = (t, gyro, accel)
    ref, phi = _run(nav0, imu, np.zeros(3), np.zeros(3), transition=True)
    fd = np.zeros((9, 15))
    for k in range(15):
        ends = []
        for sign in (1.0, -1.0):
            dx = np.zeros(15)
            dx[k] = sign * FD_EPS[k]
            # a bias error dx[BA] is what the run wrongly adds to the data: ba = -dx[BA]
            end, _ = _run(_with_error(nav0, dx), imu, -dx[BA], -dx[BG])
            ends.append(_error(end, ref))
        fd[:, k] = (ends[0] - ends[1]) / (2.0 * FD_EPS[k])
    blocks = {"pos": POS, "vel": VEL, "att": ATT, "ba": BA, "bg": BG}
    for rn, rows in list(blocks.items())[:3]:
        for cn, cols in blocks.items():
            got, model = fd[rows, cols], phi[rows, cols]
            size = np.linalg.norm(model)
            if size == 0.0:  # the psi-angle form: no attitude error from position/velocity/ba
                assert np.linalg.norm(got) < 1e-7, (rn, cn, got)
                continue
            # the gravity gradient G (a Schuler effect of 3e-5 here) is modelled to 0.4 %
            # (radius and gravity taken constant); every other block to ~1e-6
            rtol = 1e-2 if (rn, cn) == ("vel", "pos") else 1e-5
            assert np.linalg.norm(got - model) <= rtol * size, (rn, cn, got, model)


def test_phi_is_zero_outside_the_pattern_the_history_keeps():
    """The filter keeps only PHI_NONZERO's entries of each transition: every other entry of
    discretize's Phi is exactly +0.0 (what the smoother puts back), over random states,
    specific forces, attitudes and intervals."""
    from sinsnav.nav.error_model import PHI_COLS, PHI_NONZERO, PHI_ROWS, discretize

    rng = np.random.default_rng(11)
    for _ in range(200):
        lat, h = rng.uniform(-1.4, 1.4), rng.uniform(-100, 5000)
        c = euler_to_mat(*rng.uniform(-math.pi, math.pi, 3))
        F = continuous_f(lat, h, rng.normal(0, 20, 3), c, rng.normal(0, 10, 3), 300.0, 500.0, True)
        phi, _ = discretize(F, rng.uniform(1e-3, 0.5), np.full(15, 1e-6))
        off = phi[~PHI_NONZERO]
        assert np.all(off == 0.0) and not np.any(np.signbit(off))
    assert PHI_ROWS.size == int(PHI_NONZERO.sum()) == 105
    assert np.array_equal(PHI_NONZERO[PHI_ROWS, PHI_COLS], np.ones(105, bool))
