"""GET /: the monitor page (plain HTML and a little JavaScript, no build step)."""

from __future__ import annotations

from functools import cache
from pathlib import Path

from fastapi import APIRouter
from fastapi.responses import HTMLResponse

router = APIRouter(tags=["monitor"])
PAGE = Path(__file__).resolve().parents[2] / "static" / "index.html"


@cache
def _page() -> str:
    return PAGE.read_text()


@router.get("/", response_class=HTMLResponse, include_in_schema=False)
async def monitor() -> HTMLResponse:
    return HTMLResponse(_page())
