"""``GET /``: the dashboard page, and ``/static/plots.js``, the plots it shares with the review page (plain
HTML and JavaScript, served as is: no build step)."""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter
from fastapi.responses import HTMLResponse, Response

router = APIRouter()
STATIC = Path(__file__).resolve().parent.parent / "static"
PAGE = STATIC / "index.html"
PLOTS_JS = STATIC / "plots.js"


@router.get("/", response_class=HTMLResponse, include_in_schema=False)
def page() -> HTMLResponse:
    return HTMLResponse(PAGE.read_text())


@router.get("/static/plots.js", include_in_schema=False)
def plots_js() -> Response:
    return Response(PLOTS_JS.read_text(), media_type="text/javascript")
