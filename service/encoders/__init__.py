"""Answers as bytes, one module per representation, chosen by media type from one registry.

==========================  =========================================================
media type                  module
==========================  =========================================================
``application/json``        :mod:`.json`: the structured answer (orjson, numpy-aware)
``text/csv``                :mod:`.csv`: one row per frame, the echo in ``#`` lines
``application/vnd.opensim.sto`` :mod:`.sto`: an OpenSim Storage (``version=1``), as OpenSim reads it
``application/zip``         :mod:`.zip`: a batch, one table per file and a manifest
==========================  =========================================================

Tables (:data:`TABLES`) are the per-file representations: a single file can be answered as one,
and a ZIP holds one per file (``options.table_format`` picks which). Every table is fed by the
core's table of result columns (:mod:`hns_core.results`), so a new table format is one module
and one line here.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

from starlette.responses import Response, StreamingResponse

from hns_core.analysis import Analysis

from .csv import result_csv
from .json import STREAM_CHUNK_BYTES, JSONBytes, dumps, json_chunks, result_dict
from .sto import result_sto
from .zip import safe_stem, to_zip

__all__ = ["TableFormat", "TABLES", "JSON", "ZIP", "table_for", "JSONBytes", "dumps", "result_dict", "safe_stem",
           "to_zip", "json_response", "bytes_response", "STREAM_FRAMES"]

#: Answers of more frames than this are streamed in pieces (chunked transfer encoding), not sent
#: as one body: a 100,000-frame JSON answer is about 80 MB.
STREAM_FRAMES = 100_000

JSON = "application/json"
ZIP = "application/zip"


@dataclass(frozen=True)
class TableFormat:
    """One table representation of a single result.

    name:       the value of ``options.table_format``.
    media_type: what it answers with (Content-Type, without parameters).
    content_type: the full Content-Type.
    suffix:     file name suffix, for downloads and ZIP members.
    chunks:     ``chunks(analysis, filename)`` -> the table in pieces.
    """

    name: str
    media_type: str
    content_type: str
    suffix: str
    chunks: Callable[[Analysis, str | None], Iterator[bytes]]

    def encode(self, analysis: Analysis, filename: str | None) -> bytes:
        return b"".join(self.chunks(analysis, filename))

    def response(self, analysis: Analysis, filename: str | None, download_name: str) -> Response:
        headers = {"Content-Disposition": f'attachment; filename="{download_name}{self.suffix}"'}
        if analysis.kinematics.n_frames > STREAM_FRAMES:
            return StreamingResponse(_coalesce(self.chunks(analysis, filename)), media_type=self.content_type,
                                     headers=headers)
        return Response(self.encode(analysis, filename), media_type=self.content_type, headers=headers)


def _csv(analysis: Analysis, filename: str | None) -> Iterator[bytes]:
    return result_csv(analysis, filename=filename)


def _sto(analysis: Analysis, filename: str | None) -> Iterator[bytes]:
    return result_sto(analysis, filename=filename)


#: Table formats, by media type.
TABLES: dict[str, TableFormat] = {
    "text/csv": TableFormat("csv", "text/csv", "text/csv; charset=utf-8", ".csv", _csv),
    "application/vnd.opensim.sto": TableFormat("sto", "application/vnd.opensim.sto",
                                               "application/vnd.opensim.sto; charset=utf-8", ".sto", _sto),
}


def table_for(name: str) -> TableFormat:
    """The table format called ``name`` (``options.table_format``)."""
    return next(t for t in TABLES.values() if t.name == name)


def json_response(obj: Any, frames: int, headers: dict[str, str] | None = None) -> Response:
    """The structured answer: one body, or streamed in pieces when it holds more than
    :data:`STREAM_FRAMES` frames (the same bytes either way)."""
    if frames > STREAM_FRAMES:
        return StreamingResponse(json_chunks(obj), media_type=JSON, headers=headers)
    return JSONBytes(obj, headers=headers)


def bytes_response(data: bytes, media_type: str, headers: dict[str, str] | None = None) -> Response:
    """A body built whole (a ZIP): sent in slices when large, never in one write."""
    if len(data) > 8 * STREAM_CHUNK_BYTES:
        slices = (data[i:i + STREAM_CHUNK_BYTES] for i in range(0, len(data), STREAM_CHUNK_BYTES))
        return StreamingResponse(slices, media_type=media_type, headers=headers)
    return Response(data, media_type=media_type, headers=headers)


def _coalesce(chunks: Iterator[bytes]) -> Iterator[bytes]:
    """Pieces of at least :data:`STREAM_CHUNK_BYTES` (the head of a table is small)."""
    buf = bytearray()
    for c in chunks:
        buf += c
        if len(buf) >= STREAM_CHUNK_BYTES:
            yield bytes(buf)
            buf.clear()
    if buf:
        yield bytes(buf)

