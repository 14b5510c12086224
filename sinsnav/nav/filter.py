"""Forward error-state Kalman filter with closed-loop correction, and its history.

The strapdown runs at the full IMU rate (numba kernel); the covariance is propagated per
filter epoch (a regular grid, ``filter_dt``, plus the IMU sample nearest each measurement),
with the transition matrix of the epoch's interval. At an epoch with measurements each source
is processed in turn: chi-square gate on the normalised innovation, Joseph-form update, and
the estimate is fed back into the nominal state and the IMU compensation (then reset to zero).

The whole epoch loop is compiled (:func:`_forward_kernel`, numba): propagation, the
measurement models (:func:`sinsnav.nav.measurements.measure`, by each source's ``kind``),
gating, resets and the Joseph update, writing into preallocated history arrays. Python only
builds the epochs and the event table from the sources' specs, and collects the results.

The history kept per epoch (posterior nominal, prior and posterior covariances, transition,
applied correction) is what :func:`sinsnav.nav.smoother.rts_backward` needs; it is stored per
epoch, not per IMU sample, so an hour at 400 Hz fits in memory.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, overload

import numpy as np
from numba import njit

from ..config import ImuModel
from ..errors import EstimationError
from ..geo import earth
from .error_model import PHI_COLS, PHI_ROWS, noise_psd
from .linalg import copy1, copy2, pack_sym, sym_index
from .measurements import measure
from .states import ATT, N_STATES
from .strapdown import _qmul, _rv_quat, propagate_epochs, quat_mat

# After this long without an accepted GNSS position, a rejected fix is taken as evidence that
# the inertial solution, not the receiver, has drifted: the position and velocity covariance is
# inflated to the innovation and the fix accepted (a "reset", counted and reported).
RESET_AFTER_S = 10.0
# Recovery: sooner, after this long, when every fix since the last accepted one is
# consistent with the one before it (``GnssPosition.consistent``: steps against the receiver's
# own velocities, or a smooth track): the receiver has not jumped, so the inertial solution has
# drifted. A chain broken by a jump leaves only the rule above. A fix that jumped (its step
# tested and failed, ``GnssPosition.jumped``: -1 in that column) is rejected whatever its
# innovation (counted and written, as any rejection) and is otherwise left out, as if the
# receiver had not sent it: neither a reset nor a part of the rejected fixes that lead to one.
RECOVER_AFTER_S = 3.0
ROW_CONSISTENT = 7  # the column of a gnss_pos row holding that flag


RESET_CONSISTENT_FIXES = 5
RESET_MAX_SD_M = 5.0


@njit(cache=True)
def _fixes_agree(rej: np.ndarray, n_rej: int) -> bool:
    """True when the last rejected fixes disagree with the inertial solution *consistently*:
    their innovations change from fix to fix by no more than the receiver noise allows. A
    drifting inertial solution gives a smooth innovation trend; a glitching receiver gives
    jumps, and then no reset is made. rej : (RESET_CONSISTENT_FIXES, 2 m) rows nu, sd."""
    if n_rej < RESET_CONSISTENT_FIXES:
        return False
    m = rej.shape[1] // 2
    for r in range(1, n_rej):
        for c in range(m):
            step = abs(rej[r, c] - rej[r - 1, c])
            # the noise allowance is capped: a glitching receiver also reports tens of metres,
            # and its fixes must not pass for consistent just because their claimed sigma is
            # large
            sd = min(max(rej[r, m + c], rej[r - 1, m + c]), RESET_MAX_SD_M)
            if not step <= 3.0 * np.sqrt(2.0) * sd:
                return False
    return True


@dataclass
class ImuArrays:
    t: np.ndarray  # (N,) s
    gyro: np.ndarray  # (N, 3) rad/s
    accel: np.ndarray  # (N, 3) m/s^2
    average: bool  # True for interval averages, False for instantaneous samples
    # (N, 2) or None: per sample, the gyro (rad/s) and accelerometer (m/s^2) range of a sample
    # that is saturated (0 where not): its error is unknown up to the range, so the process
    # noise of its interval is widened by (range * dt)^2 (saturation_noise) instead of the
    # sample being trusted
    sat_range: np.ndarray | None = None


def saturation_noise(imu: ImuArrays, epoch_idx: np.ndarray) -> np.ndarray:
    """(E, 2) attitude and velocity variance per axis to add to the process noise of each
    epoch interval e -> e+1: the sum over its saturated samples of (range * dt)^2."""
    out = np.zeros((epoch_idx.size, 2))
    if imu.sat_range is None or not np.any(imu.sat_range):
        return out
    dt = np.diff(imu.t, prepend=imu.t[0])
    var = (np.asarray(imu.sat_range, float) * dt[:, None]) ** 2
    cs = np.concatenate([np.zeros((1, 2)), np.cumsum(var, axis=0)])
    # samples i0+1 .. i1 belong to the interval (i0, i1]
    out[:-1] = cs[epoch_idx[1:] + 1] - cs[epoch_idx[:-1] + 1]
    return out


N_PACKED = N_STATES * (N_STATES + 1) // 2  # values of a packed symmetric covariance
_SYM = sym_index(N_STATES)


@dataclass
class PackedCov:
    """A (15, 15) covariance per epoch, symmetric, kept as its upper triangle row by row
    (``packed`` (E, 120), :func:`~sinsnav.nav.linalg.pack_sym`: 47 % less than (E, 15, 15));
    ``first`` (15, 15) is epoch 0's exactly as the filter had it (a start covariance built
    from products need not be symmetric to the last bit, so its triangle alone could change
    a number)."""

    packed: np.ndarray
    first: np.ndarray

    def __len__(self) -> int:
        return int(self.packed.shape[0])

    @staticmethod
    def of(p: np.ndarray | PackedCov) -> PackedCov:
        """``p`` itself, or the (E, 15, 15) array ``p`` packed (epoch 0 kept whole)."""
        if isinstance(p, PackedCov):
            return p
        iu = np.triu_indices(N_STATES)
        first = p[0].copy() if len(p) else np.zeros((N_STATES, N_STATES))
        return PackedCov(np.ascontiguousarray(p[:, iu[0], iu[1]]), first)

    def full(self, e: int) -> np.ndarray:
        """The (15, 15) matrix at epoch e (negative counts from the end)."""
        e = e + len(self) if e < 0 else e
        return self.first.copy() if e == 0 else self.packed[e][_SYM]

    def at(self, idx: np.ndarray) -> np.ndarray:
        """(K, 15, 15) the matrices at epochs idx."""
        out: np.ndarray = self.packed[idx][:, _SYM]
        out[np.asarray(idx) == 0] = self.first
        return out

    @staticmethod
    def rows_at(p: np.ndarray | PackedCov, idx: np.ndarray) -> np.ndarray:
        """(K, 15, 15) the matrices at epochs idx of (E, 15, 15) ``p`` or of a PackedCov."""
        return p.at(idx) if isinstance(p, PackedCov) else p[idx]

    def parts(self) -> tuple[np.ndarray, np.ndarray]:
        """Per epoch the diagonal (E, 15) and the attitude block (E, 3, 3)."""
        diag = self.packed[:, np.diagonal(_SYM)]
        att = self.packed[:, _SYM[ATT, ATT]]
        if len(self):
            diag[0], att[0] = np.diagonal(self.first), self.first[ATT, ATT]
        return diag, att


def _parts(p: np.ndarray | PackedCov) -> tuple[np.ndarray, np.ndarray]:
    """Per epoch the diagonal (E, 15) and the attitude block (E, 3, 3) of ``p``."""
    if isinstance(p, PackedCov):
        return p.parts()
    return np.diagonal(p, axis1=1, axis2=2).copy(), p[:, ATT, ATT].copy()


@dataclass
class ForwardCov:
    """What the forward solution's rows need of the filter's covariances: per epoch the
    diagonal (E, 15) and the attitude block (E, 3, 3) of the posterior and of the prior."""

    post_diag: np.ndarray
    post_att: np.ndarray
    prior_diag: np.ndarray
    prior_att: np.ndarray

    @staticmethod
    def of(p_post: np.ndarray | PackedCov, p_prior: np.ndarray | PackedCov) -> ForwardCov:
        """From the per-epoch covariances, (E, 15, 15) arrays or :class:`PackedCov`."""
        return ForwardCov(*_parts(p_post), *_parts(p_prior))

    @staticmethod
    def both(p: np.ndarray | PackedCov) -> ForwardCov:
        """``of(p, p)`` holding one copy of p's parts (the smoothed covariance, which is its
        own prior and posterior)."""
        diag, att = _parts(p)
        return ForwardCov(diag, att, diag, att)

    def interp(
        self, ia: np.ndarray, ib: np.ndarray, a: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Diagonal (K, 15) and attitude block (K, 3, 3) of (1-a) posterior[ia] + a prior[ib]
        (a: (K, 1)), without building (K, 15, 15) arrays."""
        diag = (1 - a) * self.post_diag[ia] + a * self.prior_diag[ib]
        a3 = a[:, :, None]
        return diag, (1 - a3) * self.post_att[ia] + a3 * self.prior_att[ib]


