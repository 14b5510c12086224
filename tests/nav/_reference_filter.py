"""The forward filter's epoch loop as it was in plain Python (numpy per epoch) before it was
compiled (issue 15), kept as the reference the compiled :func:`sinsnav.nav.filter.run_forward`
must reproduce. Its measurement models are the numpy ones of that version too, so nothing of
the compiled path is shared except the set-up (epochs, events) and the strapdown/propagation
kernel, which was compiled already."""

from __future__ import annotations

import numpy as np

from sinsnav.errors import EstimationError
from sinsnav.geo import earth
from sinsnav.geo.rotations import skew
from sinsnav.nav.error_model import PHI_COLS, PHI_ROWS, noise_psd
from sinsnav.nav.filter import (
    RECOVER_AFTER_S,
    RESET_AFTER_S,
    RESET_CONSISTENT_FIXES,
    RESET_MAX_SD_M,
    FilterHistory,
    build_epochs,
    hold_epochs,
    saturation_noise,
)
from sinsnav.nav.linalg import sym_index
from sinsnav.nav.states import ATT, BA, BG, N_STATES, POS, VEL
from sinsnav.nav.strapdown import propagate_epochs, quat_mat, quat_mult, rotvec_quat


def _evaluate(src, j, t, nav, c_nb, omega_b, acc):
    """(nu, H, R) as the numpy measurement classes computed them."""
    H = np.zeros((len(src.components), N_STATES))
    if src.name == "gnss_pos":
        lat, lon, h = nav[0], nav[1], nav[2]
        rm, rn = earth.radii(lat)
        dt = t - src.times[j]
        lever_n = c_nb @ src.lever
        pred = np.array(
            [
                (lat - src.lat[j]) * (rm + h),
                (lon - src.lon[j]) * (rn + h) * np.cos(lat),
                -(h - src.h[j]),
            ]
        )
        H[:, POS] = np.eye(3)
        H[:, ATT] = -skew(lever_n)
        return pred + lever_n - nav[3:6] * dt, H, np.diag(src.sd[j] ** 2)
    if src.name == "gnss_vel":
        dt = t - src.times[j]
        lever_v = c_nb @ np.cross(omega_b, src.lever)
        H[:, VEL] = np.eye(3)
        H[:, ATT] = -skew(lever_v)
        H[:, BG] = -c_nb @ skew(src.lever)
        return nav[3:6] - acc * dt + lever_v - src.vel[j], H, np.diag(src.sd[j] ** 2)
    if src.name == "zupt":
        H[:, VEL] = np.eye(3)
        return nav[3:6].copy(), H, np.eye(3) * src.sd_mps**2
    if src.name == "zero_rate":  # heading hold at rest: the window's mean rate, vertical
        w_n = c_nb @ (omega_b + src.dgyro[j])
        H[0, BG] = c_nb[2]
        H[0, ATT] = -skew(w_n)[2]
        return (
            np.array([w_n[2] + earth.OMEGA_IE * np.sin(nav[0])]),
            H,
            np.array([[src.sd[j] ** 2]]),
        )
    if src.name in ("nhc", "odometry"):
        # the velocity in the vehicle frame, written apart from the compiled model
        c_vn = src.mat_vb @ c_nb.T
        hv = np.zeros((3, N_STATES))
        hv[:, VEL] = c_vn
        hv[:, ATT] = c_vn @ skew(nav[3:6])
        v_v = c_vn @ nav[3:6]
        if src.name == "nhc":
            return v_v[1:], hv[1:], np.eye(2) * src.sd[j] ** 2
        return np.array([v_v[0] - src.speed[j]]), hv[:1], np.array([[src.sd[j] ** 2]])
    if src.name == "mag":
        m_n = c_nb @ src.field[j]
        hh = float(m_n[:2] @ m_n[:2])
        dip = np.arctan2(m_n[2], np.sqrt(hh))
        if hh <= 0.01 * float(m_n @ m_n) or abs(dip - src.incl[j]) > src.incl_tol_rad:
            return np.zeros(0), np.zeros((0, N_STATES)), np.zeros((0, 0))  # skipped
        nu = np.angle(np.exp(1j * (np.arctan2(m_n[1], m_n[0]) - src.decl[j])))
        H[0, ATT] = [-m_n[2] * m_n[0] / hh, -m_n[2] * m_n[1] / hh, 1.0]
        return np.array([nu]), H, np.array([[src.sd_rad**2]])
    assert src.name == "baro"
    h_ins = nav[2] + nav[5] * (t - src.times[j])
    H[0, POS.start + 2] = 1.0
    return np.array([-(h_ins - src.h[j])]), H, np.array([[src.sd_m**2]])


