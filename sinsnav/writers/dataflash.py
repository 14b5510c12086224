"""ArduPilot DataFlash (.bin) records as numpy structured arrays, and the file writer.

The record formats (type numbers, format strings, column names, lengths, units) are those
ArduCopter 4.7 writes, copied from the real log
``../shared/logs/ardupilot/SITL_copter470dev_uavsysid_00000001.BIN`` (a test compares them
with that file). A record is ``0xA3 0x95 <type>`` followed by its fields, little-endian,
packed. Values are kept in the file's own integer encodings (``Lat`` in 1e-7 deg, ``Alt`` in
cm, ...): :func:`encode` scales physical values in, :func:`decode` scales them out exactly as
pymavlink's DFReader does, so that what the simulator hands to Python is bit for bit what a
reader of the file gets.

The writer never loops over records in Python: each message type is one structured array,
the timed records are interleaved by a stable sort of (TimeUS, type priority, index), and the
file's bytes are scattered into one buffer type by type.
"""

from __future__ import annotations

import numpy as np

from ..readers.dataflash import FORMAT_CHARS, HEAD1, HEAD2

#: name -> (type, length, format, columns, unit ids, multiplier ids), ArduCopter 4.7.
FORMATS: dict[str, tuple[int, int, str, str, str, str]] = {
    "FMT": (128, 89, "BBnNZ", "Type,Length,Name,Format,Columns", "-b---", "-----"),
    "UNIT": (117, 76, "QbZ", "TimeUS,Id,Label", "s--", "F--"),
    "MULT": (118, 20, "Qbd", "TimeUS,Id,Mult", "s--", "F--"),
    "FMTU": (116, 44, "QBNN", "TimeUS,FmtType,UnitIds,MultIds", "s---", "F---"),
    "PARM": (32, 35, "QNff", "TimeUS,Name,Value,Default", "s---", "F---"),
    "MSG": (59, 75, "QZ", "TimeUS,Message", "s-", "F-"),
    "VER": (
        206,
        98,
        "QBHBBBBIZHBBII",
        "TimeUS,BT,BST,Maj,Min,Pat,FWT,GH,FWS,APJ,BU,FV,IMI,ICI",
        "s-------------",
        "F-------------",
    ),
    "IMU": (
        163,
        54,
        "QBffffffIIfBBHH",
        "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ,EG,EA,T,GH,AH,GHz,AHz",
        "s#EEEooo--O--zz",
        "F-000000-----00",
    ),
    "GPS": (
        94,
        51,
        "QBBIHBcLLeffffB",
        "TimeUS,I,Status,GMS,GWk,NSats,HDop,Lat,Lng,Alt,Spd,GCrs,VZ,Yaw,U",
        "s#-s-S-DUmnhnh-",
        "F--C-0BGGB000--",
    ),
    "GPA": (
        95,
        39,
        "QBCCCCfBIHeHH",
        "TimeUS,I,VDop,HAcc,VAcc,SAcc,YAcc,VV,SMS,Delta,AEl,RTCMFU,RTCMFD",
        "s#-mmnd-ssm--",
        "F-BBBB0-CCB--",
    ),
    "MAG": (
        111,
        35,
        "QBhhhhhhhhhBI",
        "TimeUS,I,MagX,MagY,MagZ,OfsX,OfsY,OfsZ,MOX,MOY,MOZ,Health,S",
        "s#GGGGGGGGG-s",
        "F-CCCCCCCCC-F",
    ),
    "ATT": (
        72,
        36,
        "QffffffB",
        "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw,AEKF",
        "sddddhh-",
        "F000000-",
    ),
    # camera trigger events: a stream's .camera is written as CAM records
    "CAM": (
        81,
        46,
        "QBHIHLLeeeccC",
        "TimeUS,I,Img,GPSTime,GPSWeek,Lat,Lng,Alt,RelAlt,GPSAlt,R,P,Y",
        "s#---DUmmmddd",
        "F----GGBBBBBB",
    ),
    "TRIG": (
        82,
        46,
        "QBHIHLLeeeccC",
        "TimeUS,I,Img,GPSTime,GPSWeek,Lat,Lng,Alt,RelAlt,GPSAlt,R,P,Y",
        "s#---DUmmmddd",
        "F----GGBBBBBB",
    ),
}

