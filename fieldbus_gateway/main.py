"""Wiring only: the app factory and the entry point."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI

from fieldbus_gateway import __version__
from fieldbus_gateway.api.routes import batch, legacy, monitor, subscribe, traffic, variables
from fieldbus_gateway.config import Settings, load_config
from fieldbus_gateway.gateway import Gateway
from fieldbus_gateway.traffic import TrafficMiddleware
from services.app import create_app as kit_create_app
from services.app import serve
from services.logging import configure_logging


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()
    gateway = Gateway(load_config(settings.config_path), settings)

    @asynccontextmanager
    async def lifespan(_: FastAPI) -> AsyncIterator[None]:
        await gateway.start()
        try:
            yield
        finally:
            await gateway.stop()

    async def health() -> dict[str, Any]:
        return gateway.health()

    app = kit_create_app(
        title="fieldbus-gateway", version=__version__, settings=settings, lifespan=lifespan, health=health,
        routers=[variables.router, batch.router, legacy.router, subscribe.router, traffic.router, monitor.router],
        description="PLC variables over REST and WebSocket: sim, ADS, Modbus TCP and OPC UA drivers.",
    )
    app.state.gateway = gateway
    gateway.attach_metrics(app.state.metrics.registry)
    app.add_middleware(TrafficMiddleware, traffic=gateway.traffic)
    return app


def main() -> None:
    settings = Settings()
    configure_logging(settings.log_level)
    serve(create_app(settings), settings)
