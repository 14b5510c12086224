"""sinsnav.geo.rotations helpers used on whole logs."""

from __future__ import annotations

import numpy as np

from sinsnav.geo.rotations import row_norms


def test_row_norms_is_numpys_norm_to_the_bit():
    rng = np.random.default_rng(7)
    v = rng.normal(size=(100_003, 3)) * np.array([1e-4, 3.0, 2e4])
    v[5] = [np.nan, 1.0, 2.0]
    v[6] = [np.inf, 0.0, 0.0]
    v[7] = 0.0
    want = np.linalg.norm(v, axis=1)
    got = row_norms(v)
    assert np.array_equal(got, want, equal_nan=True)
    assert np.array_equal(got.view(np.int64), want.view(np.int64))  # bits, not just values
    sl = v[10:20]  # a view (the blocks the callers pass)
    assert np.array_equal(row_norms(sl), np.linalg.norm(sl, axis=1))
    assert row_norms(np.empty((0, 3))).shape == (0,)
