"""The GNSS noise learned from a pass's innovations: one scale per component of the
receiver's position (N, E, D) and velocity (N, E, D) sds, for the next pass.

Receivers' accuracy fields are rarely right: u-blox hAcc is conservative (real logs show
normalised position innovations of 0.0-0.5), and a config's or the defaults' sds are guesses.
The estimate is the expectation-maximisation step for R of a linear-Gaussian smoother
(Shumway and Stoffer): ``E[v^2 | all data] = r^2 + H Ps H'``, r the residual of the fix
against the smoothed state, Ps the smoothed covariance, so ``s^2 = mean((r^2 + H Ps H') /
R)`` over the fixes the forward filter accepted (the gate keeps the glitches out), bounded
to :data:`SCALE_BOUNDS`. Unlike the forward innovations (``S = HPH' + R``), it does not
blame the receiver for a pessimistic IMU model: with the tactical IMU of the ``paper``
flights and the autopilot defaults, the forward innovations are small because HPH' is too
large, not R; the smoothed residuals are small because the trajectory is good.
The RMS of the first pass's normalised forward innovations is reported beside it.

Where the config file or the command line sets the receiver noise (``[gnss] pos_sd_m``,
``vel_sd_m_s``), the scale is still measured and reported but not used (source ``config``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from .aiding import Aiding
from .filter import apply_correction
from .inputs import NavInputs
from .measurements import (
    POS_SD_FLOOR_M,
    VEL_SD_FLOOR_MPS,
    GnssPosition,
    GnssVelocity,
    measure,
)
from .segments import SegmentSolution, Solved
from .strapdown import quat_mat

# Real receivers (u-blox hAcc) overstate their position noise 5-9 times (raw scales 0.12-0.22
# measured on the real logs of ../shared/logs): 0.1 lets them be learned, not hit a bound.
SCALE_BOUNDS = (0.1, 3.0)
MIN_INNOVATIONS = 20  # fewer accepted innovations of a component: not learned (scale 1)
COMPONENTS = {"gnss_pos": ("pn", "pe", "pd"), "gnss_vel": ("vn", "ve", "vd")}
CONFIG_KEY = {"gnss_pos": "gnss.pos_sd_m", "gnss_vel": "gnss.vel_sd_m_s"}
EXPLICIT = ("option", "config")  # config sources that set the receiver noise on purpose


@dataclass
class GnssNoise:
    """Per component (pn, pe, pd, vn, ve, vd): the scale used on the receiver's sds, the raw
    estimate, the RMS of the accepted normalised innovations it came from and their number,
    and where the scale used comes from (``learned``, ``config`` or ``default``)."""

    scale: dict[str, float]
    raw: dict[str, float | None]
    nis_rms: dict[str, float | None]
    n: dict[str, int]
    source: dict[str, str]

    def factors(self, name: str) -> np.ndarray:
        return np.array([self.scale[c] for c in COMPONENTS[name]])

    def compose(self, earlier: GnssNoise) -> GnssNoise:
        """This pass's scales on top of an earlier pass's (the scales multiply, bounded); the
        raw figures stay the first pass's, as measured on the receiver's own sds."""
        scale = {
            c: float(np.clip(self.scale[c] * earlier.scale[c], *SCALE_BOUNDS))
            if self.source[c] == "learned"
            else earlier.scale[c]
            for c in self.scale
        }
        return GnssNoise(scale, earlier.raw, earlier.nis_rms, earlier.n, earlier.source)

    def to_dict(self) -> dict[str, Any]:
        r = {k: (None if v is None else round(v, 4)) for k, v in self.raw.items()}
        return {
            "scale": {k: round(v, 4) for k, v in self.scale.items()},
            "raw_scale": r,
            "raw_nis_rms": {
                k: (None if v is None else round(v, 4)) for k, v in self.nis_rms.items()
            },
            "innovations": self.n,
            "source": self.source,
            "bounds": list(SCALE_BOUNDS),
        }


@njit(cache=True)
def _residuals(
    kind: int,
    rows: np.ndarray,
    par: np.ndarray,
    ek: np.ndarray,
    t_ep: np.ndarray,
    nav_post: np.ndarray,
    hba: np.ndarray,
    hbg: np.ndarray,
    xs: np.ndarray,
    ps: np.ndarray,
    gyro_ep: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per event (rows (M, D), at epochs ``ek``): the residual against the smoothed state,
    H Ps H' and R on the diagonal, (M, m) each."""
    m = 3
    res, hph, rr = (
        np.zeros((rows.shape[0], m)),
        np.zeros((rows.shape[0], m)),
        np.zeros((rows.shape[0], m)),
    )
    for j in range(rows.shape[0]):
        k = ek[j]
        nav = nav_post[k].copy()
        ba, bg = hba[k].copy(), hbg[k].copy()
        apply_correction(nav, ba, bg, xs[k])
        acc = np.zeros(3)
        if k > 0 and t_ep[k] > t_ep[k - 1]:
            prev = nav_post[k - 1].copy()
            apply_correction(prev, hba[k - 1].copy(), hbg[k - 1].copy(), xs[k - 1])
            acc = (nav[3:6] - prev[3:6]) / (t_ep[k] - t_ep[k - 1])
        nu, H, R = measure(
            kind, rows[j], par, t_ep[k], nav, quat_mat(nav[6:10]), gyro_ep[k] - bg, acc
        )
        hp = H @ ps[k] @ H.T
        for c in range(m):
            res[j, c] = nu[c]
            hph[j, c] = hp[c, c]
            rr[j, c] = R[c, c]
    return res, hph, rr


