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

from collections.abc import Callable
from dataclasses import dataclass

from hns_core.analysis import Analysis

from .csv import result_csv
from .sto import result_sto
from .json import JSONBytes, dumps, result_dict
from .zip import safe_stem, to_zip

__all__ = ["TableFormat", "TABLES", "JSON", "ZIP", "table_for", "JSONBytes", "dumps", "result_dict", "safe_stem",
           "to_zip"]

JSON = "application/json"
ZIP = "application/zip"


@dataclass(frozen=True)
class TableFormat:
    """One table representation of a single result.

    name:       the value of ``options.table_format``.
    media_type: what it answers with (Content-Type, without parameters).
    content_type: the full Content-Type.
    suffix:     file name suffix, for downloads and ZIP members.
    encode:     ``encode(analysis, filename)`` -> bytes.
    """

    name: str
    media_type: str
    content_type: str
    suffix: str
    encode: Callable[[Analysis, str | None], bytes]


def _csv(analysis: Analysis, filename: str | None) -> bytes:
    return result_csv(analysis, filename=filename)


def _sto(analysis: Analysis, filename: str | None) -> bytes:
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
