"""Hostile header cells and names: every pattern the readers apply to file text is linear.

The regexes these functions replace backtracked quadratically or worse (measured before the fix:
``angle_unit_in`` 6.9 s on 40,000 characters, the generic time-column pattern 83 s on 507, the legacy
unit pattern 5.4 s on 40,000). The hostile inputs below are a megabyte long: a quadratic pattern
would take hours on them, so the suite would never finish. Each test asserts the *result*; the
differential tests check that the rewrites answer as the old patterns did on short inputs.
"""

from __future__ import annotations

import importlib
import itertools
import pkgutil
import re

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import hns_core.readers as readers_pkg
from hns_core.errors import ReaderError
from hns_core.readers import generic, kinovea_csv, read_file
from hns_core.readers.series import angle_unit_in, parse_timecode, strip_frame_suffix

from .test_properties import FAST

MB = 1 << 20

# The patterns as they were (applied here only to short inputs).
OLD_ANGLE_UNIT = re.compile(r"(?:^|[\s_\-(\[])(?P<u>deg|degs|degrees?|°|rad|rads|radians?)\s*[)\]]?\s*$",
                            re.IGNORECASE)
OLD_TIME_NAME = re.compile(r"\s*(?:time|times|t|timestamp|zeit|tiempo|temps|tempo|czas|tijd|tid|aika)"
                           r"(?:\s*[_\s(\[]\s*(?P<unit>[^()\[\]]*?)\s*[)\]]?)?\s*", re.IGNORECASE)
OLD_WITH_UNIT = re.compile(r".+ \(.+\)")
OLD_TC_FRAME = re.compile(r"\s*\(-?\d+\)\s*$")

NAME_ALPHABET = st.sampled_from(list(" _-([])°sdegradiantmfx1(") + ["deg", "rad", "time", "Time", " (", "ms", "\t"])
NAMES = st.lists(NAME_ALPHABET, max_size=10).map("".join)


def _old_angle_unit(name: str) -> str | None:
    m = OLD_ANGLE_UNIT.search(name.strip())
    return None if m is None else ("rad" if m.group("u").lower().startswith("rad") else "deg")


@FAST
@given(NAMES)
def test_angle_unit_agrees_with_the_old_pattern(name: str) -> None:
    assert angle_unit_in(name) == _old_angle_unit(name)


@FAST
@given(NAMES)
def test_time_name_agrees_with_the_old_pattern(name: str) -> None:
    m = OLD_TIME_NAME.fullmatch(name)
    old = (m is not None, (m.group("unit") or None) if m else None)
    assert generic._time_name_unit(name) == old


@FAST
@given(NAMES)
def test_with_unit_agrees_with_the_old_pattern(cell: str) -> None:
    assert kinovea_csv._with_unit(cell) == bool(OLD_WITH_UNIT.fullmatch(cell))


@settings(max_examples=200, deadline=None, database=None, derandomize=True)
@given(st.lists(st.sampled_from(list(" ()-0123x") + ["(12)", " (-3)"]), max_size=10).map("".join))
def test_frame_suffix_agrees_with_the_old_pattern(text: str) -> None:
    assert strip_frame_suffix(text) == OLD_TC_FRAME.sub("", text).strip()


