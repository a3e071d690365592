"""Schemas shared across services: meshes and poses in metres, SI units.

A mesh in JSON is ``{"vertices": [[x, y, z], ...], "faces": [[i, j, k], ...]}``;
a pose is ``{"position": [x, y, z], "quaternion": [x, y, z, w]}`` (scalar last, as pybullet).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import numpy as np
from pydantic import BaseModel, Field, field_validator

Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]
Quat = Annotated[list[float], Field(min_length=4, max_length=4)]
Face = Annotated[list[int], Field(min_length=3, max_length=3)]


def _finite(values: list[float], what: str) -> list[float]:
    for v in values:
        if not math.isfinite(v):
            raise ValueError(f"expected finite numbers in {what}, got {values!r}")
    return values


class Pose(BaseModel):
    position: Vec3 = Field(description="metres, world frame")
    quaternion: Quat = Field(default=[0.0, 0.0, 0.0, 1.0], description="x, y, z, w; normalised on use")

    @field_validator("position")
    @classmethod
    def _pos_finite(cls, v: list[float]) -> list[float]:
        return _finite(v, "position")

    @field_validator("quaternion")
    @classmethod
    def _quat_ok(cls, v: list[float]) -> list[float]:
        _finite(v, "quaternion")
        big = max(abs(c) for c in v)
        if big < 1e-9:
            raise ValueError(f"expected a non-zero quaternion, got {v!r}")
        scaled = [c / big for c in v]  # no overflow for huge components (a sum of squares gave inf, then 0s)
        n = math.hypot(*scaled)
        return [c / n for c in scaled]


class Mesh(BaseModel):
    vertices: list[Vec3] = Field(description="(n, 3) float, metres")
    faces: list[Face] = Field(description="(m, 3) int, indices into vertices")

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """Return ``vertices : (n, 3) float64`` and ``faces : (m, 3) int64``."""
        v = np.asarray(self.vertices, dtype=np.float64).reshape(-1, 3)
        f = np.asarray(self.faces, dtype=np.int64).reshape(-1, 3)
        return v, f

    @classmethod
    def from_arrays(cls, vertices: np.ndarray, faces: np.ndarray) -> Mesh:
        return cls.model_construct(vertices=np.asarray(vertices).tolist(), faces=np.asarray(faces).tolist())


#: the files of a session directory that the images route zips (``GET /instances/{id}/images``) and the in-process
#: backend copies: screenshots and the printing scene's exports (GLB, Rhino .3dm, STL, OBJ, PLY)
SESSION_FILE_PATTERNS = ("*.png", "*.glb", "*.3dm", "*.stl", "*.obj", "*.ply")


def session_files(folder: Path) -> list[Path]:
    """The session files in ``folder`` (see :data:`SESSION_FILE_PATTERNS`), sorted by name; none if it is absent."""
    if not folder.is_dir():
        return []
    return sorted({f for pattern in SESSION_FILE_PATTERNS for f in folder.glob(pattern)}, key=lambda f: f.name)
