"""rosbag2 ``.db3`` (sqlite3 storage) files, read through our own read-only SQLite connection:
every query runs under a progress handler with a work limit (a database whose tables are
views, recursive or not, cannot spin), blobs are capped at the chunk limit, only the tables
rosbag2 writes are read (``topics``, ``messages``, ``message_definitions``), and each must be
a real table. Compressed messages (rosbag2's "message" compression mode) are decompressed
within the limits of :mod:`sinsnav.limits`.
"""

from __future__ import annotations

import sqlite3
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ...errors import LogReadError
from ...limits import Budget, LimitError, decompress, max_chunk_bytes, max_sqlite_steps
from .decode import RawTopic, _fill

_STEP = 10_000  # SQLite virtual-machine instructions between two progress calls


class _Db:
    def __init__(self, path: Path) -> None:
        self.path = path
        self.limit = max_sqlite_steps()
        self.steps = 0
        self.con = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro&immutable=1", uri=True)
        self.con.set_progress_handler(self._progress, _STEP)
        self.con.setlimit(sqlite3.SQLITE_LIMIT_LENGTH, max_chunk_bytes())

    def _progress(self) -> int:
        self.steps += _STEP
        return 1 if self.steps > self.limit else 0

    def query(self, sql: str, args: tuple[Any, ...] = ()) -> sqlite3.Cursor:
        try:
            return self.con.execute(sql, args)
        except sqlite3.OperationalError as err:
            self.check(err)
            raise

    def check(self, err: BaseException) -> None:
        if self.steps > self.limit:
            raise LimitError(
                f"reading the database took more than {self.limit:.3g} SQLite "
                "steps (limit SINSNAV_MAX_SQLITE_STEPS): refused",
                self.path,
            ) from err


def read_db3(
    path: Path,
    wanted: Callable[[str, str], bool],
    budget: Budget,
    message_compression: str | None = None,
) -> tuple[dict[str, RawTopic], list[tuple[str, str]]]:
    """The wanted topics of one .db3 file and the message definitions it carries.

    Returns ({topic: RawTopic}, [(type, ros2msg text)]). Raises LogReadError for a file that
    is not a rosbag2 database, LimitError past a limit."""
    try:
        db = _Db(path)
    except sqlite3.Error as err:
        raise LogReadError(f"cannot open the SQLite database: {err}", path) from err
    try:
        return _read(db, wanted, budget, message_compression)
    except LimitError:
        raise
    except sqlite3.Error as err:
        db.check(err)
        raise LogReadError(
            f"cannot read the rosbag2 database: {type(err).__name__}: {err}", path
        ) from err
    finally:
        db.con.close()


def _read(
    db: _Db, wanted: Callable[[str, str], bool], budget: Budget, message_compression: str | None
) -> tuple[dict[str, RawTopic], list[tuple[str, str]]]:
    kinds = dict(
        db.query(
            "SELECT name, type FROM sqlite_master WHERE name IN "
            "('topics', 'messages', 'message_definitions')"
        ).fetchall()
    )
    for name in ("topics", "messages"):
        if kinds.get(name) != "table":
            what = f"is a {kinds[name]}, not a table" if name in kinds else "is missing"
            raise LogReadError(f"not a rosbag2 database: its {name!r} {what}", db.path)
        # computed columns would run the file's own expressions on every row read
        cols = db.query(f"PRAGMA table_xinfo({name})").fetchall()
        if any(c[6] for c in cols):
            raise LogReadError(
                f"not a rosbag2 database: its {name!r} table has generated columns", db.path
            )
    names = {}
    for tid, name, typ, fmt in db.query("SELECT id, name, type, serialization_format FROM topics"):
        names[int(tid)] = (str(name), str(typ), str(fmt))
    counts = dict(db.query("SELECT topic_id, count(*) FROM messages GROUP BY topic_id"))
    budget.add_messages(sum(int(c) for c in counts.values()))
    topics: dict[str, RawTopic] = {}
    for tid, (name, typ, fmt) in names.items():
        t = topics.get(name)
        if t is None:
            t = topics[name] = RawTopic(
                topic=name, msgtype=typ, dialect="cdr" if fmt == "cdr" else fmt
            )
        t.count += int(counts.get(tid, 0))
    keep = [tid for tid, (name, typ, fmt) in names.items() if fmt == "cdr" and wanted(name, typ)]
    raws: dict[str, list[bytes]] = {}
    times: dict[str, list[int]] = {}
    if keep:
        q = (
            f"SELECT topic_id, timestamp, data FROM messages WHERE topic_id IN "
            f"({','.join('?' * len(keep))}) ORDER BY timestamp"
        )
        for tid, stamp, data in db.query(q, tuple(keep)):
            name = names[int(tid)][0]
            raw = bytes(data) if data is not None else b""
            if message_compression:
                raw = decompress(message_compression, raw, db.path, f"a message of {name}", budget)
            raws.setdefault(name, []).append(raw)
            times.setdefault(name, []).append(int(stamp) if stamp is not None else 0)
    for name, r in raws.items():
        count = topics[name].count
        _fill(topics[name], r, times[name])
        topics[name].count = count
    defs: list[tuple[str, str]] = []
    if kinds.get("message_definitions") == "table":
        for typ, enc, text in db.query(
            "SELECT topic_type, encoding, encoded_message_definition FROM message_definitions"
        ):
            if enc == "ros2msg" and text:
                defs.append((str(typ), str(text)))
    return topics, defs
