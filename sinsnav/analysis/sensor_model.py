"""The IMU's sensor model learned from the log, for what the config and the
command line do not give.

White noise: on the quietest rest stretch (:func:`sinsnav.nav.align.stationary_mask`, with
GNSS speed under :data:`REST_GNSS_SPEED_MAX` where logged, at least :data:`MIN_REST_S` long,
its first and last :data:`REST_TRIM_S` dropped; the quietest by gyro variance, since a hover
passes the rest detector too), the per-axis variance about a straight line (a slow bias drift
or warm-up is not noise) is converted to the config's densities as the filter sees the
samples: an angle random walk of ``sigma * sqrt(dt)`` rad/sqrt(s) at the logged interval
``dt`` (for averaged samples that is the sensor's density; for instantaneous samples of a
low-passed signal it is the noise the strapdown integration actually gets). The median over
the axes is used (one axis of a consumer IMU is often noisier, but one value is what the
config holds).

Bias stability: an overlapping Allan deviation of each axis (own implementation below: a
cumulative-sum form over octave averaging times, a few lines of numpy; ``allantools`` would be
a dependency for one function). Its flicker floor needs averaging times beyond the bias
correlation time, so it is used only where one rest stretch is at least
:data:`ALLAN_MIN_TAU_FACTOR` times the prior's ``*_bias_tau_s``; otherwise the raw figures are
reported and the prior kept.

Learned values are bounded: clipped to [prior / :data:`LEARN_DOWN`, prior * :data:`LEARN_UP`],
the prior being the preset in force (``--preset``, else the defaults). A rest on the ground
has no motor vibration, so the learned white noise can be far below what the flight sees: the
bound keeps the prior's margin for that.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..nav import align as al
from ..types import GnssData, ImuData, LogStream

MIN_REST_S = 5.0
REST_GNSS_SPEED_MAX = 0.3  # m/s
REST_TRIM_S = 0.5
#: learned values are clipped to [prior / LEARN_DOWN, prior * LEARN_UP]
LEARN_DOWN = 30.0
LEARN_UP = 3.0
ALLAN_MIN_TAU_FACTOR = 3.0
#: Allan deviation floor of a flicker (bias instability) process: sigma_A = 0.664 B
FLICKER_FACTOR = 0.664
#: Learned values are not used by default: measured on simulated mems and paper flights
#: (seeds 1, 2) without a config, they improve the smoothed velocity (RMS -13 to -18 %) and
#: mostly the yaw, but worsen roll or pitch in 6 of 8 cases (up to +83 %): the remaining gap to
#: the datasheet config is the bias model, which a short rest cannot give. The raw figures
#: are always in ``summary.sensor_model_learned``; set True to use them (the command line and
#: config still win).
LEARN_BY_DEFAULT = False


def rest_stretches(
    imu: ImuData, gnss: GnssData | None = None, min_s: float = MIN_REST_S
) -> list[tuple[int, int]]:
    """(first, last+1) sample indices of the rest stretches at least ``min_s`` long: the IMU
    looks at rest and, where GNSS velocity is logged, its speed is under
    :data:`REST_GNSS_SPEED_MAX` (a straight line at constant speed looks at rest to an IMU)."""
    t = imu.time_us * 1e-6
    m = al.stationary_mask(t, imu.gyro, imu.accel)
    if gnss is not None and gnss.vel_valid.sum() >= 2:
        vv = gnss.vel_valid
        spd = np.interp(t, gnss.time_us[vv] * 1e-6, np.linalg.norm(gnss.vel_ned[vv], axis=1))
        m &= spd < REST_GNSS_SPEED_MAX
    d = np.diff(np.concatenate([[0], m.astype(np.int8), [0]]))
    a, b = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    rate = imu.rate_hz
    trim = round(REST_TRIM_S * rate) if math.isfinite(rate) else 0
    out = []
    for i, j in zip(a, b, strict=True):
        i2, j2 = i + trim, j - trim
        if j2 - i2 < 3 or t[j2 - 1] - t[i2] < min_s:
            continue
        step = np.diff(imu.time_us[i2:j2])
        if np.max(step) <= 5 * np.median(step):  # no recording gap inside
            out.append((int(i2), int(j2)))
    return out


def _detrended_var(x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Per column: the variance about a least-squares line in time."""
    A = np.column_stack([np.ones_like(t), t - t.mean()])
    coef, *_ = np.linalg.lstsq(A, x, rcond=None)
    r = x - A @ coef
    return np.sum(r**2, axis=0) / max(1, x.shape[0] - 2)


