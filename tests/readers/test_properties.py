"""Property-based tests: whatever the bytes, read_file returns a Recording or raises an InputError."""

from __future__ import annotations

import contextlib
import json
import os

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from hns_core.errors import InputError
from hns_core.readers import read_file
from tests import mocap_fixtures as fx

from .conftest import SAMPLES, SYNTHETIC, make_ods, make_xlsx

# HNS_FUZZ_EXAMPLES raises the count for a longer, random hunt; by default 200 examples from a fixed
# seed keep the suite fast and a CI run reproducible (a failure found by a hunt becomes a test below).
HUNT = os.environ.get("HNS_FUZZ_EXAMPLES")
FAST = settings(max_examples=int(HUNT or "200"), deadline=None, database=None, derandomize=HUNT is None,
                suppress_health_check=[HealthCheck.too_slow])


def _valid_files() -> list[tuple[str, bytes]]:
    own = [
        ("t.csv", b'"Time","C7/0/X","C7/0/Y"\r\n"0","1","2"\r\n"0.033",,\r\n"0.067","3","4"\r\n'),
        ("k.csv", '"Tiempo (ms)";"Ángulo 2"\r\n"0";"-176,5862"\r\n"267";"-166,9165"\r\n'.encode()),
        ("t.txt", b"#Kinovea Trajectory data export\r\n#T X Y\r\n\r\n# P\r\n0.608 -84,99 -190,03 \r\n"
                  b"0.617 -79,24 -191,06 \r\n"),
        ("e.json", json.dumps({"metadata": {"captureFramerate": 30.0}, "data": {"timeseries": [
            {"name": "P", "timeUnit": "s", "dataUnit": "px", "time": [0.0, 0.033],
             "data": {"0": [[1.0, 2.0], ["NaN", 3.0]]}}]}}).encode()),
        ("g.json", b'[{"time": 0, "theta1": 1}, {"time": 0.01, "theta1": 2}]'),
        ("g.csv", b"time,theta1_deg,neck\n0,1,2\n0.01,1.5,2.5\n"),
        ("s.csv", b'"Time (s)","X (cm)","Y (cm)"\r\n"0","1","2"\r\n"0.04","3","4"\r\n'),
        ("m.xml", b'<?xml version="1.0"?><?mso-application progid="Excel.Sheet"?><Workbook xmlns="urn:schemas-'
                  b'microsoft-com:office:spreadsheet" xmlns:ss="urn:schemas-microsoft-com:office:spreadsheet">'
                  b'<Worksheet ss:Name="a"><Table><Row><Cell><Data ss:Type="String">Track</Data></Cell></Row>'
                  b'<Row><Cell><Data ss:Type="String">Label :</Data></Cell><Cell><Data ss:Type="String">Hip</Data>'
                  b'</Cell></Row><Row><Cell><Data ss:Type="String">Coords (x,y:cm; t:time)</Data></Cell></Row><Row>'
                  + b"".join(b'<Cell><Data ss:Type="String">%s</Data></Cell>' % c for c in (b"x", b"y", b"t"))
                  + b"</Row>" + b"".join(b'<Row><Cell><Data ss:Type="Number">%d</Data></Cell><Cell><Data ss:Type='
                                         b'"Number">2.5</Data></Cell><Cell><Data ss:Type="String">0:00:00:%02d</Data>'
                                         b"</Cell></Row>" % (k, 4 * k) for k in range(3))
                  + b"</Table></Worksheet></Workbook>"),
        ("a.xlsx", make_xlsx([(1, ["P"]), (2, [None, "0"]), (3, ["Time (s)", "X (px)", "Y (px)"]),
                              (4, [0.0, 1.0, 2.0]), (5, [0.02, 1.5, 2.5])])),
        ("a.ods", make_ods([["P"], [None, "0"], ["Time (s)", "X (px)", "Y (px)"], [0.0, 1.0, 2.0]])),
        ("a.kva", b'<?xml version="1.0"?><KinoveaVideoAnalysis><AverageTimeStampsPerFrame>1</AverageTimeStampsPerFrame>'
                  b"<CaptureFramerate>25</CaptureFramerate><Tracks><Track name='P'><TrackPointList>"
                  b"<TrackPoint>1;2;0</TrackPoint><TrackPoint>3;4;1</TrackPoint></TrackPointList></Track></Tracks>"
                  b"</KinoveaVideoAnalysis>"),
    ]
    mov = fx.movement(duration=0.3)
    own += [("m.c3d", fx.c3d_bytes(mov)), ("m.trc", fx.trc_bytes(mov)), ("m.mot", fx.mot_bytes(mov))]
    shared = [(p.name, p.read_bytes()) for folder in (SAMPLES, SYNTHETIC) if folder.is_dir()
              for p in sorted(folder.iterdir()) if not p.name.endswith((".source.txt", ".md"))]
    return own + [(n, d) for n, d in shared if len(d) < 200_000]


VALID = _valid_files()


def _read(data: bytes, name: str = "f.csv", **kw: str | None) -> None:
    """Read, accepting a Recording or an InputError; anything else fails the test."""
    with contextlib.suppress(InputError):
        read_file(data, name, **kw)


