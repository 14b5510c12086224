"""The compiled forward filter (issue 15) reproduces the plain-Python epoch loop it replaced
(tests/nav/_reference_filter.py) on sample_logs/short.bin: every CSV column within its printed
precision (one unit in the last printed digit), the innovation table and the counts alike."""

import re
from pathlib import Path

import numpy as np
import pytest

from sinsnav.nav import segments as solve_stage
from sinsnav.nav.filter import run_forward
from sinsnav.options import ProcessOptions
from sinsnav.pipeline import process_file

from ._reference_filter import run_forward_reference

ROOT = Path(__file__).resolve().parents[2]
SHORT = ROOT / "sample_logs" / "short.bin"
CSVS = ("trajectory", "forward", "states", "innovations")


def _columns(path: Path) -> dict[str, list[str]]:
    lines = path.read_text().splitlines()
    head = lines[0].split(",")
    rows = [ln.split(",") for ln in lines[1:]]
    return {h: [r[k] for r in rows] for k, h in enumerate(head)}


def _decimals(v: str) -> int:
    m = re.fullmatch(r"-?\d+(?:\.(\d+))?", v)
    return len(m.group(1) or "") if m else -1


def assert_within_printed(ref: Path, new: Path) -> int:
    """Columns equal within one unit of the last printed digit; returns the rows compared."""
    a, b = _columns(ref), _columns(new)
    assert list(a) == list(b), f"{new.name}: columns differ"
    for name, col in a.items():
        other = b[name]
        assert len(col) == len(other), f"{new.name}: {name} has {len(other)} rows, not {len(col)}"
        for k, (x, y) in enumerate(zip(col, other, strict=True)):
            if x == y:
                continue
            dec = _decimals(x)
            assert dec >= 0 and _decimals(y) == dec, f"{new.name} {name} row {k}: {x} vs {y}"
            assert abs(float(x) - float(y)) <= 1.0001 * 10.0**-dec, (
                f"{new.name} {name} row {k}: {x} vs {y}"
            )
    return len(next(iter(a.values())))


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    out = {}
    for label, fn in (("reference", run_forward_reference), ("compiled", run_forward)):
        d = tmp_path_factory.mktemp(label)
        mp = pytest.MonkeyPatch()
        mp.setattr(solve_stage, "run_forward", fn)
        try:
            out[label] = (d, process_file(SHORT, d, config_file=SHORT.with_suffix(".toml")))
        finally:
            mp.undo()
    return out


@pytest.mark.parametrize("table", CSVS)
def test_compiled_filter_reproduces_the_python_loop(outputs, table):
    (ref_dir, _), (new_dir, _) = outputs["reference"], outputs["compiled"]
    name = f"short.{table}.csv"
    n = assert_within_printed(ref_dir / name, new_dir / name)
    assert n > 100  # a real comparison, not two empty tables


def test_compiled_filter_counts_match(outputs):
    ref, new = outputs["reference"][1], outputs["compiled"][1]
    for key in ("epochs", "updates", "segments"):
        assert new[key] == ref[key], key
    assert ref["updates"]["gnss_pos"]["used"] > 100  # the update path was taken
    assert np.allclose(
        list(new["nis_rms"].values()), list(ref["nis_rms"].values()), rtol=1e-9, atol=0
    )


def test_printed_precision_check_can_fail(tmp_path):
    a = tmp_path / "a.csv"
    b = tmp_path / "b.csv"
    a.write_text("x,y\n1.2345,2.0\n")
    b.write_text("x,y\n1.2347,2.0\n")
    with pytest.raises(AssertionError, match="x row 0"):
        assert_within_printed(a, b)
    b.write_text("x,y\n1.2346,2.0\n")
    assert assert_within_printed(a, b) == 1


def _glitched_outputs(tmp_path, fn):
    """short.bin with its GNSS positions 150 m off for 40 s: fixes rejected, then (the offset
    being consistent) a reset; processed with the given run_forward."""
    from sinsnav.outputs import write_all
    from sinsnav.pipeline import process_stream, resolve_config
    from sinsnav.readers import read_log

    stream = read_log(SHORT)
    g = stream.primary_gnss()
    sel = (g.t > g.t[0] + 80.0) & (g.t < g.t[0] + 120.0)
    g.lat_deg[sel] += 150.0 / 111e3
    assert stream.primary_gnss().lat_deg[sel][0] == g.lat_deg[sel][0]  # the stream's own data
    mp = pytest.MonkeyPatch()
    mp.setattr(solve_stage, "run_forward", fn)
    try:
        res = process_stream(
            stream, resolve_config(stream, ProcessOptions(config_file=SHORT.with_suffix(".toml")))
        )
    finally:
        mp.undo()
    write_all(res, tmp_path, "short")
    return res.summary


def test_compiled_filter_reproduces_rejections_and_resets(tmp_path):
    (tmp_path / "ref").mkdir()
    (tmp_path / "new").mkdir()
    ref = _glitched_outputs(tmp_path / "ref", run_forward_reference)
    new = _glitched_outputs(tmp_path / "new", run_forward)
    pos = ref["updates"]["gnss_pos"]
    assert pos["rejected"] > 0 and pos["resets"] > 0, pos  # the paths under test were taken
    assert new["updates"] == ref["updates"]
    for table in CSVS:
        name = f"short.{table}.csv"
        assert_within_printed(tmp_path / "ref" / name, tmp_path / "new" / name)
