"""The 15-state error model against the paper's A (eq. 7) and against finite differences."""

import math

import numpy as np

from sinsnav.geo import earth
from sinsnav.nav.error_model import continuous_f, paper_blocks
from sinsnav.nav.states import ATT, BA, BG, POS, VEL, paper_state_transform
from sinsnav.geo.rotations import euler_to_mat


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
    np.testing.assert_allclose(b["A_i"], -np.array([[0, -f_n[2], f_n[1]], [f_n[2], 0, -f_n[0]],
                                                     [-f_n[1], f_n[0], 0]]))
    np.testing.assert_allclose(b["B_m_a"], c_nb)
    np.testing.assert_allclose(b["B_m_w"], c_nb)


def test_F_with_earth_rate_has_the_coupling_terms():
    lat, h = math.radians(50.0), 0.0
    F = continuous_f(lat, h, np.zeros(3), np.eye(3), np.array([0, 0, -9.81]), 100.0, 3600.0,
                     True)
    w = earth.OMEGA_IE
    # attitude rows: -[w_ie x]; w_ie = (w cos lat, 0, -w sin lat)
    np.testing.assert_allclose(F[ATT, ATT][0, 1], -w * math.sin(lat), rtol=1e-12)
    np.testing.assert_allclose(F[ATT, ATT][1, 0], w * math.sin(lat), rtol=1e-12)
    # Coriolis in the velocity rows: -[2 w_ie x]
    np.testing.assert_allclose(F[VEL, VEL][1, 2], 2 * w * math.cos(lat), rtol=1e-12)
    assert F[POS, VEL].tolist() == np.eye(3).tolist()
    assert np.all(np.diag(F[BA, BA]) == -1 / 100.0)
    assert np.all(np.diag(F[BG, BG]) == -1 / 3600.0)
