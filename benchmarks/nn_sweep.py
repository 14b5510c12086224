"""Does the paper's network help? Heading RMS where heading is unobservable, with and without
it, and with the physical baseline, as the share of temperature-driven gyro drift falls.

    python benchmarks/nn_sweep.py [--out TABLE.md] [--figures DIR] [--ratios 100 30 10 3 0.894]

Flights (all simulated, processed with the sensor model they were written with, as
``process --config X.toml``): the ``paper`` scenario (25 min mission, 1 Hz GNSS of 6/5/10 m,
tactical IMU noise) at 100 Hz, with

* the **temperature model of the sweep**: per-axis coefficients (0.4, -0.5, 0.6) deg/h/°C
  (ten times the ``paper`` scenario's; MEMS-grade thermal sensitivity) over its 20 °C warm-up,
  10.1 deg/h rms at full warm-up, and ``temp_ratio`` (temperature-driven : independent drift,
  :mod:`sinsnav.sim`) set per row by scaling the independent drift (Gauss-Markov + turn-on);
  the last row has the ``paper`` scenario's ratio, 0.894;
* two more rows with the ``paper`` scenario's own gyro (0.04, -0.05, 0.06 deg/h/°C): as it is
  (ratio 0.894) and as ``paper-temp`` (ratio 10).

Per row the network is trained (``train_from_signals``, defaults: N = 10 tanh, seed 0, a
quarter of the flights held out for validation) on seeds 1-4 of the default trajectory and
tested on seeds 11 and 12 flown on other trajectories (``track_seed`` 11, 12). The physical
baseline (:class:`sinsnav.nn.apply.TemperatureBaseline`): ``b_z = a + k (T - 20 °C)`` fitted
by least squares to the same training targets; it predicts dphi_z by integrating
``C_nb [b_x, b_y, b_z(T)]`` (b_x, b_y the smoothed drifts) and is anchored like the network.
"Network, nav-frame input" is the same network trained on the navigation-frame dphi_y of the
free-running solution (the literal reading of the paper) instead of the body-frame input.

Figures: heading RMS (arc-minutes) over all the samples where
:func:`sinsnav.analysis.observability.unobservable_mask` says heading is unobservable, pooled over
the
two test flights (root mean square of the per-flight RMS); where the network's input leaves
its training range it is not applied and the smoothed heading counts ("network applied").
Approximation error: |dphi_z_nn - dphi_z_true| over the unobservable samples where the network
is applied, relative to the range of dphi_z_true over the flight, RMS and maximum, % (the
worse test flight).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from sinsnav.nav.states import paper_axes
from sinsnav.nn.apply import RAD_TO_ARCMIN, anchor, evaluate, fit_temperature_baseline, increments
from sinsnav.sim import simulate_flight
from sinsnav.training.data import signals_from_simulation
from sinsnav.training.train import train, train_from_signals

SWEEP_COEF = (0.4, -0.5, 0.6)  # deg/h/°C
PAPER_COEF = (0.04, -0.05, 0.06)
PAPER_RATIO = 0.894  # the paper scenario's temp_ratio (sinsnav.sim: 0.91 rounded there)
RATIOS = (100.0, 30.0, 10.0, 3.0, PAPER_RATIO)
TRAIN_SEEDS = (1, 2, 3, 4)
TEST_SEEDS = (11, 12)  # flown with track_seed = seed
IMU_RATE_HZ = 100.0


def case_overrides(ratio: float, coef=SWEEP_COEF) -> dict:
    return {
        "temp_coef_deg_h_c": tuple(coef),
        "temp_ratio": float(ratio),
        "imu_rate_hz": IMU_RATE_HZ,
    }


def flights(ratio: float, coef=SWEEP_COEF, seeds=TRAIN_SEEDS, other_track: bool = False):
    kw = case_overrides(ratio, coef)
    out = []
    for s in seeds:
        extra = {"track_seed": s} if other_track else {}
        out.append(signals_from_simulation(simulate_flight("paper", s, **kw, **extra)))
    return out


def train_network(train_flights, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model, report, _ = train_from_signals(train_flights, seed=0, **kw)
    return model, report


def _nav_input(f) -> np.ndarray:
    return increments(paper_axes(f.dphi)[1], f.bounds)


def nav_frame_rms(train_flights, test_flights, evals) -> float:
    """Heading RMS of the network trained on the navigation-frame dphi_y (same targets,
    samples at 1 Hz over the whole warm-up, same anchoring and mask)."""
    xs, ys = [], []
    for f in train_flights:
        step = max(1, round(1.0 / float(np.median(np.diff(f.t)))))
        xs.append(_nav_input(f)[::step])
        ys.append(f.target[::step])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m, _ = train(xs, ys, seed=0)
    lo, hi = float(min(x.min() for x in xs)), float(max(x.max() for x in xs))
    out = []
    for f, e in zip(test_flights, evals, strict=False):
        u = e["U"]
        z_f = e["dphi_z_filter"]
        x = _nav_input(f)
        inside = (x >= lo) & (x <= hi)  # the same guard as process --nn: no extrapolation
        g = np.where(inside, m.predict(x), np.nan)
        z, _ = anchor(z_f, g, ~u & inside, f.bounds)
        z = np.where(np.isfinite(z), z, z_f)
        err = e["err_smoothed"] + np.where(u, z - z_f, 0.0) * RAD_TO_ARCMIN
        out.append(float(np.sqrt(np.mean(err[u] ** 2))))
    return float(np.sqrt(np.mean(np.square(out))))


def run_case(label: str, ratio: float, coef=SWEEP_COEF, nav_variant: bool = True) -> dict:
    t0 = time.perf_counter()
    tr = flights(ratio, coef)
    te = flights(ratio, coef, TEST_SEEDS, other_track=True)
    model, report = train_network(tr)
    base = fit_temperature_baseline(tr)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        evals = [evaluate(f, model, base) for f in te]

    def pooled(key):
        return float(np.sqrt(np.mean([e[key] ** 2 for e in evals])))

    row = {
        "label": label,
        "ratio": ratio,
        "temp_drift_deg_h": float(np.sqrt(np.mean(np.square(coef))) * 20.0),
        "independent_deg_h": float(np.sqrt(np.mean(np.square(coef))) * 20.0 / ratio),
        "unobservable_pct": 100.0 * float(np.mean([e["unobservable_fraction"] for e in evals])),
        "applied_pct": 100.0 * float(np.mean([e["applied_fraction"] for e in evals])),
        "rms_smoothed": pooled("rms_smoothed"),
        "rms_nn": pooled("rms_nn"),
        "rms_baseline": pooled("rms_baseline"),
        "approx_rms_pct": max(e["approx_rms_pct"] for e in evals),
        "approx_max_pct": max(e["approx_max_pct"] for e in evals),
        "range_arcmin": float(np.mean([e["range_arcmin"] for e in evals])),
        "val_rmse_arcmin": None if report.val_rmse is None else report.val_rmse * RAD_TO_ARCMIN,
        "baseline_k_deg_h_c": base.k * 180.0 / math.pi * 3600.0,
        "evals": evals,
        "model": model,
    }
    if nav_variant:
        row["rms_nn_nav"] = nav_frame_rms(tr, te, evals)
    row["seconds"] = time.perf_counter() - t0
    return row


def verdict(r: dict) -> str:
    nn, sm, bl = r["rms_nn"], r["rms_smoothed"], r["rms_baseline"]
    s = f"yes ({sm / nn:.1f}x lower)" if nn < sm else f"no ({nn / sm:.1f}x higher)"
    return s + ("; baseline better" if bl < nn else "; network better than baseline")


def markdown(rows: list[dict]) -> str:
    head = (
        "| gyro (deg/h/°C) | temp_ratio | temp-driven / independent drift (deg/h) "
        "| unobservable / network applied | heading RMS smoothed (arcmin) | network "
        "| baseline | network, nav-frame input | approx. error RMS / max | network helps? |"
    )
    lines = [head, "|" + "---|" * 10]
    for r in rows:
        nav = f"{r['rms_nn_nav']:.1f}" if "rms_nn_nav" in r else "-"
        lines.append(
            f"| {r['label']} | {r['ratio']:g} | {r['temp_drift_deg_h']:.2f} / "
            f"{r['independent_deg_h']:.2f} | {r['unobservable_pct']:.0f} / "
            f"{r['applied_pct']:.0f} % "
            f"| {r['rms_smoothed']:.2f} | {r['rms_nn']:.2f} | {r['rms_baseline']:.2f} | {nav} "
            f"| {r['approx_rms_pct']:.2f} / {r['approx_max_pct']:.2f} % | {verdict(r)} |"
        )
    return "\n".join(lines) + "\n"


def figures(rows: list[dict], folder: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    written = []
    sweep = [r for r in rows if r["label"].startswith("sweep")]
    if sweep:
        fig, ax = plt.subplots(figsize=(7, 4))
        x = [r["ratio"] for r in sweep]
        for key, lab, st in (
            ("rms_smoothed", "smoothed (no network)", "o-"),
            ("rms_nn", "network", "s-"),
            ("rms_baseline", "physical baseline", "^-"),
        ):
            ax.plot(x, [r[key] for r in sweep], st, label=lab)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.invert_xaxis()
        ax.set_xlabel("temp_ratio (temperature-driven : independent gyro drift)")
        ax.set_ylabel("heading RMS where unobservable (arcmin)")
        ax.axhline(20.0, color="grey", lw=0.8, ls="--")
        ax.text(x[0], 21, "paper's 20 arcmin", fontsize=8, color="grey")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
        fig.tight_layout()
        p = folder / "nn-sweep.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        written.append(p)
    premise = sweep[0] if sweep else None
    if premise is not None:
        e = premise["evals"][0]
        t = e["t"] / 60.0
        u = e["U"]
        zt, zn = e["dphi_z_true"] * RAD_TO_ARCMIN, e["dphi_z_nn"] * RAD_TO_ARCMIN
        rng = float(np.ptp(zt))
        fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
        ax[0].plot(t, zt, "k", label="true dphi_z")
        ax[0].plot(t, zn, "C1--", label="network (anchored)")
        ax[0].plot(t, e["dphi_z_filter"] * RAD_TO_ARCMIN, "C0:", label="filter")
        ax[0].set_ylabel("dphi_z (arcmin)")
        ax[0].legend(fontsize=8)
        rel = 100.0 * (zn - zt) / rng
        ax[1].plot(t, np.where(u, rel, np.nan), "C1", label="where unobservable")
        ax[1].plot(t, np.where(u, np.nan, rel), "C1", alpha=0.3, label="elsewhere")
        ax[1].axhline(2, color="grey", ls="--", lw=0.8)
        ax[1].axhline(-2, color="grey", ls="--", lw=0.8)
        ax[1].set_ylabel("approximation error\n(% of range)")
        ax[1].legend(fontsize=8)
        for key, lab in (
            ("err_smoothed", "smoothed"),
            ("err_baseline", "baseline"),
            ("err_nn", "network"),
        ):
            ax[2].plot(t, e[key], label=lab, lw=0.9)
        ax[2].fill_between(
            t, -20, 20, where=u, color="y", alpha=0.25, lw=0, label="heading unobservable"
        )
        ax[2].set_ylim(-15, 15)
        ax[2].set_ylabel("heading error (arcmin)")
        ax[2].set_xlabel("time (min)")
        ax[2].legend(fontsize=8, ncol=4)
        fig.suptitle(
            f"{e['name']}, temp_ratio {premise['ratio']:g} (not used in training)", fontsize=10
        )
        fig.tight_layout()
        p = folder / "nn-fig2.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        written.append(p)
    return written


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ratios", type=float, nargs="*", default=list(RATIOS))
    ap.add_argument("--out", type=Path, default=None, help="write the Markdown table here")
    ap.add_argument("--figures", type=Path, default=None, help="write PNG figures here")
    ap.add_argument(
        "--no-paper-gyro",
        action="store_true",
        help="skip the two rows with the paper scenario's own gyro",
    )
    a = ap.parse_args(argv)
    rows = []
    for ratio in a.ratios:
        rows.append(run_case("sweep: 0.4, -0.5, 0.6", ratio))
        print(f"ratio {ratio:g}: {rows[-1]['seconds']:.0f} s", file=sys.stderr)
    if not a.no_paper_gyro:
        rows.append(run_case("paper-temp: 0.04, -0.05, 0.06", 10.0, PAPER_COEF))
        rows.append(run_case("paper: 0.04, -0.05, 0.06", PAPER_RATIO, PAPER_COEF))
        print("paper gyro rows done", file=sys.stderr)
    text = markdown(rows)
    print(text)
    if a.out:
        a.out.write_text(text)
    if a.figures:
        for p in figures(rows, a.figures):
            print(f"wrote {p}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