#: UNIT and MULT tables as the 4.7 log writes them (id -> label / multiplier).
UNITS: tuple[tuple[int, str], ...] = (
    (45, ""),
    (63, "UNKNOWN"),
    (65, "A"),
    (97, "Ah"),
    (100, "deg"),
    (98, "B"),
    (66, "B/s"),
    (107, "deg/s"),
    (68, "deglatitude"),
    (101, "deg/s/s"),
    (69, "rad/s"),
    (71, "Gauss"),
    (104, "degheading"),
    (105, "A.s"),
    (74, "W.s"),
    (108, "l"),
    (76, "rad/s/s"),
    (109, "m"),
    (110, "m/s"),
    (111, "m/s/s"),
    (79, "degC"),
    (37, "%"),
    (83, "satellites"),
    (115, "s"),
    (116, "N.m"),
    (113, "rpm"),
    (114, "rad"),
    (85, "deglongitude"),
    (117, "ppm"),
    (118, "V"),
    (80, "Pa"),
    (119, "Ohm"),
    (87, "Watt"),
    (88, "W.h"),
    (121, "l/s"),
    (89, "us"),
    (122, "Hz"),
    (35, "instance"),
)
MULTS: tuple[tuple[int, float], ...] = (
    (45, 0.0),
    (63, 1.0),
    (50, 100.0),
    (49, 10.0),
    (48, 1.0),
    (65, 0.10000000149011612),
    (66, 0.009999999776482582),
    (67, 0.0010000000474974513),
    (68, 9.999999747378752e-05),
    (69, 9.999999747378752e-06),
    (70, 9.999999974752427e-07),
    (71, 1.0000000116860974e-07),
    (73, 9.999999717180685e-10),
    (33, 3.5999999046325684),
    (47, 3600.0),
)

# pymavlink's scaling of the integer encodings (value = stored * scale), from the reader's
# table of the format characters
_SCALE = {ch: scale for ch, (_, scale) in FORMAT_CHARS.items() if scale is not None}


def dtype(name: str) -> np.dtype:
    """Packed structured dtype of a whole record (3 header bytes, then the fields)."""
    _, length, fmt, cols, _, _ = FORMATS[name]
    fields = [("_h1", "u1"), ("_h2", "u1"), ("_type", "u1")]
    fields += [(c, FORMAT_CHARS[f][0]) for c, f in zip(cols.split(","), fmt, strict=True)]
    dt = np.dtype(fields)
    if dt.itemsize != length:  # the table above is wrong if this ever fires
        raise AssertionError(f"{name}: record length {dt.itemsize} != {length}")
    return dt


def _format_char(name: str, column: str) -> str:
    _, _, fmt, cols, _, _ = FORMATS[name]
    return fmt[cols.split(",").index(column)]


def encode(name: str, n: int, **values) -> np.ndarray:
    """``n`` records of a message type from physical values (scalars broadcast).

    Scaled formats take physical units (``Lat`` degrees, ``Alt`` metres, ``HDop`` plain) and
    are rounded to the file's resolution; strings are ASCII-encoded; absent fields are zero.
    """
    dt = dtype(name)
    rec = np.zeros(n, dtype=dt)
    rec["_h1"], rec["_h2"], rec["_type"] = HEAD1, HEAD2, FORMATS[name][0]
    for col, v in values.items():
        f = _format_char(name, col)
        if f in "nNZ":
            rec[col] = (
                np.char.encode(np.asarray(v, dtype=str), "ascii") if not isinstance(v, bytes) else v
            )
        elif f in _SCALE:
            info = np.iinfo(dt[col])
            raw = np.rint(np.asarray(v, dtype=float) / _SCALE[f])
            rec[col] = np.clip(raw, info.min, info.max)
        else:
            rec[col] = v
    return rec


