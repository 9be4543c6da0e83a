"""File uploads: POST /v1/inverse-dynamics/files (forces per file) and POST /v1/inspect (what was found).

Every uploaded file is accounted for, in upload order, with its result or its own problem;
one bad file never hides the others. File names are echoed, never used as paths.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, File, Form, Request, UploadFile
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import Response
from pydantic import ValidationError

from hns_core.angles import select_angles
from hns_core.errors import InputError
from hns_core.pipeline import Analysis, analyse
from hns_core.readers import read_file

from ..deps import negotiate, require_media_type
from ..encoding import JSONBytes, dumps, safe_stem, to_zip
from ..problems import Problem, problem_for, problem_response
from ..schemas import TIME_UNIT_PATTERN, BatchResult, FileOptions, InspectResult
from ..timing import HEADER, HEADER_DOC, timings_of
from ..translate import (
    inspection_dict,
    processing_from,
    result_csv,
    result_dict,
    subject_from,
)
from ._docs import FILE_ERRORS, JSON_ERRORS

router = APIRouter(prefix="/v1", tags=["files"])

MULTIPART = require_media_type("multipart/form-data")
FILES_DESCRIPTION = "One or more exported files (Kinovea CSV/TXT/JSON/XLSX/ODS/KVA/XML, generic CSV or JSON)."
OPTIONS_DESCRIPTION = ("A JSON object: the JSON body's settings without the arrays (angle_unit, convention, subject, "
                       "processing, model, include_mass_matrix, cg_margin_deg) plus `columns` (angle files) or "
                       "`landmarks` and `facing` (position files) and `time_unit`, for every file; `per_file` "
                       "overrides any of them for single files. See the FileOptions schema.")


def _options(raw: str | None) -> FileOptions:
    if raw is None or not raw.strip():
        return FileOptions()
    try:
        return FileOptions.model_validate_json(raw)
    except ValidationError as e:
        errors = []
        malformed = False
        for err in e.errors():
            if err["type"] == "json_invalid":
                malformed = True
            pointer = "/" + "/".join(str(p) for p in err["loc"]) if err["loc"] else ""
            errors.append({"detail": err["msg"], "parameter": "options", "in": "form", "pointer": pointer})
        slug = "malformed-request" if malformed else "invalid-request"
        detail = "options is not valid JSON" if malformed else f"options{errors[0]['pointer']}: {errors[0]['detail']}"
        raise Problem(slug, detail, errors=errors) from None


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


def _analyse_file(name: str, data: bytes, opts: FileOptions, request: Request) -> Analysis:
    settings = request.app.state.settings
    timings = timings_of(request)
    with timings.stage("read"):
        recording = read_file(data, name, time_unit=opts.time_unit or None)
        selection = select_angles(
            recording, columns=opts.columns, landmarks=opts.landmarks, facing=opts.facing,
            angle_unit=opts.angle_unit,
            convention=opts.convention,
        )
    if selection.time.shape[0] > settings.max_frames:
        raise Problem("body-too-large", f"{name}: {selection.time.shape[0]} frames; the limit is {settings.max_frames}")
    chain = request.app.state.runtime.chain(subject_from(opts.subject))
    theta = selection.theta
    analysis = analyse(
        selection.time, theta[:, 0], theta[:, 1], theta[:, 2], chain=chain,
        angle_unit="rad", convention=selection.convention, processing=processing_from(opts.processing),
        model=opts.model, mass_matrix=opts.include_mass_matrix, cg_margin_deg=opts.cg_margin_deg,
        threads=settings.rnea_threads, source={"file": name, **selection.source}, allow_missing=True,
    )
    timings.merge(analysis.timings)
    return analysis


def _per_file(opts: FileOptions, n_files: int) -> list[tuple[FileOptions, tuple[int, set[str]] | None]]:
    """Each file's options: the shared ones, or with its ``per_file`` entry applied (and which
    fields that entry gave, so that faults in them point into it)."""
    if opts.per_file is None:
        return [(opts, None)] * n_files
    if len(opts.per_file) != n_files:
        raise Problem("invalid-request", f"options/per_file has {len(opts.per_file)} entries for {n_files} file(s); "
                      "give one per file, in upload order (null for the shared settings)",
                      errors=[{"detail": f"expected {n_files} entries", "parameter": "options", "in": "form",
                               "pointer": "/per_file"}])
    return [(opts, None) if entry is None or not entry.given() else (entry.applied_to(opts), (i, entry.given()))
            for i, entry in enumerate(opts.per_file)]


def _outcome(name: str, data: bytes, opts: FileOptions, request: Request,
             given: tuple[int, set[str]] | None = None) -> tuple[dict[str, Any], Analysis | None]:
    try:
        analysis = _analyse_file(name, data, opts, request)
    except InputError as e:
        body = problem_for(e, file=name)
        if given is not None:  # a fault in a field this file's own entry set points into that entry
            index, fields = given
            for err in body["errors"]:
                pointer = err.get("pointer")
                if pointer and pointer.split("/")[1] in fields:
                    err["pointer"] = f"/per_file/{index}{pointer}"
        return {"filename": name, "status": "error", "problem": body}, None
    except Problem as p:
        body = {"type": p.type.uri, "title": p.type.title, "status": p.type.status, "detail": p.detail,
                "file": name, "errors": p.errors}
        return {"filename": name, "status": "error", "problem": body}, None
    source = analysis.input.get("source", {})
    with timings_of(request).stage("encode"):
        result = result_dict(analysis, opts.omit)
    return {"filename": name, "status": "ok", "format": source.get("format"), "source": source,
            "result": result}, analysis


@router.post(
    "/inverse-dynamics/files", operation_id="inverse_dynamics_files", dependencies=[MULTIPART],
    summary="Forces for each uploaded file; JSON, or CSV for one file, or a ZIP of CSVs for a batch",
    response_model=BatchResult,
    responses={200: {"description": "One outcome per file, in upload order.", "headers": HEADER_DOC, "content": {
        "application/json": {}, "text/csv": {"schema": {"type": "string"}},
        "application/zip": {"schema": {"type": "string", "format": "binary"}}}}, **FILE_ERRORS},
)
async def inverse_dynamics_files(
    request: Request,
    files: Annotated[list[UploadFile], File(description=FILES_DESCRIPTION, examples=[["trial.csv"]])],
    options: Annotated[str | None, Form(description=OPTIONS_DESCRIPTION,
                                        examples=['{"angle_unit": "deg", "subject": {"height": 1.8}}'])] = None,
) -> Response:
    accept = negotiate(request, ("application/json", "text/csv", "application/zip"))
    opts = _options(options)
    uploads = await _read(files, request)
    if accept == "text/csv" and len(uploads) != 1:
        raise Problem("not-acceptable", f"text/csv answers one file; this request has {len(uploads)}: "
                      "ask for application/zip", errors=[{"detail": "one CSV per file", "parameter": "Accept",
                                                          "in": "header", "expected": "application/zip"}])
    per_file = _per_file(opts, len(uploads))
    outcomes = [await run_in_threadpool(_outcome, name, data, file_opts, request, given)
                for (name, data), (file_opts, given) in zip(uploads, per_file)]
    request.state.frames = sum(a.input["frames"] for _, a in outcomes if a is not None)  # observability.py

    response = await run_in_threadpool(_answer, request, accept, outcomes)
    response.headers[HEADER] = timings_of(request).header()
    return response


def _answer(request: Request, accept: str, outcomes: list[tuple[dict[str, Any], Analysis | None]]) -> Response:
    """The batch's answer in the negotiated representation."""
    with timings_of(request).stage("encode"):
        return _encode(request, accept, outcomes)


