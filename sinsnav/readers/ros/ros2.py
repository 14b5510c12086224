"""ROS 2 bags -> the common stream, format ``ros2-bag``: bag folders (``metadata.yaml`` with
sqlite3 or mcap storage, uncompressed or zstd-compressed per message or per file), bare
``.db3`` files, and bare ``.mcap`` files with ROS 2 (CDR) messages, from rosbag2 or any other
MCAP producer.

The message types, frames, clocks and options are those of :mod:`sinsnav.readers.ros`,
which does the work (its vectorised CDR decoders). The containers are read by our own code,
bounded by :mod:`sinsnav.limits` (files from strangers): ``metadata.yaml`` by a YAML safe
load that refuses anchors and aliases (:func:`load_metadata`), ``.db3`` files through a
read-only SQLite connection with a work limit (:mod:`.sqlite`), ``.mcap`` files by a walk over
their records that needs no index or footer (:mod:`.mcap_scan`: a file cut off is read up to
the cut, with a warning); only channels with ``cdr`` message encoding are read. rosbags gives
the message types (its type store, with the definitions the bag carries registered).
``stream.meta["storage"]`` says which container it was.

Writing a stream as ROS 2 bags: :func:`sinsnav.writers.ros.write_ros2_bag` and
:func:`~sinsnav.writers.ros.write_mcap_ros2`. (The processing results as MCAP with
Foxglove's schemas: :mod:`sinsnav.outputs.mcap`.)
"""

from __future__ import annotations

import contextlib
import tempfile
from collections.abc import Callable
from pathlib import Path, PurePath
from typing import Any

from ...errors import LogReadError, SinsnavError
from ...files import check_regular, read_regular
from ...limits import MAX_METADATA_BYTES, Budget, LimitError, decompress_file
from ...types import LogStream
from ..common import Notes, read_head
from . import stream as _stream
from .decode import DAMAGE_ERRORS, FORMAT_ROS2, MCAP_MAGIC, SQLITE_MAGIC, RawTopic, _ros2_name
from .mcap_scan import McapScan
from .sqlite import read_db3
from .stream import _size, _wanted, build_stream

FORMAT_NAME = FORMAT_ROS2


def sniff(path: str | Path, head: bytes) -> bool:
    """A ROS 2 bag folder (it holds ``metadata.yaml``), its ``metadata.yaml``, an MCAP file
    (magic), or a ``.db3`` SQLite file."""
    p = Path(path)
    if p.is_dir():
        return (p / "metadata.yaml").is_file()
    if p.name == "metadata.yaml":
        return True
    return head.startswith(MCAP_MAGIC) or (
        head.startswith(SQLITE_MAGIC) and p.suffix.lower() == ".db3"
    )


def _storage(p: Path) -> str:
    if p.is_dir():
        kinds = {f.suffix.lower() for f in p.iterdir() if f.is_file()}
        return "folder, " + (
            "mcap" if ".mcap" in kinds else "sqlite3" if ".db3" in kinds else "unknown storage"
        )
    return "mcap file" if p.suffix.lower() == ".mcap" else "sqlite3 file"


def read(path: str | Path, imu: int | None = None, **options: Any) -> LogStream:
    """Read a ROS 2 bag (folder, ``metadata.yaml``, ``.db3`` or ``.mcap``); options as
    :func:`sinsnav.readers.read`."""
    p = Path(path)
    if not p.exists():
        raise LogReadError("no such file or folder", p)
    if p.is_file() and p.name == "metadata.yaml":
        p = p.parent
    head = b""
    if not p.is_dir():
        check_regular(p, LogReadError, "log file")
        head = read_head(p, 16)
        if not head.startswith((MCAP_MAGIC, SQLITE_MAGIC)):
            raise LogReadError(
                f"not a ROS 2 bag file (it starts with {head[:8]!r}, neither MCAP nor SQLite)", p
            )
    elif not (p / "metadata.yaml").is_file():
        raise LogReadError("a folder without metadata.yaml is not a ROS 2 bag", p)
    notes = Notes(p)
    try:
        topics, meta = read_ros2_topics(p, notes, _wanted(options))
    except SinsnavError:
        raise
    except DAMAGE_ERRORS as err:
        raise LogReadError(f"the bag is damaged ({type(err).__name__}: {err})", p) from err
    enc = {t.dialect for t in topics.values()}
    if topics and "cdr" not in enc:
        own = any(t.startswith("/sinsnav/") for t in topics)
        raise LogReadError(
            (
                "a sinsnav output file (MCAP with Foxglove's JSON schemas), not a log"
                if own
                else f"no ROS 2 (cdr) channels in this file (message encodings: "
                f"{', '.join(sorted(enc))}): not a ROS 2 log"
            ),
            p,
        )
    meta["file_size"] = _size(p)
    meta["storage"] = _storage(p)
    return build_stream(p, FORMAT_NAME, topics, meta, notes, imu, options)


def log_config(stream: LogStream) -> dict[str, dict[str, Any]]:
    return _stream.log_config(stream)


__all__ = ["FORMAT_NAME", "load_metadata", "log_config", "read", "sniff"]


