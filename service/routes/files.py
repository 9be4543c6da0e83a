"""File uploads: POST /v1/inverse-dynamics/files (forces per file) and POST /v1/inspect (what was found).

Every uploaded file is accounted for, in upload order, with its result or its own problem;
one bad file never hides the others. File names are echoed, never used as paths. First every
file's options (shared, with its ``per_file`` entry), reader and cost from its header; then the batch
admitted as one (``service/admission.py``: a 503 before any file is read); then each file read,
analysed (``hns_core.analysis.analyse_recording``) and encoded.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any

from fastapi import APIRouter, File, Form, Request, UploadFile
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import Response
from pydantic import ValidationError
from starlette.background import BackgroundTask

from hns_core.analysis import Analysis, AnalysisOptions, analyse_recording
from hns_core.errors import InputError
from hns_core.inspection import inspect_recording
from hns_core.readers import MEDIA_TYPES, SUPPORTED_FORMATS, Preflight, Upload, identify

from ..admission import BatchTicket, file_ticket, frames_estimate, read_ticket
from ..deps import known_form_fields, negotiate, require_media_type
from ..encoders import (
    JSON,
    TABLES,
    ZIP,
    JSONBytes,
    bytes_response,
    dumps,
    json_response,
    result_dict,
    safe_stem,
    table_for,
    table_for_media_type,
    table_media_types,
    to_zip,
)
from ..file_settings import FileSettingsProblem, with_file_settings
from ..hints import with_hints
from ..jsonkeys import duplicate_key
from ..locations import file_errors, json_pointer, summary
from ..problems import PROBLEM_TYPES, Problem, problem_body, problem_response
from ..schemas import TIME_UNIT_PATTERN, BatchResult, FileOptions, InspectResult
from ..timing import HEADER, HEADER_DOC, timings_of
from ._docs import FILE_ERRORS, JSON_ERRORS

router = APIRouter(prefix="/v1", tags=["files"])

MULTIPART = require_media_type("multipart/form-data")


def files_description() -> str:
    """The ``files`` field's description: every format read, from the reader registry."""
    return ("One or more files, each recognised by its content, whatever its name: "
            + "; ".join(f"{f.name} ({', '.join(f.extensions)})" for f in SUPPORTED_FORMATS if f.supported)
            + ". GET /v1/formats lists them, and the formats recognised and refused.")


def files_encoding() -> dict[str, Any]:
    """``openapi_extra`` giving the media types a ``files`` part may be labelled with (the formats read,
    and application/octet-stream, what a browser sends for a name it does not know)."""
    types = ", ".join((*MEDIA_TYPES, "application/octet-stream"))
    return {"requestBody": {"content": {"multipart/form-data": {"encoding": {"files": {"contentType": types}}}}}}


FILES_DESCRIPTION = files_description()
OPTIONS_DESCRIPTION = ("A JSON object: the JSON body's settings without the arrays (angle_unit, convention, subject, "
                       "processing, model, include_mass_matrix, cg_margin_deg, omit) plus `columns` (angle files) or "
                       "`landmarks` and `facing` (2-D position files) or `landmarks`, `forward` and `up` (3-D marker "
                       "files), `time_unit`, `base_motion`, `length_unit`, for every file; `per_file` overrides any of "
                       "them for single files; `table_format` picks the members of a ZIP. See the FileOptions schema.")
FAILED_HEADER = "Hns-Files-Failed"
FAILED_DOC = {FAILED_HEADER: {"description": "How many of the files failed (each has its problem in the answer: "
                                             "`files[i].problem`, or a `.problem.json` member of the ZIP); absent "
                                             "when none did", "schema": {"type": "integer", "minimum": 1}}}
