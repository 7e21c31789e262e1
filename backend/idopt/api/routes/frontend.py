"""The operator page (frontend/), and plotly.js from the installed plotly package (no CDN)."""

from importlib.resources import files
from pathlib import Path

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import FileResponse

router = APIRouter(include_in_schema=False)
PLOTLY_JS = Path(str(files("plotly") / "package_data" / "plotly.min.js"))


@router.get("/vendor/plotly.min.js")
def plotly_js() -> FileResponse:
    return FileResponse(PLOTLY_JS, media_type="text/javascript", headers={"Cache-Control": "max-age=86400"})


@router.get("/")
def index(request: Request) -> FileResponse:
    page = request.app.state.frontend_dir / "index.html"
    if not page.is_file():
        raise HTTPException(404, f"the page is not installed: {page}")
    return FileResponse(page, headers={"Cache-Control": "no-cache"})