@dataclass
class FilterHistory:
    epoch_t: np.ndarray  # (E,)
    epoch_idx: np.ndarray  # (E,) IMU sample index
    nav: np.ndarray  # (E, 10) posterior nominal
    ba: np.ndarray  # (E, 3) accelerometer bias compensation in force after epoch e
    bg: np.ndarray  # (E, 3)
    p_prior: np.ndarray | PackedCov  # (E, 15, 15), or packed (what the filter keeps)
    p_post: np.ndarray | PackedCov
    phi: np.ndarray  # (E, 105), k -> k+1: the entries at error_model.PHI_ROWS, PHI_COLS
    dx: np.ndarray  # (E, 15) correction applied at e
    out_t: np.ndarray  # (K,) output times
    out_nav: np.ndarray  # (K, 10) forward nominal at the output times
    out_epoch: np.ndarray  # (K,) epoch whose interval holds the output time
    out_alpha: np.ndarray  # (K,) fraction of that interval
    # rows, see INNOVATION_COLUMNS (the filter's: an InnovationTable)
    innovations: Sequence[tuple[Any, ...]] = field(default_factory=list)
    # per source: used, rejected, resets
    counts: dict[str, dict[str, int]] = field(default_factory=dict)
    # set once p_prior and p_post are dropped (see without_smoother_terms)
    fwd_cov: ForwardCov | None = None

    def forward_cov(self) -> ForwardCov:
        """The diagonals and attitude blocks of the forward covariances."""
        return (
            self.fwd_cov if self.fwd_cov is not None else ForwardCov.of(self.p_post, self.p_prior)
        )

    def without_smoother_terms(self) -> FilterHistory:
        """This history once smoothed: phi, p_prior and p_post (three (E, 15, 15) arrays only
        the RTS pass needs) emptied to (0, 15, 15), what the forward rows need of the
        covariances kept in ``fwd_cov``."""
        empty = np.zeros((0, N_STATES, N_STATES))
        cov = self.forward_cov()
        return dataclasses.replace(self, phi=empty, p_prior=empty, p_post=empty, fwd_cov=cov)


