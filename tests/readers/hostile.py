"""A corpus of crafted files (issue 14: hostile and careless input), generated, never
committed: decompression bombs in every container sinsnav reads, YAML alias bombs, SQLite
files with views and generated columns, FIFOs and devices where files are expected, ULog
formats that fan out, DataFlash FMT records that redefine FMT, a sparse multi-gigabyte file,
impossible GNSS values, oversized network models.

``build(folder)`` writes them all and returns ``{name: Case}``; each case says how to run it
(``sinsnav`` arguments) and what it must answer. Each file is a few KB (the sparse file is
3 GiB long but occupies a few KB on disk; the impossible-values logs are patched copies of
``sample_logs/short.bin``). ``python tests/readers/hostile.py DIR`` writes the corpus to DIR.

:func:`run_limited` runs a command in a subprocess under ``RLIMIT_AS`` and reports its exit
status, wall time, peak resident memory (``ru_maxrss`` of that child alone) and output.
"""

from __future__ import annotations

import bz2
import json
import os
import sqlite3
import struct
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SHORT = ROOT / "sample_logs" / "short.bin"
MIB = 1 << 20

ROS1_MAGIC = b"#ROSBAG V2.0\n"
MCAP_MAGIC = b"\x89MCAP0\r\n"


@dataclass
class Case:
    """One crafted input: ``args`` after ``sinsnav`` ({out} is replaced by the output
    folder), the message its one line must contain, and the environment it runs in."""

    args: list[str]
    expect: str
    env: dict[str, str] = field(default_factory=dict)
    as_gb: float = 1.5  # address-space limit (RLIMIT_AS)


def _zstd(data: bytes) -> bytes:
    try:
        from compression import zstd  # type: ignore[import-not-found]
    except ImportError:
        from backports import zstd  # type: ignore[import-not-found,no-redef]
    return zstd.compress(data)


# ---- ROS 1 --------------------------------------------------------------------------------


def _ros1_record(header: dict[str, bytes], data: bytes) -> bytes:
    h = b"".join(
        len(k.encode() + b"=" + v).to_bytes(4, "little") + k.encode() + b"=" + v
        for k, v in header.items()
    )
    return len(h).to_bytes(4, "little") + h + len(data).to_bytes(4, "little") + data


def ros1_chunk_bag(path: Path, compression: str, payload: bytes, claim: int) -> Path:
    head = _ros1_record(
        {
            "op": b"\x03",
            "index_pos": bytes(8),
            "conn_count": bytes(4),
            "chunk_count": (1).to_bytes(4, "little"),
        },
        b" " * 4000,
    )
    chunk = _ros1_record(
        {"op": b"\x05", "compression": compression.encode(), "size": claim.to_bytes(4, "little")},
        payload,
    )
    path.write_bytes(ROS1_MAGIC + head + chunk)
    return path


# ---- MCAP ---------------------------------------------------------------------------------


def _rec(op: int, body: bytes) -> bytes:
    return bytes([op]) + len(body).to_bytes(8, "little") + body


def _s(text: str) -> bytes:
    b = text.encode()
    return len(b).to_bytes(4, "little") + b


def _mcap_channel() -> bytes:
    schema = _rec(
        0x03, (1).to_bytes(2, "little") + _s("sensor_msgs/msg/Imu") + _s("ros2msg") + _s("")
    )
    channel = _rec(
        0x04,
        (1).to_bytes(2, "little")
        + (1).to_bytes(2, "little")
        + _s("/imu")
        + _s("cdr")
        + (0).to_bytes(4, "little"),
    )
    return schema + channel


def _mcap_message(t: int) -> bytes:
    return _rec(
        0x05,
        (1).to_bytes(2, "little")
        + bytes(4)
        + t.to_bytes(8, "little")
        + t.to_bytes(8, "little")
        + b"\0",
    )


