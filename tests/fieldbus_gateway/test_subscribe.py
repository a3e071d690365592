"""WS /subscribe: a subscriber that goes away (a closed browser tab) is normal: one log line, no traceback."""

from __future__ import annotations

import asyncio
import json
import logging
from collections.abc import Iterator

import pytest
import websockets

from tests.fieldbus_gateway.conftest import AUTH, serve_gateway, wait_until


@pytest.fixture
def server_log(caplog: pytest.LogCaptureFixture) -> Iterator[pytest.LogCaptureFixture]:
    """caplog, also fed by uvicorn's loggers (they do not propagate to the root), where ASGI tracebacks go."""
    uvicorn_logger = logging.getLogger("uvicorn")
    uvicorn_logger.addHandler(caplog.handler)
    caplog.set_level(logging.INFO)
    try:
        yield caplog
    finally:
        uvicorn_logger.removeHandler(caplog.handler)


@pytest.mark.parametrize("push_after_close", [False, True])
async def test_abruptly_closed_subscriber_logs_one_line(server_log: pytest.LogCaptureFixture,
                                                          push_after_close: bool) -> None:
    async with serve_gateway() as c:
        url = str(c.base_url).replace("http", "ws") + "/subscribe?names=GVL.bFanOn"
        ws = await websockets.connect(url)
        assert json.loads(await asyncio.wait_for(ws.recv(), 5))["event"] == "snapshot"
        server_log.clear()
        ws.transport.abort()  # a TCP reset with no close frame, as when a browser tab is killed
        if push_after_close:  # a change on its way to the gone subscriber
            await c.put("/variables/GVL.bFanOn", json={"value": True}, headers=AUTH)
        await wait_until(lambda: "subscriber" in server_log.text)
        await c.put("/variables/GVL.bFanOn", json={"value": False}, headers=AUTH)
        await asyncio.sleep(0.3)
        health = (await c.get("/healthz")).json()
    lines = [r for r in server_log.records if "subscriber" in r.getMessage()]
    assert len(lines) == 1 and lines[0].levelno == logging.INFO, [r.getMessage() for r in server_log.records]
    assert "GVL.bFanOn" in lines[0].getMessage()
    tracebacks = [r for r in server_log.records if r.exc_info or "Traceback" in r.getMessage()]
    assert not tracebacks, [r.getMessage() for r in tracebacks]
    assert health["status"] == "ok"
