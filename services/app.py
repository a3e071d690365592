"""The app factory every service uses.

``create_app`` gives a FastAPI app with ``/healthz``, ``/metrics`` (Prometheus text),
request logging with a request id (``X-Request-ID``), a request-body size limit, and
exception handlers that map the kit's domain errors, pydantic's validation errors, HTTP
errors (404, 405) and unexpected ones (500) to one JSON body ``{"error": code, "detail": text}``.
``/docs`` (Swagger UI) and ``/redoc`` load their JavaScript and CSS from the service itself
(``/docs/assets``, the files that the pinned ``fastapi-offline`` package ships), so they work
on a machine without internet;
operation ids are short and unique (``services.openapi.operation_id``).
"""

from __future__ import annotations

import json
import logging
import time
import uuid
import warnings
from collections.abc import Awaitable, Callable, Sequence
from contextlib import AbstractAsyncContextManager
from pathlib import Path
from typing import Any

import fastapi_offline
import orjson
from fastapi import APIRouter, FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html, get_swagger_ui_oauth2_redirect_html
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, PlainTextResponse, Response
from fastapi.staticfiles import StaticFiles
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import compile_path
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from services.config import ServiceSettings
from services.errors import DeepbuilderError
from services.logging import request_id
from services.metrics import AppMetrics
from services.openapi import Health, disambiguate_operation_ids, operation_id

logger = logging.getLogger(__name__)

HealthCheck = Callable[[], Awaitable[dict[str, Any]]]

#: Swagger UI's bundle and CSS, ReDoc's standalone bundle and a favicon, as the pinned fastapi-offline ships them
DOCS_ASSETS = Path(fastapi_offline.__file__).resolve().parent / "static"
DOCS_ASSETS_URL = "/docs/assets"
#: ReDoc's bundle shows a logo from its CDN in the side menu; the bundle served asks the service for this one
_REDOC_CDN_LOGO = "https://cdn.redoc.ly/redoc/logo-mini.svg"
_REDOC_LOGO = f"{DOCS_ASSETS_URL}/redoc-logo-mini.svg"
_REDOC_LOGO_SVG = ('<svg xmlns="http://www.w3.org/2000/svg" width="120" height="16" viewBox="0 0 120 16">'
                   '<text x="0" y="12" font-family="sans-serif" font-size="11" fill="#666">deepbuilder API</text>'
                   "</svg>")


class OrjsonResponse(JSONResponse):
    """JSON via orjson (numpy arrays allowed). For hot routes that return plain dicts."""

    def render(self, content: Any) -> bytes:
        try:
            return orjson.dumps(content, option=orjson.OPT_SERIALIZE_NUMPY | orjson.OPT_NON_STR_KEYS)
        except TypeError:  # e.g. an integer beyond 64 bits echoed from a request: the slow path, never a crash
            return json.dumps(content, default=_jsonable).encode()


def _jsonable(value: Any) -> Any:
    tolist = getattr(value, "tolist", None)
    return tolist() if callable(tolist) else str(value)


def error_response(status: int, code: str, detail: Any, **extra: Any) -> OrjsonResponse:
    return OrjsonResponse({"error": code, "detail": detail, **extra}, status_code=status)


def _describe_validation(exc: RequestValidationError) -> str:
    parts = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err.get("loc", ()))
        got = err.get("input")
        got_text = repr(got)
        if len(got_text) > 80:
            got_text = got_text[:77] + "..."
        hint = ""
        if isinstance(got, bytes | str) and err.get("type") in ("model_attributes_type", "dict_type"):
            hint = "; send the body as JSON with 'Content-Type: application/json'"
        parts.append(f"{loc}: {err.get('msg')} (got {got_text}{hint})")
    return "; ".join(parts) or "invalid request"