def mcap_file(path: Path, records: bytes, compression: str = "", claim: int | None = None) -> Path:
    """An MCAP file whose data are ``records`` in one chunk (compressed as asked)."""
    data = _zstd(records) if compression == "zstd" else records
    size = len(records) if claim is None else claim
    chunk = _rec(
        0x06,
        bytes(8)
        + bytes(8)
        + size.to_bytes(8, "little")
        + bytes(4)
        + _s(compression)
        + len(data).to_bytes(8, "little")
        + data,
    )
    header = _rec(0x01, _s("ros2") + _s("hostile"))
    footer = _rec(0x02, bytes(8) + bytes(8) + bytes(4))
    path.write_bytes(MCAP_MAGIC + header + chunk + _rec(0x0F, bytes(4)) + footer + MCAP_MAGIC)
    return path


# ---- ROS 2 folders ------------------------------------------------------------------------


def _metadata(files: list[str], storage: str, mode: str = "", distro: str = "humble") -> str:
    comp = f"  compression_format: zstd\n  compression_mode: {mode}\n" if mode else ""
    return (
        "rosbag2_bagfile_information:\n  version: 8\n"
        f"  storage_identifier: {storage}\n  relative_file_paths: {json.dumps(files)}\n"
        "  duration: {nanoseconds: 1}\n  starting_time: {nanoseconds_since_epoch: 0}\n"
        "  message_count: 1\n  topics_with_message_count: []\n"
        f"  ros_distro: {distro}\n{comp}"
    )


def db3_file(
    path: Path,
    blobs: list[bytes],
    topics_view: bool = False,
    recursive_schema: bool = False,
    generated: bool = False,
    msgtype: str = "sensor_msgs/msg/Imu",
) -> Path:
    con = sqlite3.connect(path)
    con.execute(
        "CREATE TABLE topics_t(id INTEGER PRIMARY KEY, name TEXT, type TEXT, "
        "serialization_format TEXT, offered_qos_profiles TEXT)"
    )
    con.execute("INSERT INTO topics_t VALUES (1, '/imu', ?, 'cdr', '')", (msgtype,))
    if topics_view:  # a view that never ends
        con.execute(
            "CREATE VIEW topics AS WITH RECURSIVE r(x) AS (SELECT 1 UNION ALL "
            "SELECT x + 1 FROM r) SELECT x AS id, '/imu' AS name, "
            "'sensor_msgs/msg/Imu' AS type, 'cdr' AS serialization_format FROM r"
        )
    else:
        con.execute("ALTER TABLE topics_t RENAME TO topics")
    con.execute(
        "CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER, timestamp INTEGER"
        + ("" if generated else ", data BLOB")
        + ")"
    )
    if recursive_schema:
        con.execute(
            "CREATE VIEW schema AS WITH RECURSIVE r(x) AS (SELECT 1 UNION ALL "
            "SELECT x + 1 FROM r) SELECT x AS schema_version, 'x' AS ros_distro FROM r"
        )
    for i, b in enumerate(blobs):
        if generated:
            con.execute("INSERT INTO messages(topic_id, timestamp) VALUES (1, ?)", (i,))
        else:
            con.execute("INSERT INTO messages(topic_id, timestamp, data) VALUES (1, ?, ?)", (i, b))
    if generated:  # added after the rows: SQLite computes the 200 MB value per row inserted
        con.execute(
            "ALTER TABLE messages ADD COLUMN "
            "data BLOB GENERATED ALWAYS AS (hex(zeroblob(100000000))) VIRTUAL"
        )
    con.commit()
    con.close()
    return path


def bag_folder(
    folder: Path,
    storage_files: dict[str, bytes | Path | None],
    storage: str,
    mode: str = "",
    metadata: str | None = None,
) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for name, content in storage_files.items():
        p = folder / name
        if isinstance(content, bytes):
            p.write_bytes(content)
        elif isinstance(content, Path):
            content.rename(p)
        else:
            os.mkfifo(p)
    (folder / "metadata.yaml").write_text(
        metadata if metadata is not None else _metadata(list(storage_files), storage, mode)
    )
    return folder


