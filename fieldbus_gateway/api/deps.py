"""FastAPI dependency aliases of the gateway."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends
from starlette.requests import HTTPConnection

from fieldbus_gateway.config import Settings
from fieldbus_gateway.gateway import Gateway
from services.auth import TokenDep


def get_gateway(conn: HTTPConnection) -> Gateway:
    gateway: Gateway = conn.app.state.gateway
    return gateway


def get_settings(conn: HTTPConnection) -> Settings:
    settings: Settings = conn.app.state.settings
    return settings


GatewayDep = Annotated[Gateway, Depends(get_gateway)]
SettingsDep = Annotated[Settings, Depends(get_settings)]

__all__ = ["GatewayDep", "SettingsDep", "TokenDep"]
