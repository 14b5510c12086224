"""ROS 2 bags -> the common stream, format ``ros2-bag``: bag folders (``metadata.yaml`` with
sqlite3 or mcap storage), bare ``.db3`` files, and bare ``.mcap`` files with ROS 2 (CDR)
messages, from rosbag2 or any other MCAP producer.

The message types, frames, clocks and options are those of :mod:`sinsnav.readers.ros`,
which does the work (its vectorised CDR decoders). An intact file is read through rosbags (its
index). An ``.mcap`` file rosbags cannot open (cut off, no footer or summary, damaged index) is
read record by record with the mcap library up to the first damaged record, with a warning;
only channels with ``cdr`` message encoding are read. ``stream.meta["storage"]`` says which
container it was.

Writing a stream as ROS 2 bags: :func:`sinsnav.writers.ros.write_ros2_bag` and
:func:`~sinsnav.writers.ros.write_mcap_ros2`. (The processing results as MCAP with
Foxglove's schemas: :mod:`sinsnav.outputs.mcap`.)
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from ...errors import LogReadError, SinsnavError
from ...types import LogStream
from ..common import Notes, read_head
from . import stream as _stream
from .decode import DAMAGE_ERRORS, FORMAT_ROS2
from .stream import _size, _wanted, build_stream
from .decode import MCAP_MAGIC, SQLITE_MAGIC, RawTopic, _fill, _ros2_name

FORMAT_NAME = FORMAT_ROS2


def sniff(path: str | Path, head: bytes) -> bool:
    """A ROS 2 bag folder (it holds ``metadata.yaml``), its ``metadata.yaml``, an MCAP file
    (magic), or a ``.db3`` SQLite file."""
    p = Path(path)
    if p.is_dir():
        return (p / "metadata.yaml").is_file()
    if p.name == "metadata.yaml":
        return True
    return head.startswith(MCAP_MAGIC) or (head.startswith(SQLITE_MAGIC)
                                           and p.suffix.lower() == ".db3")


def _storage(p: Path) -> str:
    if p.is_dir():
        kinds = {f.suffix.lower() for f in p.iterdir() if f.is_file()}
        return "folder, " + ("mcap" if ".mcap" in kinds else "sqlite3" if ".db3" in kinds
                             else "unknown storage")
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
    if p.is_file():
        head = read_head(p, 16)
        if not head.startswith((MCAP_MAGIC, SQLITE_MAGIC)):
            raise LogReadError(f"not a ROS 2 bag file (it starts with {head[:8]!r}, neither "
                               "MCAP nor SQLite)", p)
    elif not (p / "metadata.yaml").is_file():
        raise LogReadError("a folder without metadata.yaml is not a ROS 2 bag", p)
    notes = Notes(p)
    wanted = _wanted(options)
    try:
        try:
            topics, meta = read_ros2_topics(p, notes, wanted)
        except LogReadError as err:
            if not head.startswith(MCAP_MAGIC):
                raise
            # not a rosbag2 MCAP (another profile), or damaged: record by record, which
            # says so where it finds damage
            topics, meta = read_mcap_stream(p, notes, wanted)
            meta["read_with"] = f"mcap library (rosbags: {err.detail})"
            enc = {t.dialect for t in topics.values()}
            if topics and "cdr" not in enc:
                own = any(t.startswith("/sinsnav/") for t in topics)
                raise LogReadError(
                    ("a sinsnav output file (MCAP with Foxglove's JSON schemas), not a log"
                     if own else
                     f"no ROS 2 (cdr) channels in this MCAP file (message encodings: "
                     f"{', '.join(sorted(enc))}): not a ROS 2 log"), p) from None
    except SinsnavError:
        raise
    except DAMAGE_ERRORS as err:
        raise LogReadError(f"the bag is damaged ({type(err).__name__}: {err})", p) from err
    meta["file_size"] = _size(p)
    meta["storage"] = _storage(p)
    return build_stream(p, FORMAT_NAME, topics, meta, notes, imu, options)


def log_config(stream: LogStream) -> dict[str, dict[str, Any]]:
    return _stream.log_config(stream)


__all__ = ["FORMAT_NAME", "log_config", "read", "sniff"]


def read_ros2_topics(path: Path, notes: Notes, wanted: Callable[[str, str], bool]
                     ) -> tuple[dict[str, RawTopic], dict]:
    """The messages of the wanted (topic, type) connections of a ROS 2 bag (folder, .db3 or
    .mcap) through rosbags. Every rosbags error is re-raised as LogReadError."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    topics: dict[str, RawTopic] = {}
    meta: dict[str, Any] = {}
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as r:
            ts = r.typestore
            all_conns = list(r.connections)
            distro = [getattr(x, "ros_distro", None) for x in r.readers]
            meta["ros_distro"] = next((str(d) for d in distro if d), None)
            chosen = [c for c in all_conns if wanted(c.topic, c.msgtype)]
            for c in all_conns:
                t = topics.get(c.topic)
                if t is None:
                    topics[c.topic] = RawTopic(topic=c.topic, msgtype=c.msgtype, dialect="cdr",
                                               count=int(c.msgcount))
                else:
                    t.count += int(c.msgcount)
            chunks: dict[str, list[bytes]] = {}
            times: dict[str, list[int]] = {}
            if chosen:
                for c, tstamp, raw in r.messages(connections=chosen):
                    chunks.setdefault(c.topic, []).append(bytes(raw))
                    times.setdefault(c.topic, []).append(tstamp)
    except SinsnavError:
        raise
    except Exception as err:  # rosbags (and sqlite, yaml, zstd) raise many types when damaged
        raise LogReadError(f"cannot read the ROS 2 bag: {type(err).__name__}: {err}",
                           path) from err
    for name, raws in chunks.items():
        t = topics[name]
        _fill(t, raws, times[name])
        t.deserialize = _cdr_deserializer(ts, t.msgtype)
    return topics, meta