def alias_bomb() -> str:
    lines = ['  l0: &l0 "lol"']
    for k in range(1, 12):
        lines.append(f"  l{k}: &l{k} [{', '.join([f'*l{k - 1}'] * 9)}]")
    return (
        "rosbag2_bagfile_information:\n  version: 8\n  storage_identifier: sqlite3\n"
        "  relative_file_paths: [b.db3]\n  bomb:\n"
        + "\n".join("  " + x for x in lines)
        + "\n  ros_distro: *l11\n"
    )


# ---- ULog, DataFlash ----------------------------------------------------------------------


def _ulog_msg(t: bytes, body: bytes) -> bytes:
    return len(body).to_bytes(2, "little") + t + body


def ulog_fanout(path: Path) -> Path:
    """Formats that nest 255-wide arrays of each other (the 139-byte class of the issue)."""
    body = b"ULog\x01\x12\x35\x01" + bytes(8)
    body += _ulog_msg(b"F", b"t0:uint8_t[255] a;")
    for k in range(1, 5):
        body += _ulog_msg(b"F", f"t{k}:t{k - 1}[255] a;".encode())
    body += _ulog_msg(b"A", b"\x00" + (1).to_bytes(2, "little") + b"t4")
    path.write_bytes(body)
    return path


def _fmt(mtype: int, length: int, name: bytes, fmt: bytes, cols: bytes) -> bytes:
    return (
        bytes([0xA3, 0x95, 0x80, mtype, length])
        + name.ljust(4, b"\0")
        + fmt.ljust(16, b"\0")
        + cols.ljust(64, b"\0")
    )


def dataflash_fmt_on_fmt(path: Path) -> Path:
    """An FMT record that redefines FMT as 5 bytes, then 2 MB of 5-byte "FMT" records."""
    data = _fmt(0x80, 89, b"FMT", b"BBnNZ", b"Type,Length,Name,Format,Columns")
    data += _fmt(0x80, 5, b"FMT", b"BB", b"Type,Length")
    data += bytes([0xA3, 0x95, 0x80, 0x81, 0x05]) * (400_000)
    path.write_bytes(data)
    return path


def dataflash_sparse(path: Path, size: int = 3 << 30) -> Path:
    """A DataFlash header, then a hole to ``size`` bytes (a few KB on disk)."""
    with path.open("wb") as fh:
        fh.write(_fmt(0x80, 89, b"FMT", b"BBnNZ", b"Type,Length,Name,Format,Columns"))
        fh.truncate(size)
    return path


def dataflash_impossible_gps(path: Path, every: int = 1) -> Path:
    """``sample_logs/short.bin`` with the latitude of every ``every``-th GPS record set to
    2^31 - 1 (214.7 deg) and its altitude to 2^31 - 1 cm (21,474 km)."""
    import numpy as np

    from sinsnav.readers import dataflash as df

    log = df.index_log(SHORT)
    buf = bytearray(SHORT.read_bytes())
    f = log.formats["GPS"]
    sizes = [np.dtype(df.FORMAT_CHARS[c][0]).itemsize for c in f.format]
    at = {c: 3 + sum(sizes[: f.columns.index(c)]) for c in ("Lat", "Alt")}
    for o in log.offsets("GPS")[::every].tolist():
        buf[o + at["Lat"] : o + at["Lat"] + 4] = struct.pack("<i", 2**31 - 1)
        buf[o + at["Alt"] : o + at["Alt"] + 4] = struct.pack("<i", 2**31 - 1)
    path.write_bytes(bytes(buf))
    return path


# ---- network models -----------------------------------------------------------------------


def model_file(path: Path, n: int, in_scale: float = 1.0) -> Path:
    path.write_text(
        json.dumps(
            {
                "format": "sinsnav-nn",
                "format_version": 1,
                "n_hidden": n,
                "activation": "tanh",
                "weights": {"w1": [0.5] * n, "b1": [0.0] * n, "w2": [0.1] * n, "b2": 0.0},
                "scaling": {
                    "in_offset": 0.0,
                    "in_scale": in_scale,
                    "out_offset": 0.0,
                    "out_scale": 1.0,
                },
                "units": {"input": "rad", "output": "rad"},
            }
        )
    )
    return path


