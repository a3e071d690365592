"""``POST /union``: state plus segment, watertight."""

from __future__ import annotations

from fastapi import APIRouter

from geometry_service.api.deps import CacheDep, SettingsDep
from geometry_service.api.routes._convert import guarded, mesh_json, state_solid
from geometry_service.lib.booleans import union as union_solids
from geometry_service.models import UnionRequest, UnionResponse
from services.app import OrjsonResponse
from services.openapi import error_responses

router = APIRouter(tags=["booleans"], responses=error_responses(400, 413, 422))


@router.post("/union", response_model=UnionResponse, summary="Union of state and segment")
def union(body: UnionRequest, settings: SettingsDep, cache: CacheDep) -> OrjsonResponse:
    with guarded():
        state = state_solid(body.state, settings, cache)
        solid = union_solids(state, state_solid(body.segment, settings, None, "segment mesh"))
        return OrjsonResponse({"mesh": mesh_json(solid), "volume": float(solid.volume())})
