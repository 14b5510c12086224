"""Backward Rauch-Tung-Striebel pass over the history of a closed-loop (feedback) filter.

The forward filter resets its error estimate to zero after each correction, so at epoch k its
posterior estimate of the error of the *posterior* nominal state is 0 with covariance P+_k,
and its prior estimate of the error of the *prior* nominal at k+1 is 0 with covariance P-_k+1.
The nominal jumps at each correction by the applied estimate dx_k+1 (corrected = prior - dx),
so the error of the prior nominal is e-_k+1 = e+_k+1 + dx_k+1. The RTS recursion in these
variables is

    C_k   = P+_k Phi_k^T (P-_k+1)^-1
    xs_k  = C_k (xs_k+1 + dx_k+1)             (error of the posterior nominal at k)
    Ps_k  = P+_k + C_k (Ps_k+1 - P-_k+1) C_k^T

The smoothed state at k is the posterior nominal at k corrected by xs_k. The smoothed error of
the prior nominal at k+1 is xs_k+1 + dx_k+1, with the same covariance Ps_k+1.
"""

from __future__ import annotations

import numpy as np

from ..jit import njit
from .linalg import copy1, copy2, mat_mul, mat_vec, solve, transpose


@njit
def rts_backward(
    phi: np.ndarray, p_prior: np.ndarray, p_post: np.ndarray, dx: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Smoothed error states and covariances.

    phi : (E, 15, 15) transition k -> k+1 (last unused).   p_prior, p_post : (E, 15, 15).
    dx : (E, 15) correction applied at each epoch (zero where no update).
    Returns xs (E, 15), ps (E, 15, 15).
    """
    xs, ps = rts_backward_into(phi, p_prior, p_post, dx, np.empty_like(p_post))
    return xs, ps


@njit
def rts_backward_into(
    phi: np.ndarray, p_prior: np.ndarray, p_post: np.ndarray, dx: np.ndarray, ps: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`rts_backward` writing the smoothed covariances into ``ps`` (E, 15, 15), which
    may be ``p_post`` itself: step k reads p_post[k] before it writes ps[k] and never reads
    it again (an hour's history then needs no fourth (E, 15, 15) array)."""
    n = phi.shape[0]
    m = phi.shape[1]
    xs = np.zeros((n, m))
    copy2(ps[n - 1], p_post[n - 1])
    for k in range(n - 2, -1, -1):
        pm = p_prior[k + 1]
        # C = P+ Phi^T Pm^-1  <=>  Pm C^T = Phi P+  (Pm symmetric)
        ct = solve(pm, mat_mul(phi[k], p_post[k]))
        c = transpose(ct)
        copy1(xs[k], mat_vec(c, xs[k + 1] + dx[k + 1]))
        pk = p_post[k] + mat_mul(mat_mul(c, ps[k + 1] - pm), ct)
        copy2(ps[k], 0.5 * (pk + pk.T))
    return xs, ps