# ---- the corpus ---------------------------------------------------------------------------


def build(d: Path) -> dict[str, Case]:
    """Write the crafted files into ``d`` and return the cases (``{out}``: the -o folder)."""
    d.mkdir(parents=True, exist_ok=True)
    P = ["process"]
    o = ["-o", "{out}"]
    zeros = bytes(100 * MIB)
    cases: dict[str, Case] = {}

    def log(name: str, path: Path, expect: str, *extra: str, **kw) -> None:
        cases[name] = Case([*P, str(path), *o, *extra], expect, **kw)

    bz = bz2.compress(zeros[: 20 * MIB])  # 49 bytes
    log(
        "ros1_bz2_claims_2gib",
        ros1_chunk_bag(d / "claim.bag", "bz2", bz, 2**31),
        "claims 2147483648 bytes",
    )
    log("ros1_bz2_bomb", ros1_chunk_bag(d / "bomb.bag", "bz2", bz, 200 * MIB), "decompression bomb")
    log(
        "ros1_bz2_lies",
        ros1_chunk_bag(d / "lies.bag", "bz2", bz2.compress(zeros[:MIB]), 1000),
        "more than the 1000 bytes it claims",
    )
    import lz4.frame

    log(
        "ros1_lz4_lies",
        ros1_chunk_bag(d / "lz4.bag", "lz4", lz4.frame.compress(zeros[:MIB]), 1000),
        "more than the 1000 bytes it claims",
    )
    log(
        "mcap_zstd_bomb",
        mcap_file(d / "bomb.mcap", _mcap_channel() + zeros, "zstd"),
        "decompression bomb",
    )
    log(
        "mcap_zstd_claims",
        mcap_file(d / "claims.mcap", _mcap_channel() + zeros[:MIB], "zstd", claim=2**40),
        "claims 1099511627776 bytes",
    )
    tiny = _mcap_channel() + b"".join(_mcap_message(k) for k in range(2000)) * 1000
    log("mcap_2m_tiny_messages", mcap_file(d / "tiny.mcap", tiny, "zstd"), "decompression bomb")
    log(
        "mcap_message_limit",
        mcap_file(
            d / "many.mcap", _mcap_channel() + b"".join(_mcap_message(k) for k in range(2000))
        ),
        "more than 1000 messages",
        env={"SINSNAV_MAX_MESSAGES": "1000"},
    )
    z = _zstd(zeros)
    log(
        "ros2_message_mode_bomb",
        bag_folder(d / "msgmode", {"b.db3": db3_file(d / "mm.db3", [z])}, "sqlite3", "message"),
        "decompression bomb",
    )
    log(
        "ros2_file_mode_bomb",
        bag_folder(d / "filemode", {"b.db3.zstd": z}, "sqlite3", "file"),
        "decompression bomb",
    )
    log(
        "ros2_mcap_message_mode_bomb",
        bag_folder(
            d / "mcapmsg",
            {
                "b.mcap": mcap_file(
                    d / "mm.mcap",
                    _mcap_channel() + _rec(0x05, (1).to_bytes(2, "little") + bytes(20) + z),
                )
            },
            "mcap",
            "message",
        ),
        "decompression bomb",
    )
    log(
        "ros2_yaml_alias_bomb",
        bag_folder(
            d / "alias", {"b.db3": db3_file(d / "al.db3", [])}, "sqlite3", metadata=alias_bomb()
        ),
        "anchors or aliases",
    )
    log(
        "db3_recursive_schema_view",
        db3_file(d / "view.db3", [b"\0" * 8], recursive_schema=True, msgtype="std_msgs/msg/Header"),
        "no IMU",
    )
    log(
        "db3_topics_recursive_view",
        db3_file(d / "tview.db3", [b"\0" * 8], topics_view=True),
        "'topics' is a view, not a table",
    )
    log(
        "db3_generated_column",
        db3_file(d / "gen.db3", [b""] * 50, generated=True),
        "generated columns",
    )
    log(
        "db3_work_limit",
        db3_file(d / "work.db3", [b"\0" * 8] * 20000),
        "SQLite steps",
        env={"SINSNAV_MAX_SQLITE_STEPS": "100000"},
    )
    os.mkfifo(d / "fifo.bin")
    log("fifo_log", d / "fifo.bin", "FIFO")
    log("fifo_config", SHORT, "FIFO", "--config", str(d / "fifo.bin"))
    log("dev_zero_config", SHORT, "character device", "--config", "/dev/zero")
    log("fifo_model", SHORT, "FIFO", "--nn", str(d / "fifo.bin"))
    log(
        "fifo_metadata",
        bag_folder(d / "fifometa", {"b.db3": db3_file(d / "fm.db3", [])}, "sqlite3", metadata="")
        / "metadata.yaml",
        "FIFO",
    )
    (d / "fifometa" / "metadata.yaml").unlink()
    os.mkfifo(d / "fifometa" / "metadata.yaml")
    log("fifo_storage_file", bag_folder(d / "fifostore", {"b.db3": None}, "sqlite3"), "FIFO")
    log("ulog_fanout", ulog_fanout(d / "fanout.ulg"), "expands to more than")
    log(
        "dataflash_fmt_redefines_fmt",
        dataflash_fmt_on_fmt(d / "fmtfmt.bin"),
        "not an ArduPilot DataFlash log",
    )
    log(
        "dataflash_sparse_3gib",
        dataflash_sparse(d / "sparse.bin"),
        "not an ArduPilot DataFlash log",
        as_gb=1.5 + 3.0,
    )
    log(
        "gps_all_impossible",
        dataflash_impossible_gps(d / "impossible.bin"),
        "no usable GNSS fix: GPS[0]: 895 of 895 samples refused as impossible",
    )
    log(
        "model_20000_units",
        SHORT,
        "more than the 1000 hidden units",
        "--nn",
        str(model_file(d / "big.json", 20000)),
    )
    log(
        "model_tiny_in_scale",
        SHORT,
        "in_scale is 1e-308",
        "--nn",
        str(model_file(d / "tiny.json", 10, 1e-308)),
    )
    return cases


