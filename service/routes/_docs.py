"""The error responses each kind of operation documents (all RFC 9457 problem details)."""

from __future__ import annotations

from typing import Any

from ..problems import PROBLEM_JSON

_REF = {"$ref": "#/components/schemas/Problem"}


def _problem(description: str) -> dict[str, Any]:
    return {"description": description, "content": {PROBLEM_JSON: {"schema": _REF}}}


BAD = _problem("Malformed: the body is not valid JSON, or the form cannot be parsed")
TOO_LARGE = _problem("The body (or the number of files or frames) exceeds the service's limit")
MEDIA = _problem("Wrong Content-Type for this operation")
INVALID = _problem("Invalid input; `errors` locates every fault (JSON pointer, parameter, or file/line/column)")
NOT_ACCEPTABLE = _problem("The Accept header asks for a representation this operation cannot give")

JSON_ERRORS: dict[int | str, dict[str, Any]] = {400: BAD, 413: TOO_LARGE, 415: MEDIA, 422: INVALID}
FILE_ERRORS: dict[int | str, dict[str, Any]] = {400: BAD, 406: NOT_ACCEPTABLE, 413: TOO_LARGE, 415: MEDIA,
                                                422: INVALID}
QUERY_ERRORS: dict[int | str, dict[str, Any]] = {422: INVALID}
