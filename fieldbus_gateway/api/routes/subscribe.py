"""WS /subscribe?names=a,b: a snapshot, then value changes as the gateway sees them."""

from __future__ import annotations

import asyncio
import contextlib
import logging

import orjson
from fastapi import APIRouter, WebSocket, WebSocketDisconnect
from starlette.websockets import WebSocketState

from fieldbus_gateway.api.deps import GatewayDep

logger = logging.getLogger(__name__)
router = APIRouter(tags=["subscribe"])
UNKNOWN_NAME_CLOSE = 4404


@router.websocket("/subscribe")
async def subscribe(websocket: WebSocket, gateway: GatewayDep) -> None:
    raw = websocket.query_params.getlist("names")
    names = [n for part in raw for n in part.split(",") if n] or list(gateway.variables)
    await websocket.accept()
    unknown = [n for n in names if n not in gateway.variables]
    if unknown:
        await websocket.send_text(orjson.dumps({
            "event": "error", "error": "unknown_variable",
            "detail": f"expected declared variable names (GET /variables), got unknown {unknown}"}).decode())
        await websocket.close(code=UNKNOWN_NAME_CLOSE)
        return
    names = list(dict.fromkeys(names))
    sub = gateway.hub.add(names)
    code: int | str = "none"
    receiver: asyncio.Task[int | str] | None = None
    getter: asyncio.Task[object] | None = None
    try:
        snapshot = await gateway.read_many(names)
        sub.seed(snapshot)
        await websocket.send_text(orjson.dumps({"event": "snapshot", "items": snapshot}).decode())
        receiver = asyncio.create_task(_drain(websocket))
        while not receiver.done():
            getter = asyncio.create_task(sub.queue.get())
            done, _ = await asyncio.wait({getter, receiver}, return_when=asyncio.FIRST_COMPLETED)
            if getter in done:
                await websocket.send_text(orjson.dumps(getter.result()).decode())
        code = receiver.result()
    except WebSocketDisconnect as exc:  # a send to a client that is gone (a closed browser tab): normal
        code = exc.code
    except RuntimeError:  # the connection's state machine says it is over
        code = "gone"
    finally:
        for task in (getter, receiver):
            if task is not None:
                task.cancel()
        gateway.hub.remove(sub)
        if (websocket.client_state, websocket.application_state) == (WebSocketState.CONNECTED,) * 2:
            with contextlib.suppress(WebSocketDisconnect, RuntimeError):
                await websocket.close()
        client = f"{websocket.client.host}:{websocket.client.port}" if websocket.client else "?"
        shown = ",".join(names[:4]) + (f" and {len(names) - 4} more" if len(names) > 4 else "")
        logger.info("subscriber %s of %s left (close code %s)", client, shown, code)


async def _drain(websocket: WebSocket) -> int | str:
    """Read (and ignore) client messages until the client goes away; its close code (1006: no close frame)."""
    try:
        while True:
            await websocket.receive_text()
    except WebSocketDisconnect as exc:
        return exc.code
    except RuntimeError:
        return "gone"