def _cdr_deserializer(ts: Any, typ: str) -> Callable[[bytes], Any]:
    return lambda raw: ts.deserialize_cdr(raw, typ)


def read_mcap_stream(path: Path, notes: Notes, wanted: Callable[[str, str], bool]
                     ) -> tuple[dict[str, RawTopic], dict]:
    """The messages of an MCAP file read record by record with the mcap library (no index,
    no footer needed), up to the first damaged record. ROS 2 (cdr) channels only."""
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    schemas: dict[int, tuple[str, str, str]] = {}
    channels: dict[int, tuple[str, str, str]] = {}
    raws: dict[str, list[bytes]] = {}
    times: dict[str, list[int]] = {}
    counts: dict[str, int] = {}
    n = 0
    problem = None
    try:
        with path.open("rb") as fh:
            for rec in StreamReader(fh, skip_magic=False).records:
                n += 1
                if isinstance(rec, Schema):
                    schemas[rec.id] = (rec.name, rec.encoding, rec.data.decode("utf-8", "replace"))
                elif isinstance(rec, Channel):
                    sch = schemas.get(rec.schema_id, ("", "", ""))
                    channels[rec.id] = (rec.topic, _ros2_name(sch[0]), rec.message_encoding)
                elif isinstance(rec, Message):
                    ch = channels.get(rec.channel_id)
                    if ch is None:
                        continue
                    counts[ch[0]] = counts.get(ch[0], 0) + 1
                    if ch[2] == "cdr" and wanted(ch[0], ch[1]):
                        raws.setdefault(ch[0], []).append(bytes(rec.data))
                        times.setdefault(ch[0], []).append(int(rec.log_time))
    except Exception as err:  # noqa: BLE001 - the mcap library raises many types here
        problem = f"{type(err).__name__}: {err}".rstrip(": ")
    if not n:
        raise LogReadError(f"no MCAP record could be read ({problem})", path)
    if problem:
        notes.add(f"the MCAP file is damaged or cut off after {n} records ({problem}): read "
                  "record by record, using the messages before")
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    for name, enc, text in schemas.values():
        if enc == "ros2msg" and text:
            try:
                ts.register(get_types_from_msg(text, _ros2_name(name)))
            except Exception:  # noqa: BLE001, S110 - a damaged schema: defaults stay
                pass
    topics: dict[str, RawTopic] = {}
    for topic, typ, enc in channels.values():
        if topic in topics:
            continue
        t = RawTopic(topic=topic, msgtype=typ, dialect="cdr" if enc == "cdr" else enc,
                     count=counts.get(topic, 0))
        if topic in raws:
            _fill(t, raws[topic], times[topic])
            t.deserialize = _cdr_deserializer(ts, typ)
        topics[topic] = t
    return topics, {"truncated": problem is not None, "mcap_records": n}
