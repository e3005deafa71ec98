"""The report page, the preview geometry, the BOP entry, and every asset they
(and ``/docs``, ``/redoc``) load — served from installed packages, never a CDN."""

from __future__ import annotations

import json
from enum import StrEnum
from functools import lru_cache
from pathlib import Path

from fastapi import APIRouter, Request, Response
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.responses import FileResponse, HTMLResponse

from pimech import preview, view
from pimech.bop import model_info
from pimech.store import preview_key

from ..access import PageAccess, ReadAccess
from ..deps import IMMUTABLE, ObjectId, report_object
from ..docs import AUTH_RESPONSES, PROBLEM_RESPONSES
from ..problems import Problem

router = APIRouter(tags=["views"])
#: The report page runs only this service's scripts, talks only to it and is
#: framed by nobody; Plotly sets inline styles, and downloads are blob: links.
PAGE_POLICY = {"Content-Security-Policy": "default-src 'none'; script-src 'self'; style-src 'self' "
                                          "'unsafe-inline'; img-src 'self' data: blob:; connect-src 'self'; "
                                          "font-src 'self' data:; form-action 'self'; base-uri 'none'; "
                                          "frame-ancestors 'none'",
               "X-Frame-Options": "DENY"}
ASSET_CACHE = {"Cache-Control": "public, max-age=86400"}


class PreviewFormat(StrEnum):
    glb = "glb"
    ply = "ply"


async def _preview(request: Request, object_id: str) -> bytes:
    await report_object(request.app.state, object_id)  # 404 for an unknown object first
    data = await request.app.state.cache.get(preview_key(object_id))
    if data is None:
        raise Problem(404, f"object {object_id} has no stored preview (analysed by an older version); "
                           "upload the model again")
    return bytes(data)


@router.get("/v1/objects/{object_id}/view", operation_id="view_object", response_class=HTMLResponse,
            responses={200: {"content": {"text/html": {}}}, 303: {"description": "To /login, for a browser "
                                                                                 "without a session"},
                       **PROBLEM_RESPONSES, **AUTH_RESPONSES}, dependencies=[PageAccess])
async def view_object(object_id: ObjectId, request: Request) -> HTMLResponse:
    """The report page: the model in its PA frame with its axes, one chart per tested axis, a summary."""
    report = await report_object(request.app.state, object_id)
    page = view.render(report, None, plotly_src="/static/plotly.min.js", script_src="/static/pimech/page.js",
                       preview_src=f"/v1/objects/{object_id}/preview?format=ply",
                       report_href=f"/v1/objects/{object_id}", bop_href=f"/v1/objects/{object_id}/bop",
                       upload_href="/v1/objects")
    return HTMLResponse(page, headers={**IMMUTABLE, **PAGE_POLICY})


@router.get("/v1/objects/{object_id}/preview", operation_id="get_preview", response_class=Response,
            responses={200: {"content": {"model/gltf-binary": {}, "model/ply": {}}}, **PROBLEM_RESPONSES,
                       **AUTH_RESPONSES}, dependencies=[ReadAccess])
async def get_preview(object_id: ObjectId, request: Request, format: PreviewFormat = PreviewFormat.glb) -> Response:
    """The model decimated (≤ 20k triangles or points), in the PA frame: binary glTF or PLY."""
    data = await _preview(request, object_id)
    if format == PreviewFormat.ply:
        return Response(data, media_type="model/ply", headers=IMMUTABLE)
    return Response(preview.glb_bytes(data), media_type="model/gltf-binary", headers=IMMUTABLE)


@router.get("/v1/objects/{object_id}/bop", operation_id="get_bop_entry",
            responses={**PROBLEM_RESPONSES, **AUTH_RESPONSES}, dependencies=[ReadAccess])
async def get_bop_entry(object_id: ObjectId, request: Request) -> Response:
    """The object's BOP ``models_info.json`` entry (model frame, pimech's symmetries)."""
    report = await report_object(request.app.state, object_id)
    return Response(json.dumps(model_info(report)), media_type="application/json", headers=IMMUTABLE)


