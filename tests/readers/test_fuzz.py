"""Fuzzing each reader: raw bytes behind its signature, and structured mutations of real files it reads.

Mutations: truncation, byte flips, duplicated blocks, and huge repeat counts (every number in the
file is a candidate for 999999999 and friends); zip members are mutated inside the archive and the
archive rebuilt, so the mutation reaches the XML rather than a CRC check. Every outcome must be a
well-formed :class:`Recording` or an :class:`InputError`, and no read may raise the process's peak
RSS by 300 MiB or more (measured on Linux by resetting the peak before each read).

A fixed seed and ``HNS_FUZZ_EXAMPLES`` (default 40 per test) as in test_properties.py: a longer
random hunt is ``HNS_FUZZ_EXAMPLES=5000 scripts/test tests/readers/test_fuzz.py``.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import zipfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hns_core.errors import InputError
from hns_core.readers import READERS, Probe, read_file
from hns_core.recording import Recording

from .hostile import BUDGET
from .test_properties import VALID

HUNT = os.environ.get("HNS_FUZZ_EXAMPLES")
FUZZ = settings(max_examples=int(HUNT or "40"), deadline=None, database=None, derandomize=HUNT is None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def _status_kib(field: str) -> int | None:
    try:
        with open("/proc/self/status") as f:
            return next((int(line.split()[1]) for line in f if line.startswith(field + ":")), None)
    except OSError:
        return None


def _reset_peak() -> int | None:
    """Reset the peak RSS (Linux: /proc/self/clear_refs); the RSS now, in bytes, or None where unsupported."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
    except OSError:
        return None
    rss = _status_kib("VmRSS")
    return None if rss is None else rss * 1024


def _reader_of(name: str, data: bytes) -> str:
    probe = Probe.of(data, name)
    return next(r.name for r in READERS if r.sniff(probe))


def _plain_zip() -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("Subject1/a.csv", "time,a\n0,1\n")
    return buf.getvalue()


_EXTRA = [  # files of the refusing readers, which no fixture holds
    ("a.zip", _plain_zip()),
    ("a.html", b'<?xml version="1.0"?><html><body><table><tr><td>1</td></tr></table></body></html>'),
    ("a.svg", b'<?xml version="1.0"?><svg xmlns="http://www.w3.org/2000/svg"><rect width="1"/></svg>'),
]
CORPUS: dict[str, list[tuple[str, bytes]]] = {}
for _name, _data in [*VALID, *_EXTRA]:
    with contextlib.suppress(InputError):
        CORPUS.setdefault(_reader_of(_name, _data), []).append((_name, _data))
READER_NAMES = sorted(CORPUS)

SIGNATURES = {  # bytes that make a file reach each reader, for the raw-bytes fuzz
    "c3d": b"\x02\x50" + bytes(510) + b"\x01\x50\x02\x54", "trc": b"PathFileType\t4\t(X/Y/Z)\tf.trc\n",
    "opensim_table": b"version=1\nnRows=3\nnColumns=2\ninDegrees=yes\nendheader\n",
    "kinovea_ods": b"PK\x03\x04", "kinovea_xlsx": b"PK\x03\x04", "zip_archive": b"PK\x03\x04",
    "kva": b'<?xml version="1.0"?><KinoveaVideoAnalysis>',
    "kinovea_msxml": b'<?xml version="1.0"?><?mso-application progid="Excel.Sheet"?><Workbook>',
    "kinovea_xhtml": b"<html>", "other_xml": b"<?xml version='1.0'?><a>",
    "kinovea_json": b'{"metadata": {}, "data": ', "generic_json": b"[",
    "kinovea_txt": b"#Kinovea Trajectory data export\n#T X Y\n", "kinovea_csv": b'"Time","P/0/X","P/0/Y"\r\n',
    "generic_csv": b"time,theta1\n",
}
HUGE = [b"999999999", b"4294967296", b"1e308", b"-1", b"0", b"99999999999999999999", b"NaN", b"1.5e-300"]


def _check(data: bytes, name: str) -> None:
    """Read: a Recording that holds together, or an InputError; anything else fails. Peak RSS stays bounded."""
    start = _reset_peak()
    try:
        rec = read_file(data, name)
    except InputError as e:
        assert e.faults and str(e)
    else:
        _well_formed(rec)
    peak = _status_kib("VmHWM")
    if start is not None and peak is not None:
        assert peak * 1024 - start < BUDGET, f"peak RSS grew by {(peak * 1024 - start) / 2**20:.0f} MiB"


