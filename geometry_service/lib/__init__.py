"""The geometry library: no FastAPI here, the simulation worker imports it in-process.

Per action of case study B the worker calls::

    candidate = Candidate.at(position, quaternion, rotation)          # candidate.py
    result = evaluate(state.solid, candidate, params)                 # printability.py
    if result.printable:
        path = plan(result, params)                                   # toolpath.py
        state = state.add(result)                                     # booleans.py (PrintState)
    sdf = mesh_sdf_grid(*state.mesh(), Grid(bounds, (64, 64, 64)))    # sdf.py

Every tolerance lives in :mod:`tolerances`.
"""

from geometry_service.lib.booleans import OrientedBox, PrintState, union
from geometry_service.lib.candidate import Candidate, tilt_of
from geometry_service.lib.measures import StateMeasures, closest_point, measure_state
from geometry_service.lib.mesh import check_mesh, from_manifold, to_manifold
from geometry_service.lib.printability import REASONS, Printability, evaluate
from geometry_service.lib.sdf import Grid, boxes_sdf_grid, column_tops, exact_signed_distance, mesh_sdf_grid
from geometry_service.lib.tolerances import MeshLimits, PrintParams
from geometry_service.lib.toolpath import ToolPath, plan

__all__ = [
    "REASONS", "Candidate", "Grid", "MeshLimits", "OrientedBox", "PrintParams", "PrintState", "Printability",
    "StateMeasures", "ToolPath", "boxes_sdf_grid", "check_mesh", "closest_point", "column_tops", "evaluate",
    "exact_signed_distance", "from_manifold", "measure_state", "mesh_sdf_grid", "plan", "tilt_of", "to_manifold",
    "union",
]