def _encode(request: Request, accept: str, outcomes: list[tuple[dict[str, Any], Analysis | None]]) -> Response:
    if accept == "text/csv":
        outcome, analysis = outcomes[0]
        if analysis is None:
            return problem_response({**outcome["problem"], "instance": request.url.path})
        return Response(result_csv(analysis, filename=outcome["filename"], omit=outcome["result"]["omitted"]),
                        media_type="text/csv; charset=utf-8",
                        headers={"Content-Disposition": f'attachment; filename="{safe_stem(outcome["filename"], 1)}.csv"'})
    if accept == "application/zip":
        members: list[tuple[str, bytes]] = []
        manifest = []
        for i, (outcome, analysis) in enumerate(outcomes, start=1):
            stem = safe_stem(outcome["filename"], i)
            if analysis is None:
                member = f"{stem}.problem.json"
                members.append((member, dumps(outcome["problem"])))
            else:
                member = f"{stem}.csv"
                members.append((member, result_csv(analysis, filename=outcome["filename"],
                                                   omit=outcome["result"]["omitted"])))
            manifest.append({"filename": outcome["filename"], "status": outcome["status"], "member": member})
        members.insert(0, ("manifest.json", dumps({"files": manifest})))
        return Response(to_zip(members), media_type="application/zip",
                        headers={"Content-Disposition": 'attachment; filename="hns_results.zip"'})
    listed = [o for o, _ in outcomes]
    ok = sum(1 for o in listed if o["status"] == "ok")
    return JSONBytes({"files": listed, "ok": ok, "failed": len(listed) - ok})


@router.post(
    "/inspect", operation_id="inspect", dependencies=[MULTIPART], response_model=InspectResult,
    responses={k: v for k, v in JSON_ERRORS.items()},
    summary="What each uploaded file holds: format, version family, columns or tracked points, sample rate",
)
async def inspect(
    request: Request,
    files: Annotated[list[UploadFile], File(description=FILES_DESCRIPTION, examples=[["trial.csv"]])],
    time_unit: Annotated[str | None, Form(description="Unit of a unitless time column, as in FileOptions.time_unit",
                                          pattern=TIME_UNIT_PATTERN, examples=["ms"])] = None,
) -> JSONBytes:
    uploads = await _read(files, request)
    out = []
    for name, data in uploads:
        try:
            rec = await run_in_threadpool(read_file, data, name, time_unit=time_unit or None)
        except InputError as e:
            out.append({"filename": name, "status": "error", "problem": problem_for(e, file=name)})
            continue
        out.append(inspection_dict(rec))
    return JSONBytes({"files": out})
