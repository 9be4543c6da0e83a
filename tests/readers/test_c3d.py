"""C3D reader: files written by ezc3d (as capture software does) and by a test builder for the
layouts and faults ezc3d's writer cannot produce."""

from __future__ import annotations

import os
import struct
import tempfile
import types

import numpy as np
import pytest

from hns_core.errors import InputError, ReaderError, UnsupportedFormatError
from hns_core.readers import c3d, limits
from tests import mocap_fixtures as fx

from .c3d_builder import DEC, build_c3d


def probe(data: bytes, name: str = "trial.c3d") -> types.SimpleNamespace:
    return types.SimpleNamespace(data=data, head=data[:65536], filename=name)


@pytest.fixture(scope="module")
def trial() -> tuple[fx.Movement, bytes]:
    mov = fx.movement()
    return mov, fx.c3d_bytes(mov, first_frame=11)


def test_reads_labels_units_rate_time_and_axes(trial: tuple[fx.Movement, bytes]) -> None:
    mov, data = trial
    r = c3d.read(probe(data))
    assert r.format == "c3d" and r.up_axis == "+z" and r.frame_rate_hz == 100.0
    assert [p.label for p in r.points] == list(fx.MARKERS)
    assert {p.length_unit for p in r.points} == {"mm"}
    assert all(p.z is not None and p.z.shape == (mov.time.size,) for p in r.points)
    # frame 11 is the first stored frame: frame 1 would be 0 s
    np.testing.assert_allclose(r.time, (10 + np.arange(mov.time.size)) / 100.0, rtol=0, atol=1e-15)
    lab = fx.lab_markers(mov, up="z")
    c7 = next(p for p in r.points if p.label == "C7")
    got = np.column_stack([c7.x, c7.y, c7.z])
    # float32 storage: each coordinate within half a unit in the last place of a 32-bit float
    np.testing.assert_allclose(got, lab["C7"], rtol=2.0 ** -24, atol=0)
    assert any("2 analog channel(s) at 1000 Hz" in n and "ignored" in n for n in r.notes)
    assert r.extra["analog_channels"] == 2 and r.extra["first_frame"] == 11


def test_negative_residual_is_missing(trial: tuple[fx.Movement, bytes]) -> None:
    _, data = trial
    r = c3d.read(probe(data))
    gap = next(p for p in r.points if p.label == fx.GAP_MARKER)
    missing = np.flatnonzero(np.isnan(gap.x))
    assert missing.tolist() == list(range(fx.GAP.start, fx.GAP.stop))
    assert np.isnan(gap.y[missing]).all() and np.isnan(gap.z[missing]).all()
    assert all(not np.isnan(p.x).any() for p in r.points if p.label != fx.GAP_MARKER)
    assert any("5 marker sample(s) with a negative residual" in n for n in r.notes)


@pytest.mark.parametrize(("processor", "scale"), [(84, -1.0), (84, 0.1), (DEC, -1.0), (DEC, 0.1)],
                         ids=["intel-float", "intel-int16", "dec-float", "dec-int16"])
def test_byte_orders_and_integer_storage(processor: int, scale: float) -> None:
    rng = np.random.default_rng(1)
    pts = rng.uniform(-1500, 1500, (4, 9, 3)).round(1)
    data = build_c3d(pts, processor=processor, scale=scale, analog=rng.integers(-50, 50, (2, 27)).astype(float),
                     analog_per_frame=3)
    r = c3d.read(probe(data))
    got = np.stack([np.column_stack([p.x, p.y, p.z]) for p in r.points])
    # float32 arithmetic: 32-bit floats, or 16-bit integers times a 32-bit scale
    np.testing.assert_allclose(got, pts, rtol=0, atol=1500 * 2.0 ** -22)
    assert r.extra["processor"] == ("DEC" if processor == DEC else "Intel")
    assert r.extra["point_storage"] == ("float" if scale < 0 else "integer")


def test_model_outputs_are_left_out_and_labels_repaired() -> None:
    pts = np.zeros((4, 3, 3))
    groups = {"POINT": {"LABELS": ["C7", "C7", "LKneeAngles"], "ANGLES": ["LKneeAngles"]}}
    r = c3d.read(probe(build_c3d(pts, groups=groups)))
    assert [p.label for p in r.points] == ["C7", "C7 #2", "Point 4"]
    assert r.extra["model_outputs_dropped"] == ["LKneeAngles"]
    assert any("model outputs" in n for n in r.notes)
    assert any("labelled 'Point 4'" in n for n in r.notes)
    assert any("exactly at (0, 0, 0)" in n for n in r.notes)