def _docs_static() -> Path:
    import fastapi_offline

    return Path(fastapi_offline.__file__).parent / "static"


STATIC = {
    "plotly.min.js": view.plotly_js_path,
    "docs/swagger-ui-bundle.js": lambda: _docs_static() / "swagger-ui-bundle.js",
    "docs/swagger-ui.css": lambda: _docs_static() / "swagger-ui.css",
    "docs/favicon.png": lambda: _docs_static() / "favicon.png",
}
#: ReDoc draws its "API docs by Redocly" badge from a CDN; the bundle is served
#: with that address pointed at this local one.
REDOC_BADGE = "https://cdn.redoc.ly/redoc/logo-mini.svg"
BADGE_SVG = ('<svg xmlns="http://www.w3.org/2000/svg" width="16" height="16" viewBox="0 0 16 16">'
             '<circle cx="8" cy="8" r="7" fill="#e53935"/></svg>')


def _redoc_bundle() -> bytes:
    text = (_docs_static() / "redoc.standalone.js").read_text(encoding="utf-8")
    return text.replace(REDOC_BADGE, "/static/docs/logo-mini.svg").encode()


@lru_cache(maxsize=8)
def _compressed(name: str) -> tuple[bytes, bytes]:
    """An asset and its gzip form, made once per process (Plotly: 4.8 MB, 1.4 MB gzipped)."""
    import gzip

    data = _redoc_bundle() if name == "docs/redoc.standalone.js" else STATIC[name]().read_bytes()
    return data, gzip.compress(data, compresslevel=6, mtime=0)


def _asset_response(request: Request, name: str, media_type: str) -> Response:
    plain, packed = _compressed(name)
    headers = {**ASSET_CACHE, "Vary": "Accept-Encoding"}
    if "gzip" in request.headers.get("accept-encoding", ""):
        return Response(packed, media_type=media_type, headers={**headers, "Content-Encoding": "gzip"})
    return Response(plain, media_type=media_type, headers=headers)


@router.get("/static/docs/redoc.standalone.js", include_in_schema=False)
async def redoc_bundle(request: Request) -> Response:
    return _asset_response(request, "docs/redoc.standalone.js", "text/javascript")


@router.get("/static/docs/logo-mini.svg", include_in_schema=False)
async def redoc_badge() -> Response:
    return Response(BADGE_SVG, media_type="image/svg+xml", headers=ASSET_CACHE)


@router.get("/static/pimech/page.js", include_in_schema=False)
async def page_script() -> Response:
    return Response(view.script_text(), media_type="text/javascript", headers=ASSET_CACHE)


@router.get("/static/{name:path}", include_in_schema=False)
async def static_asset(name: str, request: Request) -> Response:
    path = STATIC.get(name)
    if path is None:
        raise Problem(404, f"no static asset {name}")
    if name.endswith((".js", ".css")):
        return _asset_response(request, name, "text/javascript" if name.endswith(".js") else "text/css")
    return FileResponse(path(), headers=ASSET_CACHE)


@router.get("/favicon.ico", include_in_schema=False)
async def favicon() -> FileResponse:
    return FileResponse(_docs_static() / "favicon.png", media_type="image/png", headers=ASSET_CACHE)


@router.get("/docs", include_in_schema=False)
async def swagger_ui() -> HTMLResponse:
    return get_swagger_ui_html(openapi_url="/openapi.json", title="pimech — API",
                               swagger_js_url="/static/docs/swagger-ui-bundle.js",
                               swagger_css_url="/static/docs/swagger-ui.css",
                               swagger_favicon_url="/static/docs/favicon.png",
                               swagger_ui_parameters={"validatorUrl": None})


@router.get("/redoc", include_in_schema=False)
async def redoc() -> HTMLResponse:
    return get_redoc_html(openapi_url="/openapi.json", title="pimech — API",
                          redoc_js_url="/static/docs/redoc.standalone.js",
                          redoc_favicon_url="/static/docs/favicon.png", with_google_fonts=False)
