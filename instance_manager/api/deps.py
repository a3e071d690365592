"""FastAPI dependency aliases of the instance manager."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from instance_manager.config import Settings
from instance_manager.supervisor import Supervisor


def get_supervisor(request: Request) -> Supervisor:
    sup: Supervisor = request.app.state.supervisor
    return sup


def get_settings(request: Request) -> Settings:
    settings: Settings = request.app.state.settings
    return settings


SupervisorDep = Annotated[Supervisor, Depends(get_supervisor)]
SettingsDep = Annotated[Settings, Depends(get_settings)]
