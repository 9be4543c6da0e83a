"""Hostile inputs that made readers quadratic, and time units no recording has (CI-sized versions).

Before the fix: 629 KB of sparse JSON rows took more than 8 GB (rows x keys tuples); a JSON with
100,000 distinct repeated keys 64 s (a list scanned per key); a KVA with one <Track> shared by many
tracked points re-read it per reference; thousands of one-sample tracks merged into a table of
rows x tracks cells. Each case asserts the answer and its peak memory, never its time.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from hns_core.errors import InputError, ReaderError
from hns_core.readers import read_file

from .hostile import MiB, read_hostile

# --- JSON ----------------------------------------------------------------------------------------


def test_repeated_keys_are_refused_with_their_pointer() -> None:
    """They were silently last-wins: {"time": [...], "time": [...]} read whichever came last."""
    with pytest.raises(ReaderError, match="the key 'theta1' appears more than once") as e:
        read_file(b'{"time": [0, 1], "theta1": [1, 2], "theta1": [3, 4]}', "g.json")
    assert e.value.fault.path == ("theta1",)
    doc = b'[{"t": 0, "a": 1}, {"t": 0.5, "a/b": 1, "a/b": 2}]'
    with pytest.raises(ReaderError, match="/1: the key 'a/b'") as e:
        read_file(doc, "g.json")
    assert e.value.fault.path == (1, "a/b")


def test_kinovea_stopwatch_keys_may_repeat() -> None:
    """Kinovea writes multi-section stopwatches as repeated keys in data.times (FORMATS.md §7): tolerated there."""
    doc = {"metadata": {}, "data": {"times": ["PLACEHOLDER"], "timeseries": [
        {"name": "P", "timeUnit": "s", "time": [0, 0.04], "data": {"0": [[1, 2], [3, 4]]}}]}}
    text = json.dumps(doc).replace('"PLACEHOLDER"', '{"duration": 1, "duration": 2}')
    r = read_file(text.encode(), "e.json")
    assert any("data.times repeat the key(s) 'duration'" in n for n in r.notes)
    bad = text.replace('"timeUnit": "s"', '"timeUnit": "s", "timeUnit": "ms"')
    with pytest.raises(ReaderError, match="/data/timeseries/0: the key 'timeUnit' appears more than once"):
        read_file(bad.encode(), "e.json")


def test_many_distinct_repeated_keys_are_found_in_one_pass() -> None:
    """100,000 keys each written twice took 64 s (a list scanned for each key)."""
    body = ", ".join(f'"k{i}": 1, "k{i}": 2' for i in range(100_000))
    out = read_hostile(("{" + body + "}").encode(), "dup.json", budget=128 * MiB)
    assert "the key 'k0' appears more than once" in out.message and out.error.fault.path == ("k0",)


def test_sparse_json_rows_are_refused_before_the_table_is_built() -> None:
    """Rows sharing no key: 20,000 rows x 20,000 keys would be 400 million cells (the 629 KB case took > 8 GB)."""
    rows = ",".join(f'{{"time": {i / 100}, "k{i}": 1}}' for i in range(20_000))
    out = read_hostile(f"[{rows}]".encode(), "sparse.json", budget=64 * MiB)
    assert "the JSON has 20,001 keys, which exceeds the cap MAX_CHANNELS = 10,000" in out.message
    rows = ",".join(f'{{"time": {i / 100}, "k{i % 5000}": 1}}' for i in range(20_000))
    out = read_hostile(f"[{rows}]".encode(), "sparse.json", budget=64 * MiB)
    assert "20,000 rows with 5,001 different keys" in out.message and "MERGE_MAX_AMPLIFICATION = 8" in out.message


def test_dense_json_rows_still_read() -> None:
    rows = ",".join(f'{{"time": {i / 100}, "a": {i}, "b": {-i}}}' for i in range(5000))
    r = read_file(f"[{rows}]".encode(), "dense.json")
    np.testing.assert_array_equal(r.angles[1].values, -np.arange(5000.0))


# --- KVA -----------------------------------------------------------------------------------------


def _kva(body: str) -> bytes:
    return ('<?xml version="1.0" encoding="utf-8"?>\n<KinoveaVideoAnalysis><Producer>Kinovea.2025.1</Producer>'
            "<AverageTimeStampsPerFrame>100</AverageTimeStampsPerFrame><CaptureFramerate>50</CaptureFramerate>"
            f"<TimeOrigin>0</TimeOrigin>{body}</KinoveaVideoAnalysis>").encode()


def test_a_track_shared_by_tracked_points_is_read_once_and_refused() -> None:
    """One <Track> of 20,000 points referred to by 5,000 tracked points: 100 million samples asked for."""
    points = "".join(f"<TrackPoint>{k};{k};{100 * k}</TrackPoint>" for k in range(20_000))
    refs = "".join(f'<TrackablePoint key="{k}"><TrackId>t1</TrackId></TrackablePoint>' for k in range(5000))
    body = (f'<Tracks><Track id="t1" name="A.o"><TrackPointList>{points}</TrackPointList></Track></Tracks>'
            f'<Trackability><TrackableDrawing id="d1" name="A">{refs}</TrackableDrawing></Trackability>')
    out = read_hostile(_kva(body), "shared.kva", budget=64 * MiB)
    assert "the track 't1' is used by two tracked points ('A'/'0' and 'A'/'1')" in out.message


def test_kva_lines_are_the_lines_of_the_points() -> None:
    body = ("<Tracks>\n<Track id=\"t1\" name=\"A.o\"><TrackPointList>\n<TrackPoint>1;2;0</TrackPoint>\n"
            "<TrackPoint>3;4;100</TrackPoint>\n</TrackPointList></Track>\n<Track name=\"Hip\"><TrackPointList>\n"
            "<TrackPoint>5;6;200</TrackPoint>\n</TrackPointList></Track></Tracks>\n<Trackability>"
            "<TrackableDrawing id=\"d1\" name=\"A\"><TrackablePoint key=\"o\"><TrackId>t1</TrackId></TrackablePoint>"
            "</TrackableDrawing></Trackability>")
    r = read_file(_kva(body), "l.kva")
    assert [p.label for p in r.points] == ["A/o", "Hip"]
    assert r.points[0].lines.tolist() == [4, 5, 0] and r.points[1].lines.tolist() == [0, 0, 8]


def test_kva_frame_rates_outside_any_camera_are_refused() -> None:
    body = "<Tracks><Track name='P'><TrackPointList><TrackPoint>1;1;0</TrackPoint></TrackPointList></Track></Tracks>"
    data = _kva(body).replace(b"<CaptureFramerate>50", b"<CaptureFramerate>1e-9")
    with pytest.raises(ReaderError, match=r"CaptureFramerate.*1e-09 frames per second is outside 0\.001 to 10,000,000"):
        read_file(data, "slow.kva")


# --- merges, channels, labels --------------------------------------------------------------------


def test_disjoint_one_sample_blocks_are_refused_before_the_merge() -> None:
    """3,000 text-export blocks of one sample each: a table of 3,000 rows x 6,000 columns for 6,000 values."""
    blocks = "".join(f"\r\n# P{k}\r\n{k / 1000:.3f} 1 2\r\n" for k in range(3000))
    data = ("#Kinovea Trajectory data export\r\n#T X Y\r\n" + blocks).encode()
    out = read_hostile(data, "blocks.txt", budget=64 * MiB)
    assert "merging 3,000 tracks onto one time axis would make 3,000 rows x 6,000 columns" in out.message
    assert "MERGE_MAX_AMPLIFICATION = 8" in out.message


def test_a_header_with_too_many_columns_is_refused() -> None:
    header = "time," + ",".join(f"a{i}" for i in range(20_000))
    out = read_hostile((header + "\n" + "0," * 20_000 + "0\n").encode(), "wide.csv", budget=64 * MiB)
    assert "TEXT_MAX_COLUMNS = 10,000" in out.message and out.error.fault.line == 1


def test_repeated_names_are_labelled_in_one_pass() -> None:
    """Names 'C7', 'C7 #2' ... 'C7 #2000' then 2,000 more 'C7': each label was searched from #2 upwards."""
    cols = [f"C7 #{k}" if k > 1 else "C7" for k in range(1, 2001)] + ["C7"] * 2000
    header = '"Time",' + ",".join(f'"{c}/0/X","{c}/0/Y"' for c in cols)
    row = '"0",' + ",".join('"1","2"' for _ in cols)
    r = read_file(f"{header}\r\n{row}\r\n".encode(), "names.csv")
    labels = [p.label for p in r.points]
    assert len(set(labels)) == len(labels) == 4000 and labels[2000:2002] == ["C7 #2001", "C7 #2002"]


