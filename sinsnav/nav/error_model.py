"""The 15-state INS error model: continuous F, discrete transition and process noise.

State (paper's order, see :mod:`sinsnav.nav.states`): position error (m, NED), velocity error
(m/s, NED), attitude error psi (rad, NED; ``mat_nb_est = (I + [psi x]) mat_nb_true``),
accelerometer bias residual (m/s^2, body), gyro drift residual (rad/s, body). Biases are
first-order Gauss-Markov with correlation time tau and stationary sd sigma (driving PSD
2 sigma^2 / tau).

The psi-angle form: position and velocity errors are taken in the computer frame, which
removes the attitude rows' dependence on velocity and position errors (those couplings are of
order v/R ~ 1e-6 rad/s for a UAV). With Earth rate and transport rate zero, F is exactly the
paper's A (eq. 7) block by block with the paper's frame (ζ up) replaced by NED:

    F = | -[w_en x]    I                 0          0      0    |
        | G            -[(2w_ie+w_en) x]  -[f_n x]   C_nb   0    |
        | 0            0                 -[w_in x]   0      C_nb |
        | 0            0                 0          -1/ta  0    |
        | 0            0                 0          0     -1/tg  |

with G = diag(-g/R, -g/R, +2g/R) (the paper's G_m = eps r r^T - nu^2 I in NED).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit
from numba.extending import register_jitable

from ..geo import earth
from .states import ATT, BA, BG, N_STATES, POS, VEL


@register_jitable
def _put_neg_skew(F: Any, r: Any, c: Any, v0: Any, v1: Any, v2: Any) -> None:
    """F[r:r+3, c:c+3] = -[v x], as the negated skew3(v) gives it (its diagonal -0.0)."""
    F[r, c] = -0.0
    F[r, c + 1] = v2
    F[r, c + 2] = -v1
    F[r + 1, c] = -v2
    F[r + 1, c + 1] = -0.0
    F[r + 1, c + 2] = v0
    F[r + 2, c] = v1
    F[r + 2, c + 1] = -v0
    F[r + 2, c + 2] = -0.0


@njit(cache=True)
def continuous_f(
    lat: Any, h: Any, vel: Any, mat_nb: Any, f_n: Any, tau_a: Any, tau_g: Any, earth_rates: Any
) -> Any:
    """F (15x15) at a nominal state. earth_rates=False drops Earth and transport rate."""
    # written element by element (no slice assignments: each would compile numba's
    # shape-mismatch error path), the same values as the block form of the module docstring
    F = np.zeros((15, 15))
    rm, rn = earth.radii(lat)
    g = earth.gravity(lat, h)
    r = np.sqrt(rm * rn) + h
    if earth_rates:
        ie0, ie2 = earth.earth_rate_nd(lat)
        en0, en1, en2 = earth.transport_rate_ned(lat, h, vel[0], vel[1])
        ie1 = 0.0
    else:
        ie0 = ie1 = ie2 = en0 = en1 = en2 = 0.0
    _put_neg_skew(F, 0, 0, en0, en1, en2)
    for k in range(3):
        F[k, 3 + k] = 1.0
    F[3, 0] = -g / r
    F[4, 1] = -g / r
    F[5, 2] = 2.0 * g / r
    _put_neg_skew(F, 3, 3, 2.0 * ie0 + en0, 2.0 * ie1 + en1, 2.0 * ie2 + en2)
    _put_neg_skew(F, 3, 6, f_n[0], f_n[1], f_n[2])
    _put_neg_skew(F, 6, 6, ie0 + en0, ie1 + en1, ie2 + en2)
    for i in range(3):
        for j in range(3):
            F[3 + i, 9 + j] = mat_nb[i, j]
            F[6 + i, 12 + j] = mat_nb[i, j]
    for i in range(9, 12):
        F[i, i] = -1.0 / tau_a
    for i in range(12, 15):
        F[i, i] = -1.0 / tau_g
    return F


@njit(cache=True)
def discretize(F: Any, dt: Any, qdiag: Any) -> Any:
    """Transition Phi = expm(F dt) to second order and process noise Q (trapezoidal).

    qdiag : (15,) continuous white-noise PSD per state (velocity rows: accelerometer noise,
    attitude rows: gyro noise, bias rows: 2 sigma^2 / tau). Isotropic sensor noise is invariant
    under the body-to-NED rotation, so the input matrix is the identity.
    """
    n = F.shape[0]
    Fdt = F * dt
    f2 = Fdt @ Fdt
    phi = np.empty((n, n))
    qc = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            # (I + F dt) + (F dt)^2 / 2, summed in that order; qc = diag(qdiag) dt
            phi[i, j] = ((1.0 if i == j else 0.0) + Fdt[i, j]) + 0.5 * f2[i, j]
            qc[i, j] = (qdiag[i] if i == j else 0.0) * dt
    q = 0.5 * (phi @ qc @ phi.T + qc)
    return phi, q


def _phi_pattern() -> np.ndarray:
    """(15, 15) bool: the entries of :func:`discretize`'s Phi that can be nonzero. F (see
    :func:`continuous_f`) couples position to position and velocity; velocity to position,
    velocity, attitude and accelerometer bias; attitude to attitude and gyro drift; each bias
    only to itself. Phi = (I + F dt) + (F dt)^2 / 2 then has exact zeros (+0.0: every product
    of such an entry has a zero factor) in the attitude rows' position, velocity and
    accelerometer-bias columns, the position rows' gyro-drift columns and the bias rows off
    the diagonal: 120 of 225 entries (``tests/nav/test_error_model.py`` checks)."""
    nz = np.zeros((N_STATES, N_STATES), np.bool_)
    nz[POS, 0:12] = True
    nz[VEL, :] = True
    nz[ATT, 6:9] = True
    nz[ATT, 12:15] = True
    nz[np.arange(9, 15), np.arange(9, 15)] = True
    return nz


PHI_NONZERO = _phi_pattern()
# where the filter's history keeps each stored entry of Phi (row by row): (105,) rows, columns
PHI_ROWS, PHI_COLS = (np.ascontiguousarray(a, np.int64) for a in np.nonzero(PHI_NONZERO))


def noise_psd(imu_model: Any) -> np.ndarray:
    """(15,) continuous PSDs for :func:`discretize` from a :class:`~sinsnav.config.ImuModel`."""
    q = np.zeros(N_STATES)
    q[VEL] = imu_model.accel_psd
    q[ATT] = imu_model.gyro_psd
    q[BA] = 2.0 * imu_model.accel_bias_sd**2 / imu_model.accel_bias_tau_s
    q[BG] = 2.0 * imu_model.gyro_bias_sd**2 / imu_model.gyro_bias_tau_s
    return q


def paper_blocks(F: np.ndarray) -> dict[str, np.ndarray]:
    """The 3x3 blocks of F named as in the paper's A (for tests and documentation)."""
    return {
        "I_rv": F[POS, VEL],
        "G_m": F[VEL, POS],
        "A_i": F[VEL, ATT],
        "B_m_a": F[VEL, BA],
        "B_m_w": F[ATT, BG],
        "T_a": -F[BA, BA],
        "T_w": -F[BG, BG],
    }
