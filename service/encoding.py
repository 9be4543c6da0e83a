"""Turning results into bytes: JSON (orjson, numpy-aware), CSV and ZIP.

JSON: numpy arrays are serialised natively by orjson; NaN becomes null (used for CG forces
that do not exist). CSV: one row per frame, a unit in every column name, the subject and the
processing echoed in leading ``#`` lines; text cells that a spreadsheet would run as a
formula are neutralised. ZIP: one CSV per file, a ``.problem.json`` for each file that
failed, and a ``manifest.json`` listing every file in upload order.
"""

from __future__ import annotations

import io
import re
import zipfile
from typing import Any, Iterable, Sequence

import numpy as np
import orjson
from starlette.responses import Response

__all__ = ["JSONBytes", "dumps", "to_csv", "to_zip", "csv_safe", "safe_stem"]

_OPTS = orjson.OPT_SERIALIZE_NUMPY | orjson.OPT_NON_STR_KEYS


def _default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):  # orjson serialises C-contiguous arrays of plain dtypes natively
        if obj.dtype.kind in "fb" and not obj.flags.c_contiguous:  # a column of an (n, 3) array
            return np.ascontiguousarray(obj)
        return np.ascontiguousarray(obj, dtype=float if obj.dtype.kind in "fc" else obj.dtype).tolist()
    if isinstance(obj, (tuple, set, frozenset)):
        return list(obj)
    raise TypeError(f"cannot serialise {type(obj).__name__}")


def dumps(obj: Any) -> bytes:
    return orjson.dumps(obj, default=_default, option=_OPTS)


class JSONBytes(Response):
    """A JSON response from an already-built structure of dicts, lists and numpy arrays."""

    media_type = "application/json"

    def render(self, content: Any) -> bytes:
        return dumps(content)


_FORMULA_START = ("=", "+", "-", "@", "\t", "\r", "|", "%")


def csv_safe(text: str) -> str:
    """Neutralise a text cell that a spreadsheet would evaluate (OWASP CSV injection):
    prefix it with an apostrophe, then quote it for CSV."""
    if text.startswith(_FORMULA_START):
        text = "'" + text
    return '"' + text.replace('"', '""') + '"'


_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")


def safe_stem(filename: str, index: int) -> str:
    """A name for an archive member derived from an uploaded file's name: never a path."""
    base = filename.replace("\\", "/").rsplit("/", 1)[-1]
    stem = base.rsplit(".", 1)[0] if "." in base else base
    stem = _UNSAFE.sub("_", stem).strip("._") or "file"
    return f"{index:02d}_{stem[:80]}"


def to_csv(columns: Sequence[tuple[str, np.ndarray]], header_lines: Iterable[str] = ()) -> bytes:
    """CSV with one column per (name, array) and ``#`` lines first.

    Each ``#`` line is written as a single quoted cell, so whatever text it echoes (a file
    name, a note) stays inside one cell that starts with ``#``.
    """
    out = io.StringIO()
    for line in header_lines:
        out.write(csv_safe("# " + line.replace("\r", " ").replace("\n", " ")))
        out.write("\r\n")
    out.write(",".join(csv_safe(name) if not name.isidentifier() else name for name, _ in columns))
    out.write("\r\n")
    if columns:
        out.write(_rows(columns).decode("ascii"))
    return out.getvalue().encode("utf-8")


def _rows(columns: Sequence[tuple[str, np.ndarray]]) -> bytes:
    """The data rows. orjson writes each float in its shortest round-trip form, in C: a 2-D
    array becomes ``[[a,b],[c,d]]``, so rows are the text between ``],[``. NaN (null) becomes
    an empty cell. Boolean columns, which must come last, are written as 0/1."""
    flags = [np.asarray(a).dtype == bool for _, a in columns]
    n_numbers = flags.index(True) if True in flags else len(flags)
    if any(not f for f in flags[n_numbers:]):
        raise ValueError("boolean columns must come after the numeric ones")

    def block(arrays: list[np.ndarray], dtype: type) -> list[bytes]:
        text = orjson.dumps(np.ascontiguousarray(np.column_stack(arrays), dtype=dtype),
                            option=orjson.OPT_SERIALIZE_NUMPY)
        return text[2:-2].replace(b"null", b"").split(b"],[")

    arrays = [np.asarray(a) for _, a in columns]
    rows = block(arrays[:n_numbers], np.float64) if n_numbers else None
    if n_numbers < len(arrays):
        bits = block(arrays[n_numbers:], np.int8)
        rows = bits if rows is None else [a + b"," + f for a, f in zip(rows, bits)]
    return b"\r\n".join(rows) + b"\r\n"  # type: ignore[arg-type]


def to_zip(members: Iterable[tuple[str, bytes]]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=6) as zf:
        for name, data in members:
            zf.writestr(name, data)
    return buf.getvalue()