def _accepted_times(innovations: list[tuple[Any, ...]], name: str) -> np.ndarray:
    return np.array(sorted({r[0] for r in innovations if r[1] == name and r[6]}), float)


def _forward_nis(innovations: list[tuple[Any, ...]], name: str, comp: str) -> float | None:
    z = np.array([r[5] for r in innovations if r[1] == name and r[2] == comp and r[6]], float)
    z = z[np.isfinite(z)]
    return float(np.sqrt(np.mean(z**2))) if z.size >= MIN_INNOVATIONS else None


def segment_terms(sg: SegmentSolution, gyro: np.ndarray, name: str) -> np.ndarray | None:
    """(r^2 + H Ps H') / R per accepted fix and component of the source ``name`` in one
    solved segment, (M, 3); None where the segment has no such source."""
    src = next((s for s in sg.sources if s.name == name), None)
    if src is None or not src.times.size:
        return None
    h = sg.hist
    acc_t = _accepted_times(h.innovations, name)
    ok = np.isin(src.times, acc_t) & (src.times >= h.epoch_t[0]) & (src.times <= h.epoch_t[-1])
    if not ok.any():
        return None
    mt, et = src.times[ok], h.epoch_t
    k = np.clip(np.searchsorted(et, mt), 1, max(et.size - 1, 1))
    k = np.where(np.abs(et[k - 1] - mt) <= np.abs(et[k] - mt), k - 1, k).astype(np.int64)
    rows = np.ascontiguousarray(src.rows()[ok], dtype=float)
    res, hph, rr = _residuals(
        src.kind,
        rows,
        np.ascontiguousarray(src.params(), float),
        k,
        et,
        h.nav,
        h.ba,
        h.bg,
        sg.xs,
        sg.ps,
        np.ascontiguousarray(gyro[h.epoch_idx]),
    )
    terms: np.ndarray = (res**2 + hph) / rr
    return terms


def learn(solved: Solved, gyro: np.ndarray, sources: dict[str, str]) -> GnssNoise:
    """The scales from one pass (its smoothed segments, over the sds they were solved with);
    ``gyro``: the IMU's rates (N, 3); ``sources``: the config's sources by key
    (``SensorConfig.sources``)."""
    scale: dict[str, float] = {}
    raw: dict[str, float | None] = {}
    nis: dict[str, float | None] = {}
    n: dict[str, int] = {}
    src: dict[str, str] = {}
    innov = [row for sg in solved.segments for row in sg.hist.innovations]
    for name, comps in COMPONENTS.items():
        explicit = sources.get(CONFIG_KEY[name]) in EXPLICIT
        parts = [x for sg in solved.segments if (x := segment_terms(sg, gyro, name)) is not None]
        terms = np.concatenate(parts) if parts else np.zeros((0, 3))
        terms = terms[np.isfinite(terms).all(axis=1)]
        for k, c in enumerate(comps):
            n[c] = int(terms.shape[0])
            nis[c] = _forward_nis(innov, name, c)
            if n[c] < MIN_INNOVATIONS:
                scale[c], raw[c], src[c] = 1.0, None, "default"
                continue
            raw[c] = r = float(np.sqrt(np.mean(terms[:, k])))
            src[c] = "config" if explicit else "learned"
            scale[c] = 1.0 if explicit else float(np.clip(r, *SCALE_BOUNDS))
    return GnssNoise(scale, raw, nis, n, src)


def apply(inp: NavInputs, base: Aiding, noise: GnssNoise) -> NavInputs:
    """The inputs with the GNSS sds of ``base`` (the receiver's) scaled by ``noise``, no
    lower than the floors on receiver accuracies."""
    p, v = base.position, base.velocity
    fp, fv = noise.factors("gnss_pos"), noise.factors("gnss_vel")

    def sd_p(sd: np.ndarray) -> np.ndarray:  # the floors still hold (an RTK fix's 1 cm)
        out: np.ndarray = np.maximum(sd * fp, POS_SD_FLOOR_M)
        return out

    def sd_v(sd: np.ndarray) -> np.ndarray:
        out: np.ndarray = np.maximum(sd * fv, VEL_SD_FLOOR_MPS)
        return out

    pos = GnssPosition(p.times, p.lat, p.lon, p.h, sd_p(p.sd), p.lever)
    vel = GnssVelocity(v.times, v.vel, sd_v(v.sd), v.lever)
    aiding = dataclasses.replace(
        base, pos_sd=sd_p(base.pos_sd), vel_sd=sd_v(base.vel_sd), position=pos, velocity=vel
    )
    return dataclasses.replace(inp, aiding=aiding)