@pytest.mark.parametrize(
    ("name", "unit"),
    [("deg" + " " * MB + "x", None), ("Angle" + " " * MB + "(deg)", "deg"), ("(deg " * (MB // 5) + "x", None),
     ("x" * MB + "_rad", "rad"), (" " * MB + "degrees ]", "deg")],
    ids=["spaces-then-text", "spaces-then-unit", "repeated-units", "long-name", "leading-spaces"],
)
def test_angle_unit_on_megabyte_names(name: str, unit: str | None) -> None:
    assert angle_unit_in(name) == unit


@pytest.mark.parametrize(
    ("name", "expected"),
    [("time (" + " " * MB + "(", (False, None)), ("time" + " " * MB + "ms", (True, "ms")),
     ("time_" + "a " * (MB // 2) + "(", (False, None)), ("t [" + " " * MB + "ms ]", (True, "ms"))],
    ids=["spaces-then-bracket", "spaces-then-unit", "words-then-bracket", "bracketed"],
)
def test_time_name_on_megabyte_names(name: str, expected: tuple[bool, str | None]) -> None:
    assert generic._time_name_unit(name) == expected


def test_timecodes_and_frame_suffixes_on_megabyte_text() -> None:
    assert parse_timecode(" " * MB + "x") is None
    assert parse_timecode("1:10.48" + " " * MB + "(1762)") is None  # longer than any timecode
    assert strip_frame_suffix("1:10.48" + " " * MB + "(1762)") == "1:10.48"
    assert strip_frame_suffix(" " * MB + "x") == "x"


def _csv_with_header(*cells: str) -> bytes:
    return (",".join(cells) + "\n0,1\n0.5,2\n").encode()


@pytest.mark.parametrize(
    "cells",
    [('"' + " (" * (MB // 4) + '"', '"b"'), ("time (" + " " * (MB // 2) + "(", "x"),
     ("time", "deg" + " " * (MB // 2) + "x")],
    ids=["angle-angle-check", "time-column-check", "angle-unit-check"],
)
def test_csv_with_hostile_header_cells(cells: tuple[str, ...]) -> None:
    """The whole reader on such headers: a result or a located refusal, promptly."""
    try:
        r = read_file(_csv_with_header(*cells), "h.csv")
    except ReaderError as e:
        assert e.fault.line == 1
    else:
        assert r.format == "generic-csv" and r.angles[0].unit is None


def test_a_first_line_longer_than_the_cap_is_named() -> None:
    """Was: "no header in the first 0 lines"."""
    with pytest.raises(ReaderError, match=r"the line is 2,097,154 characters long") as e:
        read_file(b"a" * (2 * MB) + b",b\n1,2\n", "long.csv")
    assert e.value.fault.line == 1
    assert "TEXT_MAX_HEADER_LINE_CHARS = 1,048,576" in str(e.value)


def test_legacy_unit_row_on_megabyte_text() -> None:
    from hns_core.readers import kinovea_sheets

    assert kinovea_sheets._legacy_unit("(x,y:" * (MB // 5)) is None
    assert kinovea_sheets._legacy_unit("(x,y:a" + " " * MB) is None
    assert kinovea_sheets._legacy_unit("Coordinates (x,y: px; t:time)" + " " * MB).group("unit") == "px"


# --- the audit: every pattern the readers compile ------------------------------------------------

# pattern -> (the longest text it is applied to, None if unbounded; how it is applied; why it cannot blow up)
AUDIT: dict[str, tuple[int | None, str, str]] = {
    r"frames?(?:[_\s]?(?:no|nr|number|index|idx))?": (None, "fullmatch", "literals and one optional character"),
    r"(?:Time|t) \((?P<unit>[^)]+)\)": (None, "fullmatch", "[^)] cannot match the closing ')'"),
    r"(?P<axis>[XYxy]) \((?P<unit>[^)]*)\)": (None, "fullmatch", "as above"),
    r"\s*Time \((?P<unit>[^)]*)\)\s*": (None, "fullmatch", "as above; the spaces are anchored by literals"),
    r"\s*(?P<axis>[XY]) \((?P<unit>[^)]*)\)\s*": (None, "fullmatch", "as above"),
    r"\s*Angle \((?P<unit>[^)]*)\)\s*": (None, "fullmatch", "as above"),
    r"\(\s*x\s*,\s*y\s*:\s*(?P<unit>[^;)]+?)\s*;": (256, "search", "backtracks: applied to 256 characters only"),
    r"([A-Z]{1,3})([0-9]{1,9})": (None, "fullmatch", "bounded repeats"),
    r"[0-9]{1,9}": (None, "fullmatch", "bounded repeats"),
    r"[0-9]{1,6}": (None, "findall", "bounded repeats"),
    r"\s*(?P<time>-\s?\S+|\S+)(?P<frame>\s+\(-?\d+\))?(?P<rest>(?:\s+\S+)*)\s*":
        (None, "fullmatch", "tokens alternate strictly between \\s+ and \\S+ (lines are capped at 1 MiB)"),
    r"frames?\s*@\s*((?:\d+(?:\.\d*)?|\.\d+)(?:e[+-]?\d+)?)": (None, "fullmatch", "digits then literals, no nesting"),
    r"(\d{1,9}):(\d{1,2}):(\d{1,2}):(\d{2,3})": (64, "fullmatch", "bounded repeats, on timecodes of 64 characters"),
    r"(?:(?:(\d{1,9}):)?(\d{1,2}):)?(\d{1,9})[.,](\d{1,9})": (64, "fullmatch", "as above"),
    r'"(?:[^"]|"")*"(.+?)"': (None, "match", "a quote closes the cell or starts an escaped pair: settled in one step"),
    r'"(?:[^"]|"")*"': (None, "match", "as above (also fullmatch on the header)"),
    r"[+-]?(?:\d+(?:[.,]\d*)?|[.,]\d+)(?:[eE][+-]?\d+)?|[+-]?(?:nan|inf|infinity)": (None, "fullmatch",
                                                                                     "no nested repeats"),
    r"\S": (None, "search", "one character"),
    r"[\r\n]": (None, "search", "one character"),
    r"\r\n|\r|\n": (None, "search", "literals"),
    r"[A-Za-z_][A-Za-z0-9_]*": (None, "match", "one class repeated, nothing after it"),
    r"_t[xyz](?:/value)?$": (None, "search", "literals at each start: constant work per position"),
}


def _compiled_patterns() -> dict[str, re.Pattern]:
    found: dict[str, re.Pattern] = {}
    for info in pkgutil.iter_modules(readers_pkg.__path__):
        if info.name == "__main__":
            continue
        module = importlib.import_module(f"hns_core.readers.{info.name}")
        for value in vars(module).values():
            if isinstance(value, re.Pattern):
                found[value.pattern if isinstance(value.pattern, str) else value.pattern.decode()] = value
    return found


def test_every_reader_regex_is_audited() -> None:
    """A new pattern fails this test until it is added to AUDIT with its bound and why it is linear."""
    assert set(_compiled_patterns()) == set(AUDIT)


def test_audited_patterns_on_adversarial_text() -> None:
    """Each pattern, applied as the readers apply it, to 256 KiB strings of the characters it cares about
    (at its bound when it has one): a quadratic pattern would take minutes per string, a linear one a millisecond."""
    pieces = [" ", "(", ")", '"', "1", ":", "x", ";"]
    for source, pattern in _compiled_patterns().items():
        bound, mode, _ = AUDIT[source]
        for a, b in itertools.product(pieces, repeat=2):
            text = (a + b) * ((bound or 256 * 1024) // 2)
            getattr(pattern, mode)(text if isinstance(pattern.pattern, str) else text.encode())
