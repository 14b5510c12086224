"""What the report's figures keep of a long series: a few thousand points per line, with every
bin's extremes (spikes stay visible), in time order, gaps kept; bands still cover the band."""

from __future__ import annotations

import numpy as np

from sinsnav.report.figures import ENVELOPE_BINS, band_envelope, envelope


def test_envelope_keeps_spikes_order_and_gaps():
    n = 360_000  # two hours at 50 Hz
    t = np.arange(n) / 50.0
    y = np.sin(t / 60.0)
    y[123_457] = 25.0  # a one-sample spike
    y[200_001] = -30.0
    y[250_000:251_000] = np.nan  # a gap
    te, ye = envelope(t, y)
    assert te.size <= 2 * ENVELOPE_BINS + 2
    assert np.all(np.diff(te) >= 0)
    assert 25.0 in ye and -30.0 in ye
    assert np.nanmax(ye) == np.nanmax(y) and np.nanmin(ye) == np.nanmin(y)
    assert np.isnan(ye).any()  # the gap still breaks the line
    # each point is a sample of the series (no invented values)
    idx = np.searchsorted(t, te)
    np.testing.assert_array_equal(ye, y[idx])


def test_short_series_are_untouched():
    t = np.arange(1000.0)
    y = np.cos(t)
    te, ye = envelope(t, y)
    assert te is t and ye is y


def test_band_envelope_covers_the_band():
    n = 100_001
    t = np.linspace(0.0, 600.0, n)
    rng = np.random.default_rng(1)
    lo = -1.0 - rng.random(n)
    hi = 1.0 + rng.random(n)
    hi[77_777] = 9.0
    tb, lb, hb = band_envelope(t, lo, hi)
    assert tb.size <= 2 * ENVELOPE_BINS + 2 and np.all(np.diff(tb) >= 0)
    # at every original sample, the reduced band (step between its points) holds the band
    k = np.clip(np.searchsorted(tb, t, side="right") - 1, 0, tb.size - 1)
    assert np.all(lb[k] <= lo) and np.all(hb[k] >= hi)
    assert hb.max() == 9.0
