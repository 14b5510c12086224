"""The GNSS noise learned from a pass's innovations (issue 12): one scale per component of the
receiver's position (N, E, D) and velocity (N, E, D) sds, for the next pass.

Receivers' accuracy fields are rarely right: u-blox hAcc is conservative (real logs show
normalised position innovations of 0.0-0.5), and a config's or the defaults' sds are guesses.
A forward innovation of component c has the predicted variance ``S = HPH' + R``, R the
receiver's variance. If the true noise is ``s^2 R``, then ``nu^2 / (S - R + s^2 R)`` is
chi-square with one degree of freedom: :func:`scale_of` solves for the ``s`` that puts the
median of that ratio at the chi-square median (0.455), over the accepted innovations (a
median, so that glitches and the time-correlated tails do not decide), and bounds it to
:data:`SCALE_BOUNDS`.

Where the config file or the command line sets the receiver noise (``[gnss] pos_sd_m``,
``vel_sd_m_s``), the scale is still measured and reported but not used (source ``config``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from .aiding import Aiding
from .inputs import NavInputs
from .measurements import GnssPosition, GnssVelocity

SCALE_BOUNDS = (0.3, 3.0)
MIN_INNOVATIONS = 20  # fewer accepted innovations of a component: not learned (scale 1)
CHI2_1_MEDIAN = 0.454936
COMPONENTS = {"gnss_pos": ("pn", "pe", "pd"), "gnss_vel": ("vn", "ve", "vd")}
CONFIG_KEY = {"gnss_pos": "gnss.pos_sd_m", "gnss_vel": "gnss.vel_sd_m_s"}
EXPLICIT = ("option", "config")  # config sources that set the receiver noise on purpose


def scale_of(nu: np.ndarray, s_pred: np.ndarray, r: np.ndarray) -> float:
    """The noise scale s (on sds) with median(nu^2 / (S - R + s^2 R)) = chi-square median.

    nu : (n,) innovations.  s_pred : (n,) their predicted variances S.  r : (n,) the
    measurement variances R in them. Unbounded here, searched over 1e-3..1e3."""
    hph = np.maximum(s_pred - r, 0.0)
    lo, hi = np.log(1e-3), np.log(1e3)

    def med(log_s: float) -> float:
        return float(np.median(nu**2 / (hph + np.exp(2 * log_s) * r)))

    for _ in range(60):  # the median falls as s grows: bisection
        mid = 0.5 * (lo + hi)
        if med(mid) > CHI2_1_MEDIAN:
            lo = mid
        else:
            hi = mid
    return float(np.exp(0.5 * (lo + hi)))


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
        scale = {c: float(np.clip(self.scale[c] * earlier.scale[c], *SCALE_BOUNDS))
                 if self.source[c] == "learned" else earlier.scale[c] for c in self.scale}
        return GnssNoise(scale, earlier.raw, earlier.nis_rms, earlier.n, earlier.source)

    def to_dict(self) -> dict[str, Any]:
        r = {k: (None if v is None else round(v, 4)) for k, v in self.raw.items()}
        return {"scale": {k: round(v, 4) for k, v in self.scale.items()}, "raw_scale": r,
                "raw_nis_rms": {k: (None if v is None else round(v, 4))
                                for k, v in self.nis_rms.items()},
                "innovations": self.n, "source": self.source, "bounds": list(SCALE_BOUNDS)}


def _rows(innovations: list[tuple], name: str, comp: str):
    sel = [r for r in innovations if r[1] == name and r[2] == comp and r[6]]
    if not sel:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    a = np.array([(r[0], r[3], r[4]) for r in sel], float)
    return a[:, 0], a[:, 1], a[:, 2]


def learn(innovations: list[tuple], aiding: Aiding, sources: dict[str, str]) -> GnssNoise:
    """The scales from one pass's innovation rows (see
    :data:`sinsnav.nav.filter.INNOVATION_COLUMNS`), over the sds ``aiding`` gave them;
    ``sources``: the config's sources by key (``SensorConfig.sources``)."""
    scale, raw, nis, n, src = {}, {}, {}, {}, {}
    for name, meas in (("gnss_pos", aiding.position), ("gnss_vel", aiding.velocity)):
        explicit = sources.get(CONFIG_KEY[name]) in EXPLICIT
        for k, c in enumerate(COMPONENTS[name]):
            t, nu, sd = _rows(innovations, name, c)
            j = np.clip(np.searchsorted(meas.times, t), 0, max(meas.times.size - 1, 0))
            ok = meas.times.size > 0 and np.isfinite(nu) & (sd > 0)
            ok = ok & (np.abs(meas.times[j] - t) < 1e-9) if meas.times.size else ok
            n[c] = int(np.count_nonzero(ok))
            if n[c] < MIN_INNOVATIONS:
                scale[c], raw[c], nis[c], src[c] = 1.0, None, None, "default"
                continue
            r = meas.sd[j[ok], k] ** 2
            raw[c] = scale_of(nu[ok], sd[ok] ** 2, r)
            nis[c] = float(np.sqrt(np.mean((nu[ok] / sd[ok]) ** 2)))
            src[c] = "config" if explicit else "learned"
            scale[c] = 1.0 if explicit else float(np.clip(raw[c], *SCALE_BOUNDS))
    return GnssNoise(scale, raw, nis, n, src)


def apply(inp: NavInputs, base: Aiding, noise: GnssNoise) -> NavInputs:
    """The inputs with the GNSS sds of ``base`` (the receiver's) scaled by ``noise``."""
    p, v = base.position, base.velocity
    fp, fv = noise.factors("gnss_pos"), noise.factors("gnss_vel")
    pos = GnssPosition(p.times, p.lat, p.lon, p.h, p.sd * fp, p.lever)
    vel = GnssVelocity(v.times, v.vel, v.sd * fv, v.lever)
    aiding = dataclasses.replace(base, pos_sd=base.pos_sd * fp, vel_sd=base.vel_sd * fv,
                                 position=pos, velocity=vel)
    return dataclasses.replace(inp, aiding=aiding)