STATUS_DOC = ("200 when at least one file has a result: every file is listed in upload order with its result or its "
              "own problem, `ok` and `failed` count them, and the Hns-Files-Failed header says how many failed (so "
              "`curl --fail-with-body` succeeds and a client checks that header, or `failed`). When every file "
              "fails: one file, that file's own problem (422, or 413 for a file over a limit); several, a 422 "
              "problem of type urn:hns:problem:files-failed whose `files` holds each file's problem.")


@dataclass(frozen=True, eq=False)
class Outcome:
    """One uploaded file: its result or its problem (a problem body without ``instance``)."""

    filename: str
    analysis: Analysis | None = None
    problem: dict[str, Any] | None = None

    def as_dict(self) -> dict[str, Any]:
        if self.analysis is None:
            return {"filename": self.filename, "status": "error", "problem": self.problem}
        source = self.analysis.input.source or {}
        return {"filename": self.filename, "status": "ok", "format": source.get("format"), "source": source,
                "result": result_dict(self.analysis)}


def _options(raw: str | None) -> FileOptions:
    if raw is None or not raw.strip():
        return FileOptions()
    try:
        opts = FileOptions.model_validate_json(raw)
    except ValidationError as e:
        errors = []
        malformed = False
        for err in with_hints(FileOptions, e.errors()):
            if err["type"] == "json_invalid":
                malformed = True
            pointer = json_pointer(err["loc"])
            errors.append({"detail": err["msg"], "parameter": "options", "in": "form", "pointer": pointer})
        slug = "malformed-request" if malformed else "invalid-request"
        detail = "options is not valid JSON" if malformed else f"options{errors[0]['pointer']}: {errors[0]['detail']}"
        raise Problem(slug, detail, errors=errors) from None
    dup = duplicate_key(raw.encode("utf-8", "surrogatepass"))
    if dup is not None:
        pointer = dup.pointer + json_pointer((dup.key,))
        raise Problem("invalid-request", f"options{dup.pointer}: {dup}",
                      errors=[{"detail": str(dup), "parameter": "options", "in": "form", "pointer": pointer,
                               "expected": "each key once in an object"}])
    return opts


async def _read(files: list[UploadFile], request: Request) -> list[tuple[str, bytes]]:
    limit = request.app.state.settings.max_files
    if len(files) > limit:
        raise Problem("body-too-large", f"{len(files)} files; the limit is {limit} per request",
                      errors=[{"detail": "too many files", "parameter": "files", "in": "form"}])
    request.state.files = len(files)  # counted by service/observability.py (metrics, access log)
    return [(_upload_name(f.filename, i), await f.read()) for i, f in enumerate(files)]


def _upload_name(raw: str | None, index: int) -> str:
    """The name the user gave the file. Browsers percent-encode exactly three characters in a
    multipart file name (the double quote, CR and LF: WHATWG HTML, multipart/form-data); decode
    those and nothing else. The name is only ever echoed."""
    if not raw:
        return f"file-{index + 1}"
    return raw.replace("%22", '"').replace("%0D", "\r").replace("%0A", "\n")


def _check_entries(opts: FileOptions, n_files: int) -> None:
    if opts.per_file is not None and len(opts.per_file) != n_files:
        raise Problem("invalid-request", f"options/per_file has {len(opts.per_file)} entries for {n_files} file(s); "
                      "give one per file, in upload order (null for the shared settings)",
                      errors=[{"detail": f"expected {n_files} entries", "parameter": "options", "in": "form",
                               "pointer": "/per_file"}])


@dataclass(eq=False)
class _Pending:
    """A file whose options and preflight passed: what it needs to be read, and its ticket (the frames
    and memory its header says the read will take)."""

    upload: Upload | None  # dropped once read
    own: FileOptions
    given: set[str]
    options: AnalysisOptions
    ticket: int


def _failed(e: InputError, name: str, index: int, given: set[str]) -> Outcome:
    errors = file_errors(e, name, entry=index if given else None, entry_fields=given)
    return Outcome(name, problem={**problem_body(e, summary(e, errors), errors), "file": name})


