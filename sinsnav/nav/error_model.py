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

import numpy as np
from numba.extending import register_jitable

from .. import earth
from ..jit import njit
from .linalg import mat_mul
from .states import ATT, BA, BG, N_STATES, POS, VEL


@njit
def _skew(v):
    m = np.zeros((3, 3))
    m[0, 1] = -v[2]
    m[0, 2] = v[1]
    m[1, 0] = v[2]
    m[1, 2] = -v[0]
    m[2, 0] = -v[1]
    m[2, 1] = v[0]
    return m


@njit
def nav_rates(lat, h, vn, ve):
    """Earth rate and transport rate in NED (rad/s) at a point moving with (vn, ve)."""
    rm, rn = earth.radii(lat)
    w_ie = np.array([earth.OMEGA_IE * np.cos(lat), 0.0, -earth.OMEGA_IE * np.sin(lat)])
    w_en = np.array([ve / (rn + h), -vn / (rm + h), -ve * np.tan(lat) / (rn + h)])
    return w_ie, w_en


@register_jitable
def _put(F, r, c, m, sign):
    """F[r:r+3, c:c+3] = sign * m for a 3x3 m (in place, without a slice assignment)."""
    for i in range(3):
        for j in range(3):
            F[r + i, c + j] = sign * m[i, j]


@njit
def continuous_f(lat, h, vel, mat_nb, f_n, tau_a, tau_g, earth_rates):
    """F (15x15) at a nominal state. earth_rates=False drops Earth and transport rate."""
    F = np.zeros((15, 15))
    rm, rn = earth.radii(lat)
    g = earth.gravity(lat, h)
    r = np.sqrt(rm * rn) + h
    if earth_rates:
        w_ie, w_en = nav_rates(lat, h, vel[0], vel[1])
    else:
        w_ie = np.zeros(3)
        w_en = np.zeros(3)
    _put(F, 0, 0, _skew(w_en), -1.0)
    for i in range(3):
        F[i, 3 + i] = 1.0
    F[3, 0] = -g / r
    F[4, 1] = -g / r
    F[5, 2] = 2.0 * g / r
    _put(F, 3, 3, _skew(2.0 * w_ie + w_en), -1.0)
    _put(F, 3, 6, _skew(f_n), -1.0)
    _put(F, 3, 9, mat_nb, 1.0)
    _put(F, 6, 6, _skew(w_ie + w_en), -1.0)
    _put(F, 6, 12, mat_nb, 1.0)
    for i in range(9, 12):
        F[i, i] = -1.0 / tau_a
    for i in range(12, 15):
        F[i, i] = -1.0 / tau_g
    return F


@njit
def discretize(F, dt, qdiag):
    """Transition Phi = expm(F dt) to second order and process noise Q (trapezoidal).

    qdiag : (15,) continuous white-noise PSD per state (velocity rows: accelerometer noise,
    attitude rows: gyro noise, bias rows: 2 sigma^2 / tau). Isotropic sensor noise is invariant
    under the body-to-NED rotation, so the input matrix is the identity.
    """
    n = F.shape[0]
    Fdt = F * dt
    phi = Fdt + 0.5 * mat_mul(Fdt, Fdt)
    for i in range(n):
        phi[i, i] += 1.0
    # Q = (Phi Qc Phi^T + Qc) / 2 with Qc = diag(qdiag) dt
    qc = qdiag * dt
    q = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for k in range(n):
                acc += phi[i, k] * qc[k] * phi[j, k]
            q[i, j] = 0.5 * acc
        q[i, i] += 0.5 * qc[i]
    return phi, q


def noise_psd(imu_model) -> np.ndarray:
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
        "I_rv": F[POS, VEL], "G_m": F[VEL, POS], "A_i": F[VEL, ATT], "B_m_a": F[VEL, BA],
        "B_m_w": F[ATT, BG], "T_a": -F[BA, BA], "T_w": -F[BG, BG],
    }
