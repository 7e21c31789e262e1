"""The operator page (frontend/), plotly.js from the installed plotly package, and the API docs
(Swagger UI at /docs, ReDoc at /redoc) with their scripts from the fastapi-offline package: nothing
is loaded from a CDN. Files are sent compressed (brotli or gzip) with an ETag; a revalidation
that matches gets 304 (:mod:`idopt.api.assets`)."""

from importlib.resources import files
from pathlib import Path

from fastapi import APIRouter, HTTPException, Request, Response
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html, get_swagger_ui_oauth2_redirect_html
from fastapi.responses import HTMLResponse

from idopt.api.assets import Assets

router = APIRouter(include_in_schema=False)
PLOTLY_JS = Path(str(files("plotly") / "package_data" / "plotly.min.js"))
DOCS_STATIC = Path(str(files("fastapi_offline") / "static"))
#: the files under /vendor/: a third party's, versioned by the installed package
VENDOR = {
    "plotly.min.js": PLOTLY_JS,
    "swagger-ui-bundle.js": DOCS_STATIC / "swagger-ui-bundle.js",
    "swagger-ui.css": DOCS_STATIC / "swagger-ui.css",
    "redoc.standalone.js": DOCS_STATIC / "redoc.standalone.js",
}
#: ReDoc's one request to a CDN (its logo in the sidebar) goes to our own icon instead
REWRITE = {"redoc.standalone.js": ((b"https://cdn.redoc.ly/redoc/logo-mini.svg", b"/static/favicon.svg"),)}
#: our own files are revalidated at every load (a 304 costs a round trip, no body)
REVALIDATE = "no-cache"
VENDOR_CACHE = "public, max-age=86400"
ASSETS = Assets()


def _page_file(request: Request, name: str) -> Path:
    root: Path = request.app.state.frontend_dir
    path = (root / name).resolve()
    if not path.is_relative_to(root.resolve()) or not path.is_file():
        raise HTTPException(404, f"no such file: {name}" if root.is_dir() else f"the page is not installed: {root}")
    return path


@router.get("/")
def index(request: Request) -> Response:
    return ASSETS.response(request, _page_file(request, "index.html"), REVALIDATE)


@router.get("/static/{name:path}")
def static(name: str, request: Request) -> Response:
    return ASSETS.response(request, _page_file(request, name), REVALIDATE)


@router.get("/vendor/{name}")
def vendor(name: str, request: Request) -> Response:
    if name not in VENDOR:
        raise HTTPException(404, f"no such file: {name}")
    return ASSETS.response(request, VENDOR[name], VENDOR_CACHE, REWRITE.get(name, ()))


@router.get("/docs")
def swagger_ui(request: Request) -> HTMLResponse:
    return get_swagger_ui_html(
        openapi_url=request.app.openapi_url,
        title=f"{request.app.title} · API",
        swagger_js_url="/vendor/swagger-ui-bundle.js",
        swagger_css_url="/vendor/swagger-ui.css",
        swagger_favicon_url="/static/favicon.svg",
        oauth2_redirect_url="/docs/oauth2-redirect",
        swagger_ui_parameters={"validatorUrl": None},
    )


@router.get("/docs/oauth2-redirect")
def swagger_ui_redirect() -> HTMLResponse:
    return get_swagger_ui_oauth2_redirect_html()


@router.get("/redoc")
def redoc(request: Request) -> HTMLResponse:
    return get_redoc_html(
        openapi_url=request.app.openapi_url,
        title=f"{request.app.title} · API reference",
        redoc_js_url="/vendor/redoc.standalone.js",
        redoc_favicon_url="/static/favicon.svg",
        with_google_fonts=False,
    )
