"""``POST /export``: state and tool path as STL, OBJ, PLY, GLB, Rhino .3dm; tool paths also as CSV."""

from __future__ import annotations

import numpy as np
from fastapi import APIRouter
from fastapi.responses import Response

from geometry_service.api.deps import CacheDep, SettingsDep
from geometry_service.api.routes._convert import guarded, mesh_arrays
from geometry_service.errors import GeometryInputError
from geometry_service.lib.export import FORMATS, PathData, export
from geometry_service.models import ExportRequest
from services.openapi import error_responses

router = APIRouter(tags=["export"], responses=error_responses(400, 413, 422))


@router.post("/export", summary="Export state and tool path", response_class=Response,
             responses={200: {"content": {t: {} for t in FORMATS.values()}}})
def export_file(body: ExportRequest, settings: SettingsDep, cache: CacheDep) -> Response:
    with guarded():
        mesh = mesh_arrays(body.state, settings, cache) if body.state is not None else None
        path = None
        if body.toolpath is not None:
            tp = body.toolpath
            n = len(tp.waypoints)
            if len(tp.extrude) != n or (tp.layer is not None and len(tp.layer) != n):
                raise GeometryInputError(f"expected extrude and layer of {n} entries (one per waypoint), got "
                                         f"{len(tp.extrude)} and {len(tp.layer) if tp.layer is not None else '-'}")
            path = PathData(np.asarray(tp.waypoints, dtype=np.float64), np.asarray(tp.extrude, dtype=bool),
                            np.asarray(tp.layer if tp.layer is not None else [0] * n), np.asarray(tp.quaternion))
        data, media = export(body.format, mesh, path, settings.print_params())
        name = f"deepbuilder.{body.format.lower().lstrip('.')}"
        return Response(data, media_type=media, headers={"Content-Disposition": f'attachment; filename="{name}"'})
