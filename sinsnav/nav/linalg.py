"""Small dense linear algebra for the numba kernels, written as plain loops.

Why not ``@``, ``np.linalg.solve`` and ``a[i] = b`` inside the kernels: each of them makes
numba compile a family of helpers on a cold cache (BLAS wrappers for every layout that
meets them, the LAPACK solve with its Fortran-order copies, and for any array assigned into
a slice the formatting of a shape-mismatch error message with numba's unicode machinery).
That was about half of the 22 s a first ``process`` spent compiling. The matrices here are
15x15 at most, where plain loops are as fast as a BLAS call.

The functions are ``register_jitable``: compiled into the kernel that calls them, plain
numpy when called from Python.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba.extending import register_jitable


@register_jitable
def copy1(dst: Any, src: Any) -> Any:
    """dst[:] = src for 1-D arrays of the same length (in place)."""
    for i in range(dst.shape[0]):
        dst[i] = src[i]


@register_jitable
def copy2(dst: Any, src: Any) -> Any:
    """dst[:, :] = src for 2-D arrays of the same shape (in place)."""
    for i in range(dst.shape[0]):
        for j in range(dst.shape[1]):
            dst[i, j] = src[i, j]


@register_jitable
def transpose(a: Any) -> Any:
    """A C-ordered copy of a.T."""
    n, m = a.shape
    out = np.empty((m, n))
    for i in range(n):
        for j in range(m):
            out[j, i] = a[i, j]
    return out


@register_jitable
def mat_vec(a: Any, x: Any) -> Any:
    """a @ x: (n, m) by (m,)."""
    n, m = a.shape
    out = np.zeros(n)
    for i in range(n):
        acc = 0.0
        for k in range(m):
            acc += a[i, k] * x[k]
        out[i] = acc
    return out


@register_jitable
def mat_mul(a: Any, b: Any) -> Any:
    """a @ b: (n, m) by (m, p)."""
    n, m = a.shape
    p = b.shape[1]
    out = np.zeros((n, p))
    for i in range(n):
        for k in range(m):
            aik = a[i, k]
            if aik != 0.0:
                for j in range(p):
                    out[i, j] += aik * b[k, j]
    return out


@register_jitable
def solve(a: Any, b: Any) -> Any:
    """x with a x = b: (n, n) by (n, p), Gaussian elimination with partial pivoting (the
    algorithm of LAPACK's dgesv). Raises ValueError when a is singular."""
    n = a.shape[0]
    p = b.shape[1]
    lu = a.copy()
    x = b.copy()
    for c in range(n):
        piv = c
        big = abs(lu[c, c])
        for r in range(c + 1, n):
            if abs(lu[r, c]) > big:
                big = abs(lu[r, c])
                piv = r
        if big == 0.0:
            raise ValueError("singular matrix")
        if piv != c:
            for j in range(n):
                tmp = lu[c, j]
                lu[c, j] = lu[piv, j]
                lu[piv, j] = tmp
            for j in range(p):
                tmp = x[c, j]
                x[c, j] = x[piv, j]
                x[piv, j] = tmp
        inv = 1.0 / lu[c, c]
        for r in range(c + 1, n):
            f = lu[r, c] * inv
            if f != 0.0:
                for j in range(c + 1, n):
                    lu[r, j] -= f * lu[c, j]
                for j in range(p):
                    x[r, j] -= f * x[c, j]
    for c in range(n - 1, -1, -1):
        inv = 1.0 / lu[c, c]
        for j in range(p):
            acc = x[c, j]
            for k in range(c + 1, n):
                acc -= lu[c, k] * x[k, j]
            x[c, j] = acc * inv
    return x


@register_jitable
def skew3(v: Any) -> Any:
    """Cross-product matrix [v x] of one vector (3,), shape (3, 3) (for stacks from Python:
    :func:`sinsnav.geo.rotations.skew`)."""
    m = np.zeros((3, 3))
    m[0, 1] = -v[2]
    m[0, 2] = v[1]
    m[1, 0] = v[2]
    m[1, 2] = -v[0]
    m[2, 0] = -v[1]
    m[2, 1] = v[0]
    return m


@register_jitable
def pack_sym(dst: Any, a: Any) -> Any:
    """dst[:] = the upper triangle of the (n, n) a, row by row (n (n + 1) / 2 values; in
    place): all of a symmetric matrix."""
    n = a.shape[0]
    k = 0
    for i in range(n):
        for j in range(i, n):
            dst[k] = a[i, j]
            k += 1


@register_jitable
def unpack_sym(src: Any, n: Any) -> Any:
    """The symmetric (n, n) matrix whose upper triangle :func:`pack_sym` packed into src."""
    out = np.empty((n, n))
    k = 0
    for i in range(n):
        for j in range(i, n):
            out[i, j] = src[k]
            out[j, i] = src[k]
            k += 1
    return out


def sym_index(n: int) -> np.ndarray:
    """(n, n) int: where :func:`pack_sym` puts element (i, j) (and (j, i)) of a symmetric
    matrix, for numpy's fancy indexing of packed rows."""
    idx = np.empty((n, n), np.int64)
    iu = np.triu_indices(n)
    idx[iu] = np.arange(iu[0].size)
    idx[iu[1], iu[0]] = idx[iu]
    return idx


@register_jitable
def unpack_pattern(src: Any, rows: Any, cols: Any, n: Any) -> Any:
    """The (n, n) matrix, zero but at (rows[k], cols[k]) = src[k]."""
    out = np.zeros((n, n))
    for k in range(rows.shape[0]):
        out[rows[k], cols[k]] = src[k]
    return out
