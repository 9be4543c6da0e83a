"""Shared helpers for the reader tests: the third-party samples (read in place, skipped when absent)
and small builders for spreadsheet fixtures written by these tests themselves.

The samples are read from ``../shared`` beside the project, or from ``$HNS_SHARED_DIR`` when set (a
git worktree in a subfolder does not have ``shared/`` beside it)."""

from __future__ import annotations

import io
import zipfile
from collections.abc import Sequence
from pathlib import Path
from xml.sax.saxutils import escape

import pytest

from tests.conftest import SHARED_DIR

SHARED = SHARED_DIR
SAMPLES = SHARED / "kinovea" / "samples"
SYNTHETIC = SHARED / "kinovea" / "synthetic"


def shared_file(folder: Path, name: str) -> tuple[bytes, str]:
    """The bytes and name of a file in /work/shared/kinovea, or skip the test when it is absent."""
    path = folder / name
    if not path.is_file():
        pytest.skip(f"third-party sample {path} is not available (the shared/ folder is absent)")
    return path.read_bytes(), name


@pytest.fixture
def sample():
    return lambda name: shared_file(SAMPLES, name)


@pytest.fixture
def synthetic():
    return lambda name: shared_file(SYNTHETIC, name)


Cell = float | int | str | None


def _col(n: int) -> str:
    s = ""
    while n:
        n, r = divmod(n - 1, 26)
        s = chr(65 + r) + s
    return s


def make_xlsx(rows: Sequence[tuple[int, Sequence[Cell]]], *, shared_strings: bool = True) -> bytes:
    """A minimal XLSX (workbook, rels, shared strings, one sheet) with the given (row number, cells)."""
    strings: list[str] = []
    sheet_rows = []
    for r, cells in rows:
        xml_cells = []
        for c, v in enumerate(cells, start=1):
            ref = f"{_col(c)}{r}"
            if v is None:
                continue
            if isinstance(v, str):
                if shared_strings:
                    strings.append(v)
                    xml_cells.append(f'<x:c r="{ref}" t="s"><x:v>{len(strings) - 1}</x:v></x:c>')
                else:
                    xml_cells.append(f'<x:c r="{ref}" t="inlineStr"><x:is><x:t>{escape(v)}</x:t></x:is></x:c>')
            else:
                xml_cells.append(f'<x:c r="{ref}"><x:v>{v!r}</x:v></x:c>')
        sheet_rows.append(f'<x:row r="{r}">{"".join(xml_cells)}</x:row>')
    ns = 'xmlns:x="http://schemas.openxmlformats.org/spreadsheetml/2006/main"'
    rel_ns = "http://schemas.openxmlformats.org/officeDocument/2006/relationships"
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("[Content_Types].xml", '<?xml version="1.0"?><Types/>')
        z.writestr("xl/workbook.xml", f'\ufeff<?xml version="1.0" encoding="utf-8"?><x:workbook {ns} '
                   f'xmlns:r="{rel_ns}"><x:sheets><x:sheet name="Sheet1" sheetId="1" r:id="R1"/></x:sheets>'
                   "</x:workbook>")
        z.writestr("xl/_rels/workbook.xml.rels", '<?xml version="1.0"?><Relationships xmlns="http://schemas.'
                   'openxmlformats.org/package/2006/relationships"><Relationship Id="R1" '
                   'Target="/xl/worksheets/sheet1.xml" Type="worksheet"/></Relationships>')
        z.writestr("xl/sharedStrings.xml", f'<x:sst {ns}>' + "".join(f"<x:si><x:t>{escape(s)}</x:t></x:si>"
                                                                     for s in strings) + "</x:sst>")
        z.writestr("xl/worksheets/sheet1.xml", f'<?xml version="1.0"?><x:worksheet {ns}><x:sheetData>'
                   + "".join(sheet_rows) + "</x:sheetData></x:worksheet>")
    return buf.getvalue()


def _ods_cell(v: Cell, repeat: int = 1) -> str:
    rep = f' table:number-columns-repeated="{repeat}"' if repeat > 1 else ""
    if v is None:
        return f"<table:table-cell{rep}/>"
    if isinstance(v, str):
        return (f'<table:table-cell{rep} office:value-type="string" office:string-value="{escape(v)}">'
                f"<text:p>{escape(v)}</text:p></table:table-cell>")
    shown = repr(v).replace(".", ",")  # display text in a comma-decimal culture: must be ignored
    return (f'<table:table-cell{rep} office:value-type="float" office:value="{v!r}"><text:p>{shown}</text:p>'
            "</table:table-cell>")


def ods_content(rows: Sequence[Sequence[Cell] | str]) -> str:
    """content.xml with one table; a row given as a str is inserted verbatim (e.g. repeated margins)."""
    body = "".join(r if isinstance(r, str) else "<table:table-row>" + "".join(_ods_cell(v) for v in r)
                   + "</table:table-row>" for r in rows)
    return ('<?xml version="1.0" encoding="UTF-8"?><office:document-content '
            'xmlns:office="urn:oasis:names:tc:opendocument:xmlns:office:1.0" '
            'xmlns:table="urn:oasis:names:tc:opendocument:xmlns:table:1.0" '
            'xmlns:text="urn:oasis:names:tc:opendocument:xmlns:text:1.0"><office:body><office:spreadsheet>'
            f'<table:table table:name="Sheet1">{body}</table:table></office:spreadsheet></office:body>'
            "</office:document-content>")


def make_ods(rows: Sequence[Sequence[Cell] | str]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr(zipfile.ZipInfo("mimetype"), "application/vnd.oasis.opendocument.spreadsheet")
        z.writestr("META-INF/manifest.xml", "<manifest/>")
        z.writestr("content.xml", ods_content(rows))
    return buf.getvalue()


MARGIN = '<table:table-row table:number-rows-repeated="2"><table:table-cell/></table:table-row>'
