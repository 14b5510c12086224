"""Applying the network in ``process`` (numpy only: ``process`` never imports torch).

The signals
-----------
The free-running solution is the pipeline's uncorrected gyro integration (raw rates, no bias
compensation, started from the initial alignment, restarted at each processed segment).
``dphi`` (K, 3) is its attitude error against the smoothed solution, psi-angle in NED
(:class:`sinsnav.nav.solution.Solution`); the paper's axes are north-west-up
(:func:`sinsnav.nav.states.paper_axes`), so its heading error is ``dphi_z = -psi_D``.

* Network **output**: ``dphi_z`` of the free-running solution as an increment since the start
  of its processed segment, rad. In a level attitude a rotation about the vertical changes the
  yaw only, and ``dphi_z = yaw_true - yaw_free`` (yaw measured about down, so the up-axis error
  is the truth minus the free solution).
* Network **input**: the paper's Δφ_y taken in **body** axes, ``dphi_y_body(t) = -∫ b_y dt``
  from the segment start, with ``b_y`` the smoothed gyro drift about body y (FRD; the paper's
  body y is left, hence the sign). The paper's network maps its Δφ_y to Δφ_z because
  ``dΔφ/dt = B_m Δω`` and the drifts Δω of the axes share a driver (temperature); a static map
  from one to the other exists only while ``B_m`` is constant (the paper's analysis takes
  ``B_m = I``). A drone turns: the navigation-frame Δφ_y mixes the body x and y drifts with the
  heading history and no function of it gives Δφ_z (on simulated missions where the premise
  holds, the navigation-frame input gives a heading RMS of about 50 arcmin where the body-frame
  one gives 1, ``benchmarks/nn_sweep.py``). The integrated body drift is
  the paper's Δφ_y for ``B_m = I`` and is a property of the gyro, so a model trained on one
  trajectory applies to another. ``dphi_y_body`` is not the filter's tilt error: it is the
  integral of the smoothed drift estimate, less accurate (errors of a few arc-minutes build up
  over a flight); the navigation-frame ``dphi_y`` stays in the outputs as it was.

The correction
--------------
With ``C_free = R(dphi_true) C_true`` (truth) and ``C_free = R(dphi_filter) C_smoothed``, the
up-axis components give ``yaw_true = yaw_free + dphi_z_true`` and
``yaw_smoothed = yaw_free + dphi_z_filter``, hence

    yaw_nn = yaw_smoothed + (dphi_z_nn - dphi_z_filter)

(in the paper's up axis; with ``psi_D = -dphi_z`` it reads ``yaw_smoothed - (psi_D_nn -
psi_D_filter)``). It is applied as a rotation of the smoothed attitude about the navigation
vertical, which changes the Z-Y-X yaw by exactly that angle and leaves roll and pitch alone;
the only approximation is reading the vertical component of ``dphi`` as that angle. The error
of ``yaw_nn`` is exactly ``dphi_z_nn - dphi_z_true``, the network's identification error.

The network knows the free-running heading error only up to one constant per segment: the
initial heading error of the alignment, different in every flight. That constant is where the
filter observes the heading (the free-running error is known there: ``dphi_z_filter`` is the
truth up to the smoothed heading error), so

    dphi_z_nn(t) = f(dphi_y_body(t)) + c,   c = mean over observable samples of
                                                (dphi_z_filter - f(dphi_y_body))

per segment; a segment with no observable sample takes ``c`` at its start (the alignment is
trusted). One constant only: a slope as well would absorb a constant drift the network cannot
know, but it also takes in the smoothed heading's slow errors, and on simulated flights it was
worse where the premise holds.

Where it is applied
-------------------
Where :func:`sinsnav.analysis.observability.unobservable_mask` (the horizontal specific force of the
smoothed solution does not change by 0.5 m/s^2 within 30 s windows) says heading is
unobservable, and the input lies inside the model's training range (``input_range_rad`` in
its metadata; :data:`RANGE_MARGIN` widens it, by default not at all): a network extrapolates
badly (on simulated flights a 10 % margin let a model trained on inconsistent targets add
degrees), so it reports NaN there instead and the smoothed heading stays. The criterion is
the physical one, independent of the filter's tuning; the smoothed heading sd is not used to
decide, because in an unobservable stretch between two manoeuvres it stays small when the
gyro is good and says little about a drift that is not in the filter's model.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from itertools import pairwise
from typing import Any

import numpy as np

from ..analysis.observability import MIN_CHANGE_MPS2, SEGMENT_S, WINDOW_S
from ..nav.states import paper_axes
from .model import NNModel

RAD_TO_ARCMIN = 180.0 * 60.0 / math.pi
#: unobservable_mask parameters (its defaults, named here so the summary can state them)
MASK_WINDOW_S = WINDOW_S
MASK_SEGMENT_S = SEGMENT_S
MASK_MIN_CHANGE = MIN_CHANGE_MPS2
RANGE_MARGIN = 0.0  # fraction of the training span added on each side: no extrapolation
#: warn when the network disagrees, where heading is observable, by more than this many
#: times the median smoothed heading sd there (and by more than 1 arc-minute)
DISAGREEMENT_FACTOR = 3.0


def solution_bounds(t: np.ndarray, segments: Sequence[dict] | None = None) -> list[tuple[int, int]]:
    """Index ranges ``[i0, i1)`` of the output samples of each processed segment.

    segments : ``summary["segments"]`` of ``process`` (``start_s``, ``end_s``); without them,
    one segment, or a new one at every gap of more than 1 s in ``t``.
    """
    t = np.asarray(t, dtype=float)
    if t.size == 0:
        return []
    if segments:
        starts = [float(s["start_s"]) for s in segments]
        cuts = [int(np.searchsorted(t, s - 1e-6)) for s in starts[1:]]
    else:
        cuts = (np.flatnonzero(np.diff(t) > 1.0) + 1).tolist()
    edges = [0] + [c for c in cuts if 0 < c < t.size] + [t.size]
    return [(a, b) for a, b in pairwise(edges) if b > a]


def _cumtrapz(y: np.ndarray, t: np.ndarray) -> np.ndarray:
    out = np.zeros_like(y, dtype=float)
    if y.size > 1:
        out[1:] = np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t))
    return out


def body_input(t, gyro_drift, bounds) -> np.ndarray:
    """The network's input ``dphi_y_body`` (K,), rad: ``-∫ b_y dt`` from each segment's start.

    gyro_drift : (K, 3) rad/s, the smoothed drift in body FRD.
    """
    t = np.asarray(t, dtype=float)
    b = np.asarray(gyro_drift, dtype=float)
    x = np.zeros(t.size)
    for i0, i1 in bounds:
        x[i0:i1] = -_cumtrapz(b[i0:i1, 1], t[i0:i1])
    return x


def filter_dphi_z(dphi) -> np.ndarray:
    """The paper's dphi_z (up) of the free-running solution against the smoothed one, rad."""
    return paper_axes(np.asarray(dphi, dtype=float))[2]


