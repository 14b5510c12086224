"""Observability of the paper's 15-state error model, for a flight condition and per window
of a flight.

The model
---------
:func:`paper_model` builds the paper's A and C (eq. 7 and 9, as corrected in
``shared/seed/PAPER.md``) in its frame (xi, eta, zeta; zeta up): no Earth rate, gravity gradient
``G_m = eps r r^T - nu^2 I`` with ``nu^2 = g/r``, ``eps = 3 nu^2 / r^2``, ``A_i = -[a x]`` with the
specific force a, GNSS position and velocity measured. :func:`ned_model` is the same model in
our frames (NED, body FRD, psi-angle), i.e. our error model's F with Earth and transport rate
zero; the two are related by :func:`sinsnav.nav.states.paper_state_transform`.

Rank, scaling, tolerance
------------------------
For a piecewise-constant system (segments ``(A_j, C_j)``) the observability matrices of the
segments ``O_j = [C_j; C_j A_j; ...; C_j A_j^14]`` are stacked (the "stripped" observability
matrix of Goshen-Meskin and Bar-Itzhack). Its null space is the intersection of the segments'
unobservable subspaces; for two segments it has the same dimension as that of the total
observability matrix with the transition matrices in between, because each unobservable
subspace is invariant under its own segment's dynamics.

Raw, the matrix's singular values span some 30 decades (g^14 against (1/tau)^14), so the rank
is taken in scaled, dimensionless variables. With a time unit ``T`` (default 30 s, shortened
to the fastest decay time in A when one is shorter), the unit of each state is the amount
that moves the position by about 1 m within T:

    position 1 m, velocity 1/T m/s, attitude 1/(g T^2) rad, accelerometer bias 1/T^2 m/s^2,
    gyro drift 1/(g T^3) rad/s

(for T = 30 s: 1 m, 0.033 m/s, 0.39 arcmin, 1.1e-3 m/s^2 = 0.11 mg, 0.78 deg/h). Time is
measured in units of T (A is multiplied by T) and each measurement row is normalised. In these
variables the scaled A has entries of order one and the pinned cases' singular values fall in
two groups at least 13 decades apart: above 1e-2 (observable) and below 1e-15 (zero). The rank
counts singular values above ``tol`` (default 1e-8) times the largest.

Per window of a flight
----------------------
:func:`heading_observability` gives, for consecutive windows of a flight, the rank of the
piecewise system of the window and the one before it, and a degree of observability of the
heading in [0, 1) from a normalised observability Gramian (defined in its docstring).
:func:`unobservable_mask` is the simple criterion for applying the network: windows where
the horizontal specific force does not change enough.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError, LogReadError, MissingDataError
from ..geo.rotations import skew
from ..nav.states import ATT, BA, BG, N_STATES, PAPER_STATE_NAMES, POS, PSI_D, VEL

G0 = 9.80665  # m/s^2, the gravity used for the paper's case and the scaling
R_EARTH = 6371000.0  # m, the paper's Earth radius
PAPER_TAU_A_S = 100.0  # s, the paper's accelerometer-bias correlation time
PAPER_TAU_W_S = 3600.0  # s, the paper's gyro-drift correlation time
DEFAULT_TIME_UNIT = 30.0  # s
DEFAULT_TOL = 1e-8  # relative to the largest singular value
# the defaults of the flight criteria (unobservable_mask, heading_observability): windows of
# WINDOW_S, sub-segment means over SEGMENT_S, a change of MIN_CHANGE_MPS2 in specific force
WINDOW_S = 30.0  # s
SEGMENT_S = 5.0  # s
MIN_CHANGE_MPS2 = 0.5  # m/s^2

Segment = tuple[np.ndarray, np.ndarray]  # (A, C)


# --------------------------------------------------------------------------------------------
# The model


def _taus(tau: float | Sequence[float], what: str) -> np.ndarray:
    t = np.broadcast_to(np.asarray(tau, dtype=float), (3,)).copy()
    if not np.all(np.isfinite(t)) or np.any(t <= 0):
        raise ConfigError(f"{what} must be positive and finite, got {tau}")
    return t


def _model(f, tau_a, tau_w, mat_nb, gm: np.ndarray) -> Segment:
    f = np.asarray(f, dtype=float).reshape(3)
    b = np.eye(3) if mat_nb is None else np.asarray(mat_nb, dtype=float).reshape(3, 3)
    a = np.zeros((N_STATES, N_STATES))
    a[POS, VEL] = np.eye(3)
    a[VEL, POS] = gm
    a[VEL, ATT] = -skew(f)
    a[VEL, BA] = b
    a[ATT, BG] = b
    a[BA, BA] = -np.diag(1.0 / _taus(tau_a, "tau_a"))
    a[BG, BG] = -np.diag(1.0 / _taus(tau_w, "tau_w"))
    c = np.zeros((6, N_STATES))
    c[:, :6] = np.eye(6)
    return a, c


def _segment_model(level_f: tuple[float, float, float]):
    """Decorator: the (A, C) builder of one frame, from the function (g, r) -> the frame's 3x3
    gravity gradient, whose name and docstring it takes. The builder's arguments are the same
    in every frame: (f, tau_a, tau_w, r, mat_nb, g), f defaulting to ``level_f`` (level
    unaccelerated flight in the frame)."""

    def wrap(gravity_gradient: Callable[[float, float], np.ndarray]) -> Callable[..., Segment]:
        def model(
            f=level_f,
            tau_a: float | Sequence[float] = PAPER_TAU_A_S,
            tau_w: float | Sequence[float] = PAPER_TAU_W_S,
            r: float = R_EARTH,
            mat_nb=None,
            g: float = G0,
        ) -> Segment:
            return _model(f, tau_a, tau_w, mat_nb, gravity_gradient(g, r))

        model.__name__ = model.__qualname__ = gravity_gradient.__name__
        model.__doc__ = gravity_gradient.__doc__
        return model

    return wrap


@_segment_model(level_f=(0.0, 0.0, G0))
def paper_model(g: float, r: float) -> np.ndarray:
    """The paper's A (15x15) and C (6x15), exactly as eq. 7 and 9 (corrected in PAPER.md).

    Parameters
    ----------
    f : array_like, shape (3,)
        Specific force a in the paper's frame (xi, eta, zeta; zeta up), m/s^2: (0, 0, g) in level
        unaccelerated flight.
    tau_a, tau_w : float or array_like of 3
        Correlation times of the accelerometer biases and gyro drifts, s.
    r : float
        Distance from the Earth's centre, m; the position is r = (0, 0, r) (zeta up).
    mat_nb : array_like, shape (3, 3), optional
        B_m, body to navigation; identity by default.
    g : float
        Gravity for the Schuler frequency nu^2 = g / r.

    State order: ``sinsnav.nav.states.PAPER_STATE_NAMES`` (the paper's eq. 4).
    """
    nu2 = g / r
    eps = 3.0 * nu2 / r**2
    rv = np.array([0.0, 0.0, r])
    gm: np.ndarray = eps * np.outer(rv, rv) - nu2 * np.eye(3)
    return gm


@_segment_model(level_f=(0.0, 0.0, -G0))
def ned_model(g: float, r: float) -> np.ndarray:
    """Our error model (NED, body FRD, psi-angle) with Earth and transport rate zero: (F, H).

    The paper's model in our frames: ``G = diag(-nu^2, -nu^2, 2 nu^2)``, ``F[VEL, ATT] =
    -[f x]``, ``F[VEL, BA] = F[ATT, BG] = mat_nb``. ``f`` is the specific force in NED,
    (0, 0, -g) at rest; the other arguments as :func:`paper_model`'s. State order:
    ``sinsnav.nav.states.STATE_NAMES``. Equal to ``T15 @ paper_model(T f, ..., T mat_nb T) @
    T15`` with ``T15 = paper_state_transform()``.
    """
    nu2 = g / r
    return np.diag([-nu2, -nu2, 2.0 * nu2])


# --------------------------------------------------------------------------------------------
# Rank


def state_scale(time_unit: float = DEFAULT_TIME_UNIT, g: float = G0) -> np.ndarray:
    """The unit of each state (physical units per scaled unit), shape (15,), for time unit T.

    Position 1 m, velocity 1/T m/s, attitude 1/(g T^2) rad, accelerometer bias 1/T^2 m/s^2,
    gyro drift 1/(g T^3) rad/s: each moves the position by about 1 m within T.
    """
    t = float(time_unit)
    s = np.empty(N_STATES)
    s[POS] = 1.0
    s[VEL] = 1.0 / t
    s[ATT] = 1.0 / (g * t * t)
    s[BA] = 1.0 / (t * t)
    s[BG] = 1.0 / (g * t**3)
    return s


def _time_unit(segments: Sequence[Segment], time_unit: float | None) -> float:
    if time_unit is not None:
        return float(time_unit)
    fastest = max(float(np.max(np.abs(np.diag(a)))) for a, _ in segments)
    return DEFAULT_TIME_UNIT if fastest <= 0 else min(DEFAULT_TIME_UNIT, 1.0 / fastest)


def observability_matrix(a: np.ndarray, c: np.ndarray, scale: np.ndarray, time_unit: float):
    """The scaled observability matrix [C'; C'A'; ...; C'A'^(n-1)] of one segment.

    ``A' = S^-1 A S T`` (S = diag(scale)), ``C' = D^-1 C S`` with D normalising each row.
    Shape (n_meas * n, n).
    """
    n = a.shape[0]
    a_s = a * scale[None, :] / scale[:, None] * time_unit
    c_s = c * scale[None, :]
    c_s = c_s / np.linalg.norm(c_s, axis=1, keepdims=True)
    rows = [c_s]
    for _ in range(n - 1):
        rows.append(rows[-1] @ a_s)
    return np.vstack(rows)


def _describe(vec: np.ndarray, pivot: int, scale: np.ndarray, names: Sequence[str]) -> str:
    """'name' or 'name + c1 other1 - c2 other2' for a null vector with vec[pivot] == 1 (SI)."""
    parts = [names[pivot]]
    for i in np.argsort(-np.abs(vec / scale)):
        if i == pivot or abs(vec[i] / scale[i]) * scale[pivot] < 1e-9:
            continue
        parts.append(f"{'-' if vec[i] < 0 else '+'} {abs(vec[i]):.6g} {names[i]}")
    return " ".join(parts)


@dataclass(frozen=True)
class Observability:
    """Result of :func:`observability_rank`.

    Attributes
    ----------
    rank : int
    n_states : int
    singular_values : ndarray, shape (n,)
        Of the scaled stacked matrix, descending, relative to the largest.
    tol : float
        Relative tolerance: singular values below ``tol`` count as zero.
    time_unit : float
        T of the scaling, s.
    scale : ndarray, shape (n,)
        The unit of each state (SI per scaled unit).
    null_space : ndarray, shape (n, n - rank)
        Basis of the unobservable directions in SI units, each column 1 at its pivot state.
    unobservable : list of str
        Each direction named: ``"dphi_z"``, or ``"dphi_x + 9.80665 m_ay - 0.00333 m_wx"``
        (SI units: rad, m/s^2, rad/s ...).
    names : tuple of str
    n_segments : int
    """

    rank: int
    n_states: int
    singular_values: np.ndarray
    tol: float
    time_unit: float
    scale: np.ndarray
    null_space: np.ndarray
    unobservable: list[str]
    names: tuple[str, ...]
    n_segments: int

    def spans_exactly(self, states: Sequence[str | int], tol: float = 1e-9) -> bool:
        """True if the unobservable subspace is exactly the span of the named state axes."""
        idx = [self.names.index(s) if isinstance(s, str) else int(s) for s in states]
        if len(idx) != self.n_states - self.rank:
            return False
        e = np.zeros((self.n_states, len(idx)))
        e[idx, range(len(idx))] = 1.0
        if not idx:
            return True
        q, _ = np.linalg.qr(self.null_space / self.scale[:, None])  # scaled coordinates
        return bool(np.linalg.norm(q @ q.T - e @ e.T) < tol)

    def to_dict(self) -> dict[str, Any]:
        return {
            "rank": self.rank,
            "n_states": self.n_states,
            "n_segments": self.n_segments,
            "unobservable": list(self.unobservable),
            "null_space": self.null_space.T.tolist(),
            "singular_values_relative": self.singular_values.tolist(),
            "tolerance_relative": self.tol,
            "time_unit_s": self.time_unit,
            "state_scale": dict(zip(self.names, self.scale.tolist(), strict=False)),
            "states": list(self.names),
        }


def observability_rank(
    segments: Sequence[Segment],
    scale: np.ndarray | None = None,
    time_unit: float | None = None,
    tol: float = DEFAULT_TOL,
    names: Sequence[str] = PAPER_STATE_NAMES,
) -> Observability:
    """Rank and unobservable directions of a piecewise-constant system.

    Parameters
    ----------
    segments : sequence of (A, C)
        A (n, n) and C (m, n) of each segment, e.g. from :func:`paper_model` or
        :func:`ned_model`. The segments' observability matrices are stacked.
    scale : ndarray, shape (n,), optional
        Unit of each state; default :func:`state_scale` (time_unit).
    time_unit : float, optional
        T, s; default 30 s, or the fastest decay time in the A's diagonals if shorter.
    tol : float
        Relative rank tolerance (singular values below ``tol * max`` are zero).
    names : sequence of str
        State names for the directions (default the paper's; pass
        ``sinsnav.nav.states.STATE_NAMES`` for :func:`ned_model`).
    """
    if not segments:
        raise ConfigError("observability needs at least one segment")
    t = _time_unit(segments, time_unit)
    s = state_scale(t) if scale is None else np.asarray(scale, dtype=float)
    stacked = np.vstack([observability_matrix(a, c, s, t) for a, c in segments])
    return _rank_of(stacked, s, t, tol, tuple(names), len(segments))


def _pivots(null: np.ndarray) -> np.ndarray:
    """The pivot states of the null-space basis, as a column-pivoted QR of ``null.T`` picks
    them (the state with the largest remaining component first), with ties broken by state
    order. LAPACK's pivoted QR breaks exact ties (a tilt and an accelerometer bias of equal
    scaled size) by rounding, so the same direction got named after either state depending on
    the numpy build."""
    rows = np.array(null, dtype=float)
    piv: list[int] = []
    for _ in range(null.shape[1]):
        norms = np.linalg.norm(rows, axis=1)
        norms[piv] = -1.0
        best = int(np.flatnonzero(norms >= norms.max() * (1.0 - 1e-9))[0])
        piv.append(best)
        q = rows[best] / np.linalg.norm(rows[best])
        rows = rows - np.outer(rows @ q, q)
    return np.sort(np.array(piv, dtype=int))


def _rank_of(stacked, s, t, tol, names, n_segments) -> Observability:
    n = stacked.shape[1]
    _, sv, vt = np.linalg.svd(stacked, full_matrices=False)
    rel = sv / sv[0] if sv[0] > 0 else sv
    rank = int(np.sum(rel > tol))
    null = vt[rank:].T  # scaled coordinates, orthonormal
    descriptions: list[str] = []
    basis = np.zeros((n, 0))
    if null.shape[1]:
        piv = _pivots(null)
        phys = null * s[:, None]
        basis = phys @ np.linalg.inv(phys[piv, :])
        # exact zeros where the scaled coefficient is negligible
        small = np.abs(basis / s[:, None]) * s[piv][None, :] < 1e-12
        basis[small] = 0.0
        descriptions = [_describe(basis[:, j], int(p), s, names) for j, p in enumerate(piv)]
    return Observability(
        rank=rank,
        n_states=n,
        singular_values=rel,
        tol=tol,
        time_unit=t,
        scale=s,
        null_space=basis,
        unobservable=descriptions,
        names=names,
        n_segments=n_segments,
    )


def paper_case(
    accels: Sequence[Sequence[float]] | None = None,
    tau_a: float = PAPER_TAU_A_S,
    tau_w: float = PAPER_TAU_W_S,
    tol: float = DEFAULT_TOL,
    time_unit: float | None = None,
) -> Observability:
    """The paper's model for a sequence of specific forces (zeta up, B_m = I), one segment each.

    Default: one segment of level flight, a = (0, 0, g), tau_a = 100 s, tau_w = 3600 s: rank 13,
    unobservable {dphi_z, m_wz}.
    """
    accels = accels if accels else [(0.0, 0.0, G0)]
    segs = [paper_model(a, tau_a, tau_w) for a in accels]
    return observability_rank(segs, time_unit=time_unit, tol=tol, names=PAPER_STATE_NAMES)


# --------------------------------------------------------------------------------------------
# Per window of a flight


@dataclass(frozen=True)
class WindowObservability:
    """Per-window observability of a flight (result of :func:`heading_observability`).

    All arrays have shape (n_windows,). Window k covers ``[t_start[k], t_end[k])``.

    Attributes
    ----------
    rank : int array
        Rank (of 15) of the piecewise system of window k and window k-1 (see
        :func:`heading_observability`).
    heading_degree : float array
        Degree of observability of the heading in [0, 1): 1 - sd_post / sd_prior of psi_D.
    heading_sd_deg : float array
        That posterior sd, deg.
    fh_change : float array
        Largest change of the horizontal specific force between sub-segment means in the
        window and the one before it, m/s^2.
    fh_mean : float array
        Mean horizontal specific force magnitude in the window, m/s^2.
    unobservable : bool array
        ``fh_change < min_change``: the criterion of :func:`unobservable_mask`.
    params : dict
        The parameters used (window, thresholds, model, prior, noise).
    """

    t_start: np.ndarray
    t_end: np.ndarray
    rank: np.ndarray
    heading_degree: np.ndarray
    heading_sd_deg: np.ndarray
    fh_change: np.ndarray
    fh_mean: np.ndarray
    unobservable: np.ndarray
    params: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        windows = [
            {
                "t_start_s": float(self.t_start[k]),
                "t_end_s": float(self.t_end[k]),
                "rank": int(self.rank[k]),
                "heading_degree": round(float(self.heading_degree[k]), 6),
                "heading_sd_deg": round(float(self.heading_sd_deg[k]), 6),
                "fh_change_mps2": round(float(self.fh_change[k]), 6),
                "fh_mean_mps2": round(float(self.fh_mean[k]), 6),
                "unobservable": bool(self.unobservable[k]),
            }
            for k in range(self.t_start.size)
        ]
        return {"params": self.params, "windows": windows}


# Prior sd of the Gramian's normalisation (SI): the order of what a filter knows before a
# window: position 5 m, velocity 0.5 m/s, tilt 2 deg, heading 10 deg, the `autopilot`
# preset's total accelerometer bias (51 mg) and gyro drift (304 deg/h).
DEFAULT_PRIOR_SD = {
    "pos": 5.0, "vel": 0.5, "tilt": math.radians(2.0), "heading": math.radians(10.0),
    "accel_bias": 0.051 * G0, "gyro_drift": math.radians(304.0) / 3600.0,
}  # fmt: skip


def _check_series(t, f_n, mat_nb=None):
    t = np.asarray(t, dtype=float)
    f_n = np.asarray(f_n, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"t must be one-dimensional with at least 2 samples, got {t.shape}")
    if f_n.shape != (t.size, 3):
        raise ValueError(f"f_n must have shape ({t.size}, 3), got {f_n.shape}")
    if np.any(np.diff(t) <= 0):
        raise ValueError("t must be strictly increasing")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(f_n))):
        raise ValueError("t and f_n must be finite")
    if mat_nb is not None:
        mat_nb = np.asarray(mat_nb, dtype=float)
        if mat_nb.shape != (t.size, 3, 3):
            raise ValueError(f"mat_nb must have shape ({t.size}, 3, 3), got {mat_nb.shape}")
        if not np.all(np.isfinite(mat_nb)):
            raise ValueError("mat_nb must be finite")
    return t, f_n, mat_nb


def _bin_means(t, values, t0, width, n_bins):
    """Means of values (n, ...) over bins [t0 + i w, t0 + (i+1) w); NaN for empty bins."""
    idx = np.minimum(((t - t0) / width).astype(np.int64), n_bins - 1)
    flat = values.reshape(values.shape[0], -1)
    counts = np.bincount(idx, minlength=n_bins).astype(float)
    sums = np.stack(
        [np.bincount(idx, flat[:, j], minlength=n_bins) for j in range(flat.shape[1])], 1
    )
    with np.errstate(invalid="ignore", divide="ignore"):
        means = sums / counts[:, None]
    return means.reshape((n_bins, *values.shape[1:])), counts > 0


def _windows(t, window_s, segment_s):
    if window_s <= 0 or segment_s <= 0:
        raise ConfigError(
            f"window and segment lengths must be positive, got {window_s}, {segment_s}"
        )
    nb = max(1, int(round(window_s / segment_s)))  # noqa: RUF046 (numpy 1.x: round(np.float64) stays a float)
    seg = window_s / nb
    n_win = int((t[-1] - t[0]) // window_s) + 1
    return n_win, nb, seg


def _fh_change(t, f_n, window_s, segment_s):
    """Per window: the largest distance between horizontal sub-segment means over the window
    and the one before it, and the mean horizontal specific-force magnitude."""
    n_win, nb, seg = _windows(t, window_s, segment_s)
    fh, _ok = _bin_means(t, f_n[:, :2], t[0], seg, n_win * nb)
    fh = fh.reshape(n_win, nb, 2)
    prev = np.concatenate([np.full((1, nb, 2), np.nan), fh[:-1]], 0)
    pair = np.concatenate([prev, fh], 1)  # (n_win, 2 nb, 2)
    d = np.linalg.norm(pair[:, :, None, :] - pair[:, None, :, :], axis=-1)
    d = np.where(np.isnan(d), -np.inf, d)
    change = np.max(d.reshape(n_win, -1), axis=1)
    change = np.where(np.isfinite(change), change, 0.0)
    norms = np.linalg.norm(fh, axis=-1)
    n_ok = np.sum(np.isfinite(norms), axis=1)
    mag = np.where(n_ok > 0, np.nansum(norms, axis=1) / np.maximum(n_ok, 1), 0.0)
    return change, mag, n_win, nb, seg


def unobservable_mask(
    t,
    f_n,
    window_s: float = WINDOW_S,
    segment_s: float = SEGMENT_S,
    min_change: float = MIN_CHANGE_MPS2,
) -> np.ndarray:
    """Per sample: True where heading counts as unobservable (the network may be applied).

    The flight is cut into windows of ``window_s`` from ``t[0]``; each window's horizontal
    specific force (NED north and east components of ``f_n``) is averaged over sub-segments
    of ``segment_s`` (which removes vibration). A window is unobservable when no two sub-segment
    means of it and of the window before it differ by ``min_change`` m/s^2 or more. The
    default 0.5 m/s^2: a heading error of 1 deg then makes a horizontal acceleration error of
    0.009 m/s^2, a velocity error of 0.26 m/s within 30 s, comparable to a GNSS velocity sd,
    so a change of that size resolves heading to about a degree within a window.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Time, s, strictly increasing.
    f_n : ndarray, shape (n, 3)
        Specific force in NED, m/s^2.

    Returns
    -------
    ndarray of bool, shape (n,): the window's verdict for each sample.
    """
    t, f_n, _ = _check_series(t, f_n)
    change, _, n_win, _, _ = _fh_change(t, f_n, window_s, segment_s)
    k = np.minimum(((t - t[0]) // window_s).astype(np.int64), n_win - 1)
    return (change < min_change)[k]


def _polar(m: np.ndarray) -> np.ndarray:
    """Nearest rotation matrices to the stacked (averaged) matrices m, shape (..., 3, 3)."""
    u, _, vt = np.linalg.svd(m)
    r = u @ vt
    neg = np.linalg.det(r) < 0
    if np.any(neg):
        u[neg, :, -1] *= -1
        r = u @ vt
    return r


def _expm_taylor(x: np.ndarray, order: int = 14) -> np.ndarray:
    """exp(x) for a stack of small matrices (||x|| < 1), by Horner's scheme."""
    eye = np.eye(x.shape[-1])
    out = eye + x / order
    for k in range(order - 1, 0, -1):
        out = eye + (x @ out) / k
    return out


def heading_observability(
    t,
    f_n,
    mat_nb,
    window_s: float = WINDOW_S,
    *,
    tau_a: float = PAPER_TAU_A_S,
    tau_w: float = PAPER_TAU_W_S,
    segment_s: float = SEGMENT_S,
    step_s: float = 1.0,
    min_change: float = MIN_CHANGE_MPS2,
    min_rotation_deg: float = 10.0,
    pos_sd: float = 2.0,
    vel_sd: float = 0.2,
    prior_sd: dict[str, float] | None = None,
    tol: float = DEFAULT_TOL,
) -> WindowObservability:
    """Observability of the heading per window of a flight (the NED model, no Earth rate).

    Parameters
    ----------
    t : ndarray, shape (n,)
        Time, s, strictly increasing.
    f_n : ndarray, shape (n, 3)
        Specific force in NED, m/s^2 ((0, 0, -g) at rest).
    mat_nb : ndarray, shape (n, 3, 3)
        Attitude, body FRD to NED.
    window_s : float
        Window length, s; windows start at ``t[0]``, the last may be partial.
    tau_a, tau_w : float
        Correlation times of the model's biases, s.
    segment_s, min_change, min_rotation_deg
        Conditions for the rank (below).
    step_s, pos_sd, vel_sd, prior_sd
        Gramian's step, GNSS noise and prior (below).

    Rank
    ----
    The window and the one before it are cut into sub-segments of ``segment_s``; each gets the
    mean specific force and the mean attitude over it. A sub-segment starts a new *condition*
    when its horizontal or its vertical specific force differs from the current condition's by
    ``min_change`` m/s^2 or more, or its attitude by ``min_rotation_deg`` or more; the parts
    that changed less keep the current condition's values (smaller differences, vibration and
    wobble, would make any real flight rank 15 numerically while telling nothing). The rank is
    that of the stacked observability matrices of the distinct conditions in the two windows
    (:func:`observability_rank`, scaled, ``tol``), so a change of acceleration between the two
    windows counts.

    Degree of observability of the heading
    --------------------------------------
    Per window k, the information on the state ``x_b`` at the start of the window from GNSS
    position and velocity measured every ``step_s`` over window k-1 and window k, with the
    model piecewise constant over each step (the step's mean specific force and attitude),
    without process noise:

        W = sum_j Phi(t_j, t_b)^T H^T R^-1 H Phi(t_j, t_b),   R = diag(pos_sd^2 I, vel_sd^2 I)

    normalised by the prior sd ``P0^(1/2)`` (diagonal, :data:`DEFAULT_PRIOR_SD` unless
    ``prior_sd`` gives keys pos, vel, tilt, heading, accel_bias, gyro_drift):
    ``P = (I + P0^(1/2) W P0^(1/2))^-1``. The degree is ``1 - sqrt(P[psi_D, psi_D])``: 0 when the
    window pair tells nothing about heading, towards 1 when it determines heading far better
    than the prior. ``heading_sd_deg`` is ``sd_prior * sqrt(P[psi_D, psi_D])``. Unlike the rank,
    it weighs how strong the manoeuvre was against the noise and the prior, so it is the
    continuous measure to plot. The specific force is taken as exact: noise left in the
    sub-segment means (vibration) passes for small manoeuvres and gives a small nonzero degree
    (about 0.25 for white noise of 0.5 m/s^2 at 50 Hz, against 0.9 for a 1 m/s^2 turn); the
    rank and the mask have thresholds and do not see it. Vectorised over windows: a 1-hour
    flight at 50 Hz takes about 0.15 s.
    """
    t, f_n, mat_nb = _check_series(t, f_n, mat_nb)
    prior = _prior(prior_sd)
    change, fh_mean, n_win, nb, seg = _fh_change(t, f_n, window_s, segment_s)

    rank = _window_ranks(
        t, f_n, mat_nb, n_win, nb, seg, tau_a, tau_w, min_change, min_rotation_deg, tol
    )
    degree, sd = _heading_gramian(
        t, f_n, mat_nb, window_s, n_win, nb, seg, tau_a, tau_w, step_s, pos_sd, vel_sd, prior
    )
    t_start = t[0] + window_s * np.arange(n_win)
    params = {
        "model": "paper eq. 7 in NED (no Earth rate), GNSS position and velocity",
        "window_s": window_s, "segment_s": seg, "step_s": step_s, "tau_a_s": tau_a,
        "tau_w_s": tau_w, "min_change_mps2": min_change, "min_rotation_deg": min_rotation_deg,
        "rank_tolerance_relative": tol,
        "time_unit_s": _time_unit([ned_model(tau_a=tau_a, tau_w=tau_w)], None),
        "gnss_pos_sd_m": pos_sd, "gnss_vel_sd_mps": vel_sd,
        "prior_sd": {k: float(v) for k, v in prior.items()},
    }  # fmt: skip
    return WindowObservability(
        t_start=t_start,
        t_end=np.minimum(t_start + window_s, t[-1]),
        rank=rank,
        heading_degree=degree,
        heading_sd_deg=sd,
        fh_change=change,
        fh_mean=fh_mean,
        unobservable=change < min_change,
        params=params,
    )


def _prior(prior_sd: dict[str, float] | None) -> dict[str, float]:
    """:data:`DEFAULT_PRIOR_SD` updated with ``prior_sd``; ConfigError for an unknown key."""
    prior = dict(DEFAULT_PRIOR_SD)
    if prior_sd:
        unknown = set(prior_sd) - set(prior)
        if unknown:
            raise ConfigError(f"unknown prior_sd keys {sorted(unknown)}; known: {sorted(prior)}")
        prior.update(prior_sd)
    return prior


def _window_ranks(t, f_n, mat_nb, n_win, nb, seg, tau_a, tau_w, min_change, min_rot_deg, tol):
    n_bins = n_win * nb
    fb, ok = _bin_means(t, f_n, t[0], seg, n_bins)
    cb, _ = _bin_means(t, mat_nb, t[0], seg, n_bins)
    cos_min = math.cos(math.radians(min_rot_deg))
    cond = np.full(n_bins, -1, dtype=np.int64)
    reps: list[tuple[np.ndarray, np.ndarray]] = []
    for i in np.flatnonzero(ok).tolist():  # greedy, in time order: one loop over sub-segments
        f, c = fb[i].copy(), _polar(cb[i])
        if reps:
            # each part that changed less than its threshold keeps the current value, so that
            # e.g. a climb does not carry a sub-threshold horizontal change into the rank
            f0, c0 = reps[-1]
            new_h = np.linalg.norm(f[:2] - f0[:2]) >= min_change
            new_v = abs(f[2] - f0[2]) >= min_change
            new_c = (np.trace(c0.T @ c) - 1.0) / 2.0 <= cos_min
            if not (new_h or new_v or new_c):
                cond[i] = len(reps) - 1
                continue
            f[:2] = f[:2] if new_h else f0[:2]
            f[2] = f[2] if new_v else f0[2]
            c = c if new_c else c0
        reps.append((f, c))
        cond[i] = len(reps) - 1
    t_unit = _time_unit([ned_model(tau_a=tau_a, tau_w=tau_w)], None)
    s = state_scale(t_unit)
    blocks: dict[int, np.ndarray] = {}
    cache: dict[tuple[int, ...], int] = {}
    ranks = np.zeros(n_win, dtype=np.int64)
    cond = cond.reshape(n_win, nb)
    for k in range(n_win):
        ids = cond[max(0, k - 1) : k + 1].ravel()
        key = tuple(sorted(set(int(i) for i in ids if i >= 0)))
        if not key:
            ranks[k] = 0
            continue
        if key not in cache:
            for i in key:
                if i not in blocks:
                    a, c = ned_model(reps[i][0], tau_a, tau_w, mat_nb=reps[i][1])
                    blocks[i] = observability_matrix(a, c, s, t_unit)
            sv = np.linalg.svd(np.vstack([blocks[i] for i in key]), compute_uv=False)
            cache[key] = int(np.sum(sv > tol * sv[0]))
        ranks[k] = cache[key]
    return ranks


def _heading_gramian(
    t, f_n, mat_nb, window_s, n_win, nb, seg, tau_a, tau_w, step_s, pos_sd, vel_sd, prior
):
    m = max(1, int(round(window_s / step_s)))  # noqa: RUF046 (numpy 1.x: round(np.float64) stays a float)
    dt = window_s / m
    n_steps = n_win * m
    # the model's conditions: sub-segment means (as for the rank), so that vibration left in
    # f_n does not pass for manoeuvres; gaps hold the last condition
    n_bins = n_win * nb
    fb, ok = _bin_means(t, f_n, t[0], seg, n_bins)
    cb, _ = _bin_means(t, mat_nb, t[0], seg, n_bins)
    held = np.maximum.accumulate(np.where(ok, np.arange(n_bins), 0))
    fb, cb = fb[held], _polar(cb[held])
    step_bin = np.minimum(((np.arange(n_steps) + 0.5) * dt // seg).astype(np.int64), n_bins - 1)
    fs, cs = fb[step_bin], cb[step_bin]
    sd0 = np.empty(N_STATES)
    sd0[POS], sd0[VEL] = prior["pos"], prior["vel"]
    sd0[ATT] = prior["tilt"]
    sd0[PSI_D] = prior["heading"]
    sd0[BA], sd0[BG] = prior["accel_bias"], prior["gyro_drift"]
    a = np.zeros((n_steps, N_STATES, N_STATES))
    base, _ = ned_model((0.0, 0.0, 0.0), tau_a, tau_w)
    a[:] = base
    fx, fy, fz = fs[:, 0], fs[:, 1], fs[:, 2]
    zero = np.zeros_like(fx)
    a[:, VEL, ATT] = -np.stack(
        [np.stack([zero, -fz, fy], -1), np.stack([fz, zero, -fx], -1),
         np.stack([-fy, fx, zero], -1)], -2)  # fmt: skip
    a[:, VEL, BA] = cs
    a[:, ATT, BG] = cs
    x = a * (sd0[None, :] / sd0[:, None])[None] * dt  # normalised by the prior sd
    # Horner-Taylor needs ||x|| < 1: substeps where the specific force is large
    sub = int(max(1, math.ceil(float(np.max(np.abs(x).sum(-1))) / 0.5)))
    phi = np.linalg.matrix_power(_expm_taylor(x / sub), sub) if sub > 1 else _expm_taylor(x)
    phi_inv = np.linalg.matrix_power(_expm_taylor(-x / sub), sub) if sub > 1 else _expm_taylor(-x)
    q = np.zeros(N_STATES)
    q[POS] = (sd0[POS] / pos_sd) ** 2
    q[VEL] = (sd0[VEL] / vel_sd) ** 2
    b = np.arange(n_win) * m  # boundary step index of each window
    eye = np.broadcast_to(np.eye(N_STATES), (n_win, N_STATES, N_STATES))
    info = eye + np.einsum("kia,i,kib->kab", eye, q, eye)  # the measurement at t_b
    psi = eye.copy()
    for j in range(1, m + 1):  # forward through window k
        i = b + j - 1
        w = (i < n_steps).astype(float)
        psi = phi[np.minimum(i, n_steps - 1)] @ psi
        info = info + w[:, None, None] * np.einsum("kia,i,kib->kab", psi, q, psi)
    psi = eye.copy()
    for j in range(1, m + 1):  # backward through window k-1
        i = b - j
        w = (i >= 0).astype(float)
        psi = phi_inv[np.maximum(i, 0)] @ psi
        info = info + w[:, None, None] * np.einsum("kia,i,kib->kab", psi, q, psi)
    e = np.zeros((n_win, N_STATES, 1))
    e[:, PSI_D, 0] = 1.0
    p_dd = np.linalg.solve(info, e)[:, PSI_D, 0]
    ratio = np.sqrt(np.clip(p_dd, 0.0, 1.0))
    return 1.0 - ratio, np.degrees(prior["heading"] * ratio)


# --------------------------------------------------------------------------------------------
# A processed flight


TRAJECTORY_COLUMNS = ("time_s", "lat_deg", "lon_deg", "alt_m", "vn_mps", "ve_mps", "vd_mps",
                      "roll_deg", "pitch_deg", "yaw_deg")  # fmt: skip


def read_trajectory(path: str | Path) -> dict[str, np.ndarray]:
    """The columns of ``TRAJECTORY_COLUMNS`` from a ``*.trajectory.csv`` of ``process``."""
    path = Path(path)
    try:
        with open(path, encoding="utf-8") as fh:
            header = fh.readline().strip().split(",")
    except OSError as err:
        raise LogReadError(f"cannot read trajectory: {err.strerror or err}", path) from err
    header = [h.strip() for h in header]
    missing = [c for c in TRAJECTORY_COLUMNS if c not in header]
    if missing:
        raise MissingDataError(f"trajectory lacks columns {', '.join(missing)}", path)
    cols = [header.index(c) for c in TRAJECTORY_COLUMNS]
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, usecols=cols, ndmin=2)
    except ValueError as err:
        raise LogReadError(f"trajectory is not numeric CSV: {err}", path) from err
    if data.shape[0] < 3:
        raise MissingDataError(f"trajectory has {data.shape[0]} rows, need at least 3", path)
    if not np.all(np.isfinite(data)):
        row = int(np.flatnonzero(~np.all(np.isfinite(data), axis=1))[0])
        raise LogReadError(f"non-finite value in data row {row + 1}", path)
    if np.any(np.diff(data[:, 0]) <= 0):
        raise LogReadError("time_s is not strictly increasing", path)
    return {c: data[:, i] for i, c in enumerate(TRAJECTORY_COLUMNS)}


def trajectory_specific_force(traj: dict[str, np.ndarray]):
    """(t, f_n, mat_nb) from a trajectory: f_n = d(v_n)/dt - g_n, approximately.

    The derivative of the smoothed NED velocity (central differences) minus normal gravity
    (down); Coriolis and transport-rate terms (< 2e-3 m/s^2 for a drone) are neglected, which
    is far below the thresholds used here.
    """
    from ..geo.ellipsoid import gravity
    from ..geo.rotations import euler_to_mat

    t = traj["time_s"]
    v = np.stack([traj["vn_mps"], traj["ve_mps"], traj["vd_mps"]], -1)
    acc = np.gradient(v, t, axis=0)
    # gravity varies by < 1e-3 m/s^2 over a drone flight: one value at the median position
    g = gravity(float(np.radians(np.median(traj["lat_deg"]))), float(np.median(traj["alt_m"])))
    f_n = acc.copy()
    f_n[:, 2] -= g
    mat_nb = euler_to_mat(*(np.radians(traj[c]) for c in ("roll_deg", "pitch_deg", "yaw_deg")))
    return t, f_n, mat_nb


def _summary_taus(prefix: str) -> dict[str, float]:
    """tau_a, tau_w from ``PREFIX.summary.json`` (the config actually used), if it has them."""
    p = Path(prefix + ".summary.json")
    try:
        imu = json.loads(p.read_text(encoding="utf-8")).get("config", {}).get("imu", {})
        out = {}
        if "accel_bias_tau_s" in imu:
            out["tau_a"] = float(imu["accel_bias_tau_s"])
        if "gyro_bias_tau_s" in imu:
            out["tau_w"] = float(imu["gyro_bias_tau_s"])
        return out
    except (OSError, ValueError, AttributeError, TypeError):
        return {}


def trajectory_path(prefix: str | Path) -> Path:
    """``PREFIX.trajectory.csv`` for an output prefix (or the CSV itself if given)."""
    s = str(prefix)
    if s.endswith(".trajectory.csv"):
        return Path(s)
    return Path(s + ".trajectory.csv")


def flight_observability(
    prefix: str | Path,
    window_s: float = WINDOW_S,
    tau_a: float | None = None,
    tau_w: float | None = None,
    **kwargs: Any,
) -> WindowObservability:
    """:func:`heading_observability` of a processed flight, ``PREFIX.trajectory.csv``.

    ``prefix`` is the output prefix of ``process`` (``DIR/<name>``) or the trajectory CSV.
    Correlation times: the arguments; else ``config.imu.accel_bias_tau_s`` and
    ``config.imu.gyro_bias_tau_s`` of ``PREFIX.summary.json`` (the config ``process`` used)
    where present; else the sensor-config defaults (:data:`sinsnav.config.DEFAULTS`).
    """
    from ..config import DEFAULTS

    path = trajectory_path(prefix)
    base = str(path)[: -len(".trajectory.csv")]
    taus = _summary_taus(base)
    tau_a = tau_a if tau_a is not None else taus.get("tau_a", DEFAULTS["imu"]["accel_bias_tau_s"])
    tau_w = tau_w if tau_w is not None else taus.get("tau_w", DEFAULTS["imu"]["gyro_bias_tau_s"])
    traj = read_trajectory(path)
    t, f_n, mat_nb = trajectory_specific_force(traj)
    res = heading_observability(t, f_n, mat_nb, window_s, tau_a=tau_a, tau_w=tau_w, **kwargs)
    res.params["trajectory"] = str(path)
    return res