def allan_deviation(x: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Overlapping Allan deviation of a rate series ``x`` (N,) sampled every ``dt`` s, at octave
    averaging times from dt to N dt / 4: (taus, adev)."""
    n = x.size
    c = np.concatenate([[0.0], np.cumsum(x * dt)])
    taus, adev = [], []
    m = 1
    while m <= n // 4:
        tau = m * dt
        d = c[2 * m :] - 2 * c[m:-m] + c[: -2 * m]
        taus.append(tau)
        adev.append(math.sqrt(np.mean(d**2) / (2 * tau**2)))
        m *= 2
    return np.array(taus), np.array(adev)


def learn_imu(
    imu: ImuData, prior: dict[str, float], gnss: GnssData | None = None
) -> dict[str, Any]:
    """What the rest stretches say about the IMU: ``values`` (config keys of ``[imu]`` ->
    learned value, clipped to the bounds around ``prior``) and ``raw`` (the figures measured,
    before bounds, and what was used). Empty ``values`` when no rest is long enough."""
    rests = rest_stretches(imu, gnss)
    raw: dict[str, Any] = {
        "rest_stretches": len(rests),
        "rest_s": round(sum((imu.time_us[j - 1] - imu.time_us[i]) * 1e-6 for i, j in rests), 2),
        "bounds": f"prior / {LEARN_DOWN:g} .. prior * {LEARN_UP:g}",
    }
    values: dict[str, float] = {}
    if not rests:
        raw["why_not"] = f"no rest stretch of {MIN_REST_S:g} s or more"
        return {"values": values, "raw": raw}
    dt = float(np.median(np.diff(imu.time_us))) * 1e-6
    # the quietest stretch (by gyro variance): a hover or a slow drift also passes the rest
    # detector, and its motion is not sensor noise; the ground is the quietest
    per = []
    for i, j in rests:
        t = imu.time_us[i:j] * 1e-6
        per.append((_detrended_var(imu.gyro[i:j], t), _detrended_var(imu.accel[i:j], t)))
    k = int(np.argmin([float(np.median(g)) for g, _ in per]))
    vg, va, wsum = per[k][0], per[k][1], 1
    raw["quietest_rest_s"] = [
        round(float(imu.time_us[rests[k][0]]) * 1e-6, 2),
        round(float(imu.time_us[rests[k][1] - 1]) * 1e-6, 2),
    ]
    sg, sa = np.sqrt(vg / wsum), np.sqrt(va / wsum)
    arw = float(np.median(np.degrees(sg * math.sqrt(dt)) * 60.0))  # deg/sqrt(h)
    vrw = float(np.median(sa * math.sqrt(dt) * 60.0))  # m/s/sqrt(h)
    i0, i1 = rests[k]
    raw.update(
        {
            "dt_s": dt,
            # the mean rate at rest: the gyro's offset then (with the Earth's rate, under
            # 15.1 deg/h), which a turn-on bias sd must allow (sinsnav.nav.imu_noise)
            "gyro_rest_rate_deg_h": (np.degrees(imu.gyro[i0:i1].mean(axis=0)) * 3600.0)
            .round(2)
            .tolist(),
            "gyro_sd_rad_s": sg.round(6).tolist(),
            "accel_sd_m_s2": sa.round(5).tolist(),
            "gyro_arw_deg_rt_h": round(arw, 4),
            "accel_vrw_m_s_rt_h": round(vrw, 4),
        }
    )

    def bound(key: str, v: float) -> float:
        p = prior[key]
        return float(min(max(v, p / LEARN_DOWN), p * LEARN_UP))

    values["gyro_arw_deg_rt_h"] = bound("gyro_arw_deg_rt_h", arw)
    values["accel_vrw_m_s_rt_h"] = bound("accel_vrw_m_s_rt_h", vrw)
    # bias stability from the longest rest
    i, j = max(rests, key=lambda r: r[1] - r[0])
    span = (imu.time_us[j - 1] - imu.time_us[i]) * 1e-6
    for sensor, x, tau_key, sd_key, to_unit in (
        (
            "gyro",
            imu.gyro[i:j],
            "gyro_bias_tau_s",
            "gyro_bias_sd_deg_h",
            lambda v: math.degrees(v) * 3600.0,
        ),
        (
            "accel",
            imu.accel[i:j],
            "accel_bias_tau_s",
            "accel_bias_sd_mg",
            lambda v: v / 9.80665 * 1e3,
        ),
    ):
        floors = []
        for ax in range(3):
            _, ad = allan_deviation(x[:, ax] - x[:, ax].mean(), dt)
            if ad.size:
                floors.append(float(ad.min()) / FLICKER_FACTOR)
        if not floors:
            continue
        b = to_unit(float(np.median(floors)))
        raw[f"{sensor}_bias_instability"] = round(b, 4)
        if span >= ALLAN_MIN_TAU_FACTOR * prior[tau_key]:
            values[sd_key] = bound(sd_key, b)
        else:
            raw[f"{sensor}_bias_not_used"] = (
                f"longest rest {span:.0f} s < {ALLAN_MIN_TAU_FACTOR:g} x {tau_key} "
                f"{prior[tau_key]:g} s: the Allan floor is not reached"
            )
    raw["bounded"] = {k: round(v, 5) for k, v in values.items()}  # used only when enabled
    return {"values": values, "raw": raw}


def learn(
    stream: LogStream, preset: str | None = None, instance: int | None = None
) -> dict[str, Any]:
    """The learned ``[imu]`` values for :func:`sinsnav.config.resolve` (``values``, in schema
    form: ``{"imu": {...}}``, empty unless :data:`LEARN_BY_DEFAULT`) and the raw figures
    (``raw``), from the IMU :mod:`.imu_choice` picks (or ``instance``) and the primary GNSS."""
    from ..config import DEFAULTS, PRESETS
    from .imu_choice import choose

    if not stream.imus:
        return {"values": {}, "raw": {}}
    prior = dict(PRESETS[preset]["imu"] if preset in PRESETS else DEFAULTS["imu"])
    imu = stream.imu(choose(stream, instance).instance)
    gnss = None
    if stream.gnss:
        gnss = max(stream.gnss, key=lambda g: int(g.vel_valid.sum()))
    try:
        out = learn_imu(imu, prior, gnss)
    except (ValueError, np.linalg.LinAlgError) as err:  # degenerate data: keep the prior
        return {"values": {}, "raw": {"why_not": f"cannot learn: {err}"}}
    out["raw"]["imu"] = imu.name
    out["raw"]["prior"] = preset or "default"
    out["raw"]["enabled"] = LEARN_BY_DEFAULT
    return {
        "values": {"imu": out["values"]} if LEARN_BY_DEFAULT and out["values"] else {},
        "raw": out["raw"],
    }