def increments(z: np.ndarray, bounds) -> np.ndarray:
    """``z`` minus its value at each segment's first sample."""
    out = np.array(z, dtype=float)
    for i0, i1 in bounds:
        out[i0:i1] -= z[i0]
    return out


def heading_unobservable(t, vel, lat_deg, alt_m, rpy_deg, bounds) -> np.ndarray:
    """:func:`sinsnav.analysis.observability.unobservable_mask` of the solution, per segment (K,)
    bool.

    The specific force is that of the solution (derivative of its NED velocity minus gravity,
    :func:`sinsnav.analysis.observability.trajectory_specific_force`).
    """
    from ..analysis.observability import trajectory_specific_force, unobservable_mask

    t = np.asarray(t, dtype=float)
    vel = np.asarray(vel, dtype=float)
    rpy = np.asarray(rpy_deg, dtype=float)
    mask = np.ones(t.size, dtype=bool)
    for i0, i1 in bounds:
        if i1 - i0 < 3:
            continue
        s = slice(i0, i1)
        traj = {
            "time_s": t[s],
            "lat_deg": np.asarray(lat_deg)[s],
            "alt_m": np.asarray(alt_m)[s],
            "vn_mps": vel[s, 0],
            "ve_mps": vel[s, 1],
            "vd_mps": vel[s, 2],
            "roll_deg": rpy[s, 0],
            "pitch_deg": rpy[s, 1],
            "yaw_deg": rpy[s, 2],
        }
        _, f_n, _ = trajectory_specific_force(traj)
        mask[s] = unobservable_mask(t[s], f_n, MASK_WINDOW_S, MASK_SEGMENT_S, MASK_MIN_CHANGE)
    return mask


