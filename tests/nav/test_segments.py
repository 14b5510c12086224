"""Segments: split at recording gaps, solved over the span GNSS covers or skipped with a
reason that gives the figures, output rows at k / rate on the log clock, triggers riding
along as output times."""

from __future__ import annotations

import numpy as np
import pytest

from sinsnav.nav.filter import FilterHistory, PackedCov
from sinsnav.nav.segments import (
    MIN_SEGMENT_FIXES,
    MIN_SEGMENT_S,
    SegmentSolution,
    Window,
    merge_output_times,
    output_times,
    plan,
    split,
    split_outputs,
)
from sinsnav.time import LogClock

IDENT = LogClock()


def _t(*spans, dt=0.01):
    return np.concatenate([np.arange(a, b, dt) for a, b in spans])


def test_split_at_gaps_only():
    t = _t((0, 20), (21.0, 40))
    assert split(t) == [(0, 1999), (2000, t.size - 1)]
    jitter = np.cumsum(np.full(1000, 0.01) + np.tile([0.004, -0.004], 500))
    assert split(jitter) == [(0, 999)]
    assert split(np.array([5.0])) == [(0, 0)]


def test_plan_skips_with_the_figures():
    t = _t((100, 100.4), (101, 131), (132, 192), (193, 253))
    fixes = np.concatenate(
        [
            np.array([101.0, 101.2, 101.4]),  # 3 fixes in the 30-s stretch
            np.arange(132, 135.0, 0.2),  # the 60-s stretch: GNSS covers 3 s of it
            np.arange(195, 240, 0.2),  # the last: solved from 195 to 240.8 + 1 s
        ]
    )
    windows, skipped = plan(t, fixes, IDENT)
    assert [s.reason for s in skipped] == [
        f"too short: 0.4 s, needs at least {MIN_SEGMENT_S:g} s",
        f"too few GNSS fixes: 3, needs at least {MIN_SEGMENT_FIXES}",
        f"GNSS covers too little of it: 3.8 s, needs at least {MIN_SEGMENT_S:g} s",
    ]
    assert skipped[0].start_s == pytest.approx(100.0)
    assert skipped[0].end_s == pytest.approx(100.4, abs=0.011)
    assert len(windows) == 1
    w = windows[0]
    assert t[w.i0] == pytest.approx(195.0, abs=0.011)
    assert t[w.i1] == pytest.approx(fixes[-1] + 1.0, abs=0.011)
    assert t[w.s0] == pytest.approx(193.0) and t[w.s1] == pytest.approx(253.0, abs=0.011)
    assert skipped[1].as_dict() == {
        "start_s": skipped[1].start_s,
        "end_s": skipped[1].end_s,
        "reason": skipped[1].reason,
    }


def test_skipped_times_are_on_the_log_clock():
    """Solved on GPS time, reported on the log clock: a stretch from 200 to 200.5 s of GPS
    time on a clock running 8 % slow from 100 s on starts at 100 + 100 / 1.08 log seconds."""
    clock = LogClock(1.08, 100_000_000)
    t = _t((200, 200.5))
    _, skipped = plan(t, np.zeros(0), clock)
    assert skipped[0].start_s == pytest.approx(100 + 100 / 1.08, abs=1e-6)
    assert skipped[0].reason.startswith("too short: 0.5 s")  # duration on the solve clock


def test_output_rows_are_at_k_over_rate_on_the_log_clock():
    out = output_times(10.013, 12.0, 10.0, IDENT)
    np.testing.assert_allclose(out, np.arange(10.1, 12.01, 0.1))
    clock = LogClock(1.0832, 5_000_000)
    t0, t1 = clock.to_gps(np.array([20.0, 30.0]))
    out = output_times(t0 + 0.001, t1, 50.0, clock)
    log = clock.to_log(out)
    np.testing.assert_allclose(log * 50, np.round(log * 50), atol=1e-6)
    assert log[0] == pytest.approx(20.02) and log[-1] == pytest.approx(30.0)
    assert (out >= t0 + 0.001).all() and (out <= t1).all()


def _hist(out_t: np.ndarray) -> FilterHistory:
    n = out_t.size
    z = np.zeros((2, 15, 15))
    return FilterHistory(
        np.array([0.0, 10.0]),
        np.array([0, 1000]),
        np.zeros((2, 10)),
        np.zeros((2, 3)),
        np.zeros((2, 3)),
        z,
        z,
        z,
        np.zeros((2, 15)),
        out_t,
        np.arange(n * 10.0).reshape(n, 10),
        np.zeros(n, np.int64),
        out_t / 10.0,
    )


def test_triggers_ride_along_and_are_split_off_again():
    out = np.arange(0.0, 10.0, 1.0)
    trig = np.array([-1.0, 2.0, 3.5, 11.0])  # one at a row's instant, two outside
    merged, src = merge_output_times(out, trig, 0.0, 10.0)
    assert merged.tolist() == [0, 1, 2, 2, 3, 3.5, 4, 5, 6, 7, 8, 9]
    assert src.tolist() == [-1, -1, -1, 1, -1, 2, -1, -1, -1, -1, -1, -1]
    hist = _hist(merged)
    q = np.arange(merged.size * 4.0).reshape(-1, 4)
    h2, q2, rows = split_outputs(hist, q, src)
    np.testing.assert_array_equal(h2.out_t, out)
    np.testing.assert_array_equal(q2, q[src < 0])
    assert rows is not None and rows.index.tolist() == [1, 2]
    np.testing.assert_array_equal(rows.t, [2.0, 3.5])
    np.testing.assert_array_equal(rows.nav, hist.out_nav[src >= 0])
    np.testing.assert_array_equal(rows.alpha, [0.2, 0.35])
    same, q3, none = split_outputs(_hist(out), q[:10], np.full(10, -1))
    assert none is None and same.out_t is out and q3.shape == (10, 4)
    # no trigger inside: the rows as they are, each marked -1 (no array of them is made)
    alone, src = merge_output_times(out, trig, 4.0, 9.0)
    assert alone is out and src.tolist() == [-1] * out.size and src.strides == (0,)
    same, _, none = split_outputs(_hist(out), q[:10], src)
    assert none is None and same.out_t is out


def test_carry_gives_the_smoothed_biases_at_the_end():
    hist = _hist(np.zeros(0))
    hist.ba[-1], hist.bg[-1] = [0.1, 0.2, 0.3], [1e-4, 2e-4, 3e-4]
    xs = np.zeros((2, 15))
    xs[-1, 9:12], xs[-1, 12:15] = 0.01, 1e-5
    ps = PackedCov.of(np.tile(np.diag(np.arange(15.0)), (2, 1, 1)))
    seg = SegmentSolution(Window(0, 10, 0, 10), None, [], hist, xs, ps, np.zeros((0, 4)))
    t_end, ba, bg, pb = seg.carry()
    assert t_end == 10.0
    np.testing.assert_allclose(ba, [0.11, 0.21, 0.31])
    np.testing.assert_allclose(bg, [1.1e-4, 2.1e-4, 3.1e-4])
    np.testing.assert_array_equal(pb, np.diag(np.arange(9.0, 15.0)))
