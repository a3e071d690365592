"""``POST /measure``: height, covered area, footprint, closest point and distance, tilt."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from geometry_service.api.deps import CacheDep, SettingsDep
from geometry_service.api.routes._convert import guarded, state_solid
from geometry_service.lib.measures import closest_point, measure_state, tilt
from geometry_service.models import MeasureRequest, MeasureResponse
from services.app import OrjsonResponse
from services.openapi import error_responses

router = APIRouter(tags=["measures"], responses=error_responses(400, 413, 422))


@router.post("/measure", response_model=MeasureResponse, summary="Measures of a state")
def measure(body: MeasureRequest, settings: SettingsDep, cache: CacheDep) -> OrjsonResponse:
    with guarded():
        solid = state_solid(body.state, settings, cache)
        m = measure_state(solid, body.ground_z)
        out: dict[str, Any] = {
            "height": m.height, "highest_point": list(m.highest_point), "footprint_area": m.footprint_area,
            "covered_area": m.covered_area, "shadow_area": m.shadow_area, "volume": m.volume,
        }
        if body.point is not None:
            cp, dist, inside = closest_point(solid, body.point)
            out.update(closest_point=cp, distance=dist, inside=inside)
        if body.pose is not None:
            out["tilt"] = tilt(body.pose.quaternion)
        return OrjsonResponse(out)