def load_metadata(path: Path) -> dict[str, Any]:
    """``metadata.yaml``'s ``rosbag2_bagfile_information``: a bounded regular file, YAML safe
    load, anchors and aliases refused (rosbag2 never writes them; an alias bomb would expand
    exponentially wherever a value is used)."""
    from ruamel.yaml import YAML
    from ruamel.yaml.error import YAMLError
    from ruamel.yaml.events import AliasEvent

    text = read_regular(path, MAX_METADATA_BYTES, LogReadError, "metadata file")
    yaml = YAML(typ="safe")
    try:
        for ev in yaml.parse(text):
            if isinstance(ev, AliasEvent) or getattr(ev, "anchor", None) is not None:
                raise LogReadError(
                    "metadata.yaml uses YAML anchors or aliases, which rosbag2 "
                    "never writes: refused",
                    path,
                )
        doc = yaml.load(text)
    except YAMLError as err:
        raise LogReadError(
            f"metadata.yaml is not valid YAML: {' '.join(str(err).split())}", path
        ) from err
    except RecursionError as err:
        raise LogReadError("metadata.yaml nests too deeply: refused", path) from err
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise LogReadError("metadata.yaml has no rosbag2_bagfile_information", path)
    return info


def _folder_files(folder: Path, info: dict[str, Any]) -> tuple[list[Path], str | None, str]:
    """The storage files a bag folder's metadata names, its compression mode and format."""
    rel = info.get("relative_file_paths")
    if not isinstance(rel, list) or not rel or not all(isinstance(x, str) for x in rel):
        raise LogReadError(
            "metadata.yaml lists no storage files (relative_file_paths)", folder / "metadata.yaml"
        )
    files = [folder / PurePath(x).name for x in rel]  # never outside the folder
    for f in files:
        check_regular(f, LogReadError, "storage file")
    mode = str(info.get("compression_mode") or "").lower()
    mode_ = None if mode in ("", "none") else mode
    fmt = str(info.get("compression_format") or "")
    if mode_ and (mode_ not in ("message", "file") or fmt != "zstd"):
        raise LogReadError(
            f"compression {fmt!r} in mode {mode!r} is not supported (rosbag2 "
            "writes zstd per message or per file)",
            folder / "metadata.yaml",
        )
    return files, mode_, fmt


def read_ros2_topics(
    path: Path, notes: Notes, wanted: Callable[[str, str], bool]
) -> tuple[dict[str, RawTopic], dict]:
    """The messages of the wanted (topic, type) connections of a ROS 2 bag (folder, .db3 or
    .mcap), within the limits of :mod:`sinsnav.limits`."""
    budget = Budget(path)
    meta: dict[str, Any] = {}
    if path.is_dir():
        info = load_metadata(path / "metadata.yaml")
        d = info.get("ros_distro")
        meta["ros_distro"] = d if isinstance(d, str) else None  # never str() of a YAML object
        files, mode, _ = _folder_files(path, info)
    else:
        files, mode = [path], None
    with tempfile.TemporaryDirectory(prefix="sinsnav-ros2-") as tmp:
        if mode == "file":  # each storage file compressed whole: unpack it, bounded
            files = [decompress_file("zstd", f, Path(tmp, f.stem), budget) for f in files]
        parts = [
            _read_storage(f, notes, wanted, budget, "zstd" if mode == "message" else None, meta)
            for f in files
        ]
    topics = _merge([t for t, _ in parts])
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    for typ, text in [d for _, defs in parts for d in defs]:
        with contextlib.suppress(Exception):  # a damaged definition: the defaults stay
            ts.register(get_types_from_msg(text, _ros2_name(typ)))
    for t in topics.values():
        if t.offs.size:
            t.deserialize = _cdr_deserializer(ts, t.msgtype)
    return topics, meta


def _read_storage(
    f: Path,
    notes: Notes,
    wanted: Callable[[str, str], bool],
    budget: Budget,
    message_compression: str | None,
    meta: dict[str, Any],
) -> tuple[dict[str, RawTopic], list[tuple[str, str]]]:
    head = read_head(f, 16)
    if head.startswith(SQLITE_MAGIC):
        meta["read_with"] = "sqlite3"
        return read_db3(f, wanted, budget, message_compression)
    if not head.startswith(MCAP_MAGIC):
        raise LogReadError(
            f"a storage file that is neither SQLite nor MCAP (it starts with {head[:8]!r})", f
        )
    scan = McapScan(f, notes, wanted, budget, message_compression)
    try:
        m = scan.scan_file(f)
    except LimitError:
        raise
    except ValueError as err:
        raise LogReadError(str(err), f) from err
    meta["read_with"] = "mcap records"
    meta["truncated"] = bool(meta.get("truncated")) or m["truncated"]
    meta["mcap_records"] = meta.get("mcap_records", 0) + m["mcap_records"]
    return scan.topics(), scan.msgdefs()


def _merge(parts: list[dict[str, RawTopic]]) -> dict[str, RawTopic]:
    """Topics of several storage files as one (a bag split into files)."""
    if len(parts) == 1:
        return parts[0]
    from .decode import _fill

    out: dict[str, RawTopic] = {}
    for topics in parts:
        for name, t in topics.items():
            o = out.get(name)
            if o is None:
                out[name] = t
                continue
            count = o.count + t.count
            if t.offs.size:
                raws = [o.raw(i) for i in range(o.offs.size)] + [
                    t.raw(i) for i in range(t.offs.size)
                ]
                times = o.recv_ns.tolist() + t.recv_ns.tolist()
                _fill(o, raws, times)
            o.count = count
    return out


def _cdr_deserializer(ts: Any, typ: str) -> Callable[[bytes], Any]:
    return lambda raw: ts.deserialize_cdr(raw, typ)
