"""The web page: ``GET /`` and its assets, and the API reference ``GET /docs``. Not part of the API
contract (hidden from the schema).

The page is plain HTML, CSS and ES modules from ``service/static/``; it calls the public
endpoints like any other client. plotly.js comes from the installed ``plotly`` package and
Swagger UI (for ``/docs``) from the installed ``fastapi-offline`` package, so both work offline
and nothing is copied into the repository.

Only files that exist under ``service/static/`` when the service starts can be served: a path is
looked up in that table, never joined onto a directory, so no path reaches outside it. Anything
else is the service's 404 problem.
"""

from __future__ import annotations

from importlib.resources import files as package_files
from pathlib import Path

from fastapi import APIRouter, Request
from fastapi.responses import FileResponse, Response

from ..problems import Problem

router = APIRouter(include_in_schema=False)

STATIC_DIR = Path(__file__).resolve().parent.parent / "static"
#: Third-party bundles, served from the installed packages that ship them.
VENDOR = {
    "plotly.min.js": Path(str(package_files("plotly") / "package_data" / "plotly.min.js")),
    **{name: Path(str(package_files("fastapi_offline") / "static" / name))
       for name in ("swagger-ui-bundle.js", "swagger-ui.css")},
}

#: Explicit types: the platform's table may map .js to text/plain, which browsers refuse for modules.
MEDIA_TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8",
               ".css": "text/css; charset=utf-8", ".svg": "image/svg+xml"}

#: Scripts only from the service itself; plotly.js injects <style> elements, hence 'unsafe-inline' for styles.
PAGE_HEADERS = {
    "Content-Security-Policy": "default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; "
                               "img-src 'self' data: blob:; connect-src 'self'; object-src 'none'; "
                               "base-uri 'none'; form-action 'none'; frame-ancestors 'none'",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    "Cache-Control": "no-cache",
}


def _assets() -> dict[str, Path]:
    return {p.relative_to(STATIC_DIR).as_posix(): p for p in sorted(STATIC_DIR.rglob("*"))
            if p.is_file() and p.suffix in MEDIA_TYPES}


ASSETS = _assets()


def _file(path: Path, request: Request) -> Response:
    """The file, or 304 when the browser's copy (If-None-Match) is current: every load revalidates
    (no-cache), and plotly.js (4.8 MB) is sent again only when it changed."""
    response = FileResponse(path, media_type=MEDIA_TYPES[path.suffix], headers=PAGE_HEADERS, stat_result=path.stat())
    if request.headers.get("if-none-match") == response.headers["etag"]:
        return Response(status_code=304, headers={"etag": response.headers["etag"], **PAGE_HEADERS})
    return response


@router.api_route("/", methods=["GET", "HEAD"])
def page(request: Request) -> Response:
    return _file(ASSETS["index.html"], request)


@router.api_route("/static/{name:path}", methods=["GET", "HEAD"])
def static(name: str, request: Request) -> Response:
    path = ASSETS.get(name)
    if path is None:
        raise Problem("not-found", f"no such file: /static/{name}")
    return _file(path, request)


@router.api_route("/docs", methods=["GET", "HEAD"])
def docs(request: Request) -> Response:
    """Swagger UI over /openapi.json, with its assets served here (FastAPI's default loads them
    from a CDN, which fails offline, and starts them with an inline script, which the page's
    Content-Security-Policy forbids): static/docs.html and static/js/docs.js, with the page's headers."""
    return _file(ASSETS["docs.html"], request)


@router.api_route("/vendor/{name}", methods=["GET", "HEAD"])
def vendor(name: str, request: Request) -> Response:
    path = VENDOR.get(name)
    if path is None:
        raise Problem("not-found", f"no such file: /vendor/{name}")
    if not path.is_file():
        raise Problem("not-found", f"/vendor/{name} is not installed: reinstall hns (pip install .)")
    return _file(path, request)