def input_range(model: NNModel) -> tuple[float, float] | None:
    """The training input range (rad) a model records in its metadata, widened by
    :data:`RANGE_MARGIN` of its span; None when it records none (``paper-table1``)."""
    r = model.metadata.get("input_range_rad") if isinstance(model.metadata, dict) else None
    if not (isinstance(r, (list, tuple)) and len(r) == 2):
        return None
    try:
        lo, hi = float(r[0]), float(r[1])
    except (TypeError, ValueError):
        return None
    if not (math.isfinite(lo) and math.isfinite(hi) and hi >= lo):
        return None
    m = RANGE_MARGIN * (hi - lo)
    return lo - m, hi + m


def anchor(z_filter, g, usable, bounds) -> tuple[np.ndarray, list[dict[str, Any]]]:
    """``g + c`` per segment, with ``c`` the mean of ``z_filter - g`` over the ``usable``
    samples (observable, input in range), else at the segment's first sample (module
    docstring). Returns the anchored values and, per segment, how ``c`` was found."""
    z_filter = np.asarray(z_filter, dtype=float)
    g = np.asarray(g, dtype=float)
    out = np.full(g.size, np.nan)
    info = []
    for i0, i1 in bounds:
        s = slice(i0, i1)
        ok = usable[s] & np.isfinite(g[s])
        if ok.any():
            c = float(np.mean((z_filter[s] - g[s])[ok]))
            how = "observable heading"
        elif np.isfinite(g[i0]):
            c = float(z_filter[i0] - g[i0])
            how = "segment start (no observable heading)"
        else:
            c, how = math.nan, "none (input outside the training range)"
        out[s] = g[s] + c
        info.append(
            {
                "samples": int(ok.sum()),
                "offset_from": how,
                "offset_arcmin": round(c * RAD_TO_ARCMIN, 4) if math.isfinite(c) else None,
            }
        )
    return out, info


@dataclass
class NNApplication:
    """The network applied to one processed flight (all arrays (K,), at the output times).

    x : dphi_y_body, rad (the input).   dphi_z_nn : the identified dphi_z of the free-running
    solution (paper's up axis, absolute, anchored), rad; NaN where the input is outside the
    training range.   dphi_z_filter : the filter's, rad.   unobservable : the mask.
    applied : unobservable and identified.   yaw_nn_deg : the corrected yaw where applied, the
    smoothed yaw elsewhere, [0, 360).   summary : the ``"nn"`` block of the summary.
    """

    x: np.ndarray
    dphi_z_nn: np.ndarray
    dphi_z_filter: np.ndarray
    unobservable: np.ndarray
    applied: np.ndarray
    yaw_nn_deg: np.ndarray
    summary: dict[str, Any] = field(default_factory=dict)


def _stats_arcmin(v: np.ndarray) -> dict[str, float | None]:
    if v.size == 0:
        return {"rms": None, "mean": None, "max_abs": None}
    a = v * RAD_TO_ARCMIN
    return {
        "rms": round(float(np.sqrt(np.mean(a * a))), 4),
        "mean": round(float(np.mean(a)), 4),
        "max_abs": round(float(np.max(np.abs(a))), 4),
    }


def _runs(t: np.ndarray, mask: np.ndarray) -> list[dict[str, float]]:
    if not mask.any():
        return []
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
    return [
        {"start_s": round(float(t[a]), 3), "end_s": round(float(t[b]), 3)}
        for a, b in zip(starts, ends, strict=True)
    ]


def _model_summary(
    model: NNModel, model_label: str | None, rng: tuple[float, float] | None
) -> dict[str, Any]:
    """The head of the summary's ``"nn"`` block: the model, the signals and the criterion."""
    name = model.metadata.get("name") if isinstance(model.metadata, dict) else None
    return {
        "model": model_label or name or "model",
        "n_hidden": model.n_hidden,
        "activation": model.activation,
        "units": {"input": model.input_unit, "output": model.output_unit},
        "demonstration": name == "paper-table1",
        "signals": {
            "input": "dphi_y_body: -integral of the smoothed gyro drift about body y (FRD) "
            "from the segment start, rad (the paper's dphi_y in body axes)",
            "output": "dphi_z: the free-running solution's heading error about the up axis "
            "(paper's z, = -psi_D), increment since the segment start",
            "correction": "yaw_nn = yaw_smoothed + (dphi_z_nn - dphi_z_filter)",
        },
        "criterion": {
            "unobservable_mask": {
                "window_s": MASK_WINDOW_S,
                "segment_s": MASK_SEGMENT_S,
                "min_change_mps2": MASK_MIN_CHANGE,
            },
            "input_range_rad": None if rng is None else [rng[0], rng[1]],
        },
    }


