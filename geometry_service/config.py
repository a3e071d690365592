"""Settings of the geometry service (``DEEPBUILDER_GEOMETRY_*``; host and token are the kit's)."""

from __future__ import annotations

import math

from pydantic import Field

from geometry_service.lib.tolerances import DEFAULT_SEGMENT_SIZE, MeshLimits, PrintParams
from services.config import ServiceSettings

_DEFAULTS = PrintParams()


def _alias(name: str) -> str:
    # only the prefixed name: Procfile runners such as honcho set a bare ``PORT`` for every process
    return f"DEEPBUILDER_GEOMETRY_{name.upper()}"


class Settings(ServiceSettings):
    """Limits and the default print parameters; a request may override the slicing ones."""

    port: int = Field(default=8001, validation_alias=_alias("port"))
    max_vertices: int = Field(default=200_000, ge=4, validation_alias=_alias("max_vertices"))
    max_faces: int = Field(default=400_000, ge=4, validation_alias=_alias("max_faces"))
    #: checked state solids kept by content hash (0: none); see api/routes/_convert.py
    state_cache_size: int = Field(default=8, ge=0, validation_alias=_alias("state_cache_size"))
    max_body_bytes: int = Field(default=64 * 1024 * 1024, validation_alias=_alias("max_body_bytes"))
    segment_size: tuple[float, float, float] = Field(default=DEFAULT_SEGMENT_SIZE,
                                                     validation_alias=_alias("segment_size"))
    max_tilt_deg: float = Field(default=math.degrees(_DEFAULTS.max_tilt), gt=0, le=90,
                                validation_alias=_alias("max_tilt_deg"))
    layer_height: float = Field(default=_DEFAULTS.layer_height, gt=0, validation_alias=_alias("layer_height"))
    bead_width: float = Field(default=_DEFAULTS.bead_width, gt=0, validation_alias=_alias("bead_width"))
    feed_rate: float = Field(default=_DEFAULTS.feed_rate, ge=1e-4, le=1.0, validation_alias=_alias("feed_rate"))
    travel_rate: float = Field(default=_DEFAULTS.travel_rate, ge=1e-4, le=5.0, validation_alias=_alias("travel_rate"))

    def limits(self) -> MeshLimits:
        return MeshLimits(max_vertices=self.max_vertices, max_faces=self.max_faces)

    def print_params(self) -> PrintParams:
        return PrintParams(max_tilt=math.radians(self.max_tilt_deg), layer_height=self.layer_height,
                           bead_width=self.bead_width, feed_rate=self.feed_rate, travel_rate=self.travel_rate)