@FAST
@given(st.binary(max_size=2000))
def test_random_bytes(data: bytes) -> None:
    _read(data)


@FAST
@given(st.sampled_from(VALID), st.floats(0.0, 1.0))
def test_truncated_files(file: tuple[str, bytes], cut: float) -> None:
    name, data = file
    _read(data[: int(len(data) * cut)], name)


@FAST
@given(st.sampled_from(VALID), st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(0, 255)), min_size=1, max_size=8))
def test_corrupted_files(file: tuple[str, bytes], flips: list[tuple[float, int]]) -> None:
    name, data = file
    b = bytearray(data)
    for where, value in flips:
        b[min(int(where * len(b)), len(b) - 1)] = value
    _read(bytes(b), name)


ODD_CELLS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-10**20, 10**20).map(str),
    st.sampled_from(["", '""', '"1,5"', "NaN", "-", "1E-05", "1,5", '"a""b"', '"', "x", " ", "1.2.3", "∞",
                     "0:00:01:33", "1:10.48 (1762)", "/X", "Time"]),
    st.text(max_size=6),
)


@FAST
@given(st.sampled_from([",", ";", "\t", "|", " ", "::"]), st.lists(st.lists(ODD_CELLS, min_size=1, max_size=6),
                                                                  min_size=1, max_size=12),
       st.sampled_from(["\r\n", "\n", "\r"]), st.sampled_from(["utf-8", "cp1252", "utf-16"]))
def test_random_tables(sep: str, rows: list[list[str]], eol: str, encoding: str) -> None:
    text = eol.join(sep.join(r) for r in rows)
    try:
        data = text.encode(encoding)
    except UnicodeEncodeError:
        assume(False)
    for header in ("", '"Time","P/0/X","P/0/Y"' + eol, '"Time (ms)","A"' + eol, "time,theta1" + eol,
                   "#Kinovea Trajectory data export" + eol + "#T X Y" + eol):
        _read(header.encode(encoding, errors="replace") + data, time_unit=None)


@FAST
@given(st.lists(st.tuples(st.floats(-1e6, 1e6, allow_nan=False, width=32),
                          st.one_of(st.none(), st.floats(-1e6, 1e6, allow_nan=False, width=32))),
                min_size=1, max_size=40),
       st.sampled_from([(",", "."), (";", ","), ("\t", ".")]), st.booleans())
def test_generated_trajectory_csv_round_trips(values: list[tuple[float, float | None]], locale: tuple[str, str],
                                              quoted: bool) -> None:
    sep, dec = locale
    q = '"' if quoted else ""

    def cell(v: float | None) -> str:
        return "" if v is None else q + f"{v:.7g}".replace(".", dec) + q

    lines = [sep.join(f"{q}{h}{q}" for h in ("Time", "P/0/X", "P/0/Y"))]
    lines += [sep.join([f"{q}{k / 30:.7g}{q}".replace(".", dec), cell(x), cell(y)]) for k, (x, y) in enumerate(values)]
    r = read_file(("\r\n".join(lines) + "\r\n").encode(), "gen.csv")
    expected_x = [float(f"{x:.7g}") for x, _ in values]
    expected_y = [np.nan if y is None else float(f"{y:.7g}") for _, y in values]
    np.testing.assert_array_equal(r.points[0].x, expected_x)
    np.testing.assert_array_equal(r.points[0].y, expected_y)


HUGE = "9" * 5000  # longer than int() accepts from a string


@given(st.sampled_from([
    make_ods([f'<table:table-row table:number-rows-repeated="{HUGE}"><table:table-cell/></table:table-row>', ["P"]]),
    f"#Kinovea Trajectory data export\n#T X Y\n\n# P\n0:00.{HUGE} 1 2 \n".encode(),
    f"<?xml version='1.0'?><KinoveaVideoAnalysis><Producer>Kinovea.{HUGE}</Producer></KinoveaVideoAnalysis>".encode(),
    b'<?xml version="1.0"?><?mso-application progid="Excel.Sheet"?><Workbook xmlns="urn:schemas-microsoft-com:'
    b'office:spreadsheet" xmlns:ss="urn:schemas-microsoft-com:office:spreadsheet"><Worksheet><Table>'
    b'<Row ss:Index="\xc2\xb2"/></Table></Worksheet></Workbook>',
    f'"Time","P/0/X","P/0/Y"\n"1e999","{HUGE}","2"\n'.encode(),
    f'{{"time": [0, 1{HUGE}], "theta1": [1, 2]}}'.encode(),
]))
@settings(max_examples=10, deadline=None, database=None, derandomize=True)
def test_huge_numbers_and_unicode_digits(data: bytes) -> None:
    _read(data)


def test_an_unknown_xml_encoding_is_an_input_error() -> None:
    """Found by test_corrupted_files: one flipped byte in encoding="utf-8" made expat raise LookupError."""
    import pytest

    kva = b'<?xml version="1.0" encoding="uxf-8"?><KinoveaVideoAnalysis></KinoveaVideoAnalysis>'
    for doc in (kva, kva.replace(b"uxf-8", b"utf-16")):
        with pytest.raises(InputError) as e:
            read_file(doc, "x.kva")
        assert "encoding" in str(e.value)
