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
from .linalg import (
    copy1,
    mat_mul,
    mat_vec,
    pack_sym,
    solve,
    sym_index,
    transpose,
    unpack_pattern,
    unpack_sym,
)


def rts_backward(
    phi: np.ndarray, p_prior: np.ndarray, p_post: np.ndarray, dx: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Smoothed error states and covariances, from full matrices (:func:`rts_backward_into`
    on their upper triangles, epoch 0's posterior as it is).

    phi : (E, 15, 15) transition k -> k+1 (last unused).   p_prior, p_post : (E, 15, 15).
    dx : (E, 15) correction applied at each epoch (zero where no update).
    Returns xs (E, 15), ps (E, 15, 15).
    """
    n, m = p_post.shape[:2]
    idx = sym_index(m)
    iu = np.triu_indices(m)
    pre, post = p_prior[:, iu[0], iu[1]].copy(), p_post[:, iu[0], iu[1]].copy()
    first = np.ascontiguousarray(p_post[0]) if n else np.zeros((m, m))
    rows, cols = (np.ascontiguousarray(a.ravel(), np.int64) for a in np.indices((m, m)))
    phi_c = np.ascontiguousarray(phi.reshape(n, m * m))  # every entry, row by row
    xs, ps = rts_backward_into(phi_c, rows, cols, pre, post, first, dx, post)
    full = ps[:, idx]
    if n == 1:
        full[0] = first
    return xs, full


@njit
def rts_backward_into(
    phi: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
    p_prior: np.ndarray,
    p_post: np.ndarray,
    first: np.ndarray,
    dx: np.ndarray,
    ps: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The RTS pass on the filter's packed history: p_prior, p_post (E, n (n + 1) / 2), the
    upper triangles of the (n, n) covariances (:func:`~sinsnav.nav.linalg.pack_sym`); first
    (n, n) the posterior at epoch 0 as it is (not necessarily symmetric); phi (E, r) the
    transitions' entries at (rows, cols) (r,), the others zero (the filter's:
    :data:`~sinsnav.nav.error_model.PHI_ROWS`, ``PHI_COLS``).
    Writes the smoothed covariances, packed, into ``ps``, which may be ``p_post`` itself:
    step k reads p_post[k] before it writes ps[k] and never reads it again (an hour's
    history then needs no fourth array). With one epoch ps[0] is ``first``'s triangle
    (``first`` itself is the smoothed covariance then)."""
    n = phi.shape[0]
    m = first.shape[0]
    xs = np.zeros((n, m))
    nxt = first.copy() if n == 1 else unpack_sym(p_post[n - 1], m)
    pack_sym(ps[n - 1], nxt)
    for k in range(n - 2, -1, -1):
        pm = unpack_sym(p_prior[k + 1], m)
        post = first if k == 0 else unpack_sym(p_post[k], m)
        # C = P+ Phi^T Pm^-1  <=>  Pm C^T = Phi P+  (Pm symmetric)
        ct = solve(pm, mat_mul(unpack_pattern(phi[k], rows, cols, m), post))
        c = transpose(ct)
        copy1(xs[k], mat_vec(c, xs[k + 1] + dx[k + 1]))
        pk = post + mat_mul(mat_mul(c, nxt - pm), ct)
        nxt = 0.5 * (pk + pk.T)
        pack_sym(ps[k], nxt)
    return xs, ps