# --- time units ----------------------------------------------------------------------------------


@pytest.mark.parametrize("unit", ["frames@1e-22", "frames@0.0000000000000000000001", "frames@1e9",
                                  "frames@100000000000000000000000000", "frames@1e999"])
def test_absurd_frame_rates_are_refused(unit: str) -> None:
    with pytest.raises(InputError, match=r"frames per second is outside 0\.001 to 10,000,000") as e:
        read_file(b"frame,theta1\n0,1\n1,2\n", "f.csv", time_unit=unit)
    assert e.value.fault.path == ("mapping", "time_unit") and not isinstance(e.value, ReaderError)


@pytest.mark.parametrize("unit", ["frames@0.001", "frames@30", "frames@1e6", "frames@10000000"])
def test_plausible_frame_rates_are_accepted(unit: str) -> None:
    r = read_file(b"frame,theta1\n0,1\n1,2\n", "f.csv", time_unit=unit)
    assert r.time[1] == pytest.approx(1 / float(unit.split("@")[1]))


def test_a_json_frame_rate_outside_any_camera_is_refused() -> None:
    doc = {"metadata": {"captureFramerate": 1e-9}, "data": {"timeseries": [
        {"name": "P", "timeUnit": "F", "time": [0, 1], "data": {"0": [[1, 2], [3, 4]]}}]}}
    with pytest.raises(ReaderError, match=r"the frame rate the file states.*outside"):
        read_file(json.dumps(doc).encode(), "e.json")


def test_calibration_and_points_out_of_range() -> None:
    """Found by the fuzz hunt (a '1e308' written into the distorted.kva sample): numpy overflowed in the transform."""
    line = ("<Calibration><CalibrationLine><Length>50</Length><Segment><A>0;0</A><B>{b}</B></Segment>"
            "<Origin>0;50</Origin><Axis>LineHorizontal</Axis></CalibrationLine></Calibration>")
    track = "<Tracks><Track name='P'><TrackPointList><TrackPoint>{x};1;0</TrackPoint></TrackPointList></Track></Tracks>"
    r = read_file(_kva(line.format(b="1e200;0") + track.format(x=1)), "cal.kva")
    assert not r.points[0].y_up and any("out of range" in n for n in r.notes)  # kept in pixels, and said why
    with pytest.raises(ReaderError, match="out of range once calibrated") as e:
        read_file(_kva(line.format(b="25;0") + track.format(x="1e308")), "pt.kva")
    assert e.value.fault.line == 2
