"""The structured answer: a dict of numpy arrays serialised by orjson.

orjson writes C-contiguous numpy arrays natively (the columns of an ``(n, 3)`` array are made
contiguous first), each float in its shortest round-trip form; NaN becomes null (used for CG
forces that do not exist). The layout of a result comes from the core's table of result
columns (:mod:`hns_core.results`), the echo from the analysis itself.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import orjson
from starlette.responses import Response

from hns_core.analysis import OMITTABLE, Analysis
from hns_core.normalisation import normalisation
from hns_core.results import present_columns, units

from .. import __version__

__all__ = ["JSONBytes", "dumps", "result_dict", "json_chunks", "STREAM_CHUNK_BYTES"]

#: Pieces of a streamed answer are about this size: no single write is large (uvloop cuts off a
#: body written in one piece past 2 GiB) and no single encoding call is long.
STREAM_CHUNK_BYTES = 1 << 20
_ROWS = 10_000  # rows of an array encoded per call: a few ms with the interpreter lock held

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


def result_dict(analysis: Analysis) -> dict[str, Any]:
    """The structured answer for one analysis (numpy arrays inside), without the parts its options
    omit: per-frame series from the table of result columns, then the model, the echo and the notes."""
    d = analysis.dynamics
    omit = analysis.options.omit
    out: dict[str, Any] = {}
    for col, values in present_columns(analysis, omit):
        if col.key[0] == "M":
            continue  # M goes whole, below
        if len(col.key) == 1:
            out[col.key[0]] = values
            continue
        if "M0" not in out:
            _matrices(out, analysis)
        node = out
        for part in col.key[:-1]:
            node = node.setdefault(part, {})
        node[col.key[-1]] = values
        if col.key == ("cg_forces", "F3"):
            node["singular_frames"] = int(d.cg_force_singular.any(axis=1).sum())
            node["margin_deg"] = d.cg_margin_deg
    if "M0" not in out:
        _matrices(out, analysis)
    if analysis.uncertainty is not None and "uncertainty" not in omit:
        out.setdefault("uncertainty", {})["applied"] = analysis.uncertainty.applied
    out.update({
        "omitted": [name for name in OMITTABLE if name in omit],
        "model": d.model,
        "input": analysis.input.as_dict(),
        "subject": analysis.subject.as_dict(),
        "processing": analysis.kinematics.applied,
        "normalisation": _normalisation(analysis),
        "units": units(analysis),
        "notes": list(analysis.notes),
        "hns_version": __version__,
    })
    return out


def _normalisation(analysis: Analysis) -> dict[str, Any]:
    norm = normalisation(analysis.options.normalise, analysis.options.subject)
    return {"by": "none"} if norm is None else norm.as_dict()


def _matrices(out: dict[str, Any], analysis: Analysis) -> None:
    d = analysis.dynamics
    out.update({"M": d.M, "M0": d.M0, "K": d.K, "K_g": d.K_g, "K_s": d.K_s})


def json_chunks(obj: Any) -> Iterator[bytes]:
    """``dumps(obj)`` as a sequence of pieces of about :data:`STREAM_CHUNK_BYTES`, byte for byte the
    same text: dicts are written key by key and long arrays :data:`_ROWS` rows at a time, so each
    step is short (no call holds the interpreter for long on a 2,000,000-frame answer)."""
    buf = bytearray()
    for piece in _pieces(obj):
        buf += piece
        if len(buf) >= STREAM_CHUNK_BYTES:
            yield bytes(buf)
            buf.clear()
    if buf:
        yield bytes(buf)


def _pieces(obj: Any) -> Iterator[bytes]:
    if isinstance(obj, dict):
        yield b"{"
        for i, (key, value) in enumerate(obj.items()):
            yield (b"," if i else b"") + orjson.dumps(str(key)) + b":"
            yield from _pieces(value)
        yield b"}"
    elif isinstance(obj, np.ndarray) and obj.ndim >= 1 and obj.shape[0] > _ROWS:
        yield b"["
        for start in range(0, obj.shape[0], _ROWS):
            text = dumps(np.ascontiguousarray(obj[start:start + _ROWS]))
            yield (b"," if start else b"") + text[1:-1]
        yield b"]"
    else:
        yield dumps(obj)