def _fixes_agree(rejected):
    if len(rejected) < RESET_CONSISTENT_FIXES:
        return False
    nus = np.array([r[0] for r in rejected])
    sds = np.array([r[1] for r in rejected])
    step = np.abs(np.diff(nus, axis=0))
    sd = np.minimum(np.maximum(sds[1:], sds[:-1]), RESET_MAX_SD_M)
    return bool(np.all(step <= 3.0 * np.sqrt(2.0) * sd))


def _apply_correction(nav, ba, bg, dx):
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


def _event(f, src, j, e):
    """One event at epoch e: gate, reset, Joseph update; True when it updated."""
    t, nav, P, hist_nav, epoch_idx = f["t"], f["nav"], f["P"], f["hist_nav"], f["epoch_idx"]
    i = int(epoch_idx[e])
    i0 = int(epoch_idx[e - 1]) if e > 0 else i
    span = t[i] - t[i0]
    acc = (nav[3:6] - hist_nav[e - 1, 3:6]) / span if e > 0 and span > 0 else np.zeros(3)
    nu, H, R = _evaluate(src, j, float(t[i]), nav, quat_mat(nav[6:10]), f["gyro"][i] - f["bg"], acc)
    if nu.size == 0:  # the model skips the event (a magnetometer field off the model's dip)
        return False
    S = H @ P @ H.T + R
    Sinv = np.linalg.inv(S)
    accept = float(nu @ Sinv @ nu) <= src.gate
    jumped = src.name == "gnss_pos" and bool(src.jumped[j])
    accept = accept and not jumped
    reset = False
    if not accept and src.name == "gnss_pos" and not jumped:
        f["rejected"].append((nu.copy(), np.sqrt(np.diag(R))))
        del f["rejected"][:-RESET_CONSISTENT_FIXES]
        # recovery (issue 12): every fix since the last accepted one consistent with the one
        # before it, and rejected for RECOVER_AFTER_S
        f["chain"] = f["chain"] and bool(src.consistent[j])
        since = t[i] - f["last_pos"]
        if (since > RECOVER_AFTER_S and f["chain"]) or (
            since > RESET_AFTER_S and _fixes_agree(f["rejected"])
        ):
            infl = np.maximum(nu**2 - np.diag(R), 0.0) * 4.0
            P[POS, POS] += np.diag(infl)
            P[VEL, VEL] += np.eye(3) * max(float(np.sum(infl)) / max(since, 1.0) ** 2, 1.0)
            f["p_prior"][e] = P
            if e == 0:
                f["p_post"][0] = P
            S = H @ P @ H.T + R
            Sinv = np.linalg.inv(S)
            accept = reset = True
    sd = np.sqrt(np.diag(S))
    for c in range(nu.size):
        f["innov"].append(
            (
                float(src.times[j]),
                src.name,
                src.components[c],
                float(nu[c]),
                float(sd[c]),
                float(nu[c] / sd[c]),
                bool(accept),
            )
        )
    cnt = f["counts"][src.name]
    if not accept:
        cnt["rejected"] += 1
        return False
    cnt["used"] += 1
    cnt["resets"] += int(reset)
    if src.name == "gnss_pos":
        f["last_pos"] = t[i]
        f["rejected"].clear()
        f["chain"] = True
    K = P @ H.T @ Sinv
    dx = K @ nu
    IKH = np.eye(N_STATES) - K @ H
    Pn = IKH @ P @ IKH.T + K @ R @ K.T
    P[:, :] = 0.5 * (Pn + Pn.T)
    _apply_correction(nav, f["ba"], f["bg"], dx)
    f["dx"][e] += dx
    return True