def _well_formed(rec: Recording) -> None:
    assert isinstance(rec, Recording) and rec.time.shape == (rec.n_samples,)
    assert rec.format in {f.id for r in READERS for f in r.formats}
    for chan in (*rec.points, *rec.angles):
        arrays = (chan.x, chan.y) if hasattr(chan, "x") else (chan.values,)
        assert all(a.shape == rec.time.shape for a in arrays)
        if chan.lines is not None:
            assert chan.lines.dtype == np.int64 and chan.lines.shape == rec.time.shape and (chan.lines >= 0).all()
    if rec.n_samples and (rec.points or rec.angles):
        rec.locate(0, (rec.points or rec.angles)[0])


# --- mutations -----------------------------------------------------------------------------------


def _truncate(data: bytes, where: float) -> bytes:
    return data[: int(len(data) * where)]


def _flip(data: bytes, flips: list[tuple[float, int]]) -> bytes:
    b = bytearray(data)
    for where, value in flips:
        if b:
            b[min(int(where * len(b)), len(b) - 1)] = value
    return bytes(b)


def _duplicate(data: bytes, start: float, length: float, at: float, times: int) -> bytes:
    s = int(start * len(data))
    block = data[s : s + max(1, int(length * len(data) / 4))]
    i = int(at * len(data))
    return data[:i] + block * times + data[i:]


def _huge_counts(data: bytes, picks: list[tuple[float, int]]) -> bytes:
    numbers = list(re.finditer(rb"\d+", data))
    if not numbers:
        return data
    chosen = {int(w * len(numbers)) % len(numbers): HUGE[k % len(HUGE)] for w, k in picks}
    out, last = [], 0
    for i, m in enumerate(numbers):
        if i in chosen:
            out += [data[last : m.start()], chosen[i]]
            last = m.end()
    return b"".join([*out, data[last:]])


MUTATIONS = st.one_of(
    st.tuples(st.just("truncate"), st.floats(0.0, 1.0)),
    st.tuples(st.just("flip"), st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(0, 255)), min_size=1, max_size=8)),
    st.tuples(st.just("duplicate"), st.tuples(st.floats(0, 1), st.floats(0, 1), st.floats(0, 1), st.integers(1, 50))),
    st.tuples(st.just("huge"), st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(0, 100)), min_size=1, max_size=6)),
)


def _mutate(data: bytes, mutation: tuple) -> bytes:
    kind, arg = mutation
    if kind == "truncate":
        return _truncate(data, arg)
    if kind == "flip":
        return _flip(data, arg)
    if kind == "duplicate":
        return _duplicate(data, *arg)
    return _huge_counts(data, arg)


def _mutate_zip(data: bytes, member: float, mutation: tuple) -> bytes:
    """Mutate one member's content (chosen by ``member``) and rebuild the archive; truncation cuts the archive."""
    if mutation[0] == "truncate":
        return _truncate(data, mutation[1])
    z = zipfile.ZipFile(io.BytesIO(data))
    infos = z.infolist()
    target = infos[int(member * len(infos)) % len(infos)].filename
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as out:
        for info in infos:
            content = z.read(info)
            out.writestr(info.filename, _mutate(content, mutation) if info.filename == target else content)
    return buf.getvalue()


# --- the tests, per reader -----------------------------------------------------------------------


def test_every_reader_has_a_corpus() -> None:
    assert set(READER_NAMES) == {r.name for r in READERS}


@pytest.mark.parametrize("reader", READER_NAMES)
@FUZZ
@given(data=st.data())
def test_mutated_files(reader: str, data: st.DataObject) -> None:
    name, original = data.draw(st.sampled_from(CORPUS[reader]), label="file")
    mutation = data.draw(MUTATIONS, label="mutation")
    if original.startswith(b"PK\x03\x04"):
        mutated = _mutate_zip(original, data.draw(st.floats(0, 1), label="member"), mutation)
    else:
        mutated = _mutate(original, mutation)
    _check(mutated, name)


@pytest.mark.parametrize("reader", READER_NAMES)
@FUZZ
@given(tail=st.binary(max_size=3000))
def test_raw_bytes_behind_a_signature(reader: str, tail: bytes) -> None:
    _check(SIGNATURES[reader] + tail, f"fuzz.{reader}")


@FUZZ
@given(st.sampled_from([n for n, d in VALID if d.startswith(b"PK\x03\x04")]), st.integers(1, 10**9),
       st.sampled_from(["number-rows-repeated", "number-columns-repeated"]))
def test_ods_and_xlsx_with_huge_repeats(name: str, count: int, attribute: str) -> None:
    """Repeat attributes written on every cell and row of the spreadsheets (ODS reads them; XLSX ignores them)."""
    original = dict(VALID)[name]
    z = zipfile.ZipFile(io.BytesIO(original))
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as out:
        for info in z.infolist():
            content = z.read(info)
            if info.filename.endswith(".xml"):
                content = re.sub(rb"<(table:table-(?:cell|row)|x:c|x:row)(?=[ />])",
                                 rb'<\1 table:%s="%d"' % (attribute.encode(), count), content)
            out.writestr(info.filename, content)
    _check(buf.getvalue(), name)
