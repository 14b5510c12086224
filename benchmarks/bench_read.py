"""Time sinsnav's DataFlash reader against pymavlink's DFReader (records per second).

    python benchmarks/bench_read.py [LOG] [--tile N]

LOG defaults to the largest ArduPilot log of the test corpus (tests/data/corpus.txt: from
$SINSNAV_TEST_DATA, else pooch's cache or download). ``--tile N`` also times a
synthetic log made of the real one's data records repeated N times (time stamps shifted so
the time line stays increasing), to show the rate at the size of an hour of fast logging;
pymavlink's figure there is extrapolated from its rate on the real log unless
``--pymavlink-tiled`` asks for the real thing (slow).

Figures: records/s = DataFlash records in the file / wall time, best of 3 (after one warm-up
run that loads numba's compiled kernels from the cache).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from sinsnav.readers import dataflash as df

TESTS = Path(__file__).resolve().parents[1] / "tests"  # the corpus registry and its fetcher


def corpus_default() -> Path:
    """The largest ArduPilot log of the corpus; exits with one line when it is not here."""
    sys.path.insert(0, str(TESTS))
    import corpus

    names = corpus.names("ardupilot", (".bin",))
    try:
        paths = [corpus.fetch(n) for n in names]
    except (corpus.Unavailable, corpus.Corrupt) as err:
        sys.exit(f"bench_read: no LOG given and no corpus ({err}): {corpus.HOW_TO}")
    return max(paths, key=lambda p: p.stat().st_size)


def best_of(fn, n: int = 3) -> float:
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def pymavlink_pass(path: Path) -> int:
    """What a pymavlink user does: index, then every message with every field read."""
    from pymavlink import DFReader

    r = DFReader.DFReader_binary(str(path))
    n = 0
    while True:
        m = r.recv_msg()
        if m is None:
            break
        for c in m._fieldnames:
            getattr(m, c)
        n += 1
    r.close()
    return n


def pymavlink_messages(path: Path) -> int:
    """pymavlink's best case: messages parsed, no field read."""
    from pymavlink import DFReader

    r = DFReader.DFReader_binary(str(path))
    n = 0
    while r.recv_msg() is not None:
        n += 1
    r.close()
    return n


def ours_decode_all(path: Path) -> int:
    log = df.index_log(path)
    for name in log.names():
        if log.formats[name].dtype is not None:
            log.columns(name)
    return log.record_count


def ours_stream(path: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        df.read(path)


def tile(path: Path, n: int, out: Path) -> int:
    """Write a log with the data records of ``path`` repeated n times; returns record count."""
    buf = np.fromfile(path, np.uint8)
    log = df.index_log(path)
    header_types = {"FMT", "FMTU", "UNIT", "MULT", "PARM"}
    head_parts, data_offs, data_lens = [], [], []
    for name in log.names():
        f = log.formats[name]
        offs = log.offsets(name)
        if name in header_types:
            head_parts.append((offs, f.length))
        else:
            data_offs.append(offs)
            data_lens.append(np.full(offs.size, f.length))

    def take(offs: np.ndarray, lens: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        order = np.argsort(offs)
        offs, lens = offs[order], lens[order]
        idx = np.concatenate([np.arange(o, o + ln) for o, ln in zip(offs, lens, strict=True)])
        return buf[idx], offs

    h_offs = np.concatenate([o for o, _ in head_parts])
    h_lens = np.concatenate([np.full(o.size, ln) for o, ln in head_parts])
    head, _ = take(h_offs, h_lens)
    d_offs = np.concatenate(data_offs)
    d_lens = np.concatenate(data_lens)
    order = np.argsort(d_offs)
    d_offs, d_lens = d_offs[order], d_lens[order]
    block, _ = take(d_offs, d_lens)
    starts = np.concatenate([[0], np.cumsum(d_lens)[:-1]])
    # byte positions of TimeUS (uint64 right after the header) in the data block
    has_us = np.array(
        [
            log.formats[log_name].has("TimeUS") and log.formats[log_name].format[0] == "Q"
            for log_name in (_name_of(log, o) for o in d_offs)
        ]
    )
    pos = starts[has_us] + 3
    cols = pos[:, None] + np.arange(8)
    t0 = block[cols].copy().view("<u8").reshape(-1)
    span = int(t0.max() - t0.min()) + 1_000_000
    parts = [head]
    for k in range(n):
        b = block.copy()
        b[cols] = (t0 + np.uint64(k * span)).view(np.uint8).reshape(-1, 8)
        parts.append(b)
    np.concatenate(parts).tofile(out)
    return int(h_offs.size + n * d_offs.size)


def _name_of(log: df.DataFlashLog, off: int) -> str:
    t = int(log.buf[off + 2])
    for name, f in log.formats.items():
        if f.type == t:
            return name
    raise KeyError(t)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("log", nargs="?", type=Path)
    ap.add_argument("--tile", type=int, default=40)
    ap.add_argument("--pymavlink-tiled", action="store_true")
    a = ap.parse_args()
    path = a.log or corpus_default()
    t_cold = time.perf_counter()
    n = ours_decode_all(path)
    t_cold = time.perf_counter() - t_cold
    ours_stream(path)
    print(f"log: {path.name}, {path.stat().st_size / 1e6:.2f} MB, {n} records")
    print(f"  first call (numba kernels from cache or compiled): {t_cold:.2f} s")
    t_idx = best_of(lambda: df.index_log(path))
    t_all = best_of(lambda: ours_decode_all(path))
    t_str = best_of(lambda: ours_stream(path))
    t_pm = best_of(lambda: pymavlink_pass(path), 1)
    t_pm0 = best_of(lambda: pymavlink_messages(path), 1)
    rows = [
        ("sinsnav index (walk records)", t_idx),
        ("sinsnav index + decode every type", t_all),
        ("sinsnav read() -> LogStream", t_str),
        ("pymavlink DFReader, every field", t_pm),
        ("pymavlink DFReader, messages only", t_pm0),
    ]
    for label, t in rows:
        print(f"  {label:36s} {t:8.3f} s  {n / t / 1e3:10.0f} k records/s")
    print(
        f"  speed-up, decode every type vs pymavlink every field: {t_pm / t_all:.0f}x, vs "
        f"messages only: {t_pm0 / t_all:.0f}x"
    )
    if a.tile > 1:
        with tempfile.TemporaryDirectory() as tmp:
            big = Path(tmp) / "tiled.bin"
            nt = tile(path, a.tile, big)
            size = big.stat().st_size / 1e6
            print(f"tiled x{a.tile}: {size:.1f} MB, {nt} records")
            t_all = best_of(lambda: ours_decode_all(big))
            t_str = best_of(lambda: ours_stream(big))
            print(
                f"  {'sinsnav index + decode every type':36s} {t_all:8.3f} s  "
                f"{nt / t_all / 1e3:10.0f} k records/s"
            )
            print(
                f"  {'sinsnav read() -> LogStream':36s} {t_str:8.3f} s  "
                f"{nt / t_str / 1e3:10.0f} k records/s"
            )
            if a.pymavlink_tiled:
                t_pm = best_of(lambda: pymavlink_pass(big), 1)
                print(
                    f"  {'pymavlink DFReader, every field':36s} {t_pm:8.3f} s  "
                    f"{nt / t_pm / 1e3:10.0f} k records/s"
                )
            else:
                print(
                    f"  pymavlink at its real-log rates would take about "
                    f"{nt / (n / t_pm0):.0f} s "
                    f"(messages only) to {nt / (n / t_pm):.0f} s (every field)"
                )
    return 0


if __name__ == "__main__":
    sys.exit(main())