INNOVATION_COLUMNS = ("time_s", "source", "component", "innovation", "sd", "normalised", "accepted")


def build_epochs(
    t: np.ndarray, i_start: int, i_end: int, filter_dt: float, meas_times: list[np.ndarray]
) -> np.ndarray:
    """Epoch sample indices: the sample nearest each measurement, plus a regular grid of
    step ``filter_dt`` where measurements are sparser than that (grid points closer than
    half a step to a measurement epoch are dropped: they would only cost time)."""
    n = i_end - i_start + 1
    med = float(np.median(np.diff(t[i_start : i_end + 1]))) if n > 1 else 1.0
    step = max(1, int(round(filter_dt / med)))  # noqa: RUF046 (numpy 1.x: round(np.float64) stays a float)
    grid = np.arange(i_start, i_end + 1, step)
    seg = t[i_start : i_end + 1]
    parts = [np.array([i_start, i_end])]
    for mt in meas_times:
        mt = mt[(mt >= seg[0]) & (mt <= seg[-1])]
        j = np.clip(np.searchsorted(seg, mt), 1, n - 1)
        nearest = np.where(np.abs(seg[j - 1] - mt) <= np.abs(seg[j] - mt), j - 1, j)
        parts.append(nearest + i_start)
    meas = np.unique(np.concatenate(parts))
    # distance (in samples) from each grid point to the nearest measurement epoch
    k = np.clip(np.searchsorted(meas, grid), 1, meas.size - 1)
    dist = np.minimum(np.abs(grid - meas[k - 1]), np.abs(meas[k] - grid))
    grid = grid[dist * 2 >= step]
    return np.unique(np.concatenate([meas, grid])).astype(np.int64)