def decode(rec: np.ndarray, column: str, name: str | None = None) -> np.ndarray:
    """A column in physical units, float64 (or str for strings), as pymavlink reads it."""
    if name is None:
        name = _name_of(rec)
    f = _format_char(name, column)
    v = rec[column]
    if f in "nNZ":
        return np.char.decode(v, "ascii")
    if f in _SCALE:
        return v.astype(np.float64) * _SCALE[f]
    return v.astype(np.float64)


def _name_of(rec: np.ndarray) -> str:
    t = int(rec["_type"][0])
    for k, v in FORMATS.items():
        if v[0] == t:
            return k
    raise KeyError(t)


def format_records(names: list[str]) -> list[np.ndarray]:
    """FMT records (FMT's own first) for the given message types."""
    out = []
    for name in ["FMT"] + [n for n in names if n != "FMT"]:
        t, length, fmt, cols, _, _ = FORMATS[name]
        out.append(encode("FMT", 1, Type=t, Length=length, Name=name, Format=fmt, Columns=cols))
    return out


def unit_records(names: list[str], time_us: int) -> list[np.ndarray]:
    """UNIT, MULT and FMTU records describing the given message types."""
    out = [
        encode(
            "UNIT",
            len(UNITS),
            TimeUS=time_us,
            Id=[u[0] for u in UNITS],
            Label=[u[1] for u in UNITS],
        ),
        encode(
            "MULT", len(MULTS), TimeUS=time_us, Id=[m[0] for m in MULTS], Mult=[m[1] for m in MULTS]
        ),
    ]
    types = [FORMATS[n][0] for n in names]
    out.append(
        encode(
            "FMTU",
            len(names),
            TimeUS=time_us,
            FmtType=types,
            UnitIds=[FORMATS[n][4] for n in names],
            MultIds=[FORMATS[n][5] for n in names],
        )
    )
    return out


# Order of records with the same TimeUS (as the autopilot's scheduler writes them).
PRIORITY = {"IMU": 0, "ATT": 1, "MAG": 2, "GPS": 3, "GPA": 4, "CAM": 5, "TRIG": 6, "MSG": 7}


def serialize(header: list[np.ndarray], timed: list[np.ndarray]) -> bytes:
    """The file's bytes: the header records in order, then all timed records interleaved by
    a stable sort of (TimeUS, type priority, position in its array)."""
    head = b"".join(r.tobytes() for r in header)
    timed = [r for r in timed if r.size]
    if not timed:
        return head
    keys_t, keys_p, lens = [], [], []
    for r in timed:
        keys_t.append(r["TimeUS"].astype(np.int64))
        keys_p.append(np.full(r.size, PRIORITY.get(_name_of(r), 9), dtype=np.int8))
        lens.append(np.full(r.size, r.dtype.itemsize, dtype=np.int64))
    t_all = np.concatenate(keys_t)
    order = np.lexsort((np.concatenate(keys_p), t_all))  # lexsort is stable
    length_sorted = np.concatenate(lens)[order]
    start_sorted = np.concatenate([[0], np.cumsum(length_sorted)[:-1]])
    start = np.empty_like(start_sorted)
    start[order] = start_sorted  # byte offset of each record, in concatenation order
    total = int(length_sorted.sum())
    buf = np.empty(total, dtype=np.uint8)
    base = 0
    chunk = 1 << 16
    for r in timed:
        raw = r.view(np.uint8).reshape(r.size, r.dtype.itemsize)
        cols = np.arange(r.dtype.itemsize)
        off = start[base : base + r.size]
        for a in range(0, r.size, chunk):
            buf[off[a : a + chunk, None] + cols] = raw[a : a + chunk]
        base += r.size
    return head + buf.tobytes()
