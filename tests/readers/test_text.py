"""Bytes -> text -> cells -> numbers (hns_core.readers.text)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hns_core.errors import ReaderError
from hns_core.readers.text import (
    decode,
    first_lines,
    parse_number,
    parse_numeric_rows,
    sniff_dialect,
    split_cells,
    split_lines,
)

TEXT = "Time;Ángulo 1\r\n0;1,5\r\n"


@pytest.mark.parametrize(
    ("data", "encoding"),
    [
        (TEXT.encode("utf-8"), "UTF-8"),
        (b"\xef\xbb\xbf" + TEXT.encode("utf-8"), "UTF-8"),
        (TEXT.encode("cp1252"), "Windows-1252 (cp1252)"),
        (b"\xff\xfe" + TEXT.encode("utf-16-le"), "UTF-16 LE"),
        (b"\xfe\xff" + TEXT.encode("utf-16-be"), "UTF-16 BE"),
        (TEXT.encode("utf-16-le"), "UTF-16 LE"),
    ],
    ids=["utf8", "utf8-bom", "cp1252", "utf16le-bom", "utf16be-bom", "utf16le-no-bom"],
)
def test_decode_every_encoding(data: bytes, encoding: str) -> None:
    tf = decode(data, "f.csv")
    assert tf.text == TEXT
    assert tf.encoding == encoding
    assert tf.notes and tf.notes[0].startswith("encoding:")
    assert tf.raw[tf.raw_start:].decode("utf-8" if "UTF" in encoding else "cp1252") == TEXT


def test_ascii_is_decoded_lazily_but_completely() -> None:
    tf = decode(b"\xef\xbb\xbfa,b\n1,2\n", "f.csv")
    assert tf.decoded is None
    assert tf.head(3) == "a,b"
    assert tf.text == "a,b\n1,2\n"


@pytest.mark.parametrize("data", [b"", b"   \r\n\t", b"\xff\xfe"], ids=["empty", "blank", "bom-only"])
def test_empty_files_are_refused(data: bytes) -> None:
    with pytest.raises(ReaderError, match="empty"):
        decode(data, "f.csv")


def test_binary_is_refused() -> None:
    with pytest.raises(ReaderError, match="binary"):
        decode(bytes(range(256)) * 4, "f.bin")


def test_undecodable_bytes_are_located() -> None:
    with pytest.raises(ReaderError, match=r"byte 3 \(0x81\)"):
        decode(b"ab\x81\x8d", "f.csv")


def test_split_lines_handles_crlf_cr_lf_only() -> None:
    assert split_lines("a\r\nb\rc\nd\x0ce") == ["a", "b", "c", "d\x0ce"]


def test_first_lines_does_not_decode_everything() -> None:
    tf = decode(b"h\n" + b"1\n" * 2_000_000, "big.csv")
    assert first_lines(tf, 3) == ["h", "1", "1"]
    assert "text" not in tf.__dict__


@pytest.mark.parametrize(
    ("header", "sep", "quoted"),
    [('"Time";"A/0/X"', ";", True), ('"Time","A"', ",", True), ('"T"||"A"', "||", True), ("Time\tA", "\t", False),
     ("Time;A", ";", False), ("Time,A", ",", False), ("Time|A", "|", False)],
)
def test_sniff_dialect(header: str, sep: str, quoted: bool) -> None:
    data = ["1" + sep + "2"] * 3 if not quoted else ['"1"' + sep + '"2"'] * 3
    d = sniff_dialect([header, *data], 0, "f.csv")
    assert (d.separator, d.quoted) == (sep, quoted)


def test_sniff_prefers_the_consistent_separator_with_decimal_commas() -> None:
    lines = ["Time (ms);HEAD;Knee", "40;65,1;80,17", "80;82;100,2"]
    assert sniff_dialect(lines, 0, "f.csv").separator == ";"


def test_sniff_refuses_comma_decimal_with_comma_separator() -> None:
    lines = ["Time (ms),HEAD", "40,65,1", "80,82", "120,96,8"]
    with pytest.raises(ReaderError, match="decimal mark may be ','") as e:
        sniff_dialect(lines, 0, "f.csv")
    assert e.value.fault.line == 1


def test_split_cells_unquotes_and_unescapes() -> None:
    assert split_cells('"a ""b""";"c;d";;e', ";", "f", 1) == ['a "b"', "c;d", "", "e"]
    with pytest.raises(ReaderError) as e:
        split_cells('"a";"b', ";", "f.csv", 7)
    assert (e.value.fault.line, e.value.fault.column) == (7, 2)
    with pytest.raises(ReaderError, match="after a quoted cell"):
        split_cells('"a"x;"b"', ";", "f.csv", 1)


