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
from typing import TYPE_CHECKING
from xml.etree.ElementTree import Element, ParseError

import defusedxml
import defusedxml.ElementTree as SafeET

from hns_core.readers.registry import FormatInfo, Probe, Reader
from hns_core.readers.text import fail

if TYPE_CHECKING:
    from hns_core.recording import Recording

__all__ = ["MAX_MEMBER_BYTES", "OTHER_XML_READER", "ZIP_READER", "iter_xml", "local", "open_zip", "parse_xml",
           "read_member"]

ZIP_ARCHIVE = FormatInfo("zip-archive", "A zip archive of several files (not one spreadsheet)", ("any",),
                         "nothing usable", False, "one export file at a time: unzip the archive and upload its files")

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


def read_member(zf: zipfile.ZipFile, name: str, filename: str, cap: int = MAX_MEMBER_BYTES) -> bytes:
    """The uncompressed bytes of one member, at most ``cap`` (and :data:`MAX_MEMBER_BYTES`)."""
    cap = min(cap, MAX_MEMBER_BYTES)
    try:
        info = zf.getinfo(name)
        if info.file_size > cap:
            raise _too_big(filename, name, cap)
        with zf.open(info) as f:
            data = f.read(cap + 1)
    except _ZIP_ERRORS as err:
        raise fail(filename, f"cannot read '{name}' from the archive ({err})",
                   expected="a complete, unencrypted XLSX or ODS file") from None
    if len(data) > cap:
        raise _too_big(filename, name, cap)
    return data


def _too_big(filename: str, name: str, cap: int) -> Exception:
    return fail(filename, f"'{name}' would uncompress to more than {cap:,} bytes",
                expected=f"an archive whose parts are smaller than {cap:,} bytes")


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


def _refuse_zip(probe: Probe, *, time_unit: str | None = None) -> Recording:
    raise fail(probe.filename, "this zip archive is neither an XLSX nor an ODS spreadsheet", unsupported=True,
               expected=ZIP_ARCHIVE.use_instead)


def _refuse_xml(probe: Probe, *, time_unit: str | None = None) -> Recording:
    raise fail(probe.filename, "an XML file that is neither a Kinovea project (.kva) nor a Kinovea spreadsheet export",
               unsupported=True, expected="a .kva file or a Kinovea export")


def _is_xml(probe: Probe) -> bool:
    return probe.xml_head() is not None


def _is_zip(probe: Probe) -> bool:
    return probe.is_zip


ZIP_READER = Reader("zip_archive", (ZIP_ARCHIVE,), _is_zip, _refuse_zip)
"""Any zip the spreadsheet readers declined: refused, naming what to upload instead."""
OTHER_XML_READER = Reader("other_xml", (), _is_xml, _refuse_xml)
"""Any XML document the KVA and spreadsheet readers declined: refused."""
