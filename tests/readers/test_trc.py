"""TRC reader: the generated file, the layouts real TRC files have, and the faults they can have."""

from __future__ import annotations

import types

import numpy as np
import pytest

from hns_core.errors import ReaderError
from hns_core.readers import limits, trc
from tests import mocap_fixtures as fx


def probe(data: bytes, name: str = "walk.trc") -> types.SimpleNamespace:
    return types.SimpleNamespace(data=data, head=data[:65536], filename=name)


def small(rows: list[str], *, markers: str = "A\t\t\tB\t\t\t", n: int = 2, comps: str | None = None,
          keys: str = "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\t"
                      "OrigNumFrames", values: str | None = None) -> bytes:
    values = values or f"100\t100\t{len(rows)}\t{n}\tm\t100\t1\t{len(rows)}"
    comps = comps if comps is not None else "\t\t" + "\t".join(f"X{k}\tY{k}\tZ{k}" for k in range(1, n + 1))
    head = ["PathFileType\t4\t(X/Y/Z)\tsmall.trc", keys, values, "Frame#\tTime\t" + markers, comps, ""]
    return ("\r\n".join(head + rows) + "\r\n").encode()


def test_generated_file() -> None:
    mov = fx.movement()
    r = trc.read(probe(fx.trc_bytes(mov)))
    assert r.format == "opensim-trc" and r.up_axis == "+y" and r.frame_rate_hz == 100.0
    assert [p.label for p in r.points] == list(fx.MARKERS)
    assert {p.length_unit for p in r.points} == {"mm"} and r.separator == "\t"
    np.testing.assert_array_equal(r.time, mov.time)
    lab = fx.lab_markers(mov, up="y")
    for p in r.points:
        got = np.column_stack([p.x, p.y, p.z])
        if p.label == fx.GAP_MARKER:
            assert np.isnan(got[fx.GAP]).all()
            got[fx.GAP] = lab[p.label][fx.GAP]
        np.testing.assert_array_equal(got, lab[p.label])  # written with repr: exact
    assert [p.column for p in r.points[:3]] == [3, 6, 9]
    assert any("5 marker sample(s)" in n for n in r.notes)


def test_space_separated_nan_spellings_and_repeated_names() -> None:
    data = (b"PathFileType 4 (X/Y/Z) s.trc\nDataRate CameraRate NumFrames NumMarkers Units\n50 50 2 2 mm\n"
            b"Frame# Time A A\nX1 Y1 Z1 X2 Y2 Z2\n1 0 1 2 3 NaN nan -nan(ind)\n2 0.02 4 5 6 7 8 9\n")
    r = trc.read(probe(data))
    assert [p.label for p in r.points] == ["A", "A #2"] and r.separator == " "
    assert np.isnan(r.points[1].x[0]) and r.points[1].z[1] == 9.0
    np.testing.assert_allclose(r.time, [0.0, 0.02])


def test_partial_triples_and_short_rows() -> None:
    r = trc.read(probe(small(["1\t0\t1\t\t3\t4\t5\t6", "2\t0.01\t1\t2\t3"])))
    a, b = r.points
    assert np.isnan(a.x[0]) and np.isnan(a.y[0])        # one empty cell: the whole marker is missing
    assert np.isnan(b.x[1]) and b.x[0] == 4.0           # the second row stops after marker A
    assert any("end before their last marker" in n for n in r.notes)
    assert any("only some of their three cells" in n for n in r.notes)


def test_header_facts_are_noted() -> None:
    r = trc.read(probe(small(["1\t0\t1\t2\t3\t4\t5\t6", "2\t0.02\t1\t2\t3\t4\t5\t6"],
                             values="100\t100\t9\t2\tm\t100\t1\t9")))
    assert any("NumFrames says 9" in n for n in r.notes)
    assert any("DataRate is 100 Hz" in n for n in r.notes)   # steps of 0.02 s are 50 Hz


@pytest.mark.parametrize(
    ("data", "line", "message"),
    [(small(["1\t0\t1\t2\t3\t4\t5\t6"], markers="A\t\t\tB\t\t\tC"), 4, "NumMarkers is 2 but line 4 names 3"),
     (small(["1\t0\t1\t2\t3\t4\t5\t6"], comps="\t\tX1\tY1\tZ1"), 5, "line 5 has 3 component labels"),
     (small(["1\t0\t1\t2\t3\t4\t5\t6\t7\t8\t9"]), 7, "values in 11 or more columns"),
     (small(["1\t0\t1\t2\t3\t4\tfive\t6"]), 7, "expected a number, found 'five'"),
     (small(["1\t\t1\t2\t3\t4\t5\t6"]), 7, "the Time cell is empty"),
     (small(["1\t0\t1\t2\t3\t4\t5\t6"], values="100\t100\t1\t2\tm\t100\t1"), 3, "8 keys but line 3 has 7"),
     (small([]), 6, "no data rows")],
    ids=["names-vs-count", "components-vs-count", "columns-vs-count", "not-a-number", "no-time", "values",
         "no-rows"],
)
def test_faults_name_the_line(data: bytes, line: int, message: str) -> None:
    with pytest.raises(ReaderError, match=message) as e:
        trc.read(probe(data))
    assert e.value.fault.line == line and e.value.fault.file == "walk.trc"


def test_column_of_a_bad_cell() -> None:
    with pytest.raises(ReaderError) as e:
        trc.read(probe(small(["1\t0\t1\t2\t3\t4\tfive\t6"])))
    assert e.value.fault.column == 7 and "'B Y'" in e.value.detail


def test_time_unit() -> None:
    data = small(["1\t0\t1\t2\t3\t4\t5\t6"])
    assert trc.read(probe(data), time_unit="s").n_samples == 1
    with pytest.raises(ReaderError, match="contradicts"):
        trc.read(probe(data), time_unit="ms")


def test_caps_are_checked_before_parsing(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(limits, "TRC_MAX_MARKER_SAMPLES", 3)
    with pytest.raises(ReaderError, match="4 marker samples, which exceeds the cap TRC_MAX_MARKER_SAMPLES = 3"):
        trc.read(probe(small(["1\t0\t1\t2\t3\t4\t5\t6", "2\t0.01\tx\ty\tz\t4\t5\t6"])))


def test_sniff() -> None:
    assert trc.sniff(probe(small(["1\t0\t1\t2\t3\t4\t5\t6"]), "x.txt"))
    assert trc.sniff(probe(b"\xef\xbb\xbfPathFileType\t4\n"))
    assert not trc.sniff(probe(b"time,theta1\n0,1\n", "x.trc"))