def _warn_doubtful(agree, sd_obs, rng, unobs, in_range) -> None:
    """Warn (for :func:`apply_network`'s caller) when the network disagrees with the filter
    where heading is observable, or its input leaves the training range."""
    if (
        sd_obs is not None
        and agree["rms"] is not None
        and agree["rms"] > 1.0
        and agree["rms"] > DISAGREEMENT_FACTOR * sd_obs
    ):
        warnings.warn(
            f"the network disagrees with the filter where heading is observable: rms "
            f"{agree['rms']:.3g} arcmin against a smoothed heading sd of {sd_obs:.3g} arcmin; "
            "its heading correction is doubtful for this flight (another IMU, temperature "
            "history or drift regime than it was trained on?)",
            stacklevel=3,
        )
    if rng is not None and unobs.any() and np.mean(~in_range[unobs]) > 0.0:
        frac = float(np.mean(~in_range[unobs]))
        warnings.warn(
            f"the network's input leaves its training range on {100 * frac:.0f} % "
            "of the unobservable samples: not applied there",
            stacklevel=3,
        )


def apply_network(
    model: NNModel,
    t,
    dphi,
    gyro_drift,
    rpy_deg,
    vel,
    lat_deg,
    alt_m,
    sd_yaw_deg=None,
    bounds=None,
    model_label: str | None = None,
    unobservable: np.ndarray | None = None,
) -> NNApplication:
    """Identify dphi_z with ``model`` and correct the yaw where heading is unobservable.

    Parameters
    ----------
    model : NNModel
    t : (K,) s.  dphi : (K, 3) rad, free-running attitude error (NED psi) against the
        smoothed solution.  gyro_drift : (K, 3) rad/s body FRD (smoothed).  rpy_deg : (K, 3).
        vel : (K, 3) NED m/s.  lat_deg, alt_m : (K,).  sd_yaw_deg : (K,) smoothed yaw sd, only
        for the agreement check.
    bounds : segments as from :func:`solution_bounds` (default: one).
    model_label : the model's file or name for the summary.
    unobservable : (K,) bool, to override the mask (tests).
    """
    t = np.asarray(t, dtype=float)
    rpy = np.asarray(rpy_deg, dtype=float)
    bounds = bounds if bounds is not None else [(0, t.size)]
    x = body_input(t, gyro_drift, bounds)
    z_f = filter_dphi_z(dphi)
    unobs = (
        heading_unobservable(t, vel, lat_deg, alt_m, rpy, bounds)
        if unobservable is None
        else np.asarray(unobservable, dtype=bool)
    )
    g = np.asarray(model.predict_rad(x), dtype=float)
    rng = input_range(model)
    in_range = np.ones(t.size, dtype=bool) if rng is None else (x >= rng[0]) & (x <= rng[1])
    g = np.where(in_range, g, np.nan)
    z_nn, anchors = anchor(z_f, g, ~unobs & in_range, bounds)
    applied = unobs & np.isfinite(z_nn)
    delta = np.where(applied, z_nn - z_f, 0.0)
    yaw_nn = np.mod(rpy[:, 2] + np.degrees(delta), 360.0)

    obs = ~unobs & np.isfinite(z_nn)
    agree = _stats_arcmin((z_nn - z_f)[obs])
    sd_obs = None
    if sd_yaw_deg is not None and obs.any():
        sd_obs = round(float(np.median(np.asarray(sd_yaw_deg)[obs])) * 60.0, 4)
    dur = float(t[-1] - t[0]) if t.size > 1 else 0.0
    dt = np.gradient(t) if t.size > 1 else np.zeros(t.size)
    summary: dict[str, Any] = {
        **_model_summary(model, model_label, rng),
        "unobservable_fraction": round(float(unobs.mean()), 4) if t.size else 0.0,
        "applied_fraction": round(float(applied.mean()), 4) if t.size else 0.0,
        "applied_s": round(float(np.sum(dt[applied])), 3),
        "duration_s": round(dur, 3),
        "outside_training_range_fraction": round(float(np.mean(~in_range)), 4) if t.size else 0.0,
        "applied_runs": _runs(t, applied),
        "anchors": anchors,
        "input_range_arcmin": [
            round(float(x.min()) * RAD_TO_ARCMIN, 4),
            round(float(x.max()) * RAD_TO_ARCMIN, 4),
        ]
        if t.size
        else None,
        "heading_change_arcmin": _stats_arcmin(delta[applied]),
        "agreement_where_observable_arcmin": {**agree, "median_sd_yaw_smoothed": sd_obs},
    }
    _warn_doubtful(agree, sd_obs, rng, unobs, in_range)
    return NNApplication(
        x=x,
        dphi_z_nn=z_nn,
        dphi_z_filter=z_f,
        unobservable=unobs,
        applied=applied,
        yaw_nn_deg=yaw_nn,
        summary=summary,
    )


