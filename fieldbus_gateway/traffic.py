"""The traffic log behind GET /traffic: recent HTTP requests and the PLC traffic they caused.

Entries carry the request id, so a PLC exchange can be matched to the HTTP request that caused it
(``>`` is towards the gateway's peer, ``<`` its answer, as in the original's two coloured logs).
"""

from __future__ import annotations

import itertools
import time
import uuid
from collections import deque
from typing import Any

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from services.logging import request_id

#: Paths that are not recorded (the monitor polls them).
_QUIET_PATHS = ("/traffic", "/healthz", "/metrics", "/favicon.ico")


class TrafficLog:
    """A bounded, append-only log; readers page with ``since`` (the last ``seq`` they saw)."""

    def __init__(self, size: int = 1000) -> None:
        self._entries: deque[dict[str, Any]] = deque(maxlen=size)
        self._seq = itertools.count(1)
        self.unlogged_polls = 0

    def add(self, channel: str, direction: str, text: str, *, driver: str | None = None,
            status: int | None = None) -> None:
        if len(text) > 300:
            text = text[:297] + "..."
        self._entries.append({"seq": next(self._seq), "time": time.time(), "channel": channel, "dir": direction,
                              "request_id": request_id.get(), "driver": driver, "status": status, "text": text})

    def plc(self, driver: str, direction: str, text: str) -> None:
        self.add("plc", direction, text, driver=driver)

    def since(self, seq: int = 0, limit: int = 200) -> list[dict[str, Any]]:
        out = [e for e in self._entries if e["seq"] > seq]
        return out[-limit:]


class TrafficMiddleware:
    """Outermost ASGI layer: gives every request an id (the kit's middleware reuses it) and logs it."""

    def __init__(self, app: ASGIApp, traffic: TrafficLog) -> None:
        self.app = app
        self.traffic = traffic

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        path: str = scope["path"]
        if path == "/" or path.startswith(_QUIET_PATHS) or path.startswith("/static"):
            await self.app(scope, receive, send)
            return
        headers = list(scope.get("headers", ()))
        rid = next((v.decode("latin-1")[:64] for k, v in headers if k == b"x-request-id"), "")
        if not rid:
            rid = uuid.uuid4().hex[:16]
            scope = {**scope, "headers": [*headers, (b"x-request-id", rid.encode())]}
        token = request_id.set(rid)
        query = scope.get("query_string", b"").decode("latin-1")
        label = f"{scope.get('method', 'WS')} {path}{'?' + query if query else ''}"
        self.traffic.add("http", ">", label)
        started = time.perf_counter()
        status = [0]

        async def send_wrapper(message: Message) -> None:
            if message["type"] == "http.response.start":
                status[0] = message["status"]
            await send(message)

        try:
            await self.app(scope, receive, send_wrapper)
        finally:
            ms = (time.perf_counter() - started) * 1e3
            if scope["type"] == "http":
                self.traffic.add("http", "<", f"{status[0]} {label} ({ms:.2f} ms)", status=status[0])
            else:
                self.traffic.add("http", "<", f"closed {label} after {ms / 1e3:.1f} s")
            request_id.reset(token)
