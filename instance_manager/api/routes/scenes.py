"""``GET /scenes``: what a worker can host."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from instance_manager.api.deps import SupervisorDep
from instance_manager.models import ScenesOut

router = APIRouter(tags=["scenes"])


@router.get("/scenes", response_model=ScenesOut, summary="Scenes with their commands and config schema")
async def list_scenes(sup: SupervisorDep) -> dict[str, Any]:
    return sup.describe_scenes()
