"""Does the network help? On simulated flights not used in training (other seeds, other
trajectories), where heading is unobservable, against the truth.

The scenario: ``paper`` (25 min mission, 1 Hz GNSS of 6/5/10 m, tactical IMU noise) at 100 Hz
with a gyro whose temperature sensitivity is (0.4, -0.5, 0.6) deg/h/°C over the 20 °C
warm-up (10.1 deg/h rms at full warm-up, ten times the ``paper`` scenario's), and the share
``temp_ratio`` of temperature-driven against independent drift (:mod:`sinsnav.sim`):

* 100 (independent drift 0.10 deg/h): the premise holds. Asserted: the paper's targets, the
  network's approximation error (RMS over the unobservable samples of |dphi_z_nn -
  dphi_z_true|, relative to the range of dphi_z_true over the flight) within 2 %, and the
  heading RMS there at most 20 arcmin and lower than without the network;
* 0.894, the ``paper`` scenario's ratio (independent drift 11.3 deg/h): the premise fails.
  Asserted, as observed: the network makes the heading worse than the smoother alone.

``benchmarks/nn_sweep.py`` runs the whole sweep (100, 30, 10, 3, 0.894 and the paper's own
gyro) and draws the figures.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

pytest.importorskip("torch", reason="training needs torch (pip install 'sinsnav[nn]')")

from sinsnav.nn.apply import evaluate, fit_temperature_baseline
from sinsnav.sim import simulate_flight
from sinsnav.training.data import signals_from_simulation
from sinsnav.training.train import train_from_signals

# twelve 25-minute flights (the whole warm-up is the training signal): the full suite only
pytestmark = pytest.mark.slow

COEF = (0.4, -0.5, 0.6)
TRAIN_SEEDS = (1, 2, 3, 4)
TEST_SEEDS = (11, 12)


def _case(ratio: float):
    kw = {"temp_coef_deg_h_c": COEF, "temp_ratio": ratio, "imu_rate_hz": 100.0}
    train = [signals_from_simulation(simulate_flight("paper", s, **kw)) for s in TRAIN_SEEDS]
    test = [
        signals_from_simulation(simulate_flight("paper", s, track_seed=s, **kw)) for s in TEST_SEEDS
    ]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model, _, rows = train_from_signals(train, seed=0)
        base = fit_temperature_baseline(train)
        evals = [evaluate(f, model, base) for f in test]
    return model, base, evals, rows


@pytest.fixture(scope="module")
def premise():
    return _case(100.0)


@pytest.fixture(scope="module")
def paper_ratio():
    return _case(0.894)


def _line(e):
    return (
        f"{e['name']}: heading RMS smoothed {e['rms_smoothed']:.2f}, network "
        f"{e['rms_nn']:.2f}, baseline {e['rms_baseline']:.2f} arcmin; approximation error "
        f"RMS {e['approx_rms_pct']:.2f} %, max {e['approx_max_pct']:.2f} % of "
        f"{e['range_arcmin']:.0f} arcmin; "
        f"unobservable {100 * e['unobservable_fraction']:.0f} %"
    )


def test_premise_holds_paper_targets(premise):
    _, base, evals, rows = premise
    used = [r for r in rows if r["status"] == "used"]
    assert len(used) == len(TRAIN_SEEDS) and all(r["dphi_z_from"] == "truth" for r in used)
    assert all(r["duration_s"] > 1400 for r in used)  # the whole warm-up of each flight
    for e in evals:
        msg = _line(e)
        assert e["unobservable_fraction"] > 0.05, msg
        assert e["approx_rms_pct"] <= 2.0, msg
        assert e["rms_nn"] <= 20.0, msg
        assert e["rms_nn"] < e["rms_smoothed"], msg
    # what the sweep shows where the premise holds: the temperature coefficient, calibrated
    # on the same flights, does as well (k of the vertical gyro recovered)
    assert base.k * 180 / math.pi * 3600 == pytest.approx(0.6, abs=0.05)
    assert all(e["rms_baseline"] < e["rms_smoothed"] for e in evals)


def test_premise_fails_at_the_paper_ratio(paper_ratio):
    _, _, evals, _ = paper_ratio
    nn = np.sqrt(np.mean([e["rms_nn"] ** 2 for e in evals]))
    sm = np.sqrt(np.mean([e["rms_smoothed"] ** 2 for e in evals]))
    # the independent drift dominates: no map from dphi_y to dphi_z exists, and the
    # network's correction is worse than none
    assert nn > 2 * sm, "; ".join(_line(e) for e in evals)
    assert all(e["approx_rms_pct"] > 2.0 for e in evals)
