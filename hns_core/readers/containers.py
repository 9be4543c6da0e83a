"""Zip archives and XML, opened defensively, for the spreadsheet and KVA readers.

* Zip members are read with a hard bound on their uncompressed size (a zip bomb stops at
  :data:`MAX_MEMBER_BYTES`, whatever its header claims).
* XML is parsed with :mod:`defusedxml`, which refuses DTDs and entity declarations (entity
  expansion bombs, external entities). Kinovea never writes either.
* Every failure of :mod:`zipfile`, :mod:`zlib` or the XML parser becomes a :class:`ReaderError`
  naming the file, the archive member and, for XML, the line and column.
"""

from __future__ import annotations

import io
import zipfile
import zlib
from collections.abc import Iterator
from xml.etree.ElementTree import Element, ParseError

import defusedxml
import defusedxml.ElementTree as SafeET

from hns_core.readers.text import fail

__all__ = ["MAX_MEMBER_BYTES", "iter_xml", "local", "open_zip", "parse_xml", "read_member"]

MAX_MEMBER_BYTES = 256 * 1024 * 1024
"""Largest uncompressed size of one archive member (256 MiB): far above any Kinovea export."""

_ZIP_ERRORS = (zipfile.BadZipFile, zipfile.LargeZipFile, NotImplementedError, RuntimeError, EOFError, OSError,
               zlib.error, ValueError, KeyError)


def open_zip(data: bytes, filename: str) -> zipfile.ZipFile:
    """Open an in-memory zip archive (XLSX, ODS)."""
    try:
        return zipfile.ZipFile(io.BytesIO(data))
    except _ZIP_ERRORS as err:
        raise fail(filename, f"the zip archive is damaged or truncated ({err})",
                   expected="a complete XLSX or ODS file") from None


def read_member(zf: zipfile.ZipFile, name: str, filename: str) -> bytes:
    """The uncompressed bytes of one member, at most :data:`MAX_MEMBER_BYTES`."""
    try:
        info = zf.getinfo(name)
        if info.file_size > MAX_MEMBER_BYTES:
            raise _too_big(filename, name)
        with zf.open(info) as f:
            data = f.read(MAX_MEMBER_BYTES + 1)
    except _ZIP_ERRORS as err:
        raise fail(filename, f"cannot read '{name}' from the archive ({err})",
                   expected="a complete, unencrypted XLSX or ODS file") from None
    if len(data) > MAX_MEMBER_BYTES:
        raise _too_big(filename, name)
    return data


def _too_big(filename: str, name: str) -> Exception:
    return fail(filename, f"'{name}' would uncompress to more than {MAX_MEMBER_BYTES // 2**20} MiB",
                expected=f"an archive whose parts are smaller than {MAX_MEMBER_BYTES // 2**20} MiB")


def parse_xml(data: bytes, filename: str, part: str | None = None) -> Element:
    """Parse a whole XML document (DTDs and entities refused)."""
    try:
        return SafeET.fromstring(data, forbid_dtd=True)
    except (ParseError, defusedxml.DefusedXmlException, LookupError, ValueError) as err:
        raise _xml_error(err, filename, part) from None


def iter_xml(data: bytes, filename: str, part: str | None = None) -> Iterator[tuple[str, Element]]:
    """Stream ``("start" | "end", element)`` events (DTDs and entities refused).

    The caller should ``clear()`` elements it has finished with, to keep memory flat.
    """
    try:
        yield from SafeET.iterparse(io.BytesIO(data), events=("start", "end"), forbid_dtd=True)
    except (ParseError, defusedxml.DefusedXmlException, LookupError, ValueError) as err:
        raise _xml_error(err, filename, part) from None


def _xml_error(err: Exception, filename: str, part: str | None) -> Exception:
    where = f"'{part}' in the archive: " if part else ""
    if isinstance(err, ParseError):
        line, col = err.position
        msg = str(err).split(":")[0]
        return fail(filename, f"{where}malformed XML ({msg})", line=line, column=col + 1, expected="well-formed XML")
    if isinstance(err, (LookupError, ValueError)):  # expat: an encoding it cannot use (unknown, multi-byte)
        return fail(filename, f"{where}the XML declares an encoding that cannot be read ({err})", line=1,
                    expected='an XML declaration with encoding="utf-8" (or none)')
    return fail(filename, f"{where}the XML declares a DTD or entities, which are refused for safety",
                expected="XML without a DTD")


def local(tag: str) -> str:
    """An element's or attribute's name without its namespace (``{urn:...}row`` -> ``row``)."""
    return tag.rpartition("}")[2]