@pytest.mark.parametrize(
    ("cell", "value"),
    [("1", 1.0), ("-176,5862", -176.5862), (" 3.5 ", 3.5), ("1E-05", 1e-05), ("1.234568E+07", 1.234568e07),
     ("-0,4997698", -0.4997698), (".5", 0.5), ("5.", 5.0), ("+2", 2.0), ("NaN", math.nan), ("", math.nan),
     ("-Infinity", -math.inf)],
)
def test_parse_number(cell: str, value: float) -> None:
    got = parse_number(cell)
    assert got is not None and (got == value or (math.isnan(got) and math.isnan(value)))


@pytest.mark.parametrize("cell", ["abc", "1,2,3", "1.2,3", "0x10", "1_000", "-", "1e", "--1"])
def test_parse_number_refuses(cell: str) -> None:
    assert parse_number(cell) is None


def _rows(text: str) -> np.ndarray:
    tf = decode(text.encode("utf-8"), "f.csv")
    lines = split_lines(tf.text)
    dialect = sniff_dialect(lines, 0, "f.csv")
    header = split_cells(lines[0], dialect.separator, "f.csv", 1)
    return parse_numeric_rows(tf, 0, dialect, header)[0]


@pytest.mark.parametrize(
    "text",
    [
        '"a","b","c"\r\n"1","2","3"\r\n"4",,"6"\r\n"7","8",\r\n',          # quoted, holes (fast path, filled)
        '"a";"b";"c"\r\n"1";"2,5";"3"\r\n"4";;"6"\r\n',                       # comma decimal
        "a,b,c\n1,2,3\n4,,6\n,8,9\n",                                         # unquoted, first cell empty
        "a,b,c\r1,2,3\r4,,6\r",                                               # CR only (exact path)
    ],
)
def test_fast_and_exact_paths_agree(text: str) -> None:
    from hns_core.readers import text as text_mod

    tf = decode(text.encode("utf-8"), "f.csv")
    lines = split_lines(tf.text)
    dialect = sniff_dialect(lines, 0, "f.csv")
    header = split_cells(lines[0], dialect.separator, "f.csv", 1)
    fast = parse_numeric_rows(tf, 0, dialect, header)[0]
    exact = text_mod._exact_numeric(tf, 0, dialect, header)[0]
    np.testing.assert_array_equal(fast, exact)
    assert fast.shape[1] == 3 and np.isnan(fast).sum() >= 1


def test_numeric_rows_report_line_and_column() -> None:
    with pytest.raises(ReaderError) as e:
        _rows('"Time","b"\r\n"0","1"\r\n\r\n"1","abc"\r\n')
    assert (e.value.fault.line, e.value.fault.column) == (4, 2)
    assert "expected a number, found 'abc' (column 'b')" in str(e.value)
    with pytest.raises(ReaderError, match="expected 2 cells as in the header, found 3") as e:
        _rows("a,b\n" + "1,2\n" * 20 + "1,2,3\n")
    assert e.value.fault.line == 22


def test_blank_lines_and_scientific_notation() -> None:
    v = _rows("a;b\n\n1E-05;-1,5E+03\n\n2;NaN\n")
    np.testing.assert_array_equal(v[:, 0], [1e-05, 2.0])
    assert v[0, 1] == -1500.0 and math.isnan(v[1, 1])
