"""Every sample knows where it came from: ``channel.lines`` and ``Recording.locate``.

Each test reads a real (or synthetic) export, then for every channel and every row opens the file
*independently* of the readers (``csv`` module, ``str.split``, ``zipfile`` + ``ElementTree``) at the
line or sheet row the Recording names, and checks that it holds that sample's value in that column
-- and that a row the Recording says the channel has no sample on is a NaN it made up.
"""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from hns_core.readers import read_file
from hns_core.recording import AngleChannel, PointChannel, Recording

CSV_SAMPLES = [
    ("sample", "k2024_angular_kinematics_es_Flexion_K.csv"),
    ("sample", "k2024_angular_kinematics_es_Extension_K.csv"),
    ("sample", "k08x-09x_linear_kinematics_v1.csv"),
    ("synthetic", "S1_trajectory-csv_2024.1_en-US.csv"),
    ("synthetic", "S2_trajectory-csv_2025.x_fr-FR_with-backing-tracks.csv"),
    ("synthetic", "S3_angular-kinematics-csv_2025.2_en-US.csv"),
]
TXT_SAMPLES = [
    ("sample", "k08x_gnuplot_trajectories_MCinta.txt"),
    ("sample", "k09x_gnuplot_trajectories_pas_camera_01.txt"),
    ("sample", "k09x_gnuplot_trajectories_pas_camera_06.txt"),
    ("synthetic", "S4_trajectory-txt_2025.1_en-US.txt"),
]


def _file_lines(data: bytes, encoding: str) -> list[str]:
    codec = {"UTF-8": "utf-8-sig", "Windows-1252 (cp1252)": "cp1252"}[encoding]
    return data.decode(codec).replace("\r\n", "\n").replace("\r", "\n").split("\n")


def _number(cell: str) -> float:
    cell = cell.strip()
    return math.nan if not cell else float(cell.replace(",", "."))


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, rel=1e-12, abs=0)


def _channels(rec: Recording) -> list[tuple[AngleChannel | PointChannel, list[np.ndarray], int]]:
    """(channel, its value arrays, the 1-based column of the first) for every channel."""
    return [*((p, [p.x, p.y], p.column) for p in rec.points), *((a, [a.values], a.column) for a in rec.angles)]


def _load(kind: str, name: str, sample, synthetic) -> tuple[bytes, Recording]:
    data, name = (sample if kind == "sample" else synthetic)(name)
    return data, read_file(data, name)


@pytest.mark.parametrize(("kind", "name"), CSV_SAMPLES, ids=[n for _, n in CSV_SAMPLES])
def test_csv_lines_hold_the_values(kind: str, name: str, sample, synthetic) -> None:
    data, rec = _load(kind, name, sample, synthetic)
    assert rec.line_kind == "line"
    lines = _file_lines(data, rec.encoding)
    scale = {"ms": 1e-3, "s": 1.0}[rec.extra["time_unit"]]
    checked = 0
    for chan, arrays, column in _channels(rec):
        assert chan.lines is not None and chan.lines.dtype == np.int64 and not chan.lines.flags.writeable
        for row in range(rec.n_samples):
            line = rec.locate(row, chan)
            assert line is not None and line == chan.lines[row]  # one table: every row is on a line
            cells = next(csv.reader([lines[line - 1]], delimiter=rec.separator))
            assert rec.time[row] == pytest.approx(_number(cells[0]) * scale, abs=1e-12)
            for k, values in enumerate(arrays):
                assert _same(values[row], _number(cells[column - 1 + k])), (name, chan, row, line)
            checked += 1
    assert checked == rec.n_samples * (len(rec.points) + len(rec.angles))
    header = next(i for i, ln in enumerate(lines) if ln.strip())
    assert (rec.points[0] if rec.points else rec.angles[0]).lines[0] == header + 2  # no blank line after the header


def _txt_tokens(line: str) -> tuple[str, list[str]]:
    """A text-export row: its time text and its coordinate tokens (the time may hold spaces: '- 0:01.10 (33)')."""
    tokens = line.split()
    n_coords = len(tokens) - 1
    while n_coords % 2 or any(c in tokens[len(tokens) - n_coords] for c in ":()"):
        n_coords -= 1
    return " ".join(tokens[: len(tokens) - n_coords]), tokens[len(tokens) - n_coords:]