def _preflight(name: str, data: bytes, opts: FileOptions, index: int, request: Request) -> _Pending | Outcome:
    """One file before any file is read: its options, its reader and its ticket, from its header alone;
    or its own problem (then it takes no ticket)."""
    settings = request.app.state.settings
    own, given = opts.for_file(index)
    try:
        options = AnalysisOptions.create(**own.core_values())
        with timings_of(request).stage("read"):
            upload = identify(data, name)
            ticket = file_ticket(upload.preflight(), options.processing, settings.max_frames, name)
    except InputError as e:
        return _failed(e, name, index, given)
    return _Pending(upload, own, given, options, ticket)


def _outcome(name: str, pending: _Pending, index: int, request: Request, batch: BatchTicket) -> Outcome:
    """One admitted file: read, its share of the batch's ticket made the frames it will be computed on
    (kept until the batch has been answered), analysed."""
    settings = request.app.state.settings
    timings = timings_of(request)
    upload, pending.upload = pending.upload, None  # its decoded text and caches go with the read
    assert upload is not None
    try:
        with timings.stage("read"):
            recording = upload.read(time_unit=pending.options.mapping.time_unit)
            del upload
            recording, options = with_file_settings(recording, pending.own, pending.options,
                                                    prefix=f"/per_file/{index}" if pending.given else "")
        batch.resize(index, frames_estimate(recording.time, options.processing, settings.max_frames))
        analysis = analyse_recording(recording, options, chain=request.app.state.runtime.chain(options.subject),
                                     threads=settings.rnea_threads, max_frames=settings.max_frames)
    except InputError as e:
        return _failed(e, name, index, pending.given)
    except FileSettingsProblem as p:
        return Outcome(name, problem=p.problem)
    timings.merge(analysis.timings)
    return Outcome(name, analysis)


@router.post(
    "/inverse-dynamics/files", operation_id="inverse_dynamics_files",
    dependencies=[MULTIPART, known_form_fields("files", "options")],
    openapi_extra=files_encoding(),
    summary="Forces for each uploaded file; JSON, or a table ("
            + " or ".join(t.label for t in TABLES) + ") for one file, or a ZIP of tables for a batch",
    description=STATUS_DOC, response_model=BatchResult,
    responses={200: {"description": "At least one file has a result: one outcome per file, in upload order; "
                                    "Hns-Files-Failed counts the files that failed.",
                     "headers": {**HEADER_DOC, **FAILED_DOC}, "content": {
        JSON: {}, **{t.media_type: {"schema": {"type": "string"}} for t in TABLES},
        ZIP: {"schema": {"type": "string", "format": "binary"}}}},
        **FILE_ERRORS, 422: {**FILE_ERRORS[422], "description": FILE_ERRORS[422]["description"] + "; also when "
                             "every file failed: one file's own problem, or for several files a problem of type "
                             "urn:hns:problem:files-failed with each file's problem in `files`"}},
)
async def inverse_dynamics_files(
    request: Request,
    files: Annotated[list[UploadFile], File(description=FILES_DESCRIPTION, examples=[["trial.csv"]])],
    options: Annotated[str | None, Form(description=OPTIONS_DESCRIPTION,
                                        examples=['{"angle_unit": "deg", "subject": {"height": 1.8}}'])] = None,
) -> Response:
    accept = negotiate(request, (JSON, *table_media_types(), ZIP))
    opts = _options(options)
    uploads = await _read(files, request)
    if table_for_media_type(accept) is not None and len(uploads) != 1:
        raise Problem("not-acceptable", f"{accept} answers one file; this request has {len(uploads)}: "
                      "ask for application/zip", errors=[{"detail": "one table per file", "parameter": "Accept",
                                                          "in": "header", "expected": "application/zip"}])
    _check_entries(opts, len(uploads))
    # every file's ticket from its header, then the batch admitted as one, before any file is read
    checked = [await run_in_threadpool(_preflight, name, data, opts, i, request)
               for i, (name, data) in enumerate(uploads)]
    names = [name for name, _ in uploads]
    del uploads  # the bytes of every file: each pending upload holds its own
    batch = BatchTicket(request.app.state.admission, {i: c.ticket for i, c in enumerate(checked)
                                                       if isinstance(c, _Pending)})
    try:
        outcomes = [c if isinstance(c, Outcome) else await run_in_threadpool(_outcome, names[i], c, i, request, batch)
                    for i, c in enumerate(checked)]
        del checked
        request.state.frames = sum(o.analysis.input.frames for o in outcomes if o.analysis is not None)
        response = await run_in_threadpool(_answer, request, accept, outcomes, opts.table_format)
    except BaseException:
        batch.release()
        raise
    response.headers[HEADER] = timings_of(request).header()
    response.background = BackgroundTask(batch.release)  # once the answer has been sent
    return response


