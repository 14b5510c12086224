"""Compiled fixed-point formatting of CSV tables: the bytes ``"%.Nf" % x`` and
``"%d" % i`` give, written by a numba kernel instead of one Python %-format per row.

``%.Nf`` rounds the exact binary value of x to N decimals (ties to even). The kernel computes
y = |x| 10^N in double precision (one rounding: |y - exact| <= ulp(y) / 2) and rounds it to the
nearest integer; where y lies within a few ulp of a half-integer, or is too large for exact
integer arithmetic, the row is marked and the caller formats that row
with Python's own %-formatting. So every byte is what ``%`` would write.
"""

from __future__ import annotations

import re
from collections.abc import Iterator

import numpy as np
from numba import njit

# column kinds of the kernel's spec
COL_FLOAT, COL_INT, COL_STR = 0, 1, 2
_FLOAT_FMT = re.compile(r"%\.(\d+)f")
_ROW_BLOCK = 8192  # rows per kernel call: a block of a wide table is a few MB
_POW10 = np.array([10.0**k for k in range(16)])  # exact in double


@njit(cache=True)
def _put_uint(buf, pos, v, min_digits):
    """Decimal digits of the non-negative integer v, zero-padded to min_digits."""
    n = 0
    tmp = v
    while True:
        n += 1
        tmp //= 10
        if tmp == 0:
            break
    n = max(n, min_digits)
    for k in range(n - 1, -1, -1):
        buf[pos + k] = 48 + v % 10
        v //= 10
    return pos + n