@pytest.mark.parametrize(("kind", "name"), TXT_SAMPLES, ids=[n for _, n in TXT_SAMPLES])
def test_txt_lines_hold_the_values(kind: str, name: str, sample, synthetic) -> None:
    from hns_core.readers.series import parse_timecode

    data, rec = _load(kind, name, sample, synthetic)
    lines = _file_lines(data, rec.encoding)
    scale = {"ms": 1e-3, "s": 1.0}[rec.extra["time_unit"]]
    for p in rec.points:
        k = int(p.key) if p.key.isdigit() else 0
        located = 0
        for row in range(rec.n_samples):
            line = rec.locate(row, p)
            if line is None:  # a time only other blocks have: the reader made up a NaN
                assert np.isnan(p.x[row]) and np.isnan(p.y[row]) and p.lines[row] == 0
                continue
            located += 1
            time_text, coords = _txt_tokens(lines[line - 1])
            t = parse_timecode(time_text) if ":" in time_text else _number(time_text) * scale
            assert rec.time[row] == pytest.approx(t, abs=1e-9), (name, p.label, row, line)
            assert (p.x[row], p.y[row]) == (_number(coords[2 * k]), _number(coords[2 * k + 1])), (name, p.label, line)
        # every row of the block, and only those, were read: the block's lines are consecutive after its header
        block = p.lines[p.lines > 0]
        assert located == block.size and np.all(np.diff(np.sort(block)) >= 1)
        above = lines[int(block.min()) - 2].strip()
        assert above.startswith("#") or above == "" or block.min() == 3  # a '# name' line or a blank line opens it


def test_merged_blocks_have_zeros_where_a_track_has_no_sample(sample) -> None:
    """pas_camera_06: 'tarse #2' starts at 0.308 s, 'métatarses' at 0.608 s: before that, no line."""
    rec = read_file(*sample("k09x_gnuplot_trajectories_pas_camera_06.txt"))
    met = rec.points[0]
    first = int(np.flatnonzero(met.lines)[0])
    assert rec.time[first] == pytest.approx(0.608) and np.all(met.lines[:first] == 0)
    assert rec.locate(0, met) is None and rec.locate(first, "métatarses") == met.lines[first]


def test_json_has_no_lines(synthetic) -> None:
    rec = read_file(*synthetic("S5_export-json_2024.1.json"))
    assert all(p.lines is None for p in rec.points) and rec.locate(0, rec.points[0]) is None


def test_locate_arguments() -> None:
    rec = read_file(b'"Time","C7/0/X","C7/0/Y"\r\n\r\n"0","1","2"\r\n"0.04","3",\r\n', "t.csv")
    assert rec.locate(1, rec.points[0]) == 4 and rec.locate(0, "C7") == 3 and rec.locate(0, 2) == 3
    with pytest.raises(IndexError):
        rec.locate(2, "C7")
    with pytest.raises(KeyError):
        rec.locate(0, "Tragus")


@pytest.mark.parametrize(
    "data",
    [b"time,a\r\n0,1\r\n\r\n0.5,2\r\n\r\n\r\n1,3\r\n",          # blank lines (the vectorised path)
     b"time,a\n0,1\n  \n0.5,2\n1,3",                            # a whitespace line (the exact path), no final LF
     b"time,a\r\r0,1\r0.5,2\r1,3\r",                            # CR only (the exact path)
     b"\r\ntime,a\r\n0,1\r\n0.5,,\r\n1,3\r\n".replace(b",,", b",")],
    ids=["blank-lines", "whitespace-line", "cr-only", "leading-blank"],
)
def test_csv_lines_with_blank_lines(data: bytes) -> None:
    rec = read_file(data, "g.csv")
    lines = data.decode().replace("\r\n", "\n").replace("\r", "\n").split("\n")
    for row in range(rec.n_samples):
        line = rec.locate(row, "a")
        assert _same(_number(lines[line - 1].split(",")[1]), rec.angles[0].values[row])


def test_a_lone_cr_before_the_header_does_not_lose_a_row() -> None:
    """Found while adding lines: the vectorised path counted only LFs to skip the header."""
    rec = read_file(b"\rtime,a\n0,1\n0.5,2\n1,3\n", "g.csv")
    np.testing.assert_array_equal(rec.angles[0].values, [1, 2, 3])
    assert rec.angles[0].lines.tolist() == [3, 4, 5]


