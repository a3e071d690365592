"""FastAPI dependency aliases of the geometry service."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends
from starlette.requests import HTTPConnection

from geometry_service.api.routes._convert import SolidCache
from geometry_service.config import Settings


def get_settings(conn: HTTPConnection) -> Settings:
    settings: Settings = conn.app.state.settings
    return settings


def get_cache(conn: HTTPConnection) -> SolidCache:
    cache: SolidCache = conn.app.state.solid_cache
    return cache


SettingsDep = Annotated[Settings, Depends(get_settings)]
CacheDep = Annotated[SolidCache, Depends(get_cache)]

__all__ = ["CacheDep", "SettingsDep"]
