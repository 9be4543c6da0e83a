"""A batch as a ZIP: one table per file (CSV or OpenSim Storage), a ``.problem.json`` for each file
that failed, and a ``manifest.json`` listing every file in upload order."""

from __future__ import annotations

import io
import re
import zipfile
from collections.abc import Iterable

__all__ = ["to_zip", "safe_stem"]

_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")


def safe_stem(filename: str, index: int) -> str:
    """A name for an archive member derived from an uploaded file's name: never a path."""
    base = filename.replace("\\", "/").rsplit("/", 1)[-1]
    stem = base.rsplit(".", 1)[0] if "." in base else base
    stem = _UNSAFE.sub("_", stem).strip("._") or "file"
    return f"{index:02d}_{stem[:80]}"


def to_zip(members: Iterable[tuple[str, bytes | Iterable[bytes]]]) -> bytes:
    """A ZIP of the members, each given whole or in pieces (compressed piece by piece, so that no
    single call works on a whole long table)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=6) as zf:
        for name, data in members:
            if isinstance(data, (bytes, bytearray)):
                zf.writestr(name, data)
                continue
            with zf.open(name, "w", force_zip64=True) as out:
                for piece in data:
                    out.write(piece)
    return buf.getvalue()
