"""The CSV writer and reader of sinsnav.outputs.csv: numbers at their printed precision with NaN
as an empty field, text columns quoted by the csv module and read back."""

from __future__ import annotations

import numpy as np

from sinsnav.outputs.csv import format_table, read_csv


def test_numeric_table_text():
    t = format_table(
        ["a", "b", "n"],
        [np.array([1.0, np.nan]), np.array([0.123456, -2.5]), np.array([3, 4])],
        ["%.2f", "%.4f", "%d"],
    )
    assert t == "a,b,n\n1.00,0.1235,3\n,-2.5000,4\n"
    assert format_table(["a"], [np.zeros(0)], ["%.3f"]) == "a\n"


def test_text_columns_quoted_and_read_back(tmp_path):
    names = np.array(
        ["plain.jpg", "banana, nan.jpg", 'say "cheese".jpg', None, "two\nlines"], dtype=object
    )
    x = np.array([1.5, np.nan, 3.0, 4.0, 5.0])
    seq = np.arange(5)
    text = format_table(["seq", "image", "x"], [seq, names, x], ["%d", "", "%.3f"])
    lines = text.split("\n")
    assert lines[0] == "seq,image,x"
    assert lines[1] == "0,plain.jpg,1.500"
    assert lines[2] == '1,"banana, nan.jpg",'  # the name's "nan" kept, the number's emptied
    assert lines[3] == '2,"say ""cheese"".jpg",3.000'
    assert lines[4] == "3,,4.000"
    p = tmp_path / "t.csv"
    p.write_text(text, encoding="utf-8")
    back = read_csv(p)
    assert list(back["image"]) == [
        "plain.jpg",
        "banana, nan.jpg",
        'say "cheese".jpg',
        "",
        "two\nlines",
    ]
    np.testing.assert_array_equal(back["seq"], seq)
    np.testing.assert_array_equal(back["x"], x)


def test_text_column_first_and_empty_table(tmp_path):
    text = format_table(["image", "v"], [["a,b", "c"], np.array([np.nan, 2.0])], ["", "%.1f"])
    assert text == 'image,v\n"a,b",\nc,2.0\n'
    assert format_table(["image", "v"], [[], np.zeros(0)], ["", "%.1f"]) == "image,v\n"


def test_text_columns_through_the_compiled_path_match_the_csv_module():
    """Text columns that need no quoting go through the compiled formatter (in blocks of
    rows); its bytes are the csv module's, and a name holding "nan" keeps it."""
    from sinsnav.outputs import csv as out_csv
    from sinsnav.outputs import numfmt

    rng = np.random.default_rng(1)
    n = 3 * numfmt._ROW_BLOCK + 17
    src = np.array(rng.choice(["gnss_pos", "baro", None], n), dtype=object)
    x = rng.normal(0, 10, n)
    x[::5] = np.nan
    cols, fmts = ["t", "source", "x"], ["%.6f", "", "%.4f"]
    data = [np.arange(n) * 0.01, src, x]
    blocks = list(out_csv.table_chunks(cols, data, fmts))
    assert len(blocks) == 1 + 4  # the header, then one per block of rows
    assert b"".join(blocks).decode() == out_csv._csv_module_table(cols, data, fmts)
    src[7] = "banana"  # must not lose its "nan": the csv module's path, in one block
    blocks = list(out_csv.table_chunks(cols, data, fmts))
    assert len(blocks) == 1 and b"\n0.070000,banana," in blocks[0]