def test_more_than_32767_frames_stored_as_a_negative_count() -> None:
    n = 40_000
    pts = np.zeros((1, n, 3))
    pts[0, :, 0] = np.arange(n) % 1000
    data = build_c3d(pts, groups={"POINT": {"FRAMES": n - 65536}}, header_last=65535)
    r = c3d.read(probe(data))
    assert r.n_samples == n and r.points[0].x[-1] == (n - 1) % 1000
    assert any("above 32767" in note for note in r.notes)


def test_time_unit_must_agree_with_the_rate(trial: tuple[fx.Movement, bytes]) -> None:
    _, data = trial
    assert c3d.read(probe(data), time_unit="frames@100").n_samples == 200
    with pytest.raises(ReaderError, match="contradicts"):
        c3d.read(probe(data), time_unit="ms")
    with pytest.raises(InputError, match="not a unit of time") as e:
        c3d.read(probe(data), time_unit="fortnights")
    assert e.value.fault.path == ("mapping", "time_unit")


def test_sniff() -> None:
    data = build_c3d(np.zeros((1, 2, 3)))
    assert c3d.sniff(probe(data, "x.bin"))
    assert c3d.sniff(probe(data[:100], "x.c3d"))            # a broken C3D is still answered as one
    assert not c3d.sniff(probe(b"time,theta1\n0,1\n", "x.c3d"))
    assert not c3d.sniff(probe(b"PathFileType\t4\n", "x.trc"))


# ------------------------------------------------------------------------------- bad files


def test_no_points_is_refused_with_what_the_file_holds() -> None:
    data = build_c3d(np.zeros((0, 5, 3)), analog=np.zeros((3, 10)), analog_per_frame=2)
    with pytest.raises(UnsupportedFormatError, match=r"no 3-D points.*3 analog channel") as e:
        c3d.read(probe(data, "forces.c3d"))
    assert e.value.fault.file == "forces.c3d" and e.value.fault.column == "POINT:USED"


@pytest.mark.parametrize("cut", [1, 8, 600])
def test_truncated_file_names_the_frame(cut: int) -> None:
    # 3 float points: 48 bytes a frame; 100 frames = 4800 bytes, padded with 320 zeros to 10 blocks
    data = build_c3d(np.zeros((3, 100, 3)), truncate=320 + cut)
    with pytest.raises(ReaderError, match="truncated") as e:
        c3d.read(probe(data))
    f = e.value.fault
    assert f.file == "trial.c3d" and f.column == "data"
    assert f.line == (4800 - cut) // 48 + 1  # the first incomplete frame, 1-based
    # said as a frame, not a line of text (a binary file has none): "trial.c3d, frame 100, column data: ..."
    assert f.line_kind == "frame" and str(e.value).startswith(f"trial.c3d, frame {f.line}, column data: ")


def test_short_and_foreign_files() -> None:
    with pytest.raises(ReaderError, match="512-byte header"):
        c3d.read(probe(b"\x02\x50" + b"\x00" * 100))
    with pytest.raises(ReaderError, match="not a C3D file"):
        c3d.read(probe(b"\x02\x51" + b"\x00" * 1000))


@pytest.mark.parametrize(
    ("groups", "column", "message"),
    [({"POINT": {"USED": []}}, "POINT:USED", "has no value"),
     ({"POINT": {"RATE": 0.0}}, "POINT:RATE", "point rate is 0"),
     ({"ANALOG": {"SCALE": [1.0]}}, "ANALOG:SCALE", "1 value.*2 analog channels"),
     ({"POINT": {"FRAMES": 500}}, "data", "truncated")],
    ids=["empty-used", "no-rate", "missing-analog-scales", "frames-beyond-the-file"],
)
def test_inconsistent_parameters(groups: dict, column: str, message: str) -> None:
    data = build_c3d(np.zeros((2, 4, 3)), groups=groups, analog=np.zeros((2, 4)), analog_per_frame=1,
                     **({"rate": 0.0} if column == "POINT:RATE" else {}))
    with pytest.raises(ReaderError, match=message) as e:
        c3d.read(probe(data))
    assert e.value.fault.column == column and e.value.fault.file == "trial.c3d"


def test_corrupt_parameter_chain() -> None:
    data = bytearray(build_c3d(np.zeros((1, 2, 3))))
    # the first group's "offset to next" (bytes 512+4 + 2 + len('POINT')) now points past its entry
    at = 512 + 4 + 2 + 5
    data[at] += 7
    with pytest.raises(ReaderError, match="parameter section is corrupt"):
        c3d.read(probe(bytes(data)))


