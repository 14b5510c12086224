"""pymavlink's DFReader as sinsnav's second DataFlash decoder (``--reader pymavlink``): the
same stream as sinsnav's own decoder on real logs, the same trajectory through ``process``,
and the automatic fallback (said in the stream's warnings and the summary) when sinsnav's
decoder refuses a file that pymavlink can read."""

from __future__ import annotations

import dataclasses
import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from sinsnav.cli.main import main
from sinsnav.errors import LogReadError
from sinsnav.readers import dataflash as df
from sinsnav.readers import read_log

C344 = "ardupilot/discuss_copter344rc1_pixhawk_log0036.bin"
LOITER = "ardupilot/erle_pxf_copter33dev_2014-11-06_Loiter_RTL.bin"
DUAL33 = "ardupilot/erle_pxf_copter33dev_2014-12-22_37_dualIMU.BIN"
TRUNC = "ardupilot/copter462_pixhawk4_truncated80k.bin"
SHORT = Path(__file__).resolve().parents[2] / "sample_logs" / "short.bin"
REAL = [C344, LOITER, DUAL33, TRUNC]


def _read(path: Path, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return read_log(path, **kw)


def _assert_same_series(a, b, same_file: bool = True) -> None:
    """Every field of two sensor series equal: arrays within float precision (they come out
    bit for bit equal: the same scaling arithmetic), everything else exactly."""
    for f in dataclasses.fields(a):
        if f.name == "source" and not same_file:
            continue
        va, vb = getattr(a, f.name), getattr(b, f.name)
        where = f"{a.name}.{f.name}"
        if isinstance(va, np.ndarray):
            assert va.shape == vb.shape and va.dtype == vb.dtype, where
            if va.dtype.kind == "f":
                np.testing.assert_allclose(
                    vb, va, rtol=1e-15, atol=0, equal_nan=True, err_msg=where
                )
            else:
                np.testing.assert_array_equal(vb, va, err_msg=where)
        else:
            assert va == vb, where


@pytest.mark.parametrize("name", REAL, ids=[n.rsplit("/", 1)[-1] for n in REAL])
def test_pymavlink_gives_the_same_stream(real_log, name: str) -> None:
    path = real_log(name)
    fast = _read(path)
    ref = _read(path, reader="pymavlink")
    assert fast.meta["decoder"] == "sinsnav" and ref.meta["decoder"] == "pymavlink"
    for kind in ("imus", "gnss", "mags", "baros", "attitude_ref"):
        sa, sb = getattr(fast, kind), getattr(ref, kind)
        assert [s.name for s in sa] == [s.name for s in sb], kind
        for a, b in zip(sa, sb, strict=True):
            _assert_same_series(a, b)
    assert len(fast.imus) >= 1 and len(fast.gnss) >= 1
    assert ref.params == fast.params and ref.firmware == fast.firmware
    assert ref.warnings == fast.warnings  # truncation of TRUNC included
    assert ref.meta["record_counts"] == fast.meta["record_counts"]
    assert ref.meta["truncated_at"] == fast.meta["truncated_at"]


def test_process_with_pymavlink_gives_the_same_trajectory(real_log, tmp_path: Path) -> None:
    c344 = real_log(C344)
    out = {}
    for reader in ("sinsnav", "pymavlink"):
        r = CliRunner().invoke(
            main, ["process", str(c344), "-o", str(tmp_path / reader), "--reader", reader, "-q"]
        )
        assert r.exit_code == 0, r.output
        prefix = tmp_path / reader / c344.stem
        out[reader] = (
            (prefix.parent / f"{prefix.name}.trajectory.csv").read_text(),
            json.loads((prefix.parent / f"{prefix.name}.summary.json").read_text()),
        )
    assert out["pymavlink"][0] == out["sinsnav"][0]
    s = out["pymavlink"][1]
    assert s["input"]["decoder"] == "pymavlink" and s["options"]["reader"] == "pymavlink"
    assert out["sinsnav"][1]["input"]["decoder"] == "sinsnav"
    assert "reader" not in out["sinsnav"][1]["options"]


def _refused_copy(tmp_path: Path) -> tuple[Path, Path]:
    """A DataFlash log sinsnav's decoder refuses (more than half its bytes are not records,
    here zeros after the data) and the same log without them."""
    clean = tmp_path / "clean.bin"
    clean.write_bytes(SHORT.read_bytes()[:300_000])
    cut = df.index_log(clean).truncated_at  # the last record is cut: drop it
    assert cut is not None
    head = clean.read_bytes()[:cut]
    clean.write_bytes(head)
    padded = tmp_path / "padded.bin"
    padded.write_bytes(head + bytes(400_000))
    return clean, padded


def test_fallback_to_pymavlink_when_refused(tmp_path: Path) -> None:
    clean, padded = _refused_copy(tmp_path)
    with pytest.raises(df.RefusedLog, match="are not DataFlash records"):
        df.index_log(padded)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        stream = read_log(padded)
    said = [str(w.message) for w in caught]
    assert any(
        "refused this file" in w and "decoded with pymavlink's DFReader" in w and "padded.bin" in w
        for w in said
    ), said
    assert stream.meta["decoder"] == "pymavlink"
    assert any("refused this file" in w for w in stream.warnings)
    fast = _read(clean)
    for a, b in zip(fast.imus + fast.gnss, stream.imus + stream.gnss, strict=True):
        _assert_same_series(a, b, same_file=False)


def test_fallback_is_in_the_summary(tmp_path: Path) -> None:
    """A refused log that pymavlink reads is processed, and its summary says how."""
    data = SHORT.read_bytes()
    padded = tmp_path / "padded.bin"
    padded.write_bytes(data + bytes(len(data) + 1000))
    r = CliRunner().invoke(main, ["process", str(padded), "-o", str(tmp_path / "o"), "-q"])
    assert r.exit_code == 0, r.output
    s = json.loads((tmp_path / "o" / "padded.summary.json").read_text())
    assert s["input"]["decoder"] == "pymavlink"
    assert any("decoded with pymavlink's DFReader instead" in n for n in s["notes"])


def test_refusal_stands_when_pymavlink_finds_no_data(tmp_path: Path) -> None:
    """An FMT record and then nothing that is a record: still refused, with sinsnav's
    reason."""
    fmt = SHORT.read_bytes()[:89]
    assert fmt[:3] == bytes((df.HEAD1, df.HEAD2, df.FMT_TYPE))
    bad = tmp_path / "bad.bin"
    bad.write_bytes(fmt + bytes(range(256)) * 40)
    with pytest.raises(LogReadError, match=r"bad\.bin: not an ArduPilot DataFlash log"):
        _read(bad)


def test_reader_pymavlink_errors_are_one_line(tmp_path: Path) -> None:
    text = tmp_path / "notes.bin"
    text.write_text("not a flight log\n" * 50)
    for path, needle in (
        (text, "not an ArduPilot DataFlash log"),
        (tmp_path / "none.bin", "no such file"),
    ):
        r = CliRunner().invoke(main, ["info", str(path), "--reader", "pymavlink"])
        assert r.exit_code == 1
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and needle in lines[0] and str(path) in lines[0], r.stderr
