"""A short way in for the hot route, ``POST /instances/{id}/call``.

FastAPI's router matches a request against every route and solves the (empty) dependencies of the
route; for the call route that is about half of the manager's own time per call (0.07-0.1 ms of
~0.17 ms, measured by driving the ASGI app directly; see bench/RESULTS.md). This pure-ASGI
middleware sits inside the kit's middleware (request id, metrics, body limit stay as they are) and
hands a matching request straight to the same route function, answering domain errors the way the
kit's handler does. Anything else goes on to FastAPI untouched; the route stays in the OpenAPI spec.
"""

from __future__ import annotations

from starlette.requests import Request
from starlette.routing import Match
from starlette.types import ASGIApp, Receive, Scope, Send

from instance_manager.api.routes.instances import call_instance, router
from services.app import OrjsonResponse
from services.errors import DeepbuilderError

PREFIX = "/instances/"
SUFFIX = "/call"


class CallFastPath:
    def __init__(self, app: ASGIApp) -> None:
        self.app = app
        #: the FastAPI route of the call path: its matcher decides, its path labels the metrics
        self._route = next((r for r in router.routes if getattr(r, "endpoint", None) is call_instance), None)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        path: str = scope.get("path", "")
        route = self._route
        if route is None or scope["type"] != "http" or not (path.startswith(PREFIX) and path.endswith(SUFFIX)):
            await self.app(scope, receive, send)  # a cheap test first: most requests are not calls
            return
        match, child = route.matches(scope)  # the route's own matcher: method, path pattern, path params
        if match is not Match.FULL:
            await self.app(scope, receive, send)
            return
        scope.update(child)  # route, endpoint, path_params: as FastAPI's router would set them
        try:
            response = await call_instance(child["path_params"]["instance_id"], Request(scope, receive))
        except DeepbuilderError as exc:
            response = OrjsonResponse(exc.to_dict(), status_code=exc.status)
        await response(scope, receive, send)