def _answer(request: Request, accept: str, outcomes: list[Outcome], table_format: str) -> Response:
    """The batch's answer in the negotiated representation."""
    with timings_of(request).stage("encode"):
        return _encode(request, accept, outcomes, table_format)


def _all_failed(request: Request, outcomes: list[Outcome]) -> Response:
    """Every file failed: one file's own problem, or for several a files-failed problem holding each one's."""
    if len(outcomes) == 1:
        assert outcomes[0].problem is not None
        return problem_response({**outcomes[0].problem, "instance": request.url.path})
    pt = PROBLEM_TYPES["files-failed"]
    problems = [o.problem or {} for o in outcomes]
    detail = f"all {len(outcomes)} files failed: " + "; ".join(str(p.get("detail", "")) for p in problems)
    errors = [e for p in problems for e in p.get("errors") or [{"detail": p.get("detail", ""), "file": p["file"]}]]
    return problem_response({"type": pt.uri, "title": pt.title, "status": pt.status, "detail": detail,
                             "instance": request.url.path, "errors": errors,
                             "files": [{"filename": o.filename, "problem": o.problem} for o in outcomes]})


def _encode(request: Request, accept: str, outcomes: list[Outcome], table_format: str) -> Response:
    failed = sum(1 for o in outcomes if o.analysis is None)
    if failed == len(outcomes):
        return _all_failed(request, outcomes)
    response = _encode_some(accept, outcomes, table_format)
    if failed:
        response.headers[FAILED_HEADER] = str(failed)
    return response


def _encode_some(accept: str, outcomes: list[Outcome], table_format: str) -> Response:
    """The answer of a batch of which at least one file has a result."""
    table = table_for_media_type(accept)
    if table is not None:
        outcome = outcomes[0]
        assert outcome.analysis is not None  # one file, and it did not fail
        return table.response(outcome.analysis, outcome.filename, safe_stem(outcome.filename, 1))
    if accept == ZIP:
        members: list[tuple[str, bytes]] = []
        manifest = []
        for i, outcome in enumerate(outcomes, start=1):
            stem = safe_stem(outcome.filename, i)
            if outcome.analysis is None:
                member = f"{stem}.problem.json"
                members.append((member, dumps(outcome.problem)))
            else:
                member_table = table_for(table_format)
                member = f"{stem}{member_table.suffix}"
                members.append((member, member_table.chunks(outcome.analysis, outcome.filename)))
            manifest.append({"filename": outcome.filename, "status": "ok" if outcome.analysis else "error",
                             "member": member})
        members.insert(0, ("manifest.json", dumps({"files": manifest})))
        return bytes_response(to_zip(members), "application/zip",
                              headers={"Content-Disposition": 'attachment; filename="hns_results.zip"'})
    listed = [o.as_dict() for o in outcomes]
    ok = sum(1 for o in outcomes if o.analysis is not None)
    frames = sum(o.analysis.kinematics.n_frames for o in outcomes if o.analysis is not None)
    return json_response({"files": listed, "ok": ok, "failed": len(listed) - ok}, frames)


