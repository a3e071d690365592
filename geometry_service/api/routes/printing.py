"""``POST /printability`` and ``POST /toolpath``: a candidate at an action pose on a state."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from fastapi import APIRouter

from geometry_service.api.deps import CacheDep, SettingsDep
from geometry_service.api.routes._convert import SolidCache, guarded, mesh_json, state_solid
from geometry_service.config import Settings
from geometry_service.lib.candidate import Candidate
from geometry_service.lib.printability import Printability, evaluate
from geometry_service.lib.tolerances import PrintParams
from geometry_service.lib.toolpath import plan
from geometry_service.models import CandidateRequest, PrintabilityResponse, ToolpathRequest, ToolpathResponse
from services.app import OrjsonResponse
from services.openapi import error_responses

router = APIRouter(tags=["printing"], responses=error_responses(400, 413, 422))


def _evaluate(body: CandidateRequest, settings: Settings, cache: SolidCache, params: PrintParams) -> Printability:
    solid = state_solid(body.state, settings, cache)
    candidate = Candidate.at(body.pose.position, body.pose.quaternion, body.rotation,
                             body.size or settings.segment_size)
    return evaluate(solid, candidate, params)


def _summary(result: Printability, include_segment: bool) -> dict[str, Any]:
    segment = result.segment_world() if include_segment else None
    return {
        "printable": result.printable, "ratio": result.ratio, "reason": result.reason, "tilt": result.tilt,
        "intersection_volume": result.intersection_volume, "support_area": result.support_area,
        "contact_area": result.contact_area, "blocking_area": result.blocking_area,
        "segment_volume": result.segment_volume, "segment": mesh_json(segment) if segment is not None else None,
    }


@router.post("/printability", response_model=PrintabilityResponse, summary="Is the candidate printable?")
def printability(body: CandidateRequest, settings: SettingsDep, cache: CacheDep) -> OrjsonResponse:
    with guarded():
        result = _evaluate(body, settings, cache, settings.print_params())
        return OrjsonResponse(_summary(result, body.include_segment))


@router.post("/toolpath", response_model=ToolpathResponse, summary="Printability and the sliced tool path")
def toolpath(body: ToolpathRequest, settings: SettingsDep, cache: CacheDep) -> OrjsonResponse:
    params = settings.print_params()
    overrides = {k: getattr(body, k) for k in ("layer_height", "bead_width", "feed_rate", "travel_rate")
                 if getattr(body, k) is not None}
    params = replace(params, **overrides)
    with guarded():
        result = _evaluate(body, settings, cache, params)
        out = _summary(result, body.include_segment)
        empty = {"waypoints": [], "extrude": [], "layer": [], "quaternion": result.candidate.quaternion.tolist(),
                 "layer_count": 0, "layer_height": params.layer_height, "path_length": 0.0, "extrude_length": 0.0,
                 "travel_length": 0.0, "volume": 0.0, "print_time": 0.0, "feed_rate": params.feed_rate}
        if not result.printable:
            return OrjsonResponse({**out, **empty})
        path = plan(result, params)
        out.update(empty, waypoints=path.positions, extrude=path.extrude, layer=path.layer,
                   layer_count=path.layer_count, path_length=path.path_length, extrude_length=path.extrude_length,
                   travel_length=path.travel_length, volume=path.volume, print_time=path.print_time)
        return OrjsonResponse(out)