def test_big_endian_files_are_refused_by_name() -> None:
    data = bytearray(build_c3d(np.zeros((1, 2, 3))))
    data[512 + 3] = 86
    with pytest.raises(UnsupportedFormatError, match="big-endian"):
        c3d.read(probe(bytes(data)))


def test_caps_are_checked_before_reading(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(limits, "C3D_MAX_MARKER_SAMPLES", 10)
    calls = []
    monkeypatch.setattr(c3d, "_decode", lambda *a: calls.append(a))
    with pytest.raises(ReaderError, match="12 marker samples, which exceeds the cap C3D_MAX_MARKER_SAMPLES = 10"):
        c3d.read(probe(build_c3d(np.zeros((3, 4, 3)))))
    assert calls == []  # refused before ezc3d was asked


def test_the_temporary_file_is_removed(trial: tuple[fx.Movement, bytes], tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(c3d.tempfile, "gettempdir", lambda: str(tmp_path))
    c3d.read(probe(trial[1]))
    with pytest.raises(ReaderError):
        c3d.read(probe(build_c3d(np.zeros((2, 4, 3)), groups={"ANALOG": {"OFFSET": "x"}})))
    assert list(tmp_path.iterdir()) == []


def _ezc3d_points(data: bytes, tmp_path) -> np.ndarray:
    import ezc3d

    path = tmp_path / "same.c3d"
    path.write_bytes(data)
    return np.asarray(ezc3d.c3d(str(path))["data"]["points"])[:3]


def _with_empty_parameter_at_the_end(pts: np.ndarray) -> bytes:
    """An empty 80×0 text parameter (Vicon Nexus writes POINT:DESCRIPTIONS and ANALOG:DESCRIPTIONS so) as the
    last entry, fewer than 80 bytes before the end of the parameter section."""
    for k in range(1, 600):
        data = build_c3d(pts, groups={"ANALOG": {"FILLER": "x" * (k % 250 + 1), "PAD": "y" * (k // 250 + 1),
                                                 "DESCRIPTIONS": ("text", (80, 0), b"")}})
        pblocks = data[512 + 2]
        section_end = 512 + pblocks * 512
        at = data.rfind(b"DESCRIPTIONS", 512, section_end) + len(b"DESCRIPTIONS") + 2 + 4  # past type, dims
        if section_end - at < 80:
            return data
    raise AssertionError("no filler put the parameter near the end")


def test_an_empty_80x0_parameter_near_the_end_is_read_as_ezc3d_reads_it(tmp_path) -> None:
    """Issue 18: 0 values cannot exceed anything (a Vicon Nexus export was refused with 'declares 80×0
    values, more than the parameter section holds')."""
    pts = np.random.default_rng(3).normal(size=(3, 40, 3)) * 100
    data = _with_empty_parameter_at_the_end(pts)
    rec = c3d.read(probe(data))
    xyz = np.stack([[p.x, p.y, p.z] for p in rec.points], axis=1)
    np.testing.assert_allclose(xyz, _ezc3d_points(data, tmp_path), rtol=1e-6)
    np.testing.assert_allclose(xyz, pts.transpose(2, 0, 1), rtol=1e-6)


def test_an_empty_parameter_that_would_loop_without_end_is_refused() -> None:
    data = build_c3d(np.zeros((1, 5, 3)), groups={"ANALOG": {"DESCRIPTIONS": ("text", (255, 255, 255, 0), b"")}})
    with pytest.raises(ReaderError, match="none, but the C3D library would loop 16,581,375 times") as e:
        c3d.read(probe(data))
    assert e.value.fault.column == "DESCRIPTIONS"


def test_counts_past_data_that_end_on_a_whole_frame_read_the_frames_there_are(tmp_path) -> None:
    """Issue 18: an NDI Optotrak export says frames 1 to 1149 in its header and POINT:FRAMES = 1149, and its
    data end, exactly, after 29 frames. ezc3d reads the 29; so does hns, with a note."""
    pts = np.random.default_rng(4).normal(size=(2, 29, 3)) * 100
    whole = build_c3d(pts, groups={"POINT": {"FRAMES": 1149}}, header_last=1149)
    data_start = struct.unpack("<H", whole[16:18])[0]
    data = whole[: (data_start - 1) * 512 + 29 * 2 * 16]  # no padding after the last frame
    rec = c3d.read(probe(data))
    assert rec.time.size == 29
    xyz = np.stack([[p.x, p.y, p.z] for p in rec.points], axis=1)
    np.testing.assert_allclose(xyz, _ezc3d_points(data, tmp_path), rtol=1e-6)
    assert any("declares 1149 frames" in n and "header's frames 1 to 1149" in n and "after 29" in n
               for n in rec.notes), rec.notes
    assert c3d.preflight(probe(data)).frames == 29
    # a partial frame at the end is still a truncated file
    with pytest.raises(ReaderError, match="truncated"):
        c3d.read(probe(data[:-7]))


def test_a_header_range_that_disagrees_with_point_frames_is_noted_and_the_parameter_followed() -> None:
    pts = np.random.default_rng(5).normal(size=(2, 30, 3))
    rec = c3d.read(probe(build_c3d(pts, header_last=1149)))
    assert rec.time.size == 30
    assert any("POINT:FRAMES = 30, followed over the header's frame range 1 to 1149" in n for n in rec.notes)


def test_counts_past_the_data_with_a_rotation_section_are_refused_not_read_out_of_bounds() -> None:
    """ezc3d adds the rotations to as many frames as declared, whatever it read: with fewer frames held it
    would index past its own vector."""
    pts = np.random.default_rng(6).normal(size=(1, 10, 3))
    whole = build_c3d(pts, groups={"POINT": {"FRAMES": 50}, "ROTATION": {"USED": 0, "RATIO": 1, "DATA_START": 2}},
                      header_last=50)
    data_start = struct.unpack("<H", whole[16:18])[0]
    with pytest.raises(UnsupportedFormatError, match="declares 50 frames but its data end after 10") as e:
        c3d.read(probe(whole[: (data_start - 1) * 512 + 10 * 16]))
    assert e.value.fault.column == "ROTATION"


def test_a_markerless_file_reads_its_segment_poses_as_ezc3d_does(tmp_path) -> None:
    """Issue 18, item 9: a Theia3D export has no points but a ROTATION section of 4×4 segment poses."""
    import ezc3d

    mov = fx.movement(duration=1.0)
    data = fx.theia_c3d_bytes(mov)
    rec = c3d.read(probe(data, "theia.c3d"))
    assert rec.kind == "segments" and not rec.points
    assert [sg.label for sg in rec.segments] == list(fx.THEIA_SEGMENTS)
    path = tmp_path / "theia.c3d"
    path.write_bytes(data)
    poses = np.asarray(ezc3d.c3d(str(path))["data"]["rotations"])           # (4, 4, segments, frames)
    for k, sg in enumerate(rec.segments):
        np.testing.assert_array_equal(sg.origin, poses[:3, 3, k, :].T)
        np.testing.assert_array_equal(sg.axes, np.transpose(poses[:3, :3, k, :], (2, 0, 1)))
        assert sg.length_unit == "mm" and sg.lines[0] == 1
    np.testing.assert_allclose(rec.segments[3].origin, fx.theia_poses(mov)[3, :, :3, 3], rtol=1e-6)
    assert rec.time.size == mov.time.size and rec.frame_rate_hz == 100.0
    assert any("segment pose(s) (the ROTATION section" in n for n in rec.notes)


def test_a_file_with_neither_points_nor_segments_is_still_refused() -> None:
    data = build_c3d(np.zeros((0, 5, 3)), groups={"ROTATION": {"USED": 0, "RATIO": 1, "DATA_START": 2}})
    with pytest.raises(UnsupportedFormatError, match="no 3-D points"):
        c3d.read(probe(data))


@pytest.mark.skipif(not os.path.isdir("/proc/self/fd"), reason="unnamed copies need /proc/self/fd")
def test_the_copy_ezc3d_reads_has_no_name_while_it_is_read(trial, tmp_path, monkeypatch) -> None:
    """ezc3d reads from a path: the upload's copy has no name in the temporary directory while ezc3d reads it,
    so a worker killed during the read (the OOM killer, the health check) leaves nothing there; a named
    hns-upload-*.c3d was left per kill, up to 64 MiB each. The read is the same as before (the fixture's
    coordinates), and nothing is left after it either."""
    import ezc3d

    mov, data = trial
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    real, seen = ezc3d.ezc3d.c3d, []

    def spy(path, *args):
        seen.append((path, sorted(os.listdir(tmp_path))))
        return real(path, *args)

    monkeypatch.setattr(ezc3d.ezc3d, "c3d", spy)
    r = c3d.read(probe(data))
    assert len(seen) == 1 and seen[0][1] == [], seen
    c7 = next(p for p in r.points if p.label == "C7")
    np.testing.assert_allclose(np.column_stack([c7.x, c7.y, c7.z]), fx.lab_markers(mov, up="z")["C7"],
                               rtol=2.0 ** -24, atol=0)
    assert os.listdir(tmp_path) == []
