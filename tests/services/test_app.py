"""The kit's app factory, served by a real uvicorn on loopback."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import httpx
import pytest
from fastapi import APIRouter
from pydantic import BaseModel

from services.app import create_app
from services.auth import TokenDep, check_token
from services.config import ServiceSettings
from services.errors import Conflict, NotFound, Unauthorized
from tests.support.server import running_server

router = APIRouter()


class Echo(BaseModel):
    n: int


@router.post("/echo")
async def echo(body: Echo) -> dict[str, int]:
    return {"n": body.n * 2}


@router.get("/missing")
async def missing() -> None:
    raise NotFound("expected an existing thing, got 'nothing'", code="no_thing")


@router.get("/conflict")
async def conflict() -> None:
    raise Conflict("stale", extra={"generation": 3})


@router.get("/boom")
async def boom() -> None:
    raise RuntimeError("kaput")


@router.post("/guarded")
async def guarded(_: TokenDep) -> dict[str, bool]:
    return {"ok": True}


state: dict[str, Any] = {"health": "ok"}


async def health() -> dict[str, Any]:
    return {"status": state["health"], "extra": 1}


@pytest.fixture(scope="module")
def base() -> Iterator[str]:
    settings = ServiceSettings(token="s3cret", max_body_bytes=1000)  # type: ignore[arg-type]
    app = create_app(title="kit-test", version="0", settings=settings, routers=[router], health=health)
    with running_server(app) as url:
        yield url


def test_healthz_and_service_health(base: str) -> None:
    r = httpx.get(f"{base}/healthz")
    assert r.status_code == 200
    assert r.json() == {"status": "ok", "service": "kit-test", "version": "0", "extra": 1}
    state["health"] = "degraded"
    try:
        assert httpx.get(f"{base}/healthz").status_code == 503
    finally:
        state["health"] = "ok"


def test_domain_errors_map_to_json(base: str) -> None:
    r = httpx.get(f"{base}/missing")
    assert r.status_code == 404
    assert r.json() == {"error": "no_thing", "detail": "expected an existing thing, got 'nothing'"}
    r = httpx.get(f"{base}/conflict")
    assert r.status_code == 409 and r.json()["generation"] == 3


def test_unexpected_error_is_500_json(base: str) -> None:
    r = httpx.get(f"{base}/boom")
    assert r.status_code == 500
    assert r.json()["error"] == "internal_error" and "kaput" in r.json()["detail"]


def test_validation_error_says_expected_and_got(base: str) -> None:
    r = httpx.post(f"{base}/echo", json={"n": "many"})
    assert r.status_code == 422
    body = r.json()
    assert body["error"] == "validation_error"
    assert "body.n" in body["detail"] and "'many'" in body["detail"]
    r = httpx.post(f"{base}/echo", content=b"{not json", headers={"content-type": "application/json"})
    assert r.status_code == 422
    # curl -d sends a form content type: the message says how to send JSON
    r = httpx.post(f"{base}/echo", content=b'{"n": 1}', headers={"content-type": "application/x-www-form-urlencoded"})
    assert r.status_code == 422 and "Content-Type: application/json" in r.json()["detail"]


def test_body_limit(base: str) -> None:
    r = httpx.post(f"{base}/echo", content=b"x" * 5000, headers={"content-type": "application/json"})
    assert r.status_code == 413 and r.json()["error"] == "payload_too_large"


def test_unknown_route_is_json_404(base: str) -> None:
    r = httpx.get(f"{base}/nope")
    assert r.status_code == 404 and r.json()["error"] == "not_found"


def test_request_id_is_echoed(base: str) -> None:
    r = httpx.post(f"{base}/echo", json={"n": 2}, headers={"x-request-id": "abc123"})
    assert r.json() == {"n": 4}
    assert r.headers["x-request-id"] == "abc123"
    assert len(httpx.get(f"{base}/healthz").headers["x-request-id"]) == 16


def test_token(base: str) -> None:
    assert httpx.post(f"{base}/guarded").status_code == 401
    assert httpx.post(f"{base}/guarded", headers={"Authorization": "Bearer wrong"}).status_code == 401
    r = httpx.post(f"{base}/guarded", headers={"Authorization": "Bearer s3cret"})
    assert r.status_code == 200 and r.json() == {"ok": True}


def test_metrics_count_requests(base: str) -> None:
    httpx.post(f"{base}/echo", json={"n": 1})
    text = httpx.get(f"{base}/metrics").text
    assert 'deepbuilder_http_requests_total{method="POST",route="/echo",service="kit-test",status="200"}' in text
    assert "deepbuilder_http_request_seconds_bucket" in text


def test_no_token_configured_refuses() -> None:
    app = create_app(title="t", version="0", settings=ServiceSettings(), routers=[router])
    with running_server(app) as url:
        r = httpx.post(f"{url}/guarded", headers={"Authorization": "Bearer anything"})
        assert r.status_code == 401 and "none configured" in r.json()["detail"]


def test_empty_token_configured_refuses(monkeypatch: pytest.MonkeyPatch) -> None:
    """An empty DEEPBUILDER_TOKEN is no token (401 'none configured'), and an empty credential never matches."""
    monkeypatch.setenv("DEEPBUILDER_TOKEN", "")
    app = create_app(title="t", version="0", settings=ServiceSettings(), routers=[router])
    with running_server(app) as url:
        for headers in ({}, {"Authorization": "Bearer"}, {"Authorization": "Bearer x"}):
            r = httpx.post(f"{url}/guarded", headers=headers)
            assert r.status_code == 401 and "none configured" in r.json()["detail"], (headers, r.text)
    for expected, presented in (("", ""), ("  ", "  "), ("tok", "")):
        with pytest.raises(Unauthorized):
            check_token(expected, presented)
