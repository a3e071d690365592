"""Request and response schemas of the geometry service (metres, radians, SI).

Meshes and poses are the kit's :class:`services.schemas.Mesh` and :class:`services.schemas.Pose`.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

from services.schemas import Mesh, Pose

PositiveVec3 = Annotated[list[Annotated[float, Field(gt=0, allow_inf_nan=False)]], Field(min_length=3, max_length=3)]
FiniteVec3 = Annotated[list[Annotated[float, Field(allow_inf_nan=False)]], Field(min_length=3, max_length=3)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class CandidateRequest(_Strict):
    """A candidate at an action pose on a state: the body of ``/printability`` and ``/toolpath``."""

    state: Mesh
    pose: Pose = Field(description="action pose: TCP position and orientation; TCP z is the nozzle direction")
    rotation: float = Field(0.0, allow_inf_nan=False, description="rad about the TCP z axis (the action's 7th value)")
    size: PositiveVec3 | None = Field(None, description="candidate x, y, z in metres (default from settings)")
    include_segment: bool = Field(True, description="return the printable segment's mesh")


class ToolpathRequest(CandidateRequest):
    layer_height: float | None = Field(None, ge=1e-4, le=0.1, allow_inf_nan=False, description="m")
    bead_width: float | None = Field(None, ge=1e-4, le=0.1, allow_inf_nan=False, description="m")
    feed_rate: float | None = Field(None, gt=0, allow_inf_nan=False, description="m/s while extruding")
    travel_rate: float | None = Field(None, gt=0, allow_inf_nan=False, description="m/s while travelling")


class PrintabilityResponse(BaseModel):
    printable: bool
    ratio: float = Field(description="normalised inverse intersection volume, 0 when not printable")
    reason: str = Field(description="ok, tilt_exceeded, no_intersection, intersection_too_small, "
                                    "lateral_attachment or blocked")
    tilt: float = Field(description="rad, nozzle from vertical")
    intersection_volume: float
    support_area: float
    contact_area: float = Field(description="non-supportive (lateral) contact area inside the candidate")
    blocking_area: float = Field(description="state surface inside the candidate facing away from the build")
    segment_volume: float
    segment: Mesh | None = None


class ToolpathResponse(PrintabilityResponse):
    waypoints: list[list[float]] = Field(description="(n, 3) world positions; the first and last are the pose")
    extrude: list[bool] = Field(description="(n,) the move into waypoint i extrudes")
    layer: list[int] = Field(description="(n,) layer index, -1 at the action pose")
    quaternion: list[float] = Field(description="nozzle orientation of every waypoint (x, y, z, w)")
    layer_count: int
    layer_height: float
    path_length: float
    extrude_length: float
    travel_length: float
    volume: float
    print_time: float = Field(description="s at the feed and travel rates")
    feed_rate: float


class UnionRequest(_Strict):
    state: Mesh
    segment: Mesh


class UnionResponse(BaseModel):
    mesh: Mesh
    volume: float


class SdfRequest(_Strict):
    state: Mesh
    bounds: Annotated[list[FiniteVec3], Field(min_length=2, max_length=2, description="[min corner, max corner]")]
    shape: Annotated[list[Annotated[int, Field(ge=2, le=256)]], Field(min_length=3, max_length=3)] = [64, 64, 64]
    encoding: Literal["base64", "list"] = Field(
        "base64", description="base64 of little-endian float32 in C order (x-major), or a flat JSON list")


class SdfResponse(BaseModel):
    shape: list[int]
    bounds: list[list[float]]
    spacing: list[float]
    encoding: str
    dtype: str = "float32"
    values: str | list[float]


class MeasureRequest(_Strict):
    state: Mesh
    point: FiniteVec3 | None = Field(None, description="for closest point and distance (e.g. the TCP)")
    pose: Pose | None = Field(None, description="for the tilt")
    ground_z: float = Field(0.0, allow_inf_nan=False)


class MeasureResponse(BaseModel):
    height: float
    highest_point: list[float]
    footprint_area: float = Field(description="ground contact area")
    covered_area: float = Field(description="area covered without standing on it: shadow minus footprint")
    shadow_area: float
    volume: float
    closest_point: list[float] | None = None
    distance: float | None = None
    inside: bool | None = None
    tilt: float | None = None


class ToolpathIn(_Strict):
    waypoints: Annotated[list[FiniteVec3], Field(min_length=1)]
    extrude: list[bool]
    layer: list[int] | None = None
    quaternion: list[float] = [1.0, 0.0, 0.0, 0.0]


class ExportRequest(_Strict):
    format: str = Field(description="stl, obj, ply, glb, 3dm or csv (csv: tool path only)")
    state: Mesh | None = None
    toolpath: ToolpathIn | None = None