def apply_to_result(model: NNModel, res, model_label: str | None = None) -> NNApplication:
    """:func:`apply_network` on a :class:`sinsnav.pipeline.ProcessResult` (its smoothed
    solution and the segments of its summary)."""
    s = res.smoothed
    bounds = solution_bounds(s.t, res.summary.get("segments"))
    return apply_network(
        model,
        s.t,
        s.dphi,
        s.gyro_drift,
        s.rpy_deg,
        s.vel,
        s.lat_deg,
        s.alt_m,
        s.sd_rpy_deg[:, 2],
        bounds,
        model_label,
    )


# --------------------------------------------------------------------------------------------
# The physical baseline: a per-axis temperature coefficient of the vertical gyro


@dataclass(frozen=True)
class TemperatureBaseline:
    """``b_z(T) = a + k (T - t_ref_c)`` (body z, FRD, rad/s), calibrated on training flights.

    Its dphi_z increment is ``-∫ (C_nb [b_x, b_y, b_z(T)])_D dt`` with the smoothed ``b_x``,
    ``b_y`` (observable) and the modelled ``b_z``; anchored like the network (:func:`anchor`).
    """

    a: float
    k: float
    t_ref_c: float = 20.0

    def increment(self, t, rpy_deg, gyro_drift, temp_c, bounds) -> np.ndarray:
        known, r1, r2 = baseline_regressors(t, rpy_deg, gyro_drift, temp_c, bounds, self.t_ref_c)
        return known + self.a * r1 + self.k * r2


def _row_d(rpy_deg) -> np.ndarray:
    """Third row of mat_nb (its D components), (K, 3)."""
    r, p = np.radians(rpy_deg[:, 0]), np.radians(rpy_deg[:, 1])
    return np.stack([-np.sin(p), np.sin(r) * np.cos(p), np.cos(r) * np.cos(p)], -1)


def baseline_regressors(t, rpy_deg, gyro_drift, temp_c, bounds, t_ref_c: float = 20.0):
    """(known, r1, r2), each (K,): the dphi_z increment from the smoothed b_x and b_y, and
    those per unit ``a`` and per unit ``k`` of the vertical gyro's model."""
    t = np.asarray(t, dtype=float)
    cd = _row_d(np.asarray(rpy_deg, dtype=float))
    b = np.asarray(gyro_drift, dtype=float)
    temp = np.asarray(temp_c, dtype=float)
    known, r1, r2 = (np.zeros(t.size) for _ in range(3))
    for i0, i1 in bounds:
        s = slice(i0, i1)
        ts = t[s]
        known[s] = -_cumtrapz(cd[s, 0] * b[s, 0] + cd[s, 1] * b[s, 1], ts)
        r1[s] = -_cumtrapz(cd[s, 2], ts)
        r2[s] = -_cumtrapz(cd[s, 2] * (temp[s] - t_ref_c), ts)
    return known, r1, r2


def fit_temperature_baseline(
    flights: Sequence[Any], t_ref_c: float = 20.0, stride: int = 50
) -> TemperatureBaseline:
    """Least-squares ``a``, ``k`` on flights with a known dphi_z increment.

    flights : objects with ``t, rpy_deg, gyro_drift, temp_c, bounds, target`` (the dphi_z
    increment, rad; NaN where unknown), e.g. :class:`sinsnav.training.data.FlightSignals` with
    truth. The same targets the network is trained on, so the two get the same information.
    """
    rows, ys = [], []
    for f in flights:
        known, r1, r2 = baseline_regressors(
            f.t, f.rpy_deg, f.gyro_drift, f.temp_c, f.bounds, t_ref_c
        )
        y = f.target - known
        ok = np.isfinite(y) & np.isfinite(r2)
        idx = np.flatnonzero(ok)[::stride]
        rows.append(np.stack([r1[idx], r2[idx]], 1))
        ys.append(y[idx])
    a_mat, y_all = np.concatenate(rows), np.concatenate(ys)
    coef = np.linalg.lstsq(a_mat, y_all, rcond=None)[0]
    return TemperatureBaseline(float(coef[0]), float(coef[1]), t_ref_c)


