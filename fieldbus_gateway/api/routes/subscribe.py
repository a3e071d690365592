"""WS /subscribe?names=a,b: a snapshot, then value changes as the gateway sees them."""

from __future__ import annotations

import asyncio
import contextlib

import orjson
from fastapi import APIRouter, WebSocket, WebSocketDisconnect

from fieldbus_gateway.api.deps import GatewayDep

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
            else:
                getter.cancel()
        receiver.cancel()
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        gateway.hub.remove(sub)
        with contextlib.suppress(RuntimeError):
            await websocket.close()


async def _drain(websocket: WebSocket) -> None:
    """Read (and ignore) client messages until the client goes away."""
    with contextlib.suppress(WebSocketDisconnect, RuntimeError):
        while True:
            await websocket.receive_text()