# --- spreadsheets: sheet rows ------------------------------------------------------------------

X_NS = "{http://schemas.openxmlformats.org/spreadsheetml/2006/main}"
SS_NS = "{urn:schemas-microsoft-com:office:spreadsheet}"


def _xlsx_cells(data: bytes) -> dict[tuple[int, int], float | str]:
    """Every cell of the first sheet, read with zipfile and ElementTree: (row, column) -> number or text."""
    import io
    import re
    import xml.etree.ElementTree as ET
    import zipfile

    z = zipfile.ZipFile(io.BytesIO(data))
    strings = ["".join(t.text or "" for t in si.iter(f"{X_NS}t"))
               for si in ET.fromstring(z.read("xl/sharedStrings.xml")).iter(f"{X_NS}si")]
    cells: dict[tuple[int, int], float | str] = {}
    for c in ET.fromstring(z.read("xl/worksheets/sheet1.xml")).iter(f"{X_NS}c"):
        letters, row = re.fullmatch(r"([A-Z]+)([0-9]+)", c.get("r")).groups()
        col = 0
        for ch in letters:
            col = col * 26 + ord(ch) - 64
        v = c.find(f"{X_NS}v")
        if v is not None:
            cells[int(row), col] = strings[int(v.text)] if c.get("t") == "s" else float(v.text)
    return cells


def test_xlsx_rows_hold_the_values(sample) -> None:
    data, name = sample("k2024_xlsx_01_01_G1_C.xlsx")
    rec = read_file(data, name)
    assert rec.line_kind == "row"
    cells = _xlsx_cells(data)
    f32 = np.float32
    for p in rec.points:
        rows = p.lines[p.lines > 0]
        first = int(rows.min())
        assert cells[first - 1, 1] == "Time (s)" and cells[first - 3, 1] == p.obj  # header row, title row
        col = next(c for (r, c), v in cells.items() if r == first - 2 and v == p.key)  # the point-name row
        for row in range(rec.n_samples):
            r = rec.locate(row, p)
            if r is None:
                assert np.isnan(p.x[row])
                continue
            assert f32(cells[r, 1]) == f32(rec.time[row])  # single precision, as Kinovea wrote them
            assert (f32(cells[r, col]), f32(cells[r, col + 1])) == (f32(p.x[row]), f32(p.y[row])), (p.label, r)


def test_msxml_rows_hold_the_values(sample) -> None:
    """Rows counted independently, honouring ss:Index, in the real 0.8.x MS-XML export (repeated times too)."""
    import xml.etree.ElementTree as ET

    from hns_core.readers.series import parse_timecode

    data, name = sample("k08x_msxml_box_jump_with_missing_frames.xml")
    rec = read_file(data, name)
    table = ET.fromstring(data).find(f"{SS_NS}Worksheet").find(f"{SS_NS}Table")
    rows: dict[int, list[str]] = {}
    r = 0
    for row in table.iter(f"{SS_NS}Row"):
        r = int(row.get(f"{SS_NS}Index") or r + 1)
        rows[r] = [(c.findtext(f"{SS_NS}Data") or "") for c in row.iter(f"{SS_NS}Cell")]
    n = 0
    for p in rec.points:
        stamps = [parse_timecode(rows[int(p.lines[row])][2]) for row in np.flatnonzero(p.lines)]
        for i, row in enumerate(np.flatnonzero(p.lines)):
            x, y, t = rows[int(p.lines[row])][:3]
            assert (float(x), float(y)) == (p.x[row], p.y[row])
            if i and stamps[i] == stamps[i - 1]:  # a repeated timecode, spread towards the next stamp
                assert stamps[i] < rec.time[row] < next(s for s in stamps[i:] if s > stamps[i])
            else:
                assert parse_timecode(t) == rec.time[row]
            n += 1
        assert np.isnan(p.x[p.lines == 0]).all()
    assert n == sum(np.isfinite(p.x).sum() for p in rec.points) > 200