@njit(cache=True)
def apply_correction(nav: np.ndarray, ba: np.ndarray, bg: np.ndarray, dx: np.ndarray) -> None:
    """Feed an error estimate back: nominal := nominal - error (in place)."""
    lat, h = nav[0], nav[2]
    rm, rn = earth.radii(lat)
    nav[0] = lat - dx[0] / (rm + h)
    nav[1] = nav[1] - dx[1] / ((rn + h) * np.cos(lat))
    nav[2] = h + dx[2]
    # on scalars (slice arithmetic compiles numba's array-expression and shape-check machinery
    # on a cold cache), the same operations in the same order: quat_mult(rotvec_quat(-dx[6:9]),
    # q) normalised by the square root of np.sum(q * q), which adds from 0.0 left to right
    for k in range(3, 6):
        nav[k] = nav[k] - dx[k]
    r0, r1, r2, r3 = _rv_quat(-dx[6], -dx[7], -dx[8])
    q0, q1, q2, q3 = _qmul(r0, r1, r2, r3, nav[6], nav[7], nav[8], nav[9])
    qs = np.sqrt(0.0 + q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    nav[6], nav[7], nav[8], nav[9] = q0 / qs, q1 / qs, q2 / qs, q3 / qs
    for k in range(3):
        ba[k] = ba[k] + dx[9 + k]
        bg[k] = bg[k] + dx[12 + k]


# status codes of _forward_kernel
_GO_ON, _DONE, _NONFINITE_PROP, _NONFINITE_UPD, _NOT_PD = 0, 1, 2, 3, 4
# slots of the kernel's integer state
_S_EPOCH, _S_EVENT, _S_OUT, _S_INNOV, _S_REJ, _S_AT_EPOCH, _S_AT_SRC, _S_CHAIN = range(8)


@njit(cache=True)
def _reset(P: np.ndarray, nu: np.ndarray, R: np.ndarray, since: float) -> None:
    """Re-anchor: inflate position/velocity uncertainty to what the fix says; the velocity by
    the offset over the time it took to build up (``since`` the last accepted fix)."""
    infl = np.maximum(nu**2 - np.diag(R), 0.0) * 4.0
    for k in range(nu.size):
        P[k, k] += infl[k]
    dv = max(np.sum(infl) / max(since, 1.0) ** 2, 1.0)
    for k in range(3, 6):
        P[k, k] += dv


Bundle = tuple[Any, ...]
# The kernels' arguments travel in tuples (numba takes them as they are):
#   imu_b  (t, gyro, accel, average)
#   ev     (epoch, source, row per event; kinds, params, gates, resets per source)
#   state  (nav, ba, bg, P), updated in place
#   model  (qdiag, tau_a, tau_g, q_sat, hold, c_hold)
#   hist   (phi, p_prior, p_post, nav, dx, ba, bg) per epoch, p_prior and p_post packed
#          (E, 120) (pack_sym); first (2, 15, 15): epoch 0's prior and posterior as they are
#   outs   (out_t, out_nav, out_epoch, out_alpha) per output row
#   book   (rej, counts, inn_f, inn_i): the reset rule's rejected fixes, the counts per
#          source, the innovation table


@njit(cache=True, inline="always")
def _update_epoch(
    st: np.ndarray,
    fs: np.ndarray,
    imu_b: Bundle,
    epoch_idx: np.ndarray,
    ev: Bundle,
    state: Bundle,
    hist: Bundle,
    book: Bundle,
) -> int:
    """All events at the current epoch, in turn: gate, reset, Joseph update, feedback."""
    t, gyro = imu_b[0], imu_b[1]
    ee, es, ev_rows, kinds, pars, gates, resets = ev
    nav, ba, bg, P = state
    _, p_prior, p_post, hist_nav, dx_hist, hba, hbg, first = hist
    rej, counts, inn_f, inn_i = book
    e = st[_S_EPOCH]
    i = epoch_idx[e]
    n_ev = ee.size
    dx_total = np.zeros(N_STATES)
    updated = False
    while st[_S_EVENT] < n_ev and ee[st[_S_EVENT]] == e:
        p = st[_S_EVENT]
        s = es[p]
        row = ev_rows[p]
        st[_S_EVENT] = p + 1
        c_nb = quat_mat(nav[6:10])
        i0 = epoch_idx[e - 1] if e > 0 else i
        span = t[i] - t[i0]
        acc = (nav[3:6] - hist_nav[e - 1, 3:6]) / span if e > 0 and span > 0 else np.zeros(3)
        nu, H, R = measure(kinds[s], row, pars[s], t[i], nav, c_nb, gyro[i] - bg, acc)
        m = nu.size
        if m == 0:
            continue
        S = H @ P @ H.T + R
        st[_S_AT_EPOCH] = e
        st[_S_AT_SRC] = s
        Sinv = np.linalg.inv(S)  # LinAlgError when singular: the caller names the time
        nis = nu @ Sinv @ nu
        accept = nis <= gates[s]
        # a fix whose step from the previous one disagrees with the receiver's velocities
        jumped = resets[s] and row[ROW_CONSISTENT] < 0.0
        if jumped:
            accept = False
        reset = False
        if not accept and resets[s] and not jumped:
            n = st[_S_REJ]
            if n == rej.shape[0]:
                copy2(rej[:-1], rej[1:])  # row r from row r + 1, read before it is written
                n -= 1
            half = rej.shape[1] // 2
            for c in range(m):
                rej[n, c] = nu[c]
                rej[n, half + c] = np.sqrt(R[c, c])
            st[_S_REJ] = n + 1
            if row[ROW_CONSISTENT] == 0.0:
                st[_S_CHAIN] = 0
            since = t[i] - fs[0]
            if (since > RECOVER_AFTER_S and st[_S_CHAIN] == 1) or (
                since > RESET_AFTER_S and _fixes_agree(rej, st[_S_REJ])
            ):
                _reset(P, nu, R, since)
                # The inflation is process noise of the interval ending here: the prior must
                # say so, or the RTS pass (which divides by the prior) is no longer valid.
                pack_sym(p_prior[e], P)
                if e == 0:
                    pack_sym(p_post[0], P)
                    copy2(first[0], P)
                    copy2(first[1], P)
                S = H @ P @ H.T + R
                Sinv = np.linalg.inv(S)
                accept = True
                reset = True
        sd = np.sqrt(np.diag(S))
        for c in range(m):
            k = st[_S_INNOV]
            inn_f[k, 0] = row[0]
            inn_f[k, 1] = nu[c]
            inn_f[k, 2] = sd[c]
            inn_f[k, 3] = nu[c] / sd[c]
            inn_i[k, 0] = s
            inn_i[k, 1] = c
            inn_i[k, 2] = 1 if accept else 0
            st[_S_INNOV] = k + 1
        if not accept:
            counts[s, 1] += 1
            continue
        counts[s, 0] += 1
        if reset:
            counts[s, 2] += 1
        if resets[s]:
            fs[0] = t[i]
            st[_S_REJ] = 0
            st[_S_CHAIN] = 1
        K = P @ H.T @ Sinv
        dx = K @ nu
        IKH = np.eye(N_STATES) - K @ H
        Pn = IKH @ P @ IKH.T + K @ R @ K.T
        for r in range(N_STATES):
            for c in range(N_STATES):
                P[r, c] = 0.5 * (Pn[r, c] + Pn[c, r])  # 0.5 * (Pn + Pn.T)
        apply_correction(nav, ba, bg, dx)
        for k in range(N_STATES):
            dx_total[k] = dx_total[k] + dx[k]
        updated = True
    if not updated:
        return _GO_ON
    if not (np.isfinite(P).all() and np.isfinite(nav).all()):
        return _NONFINITE_UPD
    for k in range(N_STATES):
        if P[k, k] <= 0:
            return _NOT_PD
    pack_sym(p_post[e], P)
    if e == 0:
        copy2(first[1], P)
    copy1(hist_nav[e], nav)
    copy1(dx_hist[e], dx_total)
    copy1(hba[e], ba)
    copy1(hbg[e], bg)
    return _GO_ON


@njit(cache=True, nogil=True)  # candidates of the IMU noise search run in threads
def _forward_kernel(
    st: np.ndarray,
    fs: np.ndarray,
    e_stop: int,
    imu_b: Bundle,
    epoch_idx: np.ndarray,
    ev: Bundle,
    state: Bundle,
    model: Bundle,
    hist: Bundle,
    outs: Bundle,
    book: Bundle,
) -> int:
    """The forward filter from the state in ``st`` (epoch, next event, next output row, ...)
    until the epoch e_stop is reached or passed; returns a status code."""
    t, gyro, accel, average = imu_b
    ee = ev[0]
    nav, ba, bg, P = state
    qdiag, tau_a, tau_g, q_sat, hold, c_hold = model
    hist_phi, p_prior, p_post, hist_nav, _, hba, hbg, _ = hist
    out_t, out_nav, out_epoch, out_alpha = outs
    n_ep = epoch_idx.size
    n_ev = ee.size
    while True:
        e_cur = st[_S_EPOCH]
        p = st[_S_EVENT]
        e_next = ee[p] if p < n_ev else n_ep - 1
        if e_next > e_cur:
            st[_S_OUT] = propagate_epochs(
                t,
                gyro,
                accel,
                average,
                epoch_idx,
                e_cur,
                e_next,
                nav,
                ba,
                bg,
                P,
                qdiag,
                tau_a,
                tau_g,
                hist_phi,
                p_prior,
                p_post,
                hist_nav,
                out_t,
                st[_S_OUT],
                out_nav,
                out_epoch,
                out_alpha,
                q_sat,
                hold,
                c_hold,
            )
            for e in range(e_cur + 1, e_next + 1):
                copy1(hba[e], ba)
                copy1(hbg[e], bg)
            st[_S_AT_EPOCH] = e_next
            if not (np.isfinite(P).all() and np.isfinite(nav).all()):
                return _NONFINITE_PROP
            st[_S_EPOCH] = e_next
        if p >= n_ev:
            return _DONE
        code = _update_epoch(st, fs, imu_b, epoch_idx, ev, state, hist, book)
        if code != _GO_ON:
            return code
        if st[_S_EPOCH] >= e_stop:
            return _GO_ON


def _event_table(
    sources: list[Any], ep_t: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Events per epoch, ordered (epoch, source, event): epoch, source index, the event's
    row of its source's spec; and the per-source spec arrays for the kernel."""
    n_ep = ep_t.size
    ev_epoch, ev_src, ev_rows = [], [], []
    d_max = max([s.rows().shape[1] for s in sources] + [1])
    for si, s in enumerate(sources):
        mt = s.times
        ok = np.flatnonzero((mt >= ep_t[0]) & (mt <= ep_t[-1]))
        if ok.size == 0:
            continue
        k = np.clip(np.searchsorted(ep_t, mt[ok]), 1, n_ep - 1)
        k = np.where(np.abs(ep_t[k - 1] - mt[ok]) <= np.abs(ep_t[k] - mt[ok]), k - 1, k)
        rows = np.zeros((ok.size, d_max))
        r = np.asarray(s.rows(), float)[ok]
        rows[:, : r.shape[1]] = r
        ev_epoch.append(k)
        ev_src.append(np.full(ok.size, si))
        ev_rows.append(rows)
    if ev_epoch:
        ee = np.concatenate(ev_epoch)
        es = np.concatenate(ev_src)
        # stable within a source: events keep their order (as lexsort on the event index)
        order = np.lexsort((np.concatenate([np.arange(x.size) for x in ev_epoch]), es, ee))
        ee, es = ee[order].astype(np.int64), es[order].astype(np.int64)
        rows = np.ascontiguousarray(np.concatenate(ev_rows)[order])
    else:
        ee = es = np.zeros(0, dtype=np.int64)
        rows = np.zeros((0, d_max))
    p_max = max([np.asarray(s.params()).size for s in sources] + [1])
    pars = np.zeros((len(sources), p_max))
    for si, s in enumerate(sources):
        pr = np.asarray(s.params(), float)
        pars[si, : pr.size] = pr
    kinds = np.array([s.kind for s in sources], dtype=np.int64)
    gates = np.array([s.gate for s in sources], dtype=float)
    resets = np.array([s.name == "gnss_pos" for s in sources], dtype=np.bool_)
    return ee, es, rows, kinds, pars, gates, resets


def hold_epochs(hold: np.ndarray | None, epoch_idx: np.ndarray) -> np.ndarray:
    """(E,) bool: the interval e -> e+1 lies at rest (both its ends held samples)."""
    out = np.zeros(epoch_idx.size, dtype=np.bool_)
    if hold is not None and epoch_idx.size > 1:
        h = np.asarray(hold, bool)[epoch_idx]
        out[:-1] = h[:-1] & h[1:]
    return out


def _raise(code: int, st: np.ndarray, ep_t: np.ndarray, source_path: str) -> None:
    tm = float(ep_t[st[_S_AT_EPOCH]])
    if code == _NONFINITE_PROP:
        raise EstimationError(
            f"the navigation solution became non-finite before t={tm:.3f} s", source_path
        )
    if code == _NONFINITE_UPD:
        raise EstimationError(f"non-finite state after the update at t={tm:.3f} s", source_path)
    raise EstimationError(
        f"covariance not positive definite after the update at t={tm:.3f} s", source_path
    )


@dataclass(frozen=True)
class InnovationColumns:
    """Innovation rows (:data:`INNOVATION_COLUMNS`) by column, for statistics over them:
    time (n,) s, source and component (n,) str, normalised (n,), accepted (n,) bool."""

    time: np.ndarray
    source: np.ndarray
    component: np.ndarray
    normalised: np.ndarray
    accepted: np.ndarray

    @staticmethod
    def of(rows: Sequence[tuple[Any, ...]]) -> InnovationColumns:
        """The columns of ``rows``: an :class:`InnovationTable`'s arrays, or a list's."""
        if isinstance(rows, InnovationTable):
            return rows.columns()
        if not len(rows):
            return InnovationColumns(*(np.zeros(0, d) for d in (float, str, str, float, bool)))
        t, src, comp, _nu, _sd, nz, acc = zip(*rows, strict=True)
        return InnovationColumns(
            np.asarray(t, float),
            np.asarray(src, str),
            np.asarray(comp, str),
            np.asarray(nz, float),
            np.asarray(acc, bool),
        )

    def of_component(self, component: str, source: str | None = None) -> np.ndarray:
        """(n,) bool: the rows of ``component`` (of ``source`` where given)."""
        sel: np.ndarray = self.component == component
        return sel & (self.source == source) if source is not None else sel


class InnovationTable(Sequence[tuple[Any, ...]]):
    """The filter's innovations, rows of :data:`INNOVATION_COLUMNS`, kept as the kernel wrote
    them (per row 4 floats and 3 integers: 56 bytes, where a Python tuple of them costs about
    200): each row is made a tuple only when asked for, in blocks when iterated. Compares
    equal to any sequence of the same rows."""

    BLOCK = 65536  # rows made at a time when iterated

    def __init__(self, sources: list[Any], inn_f: np.ndarray, inn_i: np.ndarray) -> None:
        self._names = [s.name for s in sources]
        self._comps = [list(s.components) for s in sources]
        self._f, self._i = inn_f, inn_i

    @staticmethod
    def concat(tables: Sequence[InnovationTable]) -> InnovationTable:
        """The rows of ``tables`` in turn (each with its own sources); one table is itself (a
        table is not changed in place: no copy of 4 h's 450,000 rows)."""
        if len(tables) == 1:
            return tables[0]
        out = InnovationTable([], np.zeros((0, 4)), np.zeros((0, 3), np.int64))
        parts_i = []
        for tb in tables:
            i = tb._i.copy()
            i[:, 0] += len(out._names)
            parts_i.append(i)
            out._names += tb._names
            out._comps += tb._comps
        if tables:
            out._f = np.concatenate([tb._f for tb in tables])
            out._i = np.concatenate(parts_i)
        return out

    def sd_and_normalised(self, sources: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        """(sd, normalised) of the rows of the named sources (every row, accepted or not)."""
        idx = [k for k, n in enumerate(self._names) if n in sources]
        sel = np.isin(self._i[:, 0], idx)
        return self._f[sel, 2].copy(), self._f[sel, 3].copy()

    def times(self) -> np.ndarray:
        """(n,) the rows' times."""
        return self._f[:, 0].copy()

    def with_times(self, t: np.ndarray) -> InnovationTable:
        """These rows at the times ``t`` (n,)."""
        f = self._f.copy()
        f[:, 0] = t
        out = InnovationTable([], f, self._i)
        out._names, out._comps = self._names, self._comps
        return out

    def __len__(self) -> int:
        return int(self._f.shape[0])

    def _rows(self, a: int, b: int) -> list[tuple[Any, ...]]:
        f, i = self._f[a:b], self._i[a:b]
        src, comp = i[:, 0].tolist(), i[:, 1].tolist()
        names = [self._names[s] for s in src]
        comps = [self._comps[s][c] for s, c in zip(src, comp, strict=True)]
        cols = (f[:, 0].tolist(), names, comps, f[:, 1].tolist(), f[:, 2].tolist())
        return list(zip(*cols, f[:, 3].tolist(), (i[:, 2] != 0).tolist(), strict=True))

    @overload
    def __getitem__(self, k: int) -> tuple[Any, ...]: ...
    @overload
    def __getitem__(self, k: slice) -> list[tuple[Any, ...]]: ...
    def __getitem__(self, k: int | slice) -> tuple[Any, ...] | list[tuple[Any, ...]]:
        if isinstance(k, slice):
            return [self._rows(j, j + 1)[0] for j in range(*k.indices(len(self)))]
        j = k + len(self) if k < 0 else k
        if not 0 <= j < len(self):
            raise IndexError("innovation row out of range")
        return self._rows(j, j + 1)[0]

    def __iter__(self) -> Iterator[tuple[Any, ...]]:
        for a in range(0, len(self), self.BLOCK):
            yield from self._rows(a, a + self.BLOCK)

    def columns(self) -> InnovationColumns:
        """The columns that the statistics read, as arrays (no row made a tuple)."""
        offset = np.cumsum([0] + [len(c) for c in self._comps])
        names = np.array(self._names or [""])
        comps = np.array([c for cs in self._comps for c in cs] or [""])
        src, comp = self._i[:, 0], self._i[:, 1]
        return InnovationColumns(
            self._f[:, 0], names[src], comps[offset[src] + comp], self._f[:, 3], self._i[:, 2] != 0
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Sequence):
            return NotImplemented
        return len(self) == len(other) and all(a == b for a, b in zip(self, other, strict=True))

    __hash__ = None  # type: ignore[assignment]


def _history(n_ep: int, state: Bundle) -> Bundle:
    """The per-epoch history arrays (the kernels' ``hist``), epoch 0 set from ``state``."""
    nav, ba, bg, P = state
    hist_phi = np.zeros((n_ep, PHI_ROWS.size))
    hist_phi[-1] = np.eye(N_STATES)[PHI_ROWS, PHI_COLS]
    p_prior = np.empty((n_ep, N_PACKED))
    p_post = np.empty((n_ep, N_PACKED))
    hist_nav = np.empty((n_ep, 10))
    hba = np.empty((n_ep, 3))
    hbg = np.empty((n_ep, 3))
    pack_sym(p_prior[0], P)
    pack_sym(p_post[0], P)
    hist_nav[0], hba[0], hbg[0] = nav, ba, bg
    first = np.stack([P, P])
    return hist_phi, p_prior, p_post, hist_nav, np.zeros((n_ep, N_STATES)), hba, hbg, first


def _outputs(out_t: np.ndarray, nav: np.ndarray, t_start: float, st: np.ndarray) -> Bundle:
    """The output rows' arrays (the kernels' ``outs``); rows at the start (they belong to
    epoch 0) get the initial nominal, and st's next output row is the first after them."""
    n_out = out_t.size
    out_t = np.ascontiguousarray(out_t, dtype=float)
    out_nav = np.full((n_out, 10), np.nan)
    while st[_S_OUT] < n_out and out_t[st[_S_OUT]] <= t_start:
        out_nav[st[_S_OUT]] = nav
        st[_S_OUT] += 1
    return out_t, out_nav, np.zeros(n_out, dtype=np.int64), np.zeros(n_out)


def _book(sources: list[Any], es: np.ndarray) -> Bundle:
    """The kernels' ``book``: room for the rejected fixes, the counts and the innovations."""
    m_max = max([len(s.components) for s in sources] + [1])
    dims = np.array([len(s.components) for s in sources] + [0], dtype=np.int64)
    n_inn = int(dims[es].sum()) if es.size else 0
    return (
        np.zeros((RESET_CONSISTENT_FIXES, 2 * m_max)),
        np.zeros((len(sources), 3), dtype=np.int64),
        np.empty((n_inn, 4)),
        np.empty((n_inn, 3), dtype=np.int64),
    )


def _run_chunks(
    st: np.ndarray,
    fs: np.ndarray,
    args: Bundle,
    ep_t: np.ndarray,
    sources: list[Any],
    source_path: str,
    progress: Callable[[float], object] | None,
) -> None:
    """:func:`_forward_kernel` to the end, in chunks of about 2 % of the epochs where
    ``progress`` is called between them; its failures raised as EstimationError."""
    n_ep = ep_t.size
    chunk = max(1, n_ep // 50) if progress is not None else n_ep
    code = _GO_ON
    while code == _GO_ON:
        try:
            code = _forward_kernel(st, fs, int(st[_S_EPOCH]) + chunk, *args)
        except np.linalg.LinAlgError:
            raise EstimationError(
                f"singular innovation covariance at t={ep_t[st[_S_AT_EPOCH]]:.3f} s "
                f"({sources[int(st[_S_AT_SRC])].name})",
                source_path,
            ) from None
        if code not in (_GO_ON, _DONE):
            _raise(code, st, ep_t, source_path)
        if progress is not None:
            progress(float(st[_S_EPOCH]) / max(n_ep - 1, 1) if code == _GO_ON else 1.0)


def run_forward(
    imu: ImuArrays,
    i_start: int,
    i_end: int,
    nav0: np.ndarray,
    p0: np.ndarray,
    ba0: np.ndarray,
    bg0: np.ndarray,
    imu_model: ImuModel,
    sources: list[Any],
    out_t: np.ndarray,
    filter_dt: float = 0.2,
    source_path: str = "",
    progress: Callable[[float], object] | None = None,
    hold: np.ndarray | None = None,
) -> FilterHistory:
    """Run the forward filter from sample i_start to i_end.

    sources : measurement plug-ins (see :mod:`sinsnav.nav.measurements`).
    out_t : (K,) increasing output times within [t[i_start], t[i_end]].
    progress : optional callable(fraction) for a progress bar.
    hold : optional (N,) bool per IMU sample, at rest on the ground: F is linearised at a
    fixed attitude over the filter intervals whose both ends are at rest (see
    :func:`~sinsnav.nav.strapdown.propagate_epochs`).

    Python sets up and collects; the epoch loop is :func:`_forward_kernel` (compiled), run in
    chunks of about 2 % of the epochs so that ``progress`` is called between them.
    """
    t = imu.t
    epoch_idx = build_epochs(t, i_start, i_end, filter_dt, [s.times for s in sources])
    ep_t = t[epoch_idx]
    ev = _event_table(sources, ep_t)
    state = (
        nav0.astype(float).copy(),
        ba0.astype(float).copy(),
        bg0.astype(float).copy(),
        np.ascontiguousarray(p0, dtype=float).copy(),
    )
    hist = _history(epoch_idx.size, state)
    st = np.zeros(8, dtype=np.int64)
    st[_S_CHAIN] = 1  # the alignment anchored the start on the fixes
    outs = _outputs(out_t, state[0], t[i_start], st)
    fs = np.array([ep_t[0]])  # time of the last accepted GNSS position
    book = _book(sources, ev[1])
    tau_a, tau_g = float(imu_model.accel_bias_tau_eff_s), float(imu_model.gyro_bias_tau_eff_s)
    q_sat = saturation_noise(imu, epoch_idx)
    model = (noise_psd(imu_model), tau_a, tau_g, q_sat, hold_epochs(hold, epoch_idx), np.eye(3))
    imu_b = (t, imu.gyro, imu.accel, bool(imu.average))
    args = (imu_b, epoch_idx, ev, state, model, hist, outs, book)
    _run_chunks(st, fs, args, ep_t, sources, source_path, progress)
    counts_a, inn_f, inn_i = book[1], book[2][: st[_S_INNOV]], book[3][: st[_S_INNOV]]
    counts = {s.name: {"used": 0, "rejected": 0, "resets": 0} for s in sources}
    for si, s in enumerate(sources):
        for k, key in enumerate(("used", "rejected", "resets")):
            counts[s.name][key] += int(counts_a[si, k])
    phi, p_prior, p_post, hist_nav, dx_hist, hba, hbg, first = hist
    return FilterHistory(
        ep_t,
        epoch_idx,
        hist_nav,
        hba,
        hbg,
        PackedCov(p_prior, first[0]),
        PackedCov(p_post, first[1]),
        phi,
        dx_hist,
        outs[0],
        outs[1],
        outs[2],
        outs[3],
        InnovationTable(sources, inn_f, inn_i),
        counts,
    )
