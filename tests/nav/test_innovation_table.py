"""The filter's innovation table: rows made as tuples only when read, the same rows a list
of tuples would hold; joined across segments (each with its own sources) and moved in time
without making them."""

from types import SimpleNamespace

import numpy as np
import pytest

from sinsnav.nav.filter import InnovationTable
from sinsnav.nav.solution import _innovations_on_log_clock


def _table(names, comps, n, seed):
    rng = np.random.default_rng(seed)
    sources = [SimpleNamespace(name=a, components=c) for a, c in zip(names, comps, strict=True)]
    src = rng.integers(0, len(names), n)
    comp = np.array([rng.integers(0, len(comps[s])) for s in src])
    inn_i = np.column_stack([src, comp, rng.integers(0, 2, n)]).astype(np.int64)
    inn_f = rng.normal(size=(n, 4))
    rows = [
        (f[0], names[i[0]], comps[i[0]][i[1]], f[1], f[2], f[3], bool(i[2]))
        for f, i in zip(inn_f.tolist(), inn_i.tolist(), strict=True)
    ]
    return InnovationTable(sources, inn_f, inn_i), rows


def test_rows_as_tuples(monkeypatch):
    table, rows = _table(["gnss_pos", "mag"], [["n", "e", "d"], ["x"]], 50, 1)
    monkeypatch.setattr(InnovationTable, "BLOCK", 7)  # iterated in blocks that do not divide 50
    assert len(table) == 50 and list(table) == rows and table == rows
    assert table[3] == rows[3] and table[-1] == rows[-1] and table[5:9] == rows[5:9]
    assert all(type(x) is type(y) for x, y in zip(table[0], rows[0], strict=True))
    assert table != rows[:-1] and table != [*rows[:-1], (0.0,) * 7]
    with pytest.raises(IndexError):
        table[50]
    assert not InnovationTable([], np.zeros((0, 4)), np.zeros((0, 3), np.int64))


def test_joined_segments_and_clock():
    a, ra = _table(["gnss_pos", "baro"], [["n", "e", "d"], ["h"]], 20, 2)
    b, rb = _table(["baro", "zupt", "gnss_vel"], [["h"], ["vn", "ve", "vd"], ["n", "e"]], 30, 3)
    same = SimpleNamespace(corrected=False, rows_to_log=lambda rows: rows)
    joined = _innovations_on_log_clock([a, b], same)
    assert isinstance(joined, InnovationTable) and joined == ra + rb
    shift = SimpleNamespace(corrected=True, to_log=lambda t: (t - 1.5) / 1.001)
    moved = _innovations_on_log_clock([a, b], shift)
    want = [(float((r[0] - 1.5) / 1.001), *r[1:]) for r in ra + rb]
    assert list(moved) == want
    assert list(a) == ra  # the segments' own tables are left as they were
    # rows given as lists (not the filter's tables) come back as a list
    assert _innovations_on_log_clock([ra, rb], same) == ra + rb
