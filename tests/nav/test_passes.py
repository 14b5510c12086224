"""The second pass, and the GNSS noise learned before the first (issues 11 and 12)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sinsnav.config import resolve
from sinsnav.errors import ConfigError
from sinsnav.nav import gnss_noise, passes
from sinsnav.options import ProcessOptions
from sinsnav.pipeline import process_stream, resolve_config
from sinsnav.sim import simulate_flight
from sinsnav.sim.evaluate import solution_errors

COMPS = ("pn", "pe", "pd", "vn", "ve", "vd")


def _inflated(stream, k: float):
    """The stream with the receiver's accuracy fields multiplied by k (a pessimistic
    receiver)."""
    g = stream.gnss[0]
    g2 = dataclasses.replace(
        g, h_acc_m=g.h_acc_m * k, v_acc_m=g.v_acc_m * k, s_acc_mps=g.s_acc_mps * k
    )
    return dataclasses.replace(stream, gnss=(g2, *stream.gnss[1:]))


def _rms(r, truth):
    e, ev, ea = solution_errors(r.smoothed, truth)
    return [float(np.sqrt(np.mean(np.sum(x**2, 1)))) for x in (e, ev, ea)]


def test_passes_checked():
    with pytest.raises(ConfigError, match="passes must be an integer from 1 to 5, got 0"):
        passes.check_passes(0, "x.bin")
    assert passes.check_passes(2) == 2


@pytest.fixture(scope="module")
def mems_short():
    return simulate_flight("mems", 1, duration_s=240.0)


def test_summary_keys(mems_short):
    res = mems_short
    one = process_stream(res.stream, resolve_config(res.stream), ProcessOptions(passes=1))
    assert one.summary["passes"] == 1 and "gnss_noise_scale" not in one.summary
    for n in (2, 3):
        r = process_stream(res.stream, resolve_config(res.stream), ProcessOptions(passes=n))
        assert r.summary["passes"] == n
        g = r.summary["gnss_noise_scale"]
        assert set(g["scale"]) == set(COMPS) == set(g["raw_scale"]) == set(g["raw_nis_rms"])
        assert all(g["source"][c] == "learned" for c in COMPS)
        assert all(0.3 <= g["scale"][c] <= 3.0 for c in COMPS)
        assert 1 <= g["runs"] <= gnss_noise.MATCH_RUNS
        # the pass that gives the solution sees innovations as large as it predicts
        assert all(0.8 <= r.summary["nis_rms"][c] <= 1.25 for c in COMPS), r.summary["nis_rms"]


def test_config_noise_wins(mems_short):
    res = mems_short
    cfg = resolve(res.config)  # the simulator's config sets pos_sd_m and vel_sd_m_s
    r = process_stream(_inflated(res.stream, 3.0), cfg, ProcessOptions(passes=2))
    assert "gnss_noise_scale" not in r.summary  # nothing learned: the config's noise is used
    assert all(r.summary["nis_rms"][c] < 0.5 for c in COMPS)  # the inflation shows


def test_matching_steps_in_log_log():
    # one run: the multiplicative step; two: the secant, its slope bounded
    assert gnss_noise._next_scale([(1.0, 0.25)]) == pytest.approx(0.25)
    assert gnss_noise._next_scale([(1.0, 0.5), (0.5, 1.0)]) == pytest.approx(0.5)
    # NIS = 0.8 s^-1.2: the secant lands on its root 0.8^(1/1.2)
    steep = gnss_noise._next_scale([(1.0, 0.8), (0.8, 0.8 * 0.8**-1.2)])
    assert steep == pytest.approx(0.8 ** (1 / 1.2), rel=1e-9)
    # NIS hardly moves: the slope is bounded, and the step to a factor STEP_MAX
    flat = gnss_noise._next_scale([(1.0, 0.9), (0.9, 0.9 * 1.001)])
    assert flat == pytest.approx(0.9 * (0.9 * 1.001) ** (-1 / gnss_noise.SLOPE_BOUNDS[1]))
    assert gnss_noise._next_scale([(1.0, 0.2), (0.2, 0.2)]) == pytest.approx(0.2 / 5.0)


@pytest.mark.slow
def test_learned_scale_recovers_receiver_pessimism():
    res = simulate_flight("mems", 2)
    stream = _inflated(res.stream, 3.0)
    r = process_stream(stream, resolve_config(stream), ProcessOptions(passes=2))
    g = r.summary["gnss_noise_scale"]
    for c in COMPS:
        assert g["source"][c] == "learned"
        assert 0.25 <= g["scale"][c] <= 0.42, (c, g["scale"][c])
    # the pass's innovations, on the learned noise, are consistent again
    nis = r.summary["nis_rms"]
    assert all(0.8 <= nis[c] <= 1.25 for c in COMPS), nis


@pytest.mark.slow
@pytest.mark.parametrize("name", ["mems", "paper"])
def test_second_pass_no_worse(name):
    res = simulate_flight(name, 1)
    cfg = resolve(res.config)
    one = _rms(process_stream(res.stream, cfg, ProcessOptions(passes=1)), res.truth)
    two = _rms(process_stream(res.stream, cfg, ProcessOptions(passes=2)), res.truth)
    for a, b in zip(one, two, strict=True):
        assert b <= a * 1.05, (one, two)
