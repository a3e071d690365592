"""The monitor page (GET /) in a real headless browser: its icon needs no request, and picking another example
clears the reply of the last request. Skips without Debian's chromium (apt-get install chromium)."""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from fastapi.responses import HTMLResponse

from fieldbus_gateway.config import Settings
from fieldbus_gateway.main import create_app
from tests.services.test_docs import needs_chromium, render
from tests.support.server import running_server

#: a same-origin page that drives the monitor page in an iframe and writes what it saw into its own <body>
PROBE = """<!doctype html><html><body><iframe id="f" src="/" width="1200" height="900"></iframe><script>
const f = document.getElementById("f");
f.onload = async () => {
  const d = f.contentDocument, $ = (id) => d.getElementById(id);
  const pick = (i) => { $("examples").value = String(i); $("examples").dispatchEvent(new Event("change")); };
  pick(0); $("send").click();
  for (let k = 0; k < 200 && !/^200/.test($("reply").textContent); k++) await new Promise(r => setTimeout(r, 50));
  document.body.dataset.first = $("reply").textContent.split("\\n")[0];
  pick(1);
  document.body.dataset.path = $("path").value;
  document.body.dataset.cleared = $("reply").textContent + "|" + $("reply").className;
  document.body.dataset.icon = [...d.querySelectorAll("link[rel=icon]")].map(l => l.href.slice(0, 18)).join();
};
</script></body></html>"""


@pytest.fixture
def gateway_url() -> Iterator[str]:
    app = create_app(Settings(token="t"))  # type: ignore[call-arg]

    async def probe() -> HTMLResponse:
        return HTMLResponse(PROBE)

    app.add_api_route("/probe", probe, include_in_schema=False)
    with running_server(app) as url:
        yield url


def test_page_declares_an_inline_icon(gateway_url: str) -> None:
    page = httpx.get(gateway_url + "/", timeout=10).text
    assert re.search(r'<link rel="icon" href="data:image/svg\+xml,', page)


@needs_chromium
def test_picking_another_example_clears_the_reply(gateway_url: str, tmp_path: Path) -> None:
    dom = render(gateway_url + "/probe", tmp_path / "profile", budget_ms=20000)
    seen = dict(re.findall(r'data-(\w+)="([^"]*)"', dom))
    assert seen.get("first", "").startswith("200"), dom[:3000]  # the first example's request was answered
    assert seen["path"] == "/variables"  # the second example filled the editor
    assert seen["cleared"] == "the reply appears here|hint"
    assert seen["icon"] == "data:image/svg+xml"