def run_forward_reference(
    imu,
    i_start,
    i_end,
    nav0,
    p0,
    ba0,
    bg0,
    imu_model,
    sources,
    out_t,
    filter_dt=0.2,
    source_path="",
    progress=None,
    hold=None,
) -> FilterHistory:
    t = imu.t
    epoch_idx = build_epochs(t, i_start, i_end, filter_dt, [s.times for s in sources])
    n_ep = epoch_idx.size
    ep_t = t[epoch_idx]
    ev = []  # (epoch, source, event), sorted
    for si, s in enumerate(sources):
        ok = np.flatnonzero((s.times >= ep_t[0]) & (s.times <= ep_t[-1]))
        k = np.clip(np.searchsorted(ep_t, s.times[ok]), 1, n_ep - 1)
        k = np.where(np.abs(ep_t[k - 1] - s.times[ok]) <= np.abs(ep_t[k] - s.times[ok]), k - 1, k)
        ev += list(zip(k.tolist(), [si] * ok.size, ok.tolist(), strict=True))
    ev.sort()
    z = np.zeros((n_ep, N_STATES, N_STATES))
    f = {
        "t": t,
        "gyro": imu.gyro,
        "epoch_idx": epoch_idx,
        "nav": nav0.astype(float).copy(),
        "ba": ba0.astype(float).copy(),
        "bg": bg0.astype(float).copy(),
        "P": p0.astype(float).copy(),
        "hist_nav": np.empty((n_ep, 10)),
        "p_prior": z.copy(),
        "p_post": z.copy(),
        "dx": np.zeros((n_ep, N_STATES)),
        "innov": [],
        "rejected": [],
        "last_pos": ep_t[0],
        "chain": True,
        "counts": {s.name: {"used": 0, "rejected": 0, "resets": 0} for s in sources},
    }
    phi = np.zeros((n_ep, PHI_ROWS.size))  # the entries of each transition that can be nonzero
    phi[-1] = np.eye(N_STATES)[PHI_ROWS, PHI_COLS]
    f["p_prior"][0] = f["p_post"][0] = f["P"]
    f["hist_nav"][0] = f["nav"]
    hba, hbg = np.empty((n_ep, 3)), np.empty((n_ep, 3))
    hba[0], hbg[0] = f["ba"], f["bg"]
    out_nav = np.full((out_t.size, 10), np.nan)
    out_epoch, out_alpha = np.zeros(out_t.size, dtype=np.int64), np.zeros(out_t.size)
    out_k = 0
    while out_k < out_t.size and out_t[out_k] <= t[i_start]:
        out_nav[out_k] = f["nav"]
        out_k += 1
    qdiag = noise_psd(imu_model)
    q_sat = saturation_noise(imu, epoch_idx)
    hold_ep, c_hold = hold_epochs(hold, epoch_idx), np.eye(3)
    e_cur = 0
    # the kernel writes the propagated covariances packed (upper triangles); kept whole here
    packed = np.empty((n_ep, N_STATES * (N_STATES + 1) // 2))
    sym = sym_index(N_STATES)
    by_epoch: dict[int, list] = {}
    for ee, si, j in ev:
        by_epoch.setdefault(ee, []).append((si, j))
    for e in [*sorted(by_epoch), n_ep - 1]:
        if e > e_cur:
            out_k = propagate_epochs(
                t,
                imu.gyro,
                imu.accel,
                imu.average,
                epoch_idx,
                e_cur,
                e,
                f["nav"],
                f["ba"],
                f["bg"],
                f["P"],
                qdiag,
                imu_model.accel_bias_tau_eff_s,
                imu_model.gyro_bias_tau_eff_s,
                phi,
                packed,
                packed,
                f["hist_nav"],
                out_t,
                out_k,
                out_nav,
                out_epoch,
                out_alpha,
                q_sat,
                hold_ep,
                c_hold,
            )
            f["p_prior"][e_cur + 1 : e + 1] = packed[e_cur + 1 : e + 1][:, sym]
            f["p_post"][e_cur + 1 : e + 1] = f["p_prior"][e_cur + 1 : e + 1]
            if not np.isfinite(f["P"]).all() or not np.isfinite(f["nav"]).all():
                raise EstimationError(f"non-finite before t={ep_t[e]:.3f} s", source_path)
            hba[e_cur + 1 : e + 1], hbg[e_cur + 1 : e + 1] = f["ba"], f["bg"]
            e_cur = e
        upd = [_event(f, sources[si], j, e) for si, j in by_epoch.pop(e, [])]
        if any(upd):
            f["p_post"][e], f["hist_nav"][e] = f["P"], f["nav"]
            hba[e], hbg[e] = f["ba"], f["bg"]
    return FilterHistory(
        ep_t,
        epoch_idx,
        f["hist_nav"],
        hba,
        hbg,
        f["p_prior"],
        f["p_post"],
        phi,
        f["dx"],
        out_t,
        out_nav,
        out_epoch,
        out_alpha,
        f["innov"],
        f["counts"],
    )
