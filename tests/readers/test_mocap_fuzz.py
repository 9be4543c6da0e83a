"""Property-based tests of the motion-capture readers: whatever the bytes, ``read`` returns a
Recording or raises an InputError, and ``sniff`` answers True or False (fixed seed, CI-sized;
HNS_FUZZ_EXAMPLES raises the count for a longer, random hunt, as in test_properties.py)."""

from __future__ import annotations

import contextlib
import os
import types

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hns_core.errors import InputError
from hns_core.readers import c3d, opensim_table, trc
from tests import mocap_fixtures as fx

from .c3d_builder import DEC, build_c3d

HUNT = os.environ.get("HNS_FUZZ_EXAMPLES")
FAST = settings(max_examples=int(HUNT or "200"), deadline=None, database=None, derandomize=HUNT is None,
                suppress_health_check=[HealthCheck.too_slow])

SHORT = fx.movement(duration=0.1)
_PTS = np.random.default_rng(3).uniform(-900, 900, (3, 4, 3)).round(1)
VALID = {
    c3d: [fx.c3d_bytes(SHORT), build_c3d(_PTS, scale=0.1), build_c3d(_PTS, processor=DEC),
          build_c3d(_PTS, analog=np.ones((2, 8)), analog_per_frame=2)],
    trc: [fx.trc_bytes(SHORT), (b"PathFileType 4 (X/Y/Z) s.trc\nDataRate NumFrames NumMarkers Units\n50 2 1 mm\n"
                                b"Frame# Time A\nX1 Y1 Z1\n1 0 1 2 3\n2 0.02 4 5 6\n")],
    opensim_table: [fx.mot_bytes(SHORT), b"name ik\ndatacolumns 2\ndatarows 2\nendheader\ntime a\n0 1\n0.1 2\n"],
}
NAMES = {c3d: "f.c3d", trc: "f.trc", opensim_table: "f.mot"}
MODULES = st.sampled_from(list(VALID))


def read(module, data: bytes) -> None:
    p = types.SimpleNamespace(data=data, head=data[:65536], filename=NAMES[module])
    assert module.sniff(p) in (True, False)
    with contextlib.suppress(InputError):
        module.read(p)


@FAST
@given(MODULES, st.binary(max_size=3000))
def test_random_bytes(module, data: bytes) -> None:
    read(module, data)


@FAST
@given(st.binary(min_size=510, max_size=3000))
def test_random_bytes_after_a_c3d_signature(data: bytes) -> None:
    read(c3d, b"\x02\x50" + data)


@FAST
@given(MODULES, st.data(), st.floats(0.0, 1.0))
def test_truncated_files(module, draw, cut: float) -> None:
    data = draw.draw(st.sampled_from(VALID[module]))
    read(module, data[: int(len(data) * cut)])


@FAST
@given(MODULES, st.data(), st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(0, 255)), min_size=1, max_size=8),
       st.booleans())
def test_corrupted_files(module, draw, flips: list[tuple[float, int]], near_start: bool) -> None:
    data = bytearray(draw.draw(st.sampled_from(VALID[module])))
    span = min(len(data), 2048) if near_start else len(data)   # C3D: the header and the parameters
    for where, value in flips:
        data[min(int(where * span), len(data) - 1)] = value
    read(module, bytes(data))


@FAST
@given(st.data(), st.lists(st.tuples(st.integers(0, 1023), st.sampled_from([0, 1, 0x7F, 0x80, 0xFF, 0x7FFF, 0x8000,
                                                                             0xFFFF, 84, 85, 86])),
                           min_size=1, max_size=4))
def test_c3d_extreme_words(draw, words: list[tuple[int, int]]) -> None:
    """Counts, offsets, dimensions and types set to the values that break trusting parsers."""
    data = bytearray(draw.draw(st.sampled_from(VALID[c3d])))
    for where, value in words:
        data[2 * where: 2 * where + 2] = value.to_bytes(2, "little")
    read(c3d, bytes(data))


@FAST
@given(st.sampled_from([trc, opensim_table]), st.data(),
       st.lists(st.tuples(st.floats(0.0, 1.0), st.sampled_from(["\t", " ", "\n", "", "nan", "-", "1e999", "x",
                                                                 "endheader", "\t\t\t", "time"])), max_size=5))
def test_text_edits(module, draw, edits: list[tuple[float, str]]) -> None:
    text = draw.draw(st.sampled_from(VALID[module])).decode()
    for where, token in edits:
        k = int(where * len(text))
        text = text[:k] + token + text[k + 1:]
    read(module, text.encode())