class KitMiddleware:
    """Pure-ASGI middleware: request id, access log, metrics, body-size limit (cheap on hot paths)."""

    def __init__(self, app: ASGIApp, metrics: AppMetrics, max_body_bytes: int) -> None:
        self.app = app
        self.metrics = metrics
        self.max_body = max_body_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        rid = ""
        for key, value in scope.get("headers", ()):
            if key == b"x-request-id":
                rid = value.decode("latin-1")[:64]
            elif key == b"content-length" and value.isdigit() and int(value) > self.max_body:
                resp = error_response(
                    413, "payload_too_large", f"expected a body of at most {self.max_body} bytes, got {int(value)}"
                )
                await resp(scope, receive, send)
                return
        rid = rid or uuid.uuid4().hex[:16]
        token = request_id.set(rid)
        status_holder = [500]
        started = time.perf_counter()
        seen = [0]
        max_body = self.max_body

        async def limited_receive() -> Message:
            message = await receive()
            if message["type"] == "http.request":
                seen[0] += len(message.get("body", b""))
                if seen[0] > max_body:
                    raise _BodyTooLarge(seen[0])
            return message

        async def send_wrapper(message: Message) -> None:
            if message["type"] == "http.response.start":
                status_holder[0] = message["status"]
                message.setdefault("headers", [])
                message["headers"] = [*message["headers"], (b"x-request-id", rid.encode())]
            await send(message)

        try:
            await self.app(scope, limited_receive, send_wrapper)
        except _BodyTooLarge as exc:
            resp = error_response(
                413, "payload_too_large", f"expected a body of at most {max_body} bytes, got more than {exc.args[0]}"
            )
            await resp(scope, receive, send_wrapper)
        finally:
            elapsed = time.perf_counter() - started
            route = scope.get("route")
            path = getattr(route, "path", None) or "unmatched"
            self.metrics.requests.labels(self.metrics.service, scope["method"], path, str(status_holder[0])).inc()
            self.metrics.latency.labels(self.metrics.service, path).observe(elapsed)
            if logger.isEnabledFor(logging.DEBUG) or status_holder[0] >= 400:
                logger.log(
                    logging.INFO if status_holder[0] < 500 else logging.WARNING,
                    "%s %s -> %d in %.2f ms", scope["method"], scope["path"], status_holder[0], elapsed * 1e3,
                )
            request_id.reset(token)


class _BodyTooLarge(Exception):
    pass


_HTTP_METHODS = {"get", "put", "post", "delete", "options", "head", "patch", "trace"}


def _allowed_methods(request: Request) -> list[str]:
    """Methods of every documented operation whose path template matches the request's path (several routes may
    share a path). Read from the app's OpenAPI paths, which FastAPI builds once and caches."""
    methods: set[str] = set()
    for template, operations in request.app.openapi().get("paths", {}).items():
        if compile_path(template)[0].match(request.url.path):
            methods |= {m.upper() for m in operations if m in _HTTP_METHODS}
    return sorted(methods)


def create_app(
    *,
    title: str,
    version: str,
    settings: ServiceSettings,
    routers: Sequence[APIRouter] = (),
    lifespan: Callable[[FastAPI], AbstractAsyncContextManager[None]] | None = None,
    health: HealthCheck | None = None,
    description: str = "",
) -> FastAPI:
    """Build a service app. ``health`` adds service-specific fields to ``/healthz``;
    a ``"status"`` other than ``"ok"`` in its answer turns the reply into a 503."""
    app = FastAPI(title=title, version=version, description=description, lifespan=lifespan,
                  docs_url=None, redoc_url=None, generate_unique_id_function=operation_id)
    app.state.settings = settings
    metrics = AppMetrics(title)
    app.state.metrics = metrics

    @app.get("/healthz", tags=["kit"], summary="Liveness and readiness", response_model=Health,
             responses={503: {"model": Health, "description": "not ready: `status` says what is wrong"}})
    async def healthz() -> JSONResponse:
        body: dict[str, Any] = {"status": "ok", "service": title, "version": version}
        if health is not None:
            body.update(await health())
        return OrjsonResponse(body, status_code=200 if body["status"] == "ok" else 503)

    @app.get("/metrics", tags=["kit"], summary="Prometheus metrics", response_class=PlainTextResponse, name="metrics")
    async def prometheus() -> PlainTextResponse:
        return PlainTextResponse(generate_latest(metrics.registry), media_type=CONTENT_TYPE_LATEST)

    for router in routers:
        app.include_router(router)
    _add_docs(app)
    _unique_operation_ids(app)

    @app.exception_handler(DeepbuilderError)
    async def _domain(_: Request, exc: DeepbuilderError) -> JSONResponse:
        return OrjsonResponse(exc.to_dict(), status_code=exc.status)

    @app.exception_handler(RequestValidationError)
    async def _validation(_: Request, exc: RequestValidationError) -> JSONResponse:
        return error_response(422, "validation_error", _describe_validation(exc))

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        code = {404: "not_found", 405: "method_not_allowed"}.get(exc.status_code, "http_error")
        resp = error_response(exc.status_code, code, exc.detail)
        resp.headers.update(exc.headers or {})
        allowed = _allowed_methods(request) if exc.status_code == 405 else []
        if allowed:  # RFC 9110: Allow lists every method of the path, not just the one route's that answered
            resp.headers["Allow"] = ", ".join(allowed)
        return resp

    @app.exception_handler(Exception)
    async def _unexpected(_: Request, exc: Exception) -> JSONResponse:
        logger.exception("unhandled error")
        return error_response(500, "internal_error", f"{type(exc).__name__}: {exc}")

    app.add_middleware(KitMiddleware, metrics=metrics, max_body_bytes=settings.max_body_bytes)
    return app


