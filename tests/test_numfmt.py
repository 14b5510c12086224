"""The compiled CSV formatting (issue 15) writes exactly the bytes of Python's %-formatting:
random magnitudes, NaN, inf, -0.0, ties, huge values, ints and string columns."""

import numpy as np

from sinsnav.outputs.csv import format_table


def _python(columns, data, fmts):
    fmt = ",".join(f or "%s" for f in fmts)
    rows = zip(*[c.tolist() for c in data], strict=True)
    return ",".join(columns) + "\n" + ("\n".join(map(fmt.__mod__, rows)) + "\n").replace("nan", "")


def test_format_table_matches_percent_formatting():
    rng = np.random.default_rng(3)
    n = 20000
    cols = [rng.normal(0, 1, n) * 10.0 ** rng.integers(-8, 8, n) for _ in range(6)]
    cols[0][::7] = np.nan
    cols[1][::11] = -0.0
    cols[2][:1000] = np.round(rng.normal(0, 100, 1000), 2) + 0.005  # ties at 2 decimals
    cols[3][::13] = 0.125
    cols[4][::17] = -2.5e-5
    cols[5][:10] = [np.inf, -np.inf, 1e20, -1e17, 0.5, 1.5, 2.5, -0.5, 123456.78905, 5e-7]
    ints = rng.integers(-(10**12), 10**12, n)
    strs = np.array(rng.choice(["gnss_pos", "zupt", "baro"], n), dtype=object)
    data = [*cols, ints, strs, ints > 0]
    names = [f"c{k}" for k in range(len(data))]
    for decs in [(6, 10, 2, 5, 7, 4), (0, 1, 3, 8, 9, 12)]:
        fmts = [f"%.{d}f" for d in decs] + ["%d", "", "%d"]
        assert format_table(names, data, fmts) == _python(names, data, fmts)


def test_format_table_keeps_python_for_other_types():
    data = [np.array([1.5, 2.5]), np.array([object(), 3], dtype=object)]
    out = format_table(["a", "b"], data, ["%.3f", "%s"])
    assert out.startswith("a,b\n1.500,<object object")
