"""``POST /sdf``: a signed distance grid of the state (negative inside), default 64^3."""

from __future__ import annotations

import base64

import numpy as np
from fastapi import APIRouter

from geometry_service.api.deps import CacheDep, SettingsDep
from geometry_service.api.routes._convert import guarded, mesh_arrays
from geometry_service.lib.sdf import Grid, mesh_sdf_grid
from geometry_service.models import SdfRequest, SdfResponse
from services.app import OrjsonResponse
from services.openapi import error_responses

router = APIRouter(tags=["sdf"], responses=error_responses(400, 413, 422))


@router.post("/sdf", response_model=SdfResponse, summary="Signed distance grid over a box")
def sdf(body: SdfRequest, settings: SettingsDep, cache: CacheDep) -> OrjsonResponse:
    with guarded():
        grid = Grid(body.bounds, body.shape)
        v, f = mesh_arrays(body.state, settings, cache)
        values = mesh_sdf_grid(v, f, grid).astype("<f4")
        encoded: str | np.ndarray = (base64.b64encode(values.tobytes()).decode() if body.encoding == "base64"
                                     else values.ravel())
        return OrjsonResponse({"shape": list(grid.shape), "bounds": grid.bounds, "spacing": grid.spacing,
                               "encoding": body.encoding, "dtype": "float32", "values": encoded})
