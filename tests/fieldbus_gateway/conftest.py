"""Helpers: a real uvicorn server on a free loopback port running the gateway with a given config."""

from __future__ import annotations

import asyncio
import socket
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

import httpx
import uvicorn
import yaml

from fieldbus_gateway.config import Settings
from fieldbus_gateway.main import create_app

TOKEN = "test-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


def write_config(tmp_path: Path, drivers: dict[str, Any], variables: list[dict[str, Any]]) -> Path:
    path = tmp_path / "gateway.yaml"
    path.write_text(yaml.safe_dump({"drivers": drivers, "variables": variables}))
    return path


@asynccontextmanager
async def serve_gateway(config_path: Path | None = None, **settings: Any) -> AsyncIterator[httpx.AsyncClient]:
    """Run the gateway under uvicorn on 127.0.0.1:<free port>; yields an httpx client bound to it."""
    opts: dict[str, Any] = {"token": TOKEN, **settings}
    if config_path is not None:
        opts["config_path"] = config_path
    app = create_app(Settings(**opts))
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning", ws="websockets-sansio", lifespan="on"))
    task = asyncio.create_task(server.serve(sockets=[sock]))
    for _ in range(500):
        if server.started or task.done():
            break
        await asyncio.sleep(0.01)
    assert server.started, "the gateway did not start"
    try:
        async with httpx.AsyncClient(base_url=f"http://127.0.0.1:{port}", timeout=10) as client:
            yield client
    finally:
        server.should_exit = True
        await asyncio.wait_for(task, 10)
        sock.close()


async def wait_until(predicate: Any, timeout_s: float = 10.0, interval_s: float = 0.05) -> Any:
    """Await ``predicate()`` (sync or async) until it is truthy; returns its value."""
    deadline = asyncio.get_running_loop().time() + timeout_s
    while True:
        result = predicate()
        if asyncio.iscoroutine(result):
            result = await result
        if result:
            return result
        if asyncio.get_running_loop().time() > deadline:
            raise AssertionError(f"condition not met within {timeout_s} s")
        await asyncio.sleep(interval_s)


async def wait_connected(client: httpx.AsyncClient, timeout_s: float = 15.0) -> None:
    """Wait until every driver reports ``connected`` (a loaded machine may miss the first attempt)."""

    async def ok() -> bool:
        return (await client.get("/healthz")).json()["unreachable"] == []

    await wait_until(ok, timeout_s=timeout_s)
