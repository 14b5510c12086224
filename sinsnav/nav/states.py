"""Named indices of the 15-state error model, and the one mapping to the paper's axes.

The state vector is the paper's (eq. 4), in its order, expressed in our frames::

    x = [dp_N dp_E dp_D | dv_N dv_E dv_D | psi_N psi_E psi_D | ba_x ba_y ba_z | bg_x bg_y bg_z]

- ``POS``: position error, m, NED (estimate minus truth).
- ``VEL``: velocity error, m/s, NED.
- ``ATT``: attitude error, rad, the psi-angle of ``mat_nb_est = (I + [psi x]) @ mat_nb_true``,
  components in NED (see ``sinsnav/__init__.py``).
- ``BA``: accelerometer bias, m/s^2, body FRD axes.
- ``BG``: gyro drift, rad/s, body FRD axes.

Always index with these names (``x[ATT]``, ``P[PSI_D, PSI_D]``), never with bare numbers.

The paper's axes
----------------
The paper's navigation frame (xi, eta, zeta) is right-handed with zeta up and is not specified
further. We take it as **north-west-up**: xi = north, eta = west, zeta = up, and the paper's
body frame as forward-left-up (FLU). Both are our frames (NED, FRD) turned by 180 degrees about
their first axis, so one sign matrix ``T = diag(1, -1, -1)`` maps every 3-vector block of the
state, navigation-frame and body-frame alike::

    dphi_x = psi_N,   dphi_y = -psi_E,   dphi_z = -psi_D

and ``B_m(paper) = T @ mat_nb @ T``, ``a(paper) = T @ f_n``. Why this choice and not
east-north-up: (1) a single proper rotation serves the navigation and the body blocks, so the
paper's A is our error model's F exactly after ``diag(T, T, T, T, T)`` (tested); with ENU the
body frame would have to be right-forward-up for the same property; (2) the paper's x stays our
north (forward for a vehicle heading north), so "a segment with acceleration along x" means
the same in both; (3) the paper's y, the network's input axis, is then the lateral (pitch)
axis of a level vehicle heading north, which is what "the pitch-axis attitude error" refers to.
``dphi_z = -psi_D`` holds for either choice (zeta is up, D is down).

This mapping lives here and only here: use :func:`paper_axes` and :func:`psi_from_paper`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

POS = slice(0, 3)
VEL = slice(3, 6)
ATT = slice(6, 9)
BA = slice(9, 12)
BG = slice(12, 15)
N_STATES = 15

PN, PE, PD = 0, 1, 2
VN, VE, VD = 3, 4, 5
PSI_N, PSI_E, PSI_D = 6, 7, 8
BAX, BAY, BAZ = 9, 10, 11
BGX, BGY, BGZ = 12, 13, 14

STATE_NAMES: tuple[str, ...] = (
    "pn", "pe", "pd",
    "vn", "ve", "vd",
    "psi_n", "psi_e", "psi_d",
    "bax", "bay", "baz",
    "bgx", "bgy", "bgz",
)  # fmt: skip

# The paper's names for the same 15 states (its eq. 4; ascii spelling).
PAPER_STATE_NAMES: tuple[str, ...] = (
    "dxi", "deta", "dzeta",
    "dV_xi", "dV_eta", "dV_zeta",
    "dphi_x", "dphi_y", "dphi_z",
    "m_ax", "m_ay", "m_az",
    "m_wx", "m_wy", "m_wz",
)  # fmt: skip

# Our 3-vector components (NED or FRD) -> the paper's (NWU or FLU): a 180-degree rotation
# about the first axis; it is its own inverse.
MAT_PAPER_OURS = np.diag([1.0, -1.0, -1.0])


def paper_axes(psi_ned: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The paper's attitude errors (dphi_x, dphi_y, dphi_z) from our psi-angle in NED.

    Parameters
    ----------
    psi_ned : array_like, shape (..., 3)
        psi_N, psi_E, psi_D, rad (or any angle unit; the mapping is linear).

    Returns
    -------
    (dphi_x, dphi_y, dphi_z) : three arrays of shape (...)
        ``(psi_N, -psi_E, -psi_D)``: the paper's frame is north-west-up (module docstring).
    """
    d = np.asarray(psi_ned, dtype=float) @ MAT_PAPER_OURS.T
    return d[..., 0], d[..., 1], d[..., 2]


def psi_from_paper(dphi_x: ArrayLike, dphi_y: ArrayLike, dphi_z: ArrayLike) -> np.ndarray:
    """Our psi-angle (NED), shape (..., 3), from the paper's (dphi_x, dphi_y, dphi_z).

    The inverse of :func:`paper_axes`; e.g. a network's dphi_z becomes ``psi_D = -dphi_z``.
    """
    parts = (np.asarray(v, dtype=float) for v in (dphi_x, dphi_y, dphi_z))
    d = np.stack(np.broadcast_arrays(*parts), -1)
    return d @ MAT_PAPER_OURS  # MAT_PAPER_OURS is symmetric and orthogonal: its own inverse


def paper_state_transform() -> np.ndarray:
    """The 15x15 matrix taking our state vector to the paper's: ``x_paper = T15 @ x_ours``.

    ``diag(T, T, T, T, T)`` with ``T = diag(1, -1, -1)``; orthogonal and its own inverse, so
    ``A_paper = T15 @ F_ours @ T15`` for the error model without Earth and transport rate.
    """
    return np.kron(np.eye(5), MAT_PAPER_OURS)