def run_limited(
    argv: list[str],
    as_gb: float,
    env: dict[str, str] | None = None,
    timeout: float = 120.0,
    cwd: Path | None = None,
) -> dict:
    """Run ``argv`` under an address-space limit; exit status, wall time, the child's peak
    resident memory (MB) and its output. Each call runs in its own helper process, so that
    the peak is this command's alone."""
    code = (
        "import json, resource, subprocess, sys, time\n"
        "lim = int(float(sys.argv[1]) * 2**30)\n"
        "t = time.monotonic()\n"
        "p = subprocess.run(sys.argv[3:], capture_output=True, text=True, timeout=float("
        "sys.argv[2]), preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_AS, (lim, lim)))\n"
        "ru = resource.getrusage(resource.RUSAGE_CHILDREN)\n"
        "print(json.dumps({'rc': p.returncode, 'wall_s': time.monotonic() - t, "
        "'peak_mb': ru.ru_maxrss / 1024, 'stdout': p.stdout, 'stderr': p.stderr}))\n"
    )
    full_env = {**os.environ, **(env or {})}
    out = subprocess.run(
        [sys.executable, "-c", code, str(as_gb), str(timeout), *argv],
        capture_output=True,
        text=True,
        env=full_env,
        cwd=cwd,
        check=False,
    )
    if out.returncode != 0:
        raise RuntimeError(out.stderr)
    return json.loads(out.stdout)


def sinsnav_argv(args: list[str]) -> list[str]:
    code = "import sys; from sinsnav.cli.main import main; sys.argv[0] = 'sinsnav'; main()"
    return [sys.executable, "-c", code, *args]


if __name__ == "__main__":
    folder = Path(sys.argv[1])
    t0 = time.monotonic()
    built = build(folder)
    print(f"{len(built)} cases in {folder} ({time.monotonic() - t0:.1f} s)")