@router.post(
    "/inspect", operation_id="inspect", dependencies=[MULTIPART, known_form_fields("files", "time_unit")],
    response_model=InspectResult,
    openapi_extra=files_encoding(),
    responses={k: v for k, v in JSON_ERRORS.items()},
    summary="What each uploaded file holds: format, columns or points, the sample rate the forces would use, "
            "whether it can supply three angles or four landmarks, a suggested mapping",
)
async def inspect(
    request: Request,
    files: Annotated[list[UploadFile], File(description=FILES_DESCRIPTION, examples=[["trial.csv"]])],
    time_unit: Annotated[str | None, Form(description="Unit of a unitless time column, as in FileOptions.time_unit",
                                          pattern=TIME_UNIT_PATTERN, examples=["ms"])] = None,
) -> JSONBytes:
    uploads = await _read(files, request)
    # every file's read cost from its header, then all of them admitted as one, before any file is read
    checked = [await run_in_threadpool(_inspect_preflight, name, data) for name, data in uploads]
    names = [name for name, _ in uploads]
    del uploads
    out = [c if isinstance(c, dict) else {} for c in checked]
    pending = {i: c[0] for i, c in enumerate(checked) if isinstance(c, tuple)}
    batch = BatchTicket(request.app.state.admission, {i: read_ticket(c[1]) for i, c in enumerate(checked)
                                                       if isinstance(c, tuple)})
    del checked
    try:
        for i in list(pending):  # each upload (its bytes, its caches) dropped with its read
            out[i] = await run_in_threadpool(_inspect_one, names[i], pending.pop(i), time_unit or None)
            batch.resize(i, 1)  # the read's memory given back: the file's summary is small
    finally:
        batch.release()
    return JSONBytes({"files": out})


def _inspect_failed(e: InputError, name: str) -> dict[str, Any]:
    errors = file_errors(e, name)
    return {"filename": name, "status": "error",
            "problem": {**problem_body(e, summary(e, errors), errors), "file": name}}


def _inspect_preflight(name: str, data: bytes) -> tuple[Upload, Preflight] | dict[str, Any]:
    """One file's reader and read cost, from its header; or its own problem."""
    try:
        upload = identify(data, name)
        return upload, upload.preflight()
    except InputError as e:
        return _inspect_failed(e, name)


def _inspect_one(name: str, upload: Upload, time_unit: str | None) -> dict[str, Any]:
    try:
        ins = inspect_recording(upload.read(time_unit=time_unit))
    except InputError as e:
        return _inspect_failed(e, name)
    rec = ins.recording
    return {
        "filename": rec.filename, "status": "ok", "format": rec.format, "format_name": rec.format_name,
        "version": rec.version, "kind": rec.kind, "samples": rec.n_samples, "duration_s": ins.duration_s,
        "sample_rate_hz": ins.rate.sample_rate_hz if ins.rate else None,
        "sample_rate_source": ins.rate.source if ins.rate else None,
        "frame_rate_hz": rec.frame_rate_hz, "time_source": rec.time_source,
        "angles": [{"name": c.name, "column": c.column, "unit": c.unit} for c in rec.angles],
        "up_axis": rec.up_axis,
        "points": [{"label": p.label, "obj": p.obj, "key": p.key, "length_unit": p.length_unit, "y_up": p.y_up,
                    "z": p.z is not None} for p in rec.points],
        "segments": [{"label": sg.label, "column": sg.column, "length_unit": sg.length_unit} for sg in rec.segments],
        "supplies": {k: {"possible": c.possible, "detail": c.detail} for k, c in ins.supplies.items()},
        "suggested": ins.suggested, "candidates": ins.candidates,
        "encoding": rec.encoding, "separator": rec.separator, "decimal": rec.decimal, "notes": list(rec.notes),
    }