@njit(cache=True, nogil=True)
def _format_rows(fdata, idata, kinds, src, dec, strings, str_off, r0, r1, buf, row_end, bad):
    """Rows r0..r1-1 into buf; row_end[k] the end offset of row r0 + k; bad[k] set where the
    row must be formatted by Python instead. Returns the bytes written."""
    pos = 0
    n_col = kinds.size
    for r in range(r0, r1):
        k = r - r0
        for c in range(n_col):
            if c:
                buf[pos] = 44  # ,
                pos += 1
            kind = kinds[c]
            if kind == COL_INT:
                v = idata[src[c], r]
                if v < 0:
                    buf[pos] = 45
                    pos += 1
                    if v == -9223372036854775808:
                        bad[k] = True
                        continue
                    v = -v
                pos = _put_uint(buf, pos, v, 1)
            elif kind == COL_STR:
                code = idata[src[c], r]
                for b in range(str_off[code], str_off[code + 1]):
                    buf[pos] = strings[b]
                    pos += 1
            else:
                x = fdata[src[c], r]
                d = dec[c]
                if np.isnan(x):  # "%f" writes nan (the caller blanks it), inf, -inf
                    buf[pos], buf[pos + 1], buf[pos + 2] = 110, 97, 110
                    pos += 3
                    continue
                if np.isinf(x):
                    if x < 0:
                        buf[pos] = 45
                        pos += 1
                    buf[pos], buf[pos + 1], buf[pos + 2] = 105, 110, 102
                    pos += 3
                    continue
                if x < 0 or (x == 0 and np.signbit(x)):
                    buf[pos] = 45
                    pos += 1
                y = abs(x) * _POW10[d]
                if y >= 4.0e15:
                    bad[k] = True
                    continue
                q = np.floor(y)
                f = y - q  # exact for y < 2^52
                if abs(f - 0.5) <= 8.9e-16 * y + 1e-300:
                    bad[k] = True  # within reach of a tie: Python decides
                    continue
                iv = np.int64(q) + (1 if f > 0.5 else 0)
                p10 = np.int64(_POW10[d])
                pos = _put_uint(buf, pos, iv // p10, 1)
                if d:
                    buf[pos] = 46  # .
                    pos += 1
                    pos = _put_uint(buf, pos, iv % p10, d)
        buf[pos] = 10
        pos += 1
        row_end[k] = pos
    return pos


def _spec(data: list[np.ndarray], fmts: list[str]):
    """The kernel's column spec, or None where a column is not one it writes (then the
    caller keeps Python's formatting for the table). Text columns (``%s``) hold ASCII
    strings or None (an empty field)."""
    kinds, src, dec = [], [], []
    fcols: list[np.ndarray] = []
    icols: list[np.ndarray] = []
    strings: dict[str, int] = {}
    for col, fmt in zip(data, fmts, strict=False):
        col = np.asarray(col)
        m = _FLOAT_FMT.fullmatch(fmt or "")
        if m and int(m.group(1)) < _POW10.size and col.dtype.kind in "fiub":
            kinds.append(COL_FLOAT)
            src.append(len(fcols))
            dec.append(int(m.group(1)))
            fcols.append(col)
        elif fmt == "%d" and col.dtype.kind in "iub":
            kinds.append(COL_INT)
            src.append(len(icols))
            dec.append(0)
            icols.append(col)
        elif (fmt or "%s") == "%s" and col.dtype.kind in "OU":
            vals = ["" if v is None else v for v in col.tolist()]
            if not all(isinstance(v, str) and v.isascii() for v in vals):
                return None
            codes = [strings.setdefault(v, len(strings)) for v in vals]
            kinds.append(COL_STR)
            src.append(len(icols))
            dec.append(0)
            icols.append(np.asarray(codes, dtype=np.int64))
        else:
            return None
    enc = [s.encode("ascii") for s in strings]
    str_off = np.zeros(len(enc) + 1, dtype=np.int64)
    str_off[1:] = np.cumsum([len(b) for b in enc]) if enc else []
    blob = np.frombuffer(b"".join(enc) or b"\0", dtype=np.uint8)
    width = sum(25 + d for d in dec) + sum(len(b) for b in enc) * kinds.count(COL_STR) + 1
    return (
        fcols,
        icols,
        np.array(kinds, np.int64),
        np.array(src, np.int64),
        np.array(dec, np.int64),
        blob,
        str_off,
        width + len(kinds),
    )


def _block(cols: list[np.ndarray], dtype: type, r0: int, r1: int) -> np.ndarray:
    """Rows r0..r1-1 of the columns as one (n_col, rows) array (one block at a time, so a
    table's numbers are never copied whole)."""
    out: np.ndarray = np.empty((len(cols), r1 - r0), dtype=dtype)
    for j, c in enumerate(cols):
        out[j] = c[r0:r1]
    return out


def iter_body(data: list[np.ndarray], fmts: list[str]) -> Iterator[bytes] | None:
    """The table's rows as ``"\n".join(fmt % row) + "\n"`` would write them, NaN blanked
    (an empty field) and None in a text column an empty field, as ASCII bytes in blocks of
    rows; or None where a column's format or type is not supported."""
    spec = _spec(data, fmts)
    if spec is None:
        return None
    return _blocks(data, fmts, spec)


def _blocks(data: list[np.ndarray], fmts: list[str], spec: tuple) -> Iterator[bytes]:
    fcols, icols, kinds, src, dec, blob, str_off, width = spec
    n = len(data[0])
    fmt = ",".join(f or "%s" for f in fmts)
    block = max(1, min(_ROW_BLOCK, n))
    buf = np.empty(block * width, dtype=np.uint8)
    row_end = np.empty(block, dtype=np.int64)
    for r0 in range(0, n, block):
        r1 = min(n, r0 + block)
        bad = np.zeros(r1 - r0, dtype=np.bool_)
        fdata = _block(fcols, np.float64, r0, r1)
        idata = _block(icols, np.int64, r0, r1)
        used = _format_rows(
            fdata, idata, kinds, src, dec, blob, str_off, 0, r1 - r0, buf, row_end, bad
        )
        text = buf[:used].tobytes()
        if bad.any():
            text = _patch_rows(text, row_end[: r1 - r0], bad, data, fmt, r0)
        yield text.replace(b"nan", b"")  # numbers only here: "nan" is always a whole field


def format_body(data: list[np.ndarray], fmts: list[str]) -> str | None:
    """The table's rows, as ``"\n".join(fmt % row) + "\n"`` would write them (NaN written
    as an empty field), or None where a column's format or type is not supported."""
    blocks = iter_body(data, fmts)
    return None if blocks is None else b"".join(blocks).decode("ascii")


def _patch_rows(text: bytes, row_end, bad, data, fmt, r0) -> bytes:
    """Replace the marked rows by Python's %-formatting of them."""
    pieces = []
    start = 0
    for k in np.flatnonzero(bad).tolist():
        a = int(row_end[k - 1]) if k else 0
        pieces.append(text[start:a])
        row = tuple(_py(c[r0 + k]) for c in data)
        pieces.append((fmt % row + "\n").encode("ascii"))
        start = int(row_end[k])
    pieces.append(text[start:])
    return b"".join(pieces)


def _py(v):
    """A cell as %-formatting takes it: a Python number, a text cell's None as ''."""
    if v is None:
        return ""
    return v.item() if hasattr(v, "item") else v