# --------------------------------------------------------------------------------------------
# Evaluation on a flight with truth


def _wrap_deg(a: np.ndarray) -> np.ndarray:
    return (np.asarray(a) + 180.0) % 360.0 - 180.0


def evaluate(
    fs,
    model: NNModel,
    baseline: TemperatureBaseline | None = None,
    yaw_true_deg: np.ndarray | None = None,
) -> dict[str, Any]:
    """Heading errors with and without the network (and the baseline) on a flight with truth.

    fs : :class:`sinsnav.training.data.FlightSignals` with ``dphi_z_true``.
    yaw_true_deg : the true yaw at its times; default ``fs.rpy_true_deg`` (else
        ``yaw_smoothed + dphi_z_true - dphi_z_filter``, the definitions' value).

    Returns (arc-minutes unless named otherwise), over the unobservable samples ``U``:
    ``rms_smoothed``, ``rms_nn``, ``rms_baseline`` heading RMS; ``approx_rms_pct`` and
    ``approx_max_pct``, the network's approximation error ``|dphi_z_nn - dphi_z_true|``
    over ``U`` relative to the range (max - min) of ``dphi_z_true`` over the flight, RMS and
    maximum, in %; ``range_arcmin``; ``unobservable_fraction``; and the arrays ``t``, ``U``,
    ``err_smoothed``, ``err_nn``, ``err_baseline``, ``dphi_z_true``, ``dphi_z_nn`` for figures.
    """
    if fs.dphi_z_true is None:
        raise ValueError("evaluate needs a flight with truth")
    app = apply_network(
        model,
        fs.t,
        fs.dphi,
        fs.gyro_drift,
        fs.rpy_deg,
        fs.vel,
        fs.lat_deg,
        fs.alt_m,
        fs.sd_yaw_deg,
        fs.bounds,
    )
    u = app.unobservable
    z_f, z_t = app.dphi_z_filter, fs.dphi_z_true
    if yaw_true_deg is None and getattr(fs, "rpy_true_deg", None) is not None:
        yaw_true_deg = fs.rpy_true_deg[:, 2]
    if yaw_true_deg is None:
        yaw_true_deg = fs.rpy_deg[:, 2] + np.degrees(z_t - z_f)
    err_s = _wrap_deg(fs.rpy_deg[:, 2] - yaw_true_deg) * 60.0
    err_nn = _wrap_deg(app.yaw_nn_deg - yaw_true_deg) * 60.0
    out: dict[str, Any] = {"name": fs.name}
    rng = float(np.ptp(z_t))
    ez = (app.dphi_z_nn - z_t)[u]
    ez = ez[np.isfinite(ez)]

    def rms(a):
        a = a[np.isfinite(a)]
        return float(np.sqrt(np.mean(a * a))) if a.size else math.nan

    out.update(
        rms_smoothed=rms(err_s[u]),
        rms_nn=rms(err_nn[u]),
        approx_rms_pct=100.0 * rms(ez) / rng if ez.size and rng > 0 else math.nan,
        approx_max_pct=100.0 * float(np.max(np.abs(ez))) / rng if ez.size and rng > 0 else math.nan,
        range_arcmin=rng * RAD_TO_ARCMIN,
        unobservable_fraction=float(u.mean()),
        applied_fraction=float(app.applied.mean()),
        agreement_arcmin=app.summary["agreement_where_observable_arcmin"]["rms"],
        t=fs.t,
        U=u,
        err_smoothed=err_s,
        err_nn=err_nn,
        dphi_z_true=z_t,
        dphi_z_nn=app.dphi_z_nn,
        dphi_z_filter=z_f,
    )
    if baseline is not None:
        g = baseline.increment(fs.t, fs.rpy_deg, fs.gyro_drift, fs.temp_c, fs.bounds)
        z_b, _ = anchor(z_f, g, ~u, fs.bounds)
        yaw_b = fs.rpy_deg[:, 2] + np.degrees(np.where(u, z_b - z_f, 0.0))
        err_b = _wrap_deg(yaw_b - yaw_true_deg) * 60.0
        out.update(rms_baseline=rms(err_b[u]), err_baseline=err_b, dphi_z_baseline=z_b)
    return out