def _unique_operation_ids(app: FastAPI) -> None:
    """The app's spec with no operation id twice (see ``services.openapi.disambiguate_operation_ids``)."""
    build = app.openapi

    def openapi() -> dict[str, Any]:
        with warnings.catch_warnings():  # the duplicates FastAPI warns of are resolved right below
            warnings.filterwarnings("ignore", "Duplicate Operation ID", UserWarning)
            spec = build()
        return disambiguate_operation_ids(spec)

    app.openapi = openapi  # type: ignore[method-assign]


def _add_docs(app: FastAPI) -> None:
    """``/docs`` and ``/redoc`` self-hosted, as FastAPI's "Self-hosting JavaScript and CSS for docs" describes:
    every asset the two pages reference comes from ``/docs/assets`` (no CDN, no Google Fonts, no validator);
    ``/favicon.ico`` too."""
    redoc_js = (DOCS_ASSETS / "redoc.standalone.js").read_text().replace(_REDOC_CDN_LOGO, _REDOC_LOGO)

    @app.get(f"{DOCS_ASSETS_URL}/redoc.local.js", include_in_schema=False)  # before the mount: matched first
    async def redoc_bundle() -> Response:
        return Response(redoc_js, media_type="text/javascript")

    @app.get(_REDOC_LOGO, include_in_schema=False)
    async def redoc_logo() -> Response:
        return Response(_REDOC_LOGO_SVG, media_type="image/svg+xml")

    app.mount(DOCS_ASSETS_URL, StaticFiles(directory=DOCS_ASSETS), name="docs_assets")
    openapi_url = app.openapi_url or "/openapi.json"
    oauth2_redirect = app.swagger_ui_oauth2_redirect_url or "/docs/oauth2-redirect"

    @app.get("/docs", include_in_schema=False)
    async def swagger_ui(request: Request) -> HTMLResponse:
        root = request.scope.get("root_path", "")
        return get_swagger_ui_html(
            openapi_url=f"{root}{openapi_url}", title=f"{app.title} - Swagger UI",
            oauth2_redirect_url=f"{root}{oauth2_redirect}",
            swagger_js_url=f"{root}{DOCS_ASSETS_URL}/swagger-ui-bundle.js",
            swagger_css_url=f"{root}{DOCS_ASSETS_URL}/swagger-ui.css",
            swagger_favicon_url=f"{root}{DOCS_ASSETS_URL}/favicon.png",
            swagger_ui_parameters={"validatorUrl": None, **(app.swagger_ui_parameters or {})},
        )

    @app.get(oauth2_redirect, include_in_schema=False)
    async def swagger_ui_redirect() -> HTMLResponse:
        return get_swagger_ui_oauth2_redirect_html()

    @app.get("/favicon.ico", include_in_schema=False)  # what browsers ask every page for (a 404 otherwise)
    async def favicon() -> FileResponse:
        return FileResponse(DOCS_ASSETS / "favicon.png", media_type="image/png")

    @app.get("/redoc", include_in_schema=False)
    async def redoc(request: Request) -> HTMLResponse:
        root = request.scope.get("root_path", "")
        return get_redoc_html(
            openapi_url=f"{root}{openapi_url}", title=f"{app.title} - ReDoc",
            redoc_js_url=f"{root}{DOCS_ASSETS_URL}/redoc.local.js",
            redoc_favicon_url=f"{root}{DOCS_ASSETS_URL}/favicon.png", with_google_fonts=False,
        )


def serve(app: FastAPI | str, settings: ServiceSettings) -> None:
    """Run an app under uvicorn (uvloop + httptools) on the configured host and port."""
    import uvicorn

    uvicorn.run(
        app, host=settings.host, port=settings.port, loop="uvloop", http="httptools",
        log_level=settings.log_level.lower(), access_log=False, ws="websockets-sansio",
    )