def test_ods_rows_count_repeated_rows() -> None:
    from .conftest import MARGIN, make_ods

    rows = [["Key images"], MARGIN, ["P"], [None, "0"], ["Time (s)", "X (px)", "Y (px)"], [0.0, 1.0, 2.0],
            '<table:table-row table:number-rows-repeated="2"><table:table-cell office:value-type="float" '
            'office:value="0.5"/><table:table-cell table:number-columns-repeated="2" office:value-type="float" '
            'office:value="7"/></table:table-row>']
    rec = read_file(make_ods(rows), "r.ods")
    # Key images = row 1, the margin rows 2-3, P = 4, names 5, header 6, data 7, then the repeated row 8 and 9
    assert rec.line_kind == "row" and rec.points[0].lines.tolist() == [7, 8, 9]
    assert rec.locate(2, "P") == 9 and rec.points[0].x.tolist() == [1.0, 7.0, 7.0]


# --- KVA: lines of <TrackPoint> elements -----------------------------------------------------------


def test_kva_legacy_lines_hold_the_user_values(sample) -> None:
    import re

    from hns_core.readers.series import parse_timecode

    data, name = sample("k0816_kva_complete.kva")
    rec = read_file(data, name)
    lines = data.decode("utf-8-sig").splitlines()
    p = rec.points[0]
    for row in range(rec.n_samples):
        line = rec.locate(row, p)
        attrs = dict(re.findall(r'(\w+)="([^"]*)"', lines[line - 1]))
        assert "<TrackPoint " in lines[line - 1]
        assert (float(attrs["UserXInvariant"]), float(attrs["UserYInvariant"])) == (p.x[row], p.y[row])
        assert parse_timecode(attrs["UserTime"]) == rec.time[row]


def test_kva_2025_lines_hold_the_timestamps(synthetic) -> None:
    """The S7 project: 2025.1 tracked angle, each point's samples in a hidden <Track>, 512 timestamps a frame."""
    import re

    data, name = synthetic("S7_kva_2025.1_tracked-angle_ABRIDGED.kva")
    rec = read_file(data, name)
    lines = data.decode("utf-8-sig").splitlines()
    for p in rec.points:
        seen = []
        for row in range(rec.n_samples):
            line = rec.locate(row, p)
            x, y, ts = (float(v) for v in re.search(r"<TrackPoint>([^<]*)</TrackPoint>", lines[line - 1])
                        .group(1).split(";")[:3])
            assert rec.time[row] == pytest.approx(round(ts / 512) / 30)
            seen.append((x, y))
        # the calibrated coordinates are a similarity of the pixels: distances keep their ratios
        px = np.array(seen)
        world = np.c_[p.x, p.y]
        d_px, d_w = np.diff(px, axis=0), np.diff(world, axis=0)
        scale = np.hypot(*d_w.T).sum() / np.hypot(*d_px.T).sum()
        np.testing.assert_allclose(np.hypot(*d_w.T), np.hypot(*d_px.T) * scale, rtol=1e-6, atol=1e-9)


# --- motion capture: TRC and OpenSim tables (text, lines); C3D (binary, none) ----------------------


def test_trc_and_mot_lines_hold_the_values() -> None:
    from tests import mocap_fixtures as fx

    mov = fx.movement(duration=0.5)
    trc = fx.trc_bytes(mov)
    rec = read_file(trc, "m.trc")
    lines = trc.decode().replace("\r\n", "\n").split("\n")
    for p in rec.points:
        for row in range(rec.n_samples):
            cells = lines[rec.locate(row, p) - 1].split("\t")
            assert float(cells[1]) == pytest.approx(rec.time[row])
            x, y, z = (_number(c) for c in cells[p.column - 1 : p.column + 2])
            assert _same(x, p.x[row]) and _same(y, p.y[row]) and _same(z, p.z[row])
    mot = fx.mot_bytes(mov)
    rec = read_file(mot, "m.mot")
    lines = mot.decode().replace("\r\n", "\n").split("\n")
    for a in rec.angles:
        for row in range(rec.n_samples):
            cells = lines[rec.locate(row, a) - 1].split("\t")
            assert _same(_number(cells[a.column - 1]), a.values[row]) and _number(cells[0]) == rec.time[row]


def test_c3d_samples_are_located_by_the_files_frame_numbers() -> None:
    """A C3D is binary: a sample's place is its frame, numbered from the header's first frame."""
    from tests import mocap_fixtures as fx

    rec = read_file(fx.c3d_bytes(fx.movement(duration=0.2), first_frame=31), "m.c3d")
    assert rec.line_kind == "frame" and rec.extra["first_frame"] == 31
    assert all(list(p.lines) == list(range(31, 31 + rec.n_samples)) for p in rec.points)
    assert rec.locate(4, rec.points[0]) == 35
