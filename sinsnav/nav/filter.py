"""Forward error-state Kalman filter with closed-loop correction, and its history.

The strapdown runs at the full IMU rate (numba kernel); the covariance is propagated per
filter epoch (a regular grid, ``filter_dt``, plus the IMU sample nearest each measurement),
with the transition matrix of the epoch's interval. At an epoch with measurements each source
is processed in turn: chi-square gate on the normalised innovation, Joseph-form update, and
the estimate is fed back into the nominal state and the IMU compensation (then reset to zero).

The history kept per epoch (posterior nominal, prior and posterior covariances, transition,
applied correction) is what :func:`sinsnav.nav.smoother.rts_backward` needs; it is stored per
epoch, not per IMU sample, so an hour at 400 Hz fits in memory.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..geo import earth
from ..errors import EstimationError
from .error_model import noise_psd
from .measurements import EpochContext
from .states import ATT, BA, BG, N_STATES, POS, VEL
from .strapdown import propagate_epochs, quat_mat, quat_mult, rotvec_quat

# After this long without an accepted GNSS position, a rejected fix is taken as evidence that
# the inertial solution, not the receiver, has drifted: the position and velocity covariance is
# inflated to the innovation and the fix accepted (a "reset", counted and reported).
RESET_AFTER_S = 10.0


RESET_CONSISTENT_FIXES = 5
RESET_MAX_SD_M = 5.0


def _fixes_agree(rejected: list[tuple[np.ndarray, np.ndarray]]) -> bool:
    """True when the last rejected fixes disagree with the inertial solution *consistently*:
    their innovations change from fix to fix by no more than the receiver noise allows. A
    drifting inertial solution gives a smooth innovation trend; a glitching receiver gives
    jumps, and then no reset is made."""
    if len(rejected) < RESET_CONSISTENT_FIXES:
        return False
    nus = np.array([r[0] for r in rejected])
    sds = np.array([r[1] for r in rejected])
    step = np.abs(np.diff(nus, axis=0))
    # the noise allowance is capped: a glitching receiver also reports tens of metres, and its
    # fixes must not pass for consistent just because their claimed sigma is large
    sd = np.minimum(np.maximum(sds[1:], sds[:-1]), RESET_MAX_SD_M)
    return bool(np.all(step <= 3.0 * np.sqrt(2.0) * sd))


@dataclass
class ImuArrays:
    t: np.ndarray  # (N,) s
    gyro: np.ndarray  # (N, 3) rad/s
    accel: np.ndarray  # (N, 3) m/s^2
    average: bool  # True for interval averages, False for instantaneous samples


@dataclass
class FilterHistory:
    epoch_t: np.ndarray  # (E,)
    epoch_idx: np.ndarray  # (E,) IMU sample index
    nav: np.ndarray  # (E, 10) posterior nominal
    ba: np.ndarray  # (E, 3) accelerometer bias compensation in force after epoch e
    bg: np.ndarray  # (E, 3)
    p_prior: np.ndarray  # (E, 15, 15)
    p_post: np.ndarray  # (E, 15, 15)
    phi: np.ndarray  # (E, 15, 15), k -> k+1
    dx: np.ndarray  # (E, 15) correction applied at e
    out_t: np.ndarray  # (K,) output times
    out_nav: np.ndarray  # (K, 10) forward nominal at the output times
    out_epoch: np.ndarray  # (K,) epoch whose interval holds the output time
    out_alpha: np.ndarray  # (K,) fraction of that interval
    innovations: list = field(default_factory=list)  # rows, see INNOVATION_COLUMNS
    counts: dict = field(default_factory=dict)  # per source: used, rejected, resets


INNOVATION_COLUMNS = ("time_s", "source", "component", "innovation", "sd", "normalised",
                      "accepted")


def build_epochs(t: np.ndarray, i_start: int, i_end: int, filter_dt: float,
                 meas_times: list[np.ndarray]) -> np.ndarray:
    """Epoch sample indices: the sample nearest each measurement, plus a regular grid of
    step ``filter_dt`` where measurements are sparser than that (grid points closer than
    half a step to a measurement epoch are dropped: they would only cost time)."""
    n = i_end - i_start + 1
    med = float(np.median(np.diff(t[i_start:i_end + 1]))) if n > 1 else 1.0
    step = max(1, int(round(filter_dt / med)))
    grid = np.arange(i_start, i_end + 1, step)
    seg = t[i_start:i_end + 1]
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


def apply_correction(nav: np.ndarray, ba: np.ndarray, bg: np.ndarray, dx: np.ndarray) -> None:
    """Feed an error estimate back: nominal := nominal - error (in place)."""
    lat, h = nav[0], nav[2]
    rm, rn = earth.radii(lat)
    nav[0] = lat - dx[0] / (rm + h)
    nav[1] = nav[1] - dx[1] / ((rn + h) * np.cos(lat))
    nav[2] = h + dx[2]
    nav[3:6] -= dx[VEL]
    q = quat_mult(rotvec_quat(-dx[ATT]), nav[6:10])
    nav[6:10] = q / np.sqrt(np.sum(q * q))
    ba += dx[BA]
    bg += dx[BG]


def run_forward(imu: ImuArrays, i_start: int, i_end: int, nav0: np.ndarray, p0: np.ndarray,
                ba0: np.ndarray, bg0: np.ndarray, imu_model, sources: list,
                out_t: np.ndarray, filter_dt: float = 0.2, source_path: str = "",
                progress=None) -> FilterHistory:
    """Run the forward filter from sample i_start to i_end.

    sources : measurement plug-ins (see :mod:`sinsnav.nav.measurements`).
    out_t : (K,) increasing output times within [t[i_start], t[i_end]].
    progress : optional callable(fraction) for a progress bar.
    """
    t = imu.t
    epoch_idx = build_epochs(t, i_start, i_end, filter_dt, [s.times for s in sources])
    n_ep = epoch_idx.size
    ep_t = t[epoch_idx]
    # events per epoch: (epoch, source index, event index)
    ev_epoch, ev_src, ev_j = [], [], []
    for si, s in enumerate(sources):
        mt = s.times
        ok = np.flatnonzero((mt >= ep_t[0]) & (mt <= ep_t[-1]))
        if ok.size == 0:
            continue
        k = np.clip(np.searchsorted(ep_t, mt[ok]), 1, n_ep - 1)
        k = np.where(np.abs(ep_t[k - 1] - mt[ok]) <= np.abs(ep_t[k] - mt[ok]), k - 1, k)
        ev_epoch.append(k)
        ev_src.append(np.full(ok.size, si))
        ev_j.append(ok)
    if ev_epoch:
        ee = np.concatenate(ev_epoch)
        es = np.concatenate(ev_src)
        ej = np.concatenate(ev_j)
        order = np.lexsort((ej, es, ee))
        ee, es, ej = ee[order], es[order], ej[order]
    else:
        ee = es = ej = np.zeros(0, dtype=np.int64)

    hist_phi = np.zeros((n_ep, N_STATES, N_STATES))
    hist_phi[-1] = np.eye(N_STATES)
    p_prior = np.empty((n_ep, N_STATES, N_STATES))
    p_post = np.empty((n_ep, N_STATES, N_STATES))
    hist_nav = np.empty((n_ep, 10))
    dx_hist = np.zeros((n_ep, N_STATES))
    upd_epochs: list[int] = []
    upd_ba: list[np.ndarray] = []
    upd_bg: list[np.ndarray] = []

    nav = nav0.astype(float).copy()
    ba = ba0.astype(float).copy()
    bg = bg0.astype(float).copy()
    P = p0.astype(float).copy()
    p_prior[0] = P
    p_post[0] = P
    hist_nav[0] = nav
    qdiag = noise_psd(imu_model)
    tau_a, tau_g = imu_model.accel_bias_tau_eff_s, imu_model.gyro_bias_tau_eff_s
    n_out = out_t.size
    out_nav = np.full((n_out, 10), np.nan)
    out_epoch = np.zeros(n_out, dtype=np.int64)
    out_alpha = np.zeros(n_out)
    out_k = 0
    # an output time exactly at the start belongs to epoch 0
    while out_k < n_out and out_t[out_k] <= t[i_start]:
        out_nav[out_k] = nav
        out_k += 1

    innov: list[tuple] = []
    counts = {s.name: {"used": 0, "rejected": 0, "resets": 0} for s in sources}
    last_pos_accept = ep_t[0]
    rejected_pos: list[tuple[np.ndarray, np.ndarray]] = []
    e_cur = 0
    n_ev = ee.size
    p = 0
    gyro, accel = imu.gyro, imu.accel
    next_report = 0.0
    while True:
        e_next = int(ee[p]) if p < n_ev else n_ep - 1
        if e_next > e_cur:
            out_k = propagate_epochs(t, gyro, accel, imu.average, epoch_idx, e_cur, e_next, nav,
                                     ba, bg, P, qdiag, tau_a, tau_g, hist_phi, p_prior, p_post,
                                     hist_nav, out_t, out_k, out_nav, out_epoch, out_alpha)
            if not np.isfinite(P).all() or not np.isfinite(nav).all():
                raise EstimationError(
                    f"the navigation solution became non-finite before t={ep_t[e_next]:.3f} s",
                    source_path)
            e_cur = e_next
        if p >= n_ev:
            break
        # all events at this epoch
        e = e_cur
        i = int(epoch_idx[e])
        dx_total = np.zeros(N_STATES)
        updated = False
        while p < n_ev and ee[p] == e:
            src = sources[int(es[p])]
            j = int(ej[p])
            p += 1
            c_nb = quat_mat(nav[6:10])
            i0 = int(epoch_idx[e - 1]) if e > 0 else i
            span = t[i] - t[i0]
            acc = (nav[3:6] - hist_nav[e - 1, 3:6]) / span if e > 0 and span > 0 else np.zeros(3)
            ctx = EpochContext(t=float(t[i]), nav=nav, mat_nb=c_nb, omega_b=gyro[i] - bg,
                               accel_n=acc)
            res = src.evaluate(j, ctx)
            if res is None:
                continue
            nu, H, R = res
            S = H @ P @ H.T + R
            try:
                Sinv = np.linalg.inv(S)
            except np.linalg.LinAlgError:
                raise EstimationError(f"singular innovation covariance at t={t[i]:.3f} s "
                                      f"({src.name})", source_path) from None
            nis = float(nu @ Sinv @ nu)
            accept = nis <= src.gate
            reset = False
            if not accept and src.name == "gnss_pos":
                rejected_pos.append((nu.copy(), np.sqrt(np.diag(R))))
                del rejected_pos[:-RESET_CONSISTENT_FIXES]
            if (not accept and src.name == "gnss_pos" and t[i] - last_pos_accept > RESET_AFTER_S
                    and _fixes_agree(rejected_pos)):
                # re-anchor: inflate position/velocity uncertainty to what the fix says
                infl = np.maximum(nu**2 - np.diag(R), 0.0) * 4.0
                P[POS, POS] += np.diag(infl)
                P[VEL, VEL] += np.eye(3) * max(float(np.sum(infl)) / RESET_AFTER_S**2, 1.0)
                # The inflation is process noise of the interval ending here: the prior must
                # say so, or the RTS pass (which divides by the prior) is no longer valid.
                p_prior[e] = P
                if e == 0:
                    p_post[0] = P
                S = H @ P @ H.T + R
                Sinv = np.linalg.inv(S)
                accept = True
                reset = True
            sd = np.sqrt(np.diag(S))
            tm = float(src.times[j])
            for c in range(nu.size):
                innov.append((tm, src.name, src.components[c], float(nu[c]), float(sd[c]),
                              float(nu[c] / sd[c]), bool(accept)))
            if not accept:
                counts[src.name]["rejected"] += 1
                continue
            counts[src.name]["used"] += 1
            if reset:
                counts[src.name]["resets"] += 1
            if src.name == "gnss_pos":
                last_pos_accept = t[i]
                rejected_pos.clear()
            K = P @ H.T @ Sinv
            dx = K @ nu
            IKH = np.eye(N_STATES) - K @ H
            P = IKH @ P @ IKH.T + K @ R @ K.T
            P = 0.5 * (P + P.T)
            apply_correction(nav, ba, bg, dx)
            dx_total += dx
            updated = True
        if updated:
            if not np.isfinite(P).all() or not np.isfinite(nav).all():
                raise EstimationError(f"non-finite state after the update at t={t[i]:.3f} s",
                                      source_path)
            d = np.diag(P)
            if (d <= 0).any():
                raise EstimationError(
                    f"covariance not positive definite after the update at t={t[i]:.3f} s",
                    source_path)
            p_post[e] = P
            hist_nav[e] = nav
            dx_hist[e] = dx_total
            upd_epochs.append(e)
            upd_ba.append(ba.copy())
            upd_bg.append(bg.copy())
        if progress is not None:
            frac = e / max(n_ep - 1, 1)
            if frac >= next_report:
                progress(frac)
                next_report = frac + 0.02
    # biases in force after each epoch: forward-fill from the update epochs
    hba = np.tile(ba0, (n_ep, 1)).astype(float)
    hbg = np.tile(bg0, (n_ep, 1)).astype(float)
    if upd_epochs:
        ue = np.asarray(upd_epochs)
        pos = np.searchsorted(ue, np.arange(n_ep), side="right") - 1
        have = pos >= 0
        hba[have] = np.asarray(upd_ba)[pos[have]]
        hbg[have] = np.asarray(upd_bg)[pos[have]]
    if progress is not None:
        progress(1.0)
    return FilterHistory(ep_t, epoch_idx, hist_nav, hba, hbg, p_prior, p_post, hist_phi,
                         dx_hist, out_t, out_nav, out_epoch, out_alpha, innov, counts)
