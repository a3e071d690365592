"""Measures of a state for rewards and info: height, covered area, footprint, proximity, tilt.

Covered area follows the paper (footnote 16): the area the structure covers *without standing on it* --
its shadow on the ground minus its ground contact (the footprint, which the paper discards).
"""

from __future__ import annotations

from dataclasses import dataclass

import manifold3d as m3d
import numpy as np

from geometry_service.lib.candidate import tilt_of
from geometry_service.lib.mesh import from_manifold
from geometry_service.lib.sdf import closest_points_on_triangles
from geometry_service.lib.tolerances import GROUND_CONTACT


@dataclass(frozen=True)
class StateMeasures:
    """height (m, highest point's z), shadow, footprint and covered areas (m^2), volume (m^3)."""

    height: float
    highest_point: tuple[float, float, float]
    shadow_area: float
    footprint_area: float
    covered_area: float
    volume: float


def measure_state(solid: m3d.Manifold, ground_z: float = 0.0) -> StateMeasures:
    """Measures of a world-frame solid standing on the plane z = ``ground_z``."""
    v, _ = from_manifold(solid)
    top = v[int(np.argmax(v[:, 2]))]
    shadow = float(solid.project().area())
    lifted = solid.translate((0.0, 0.0, -ground_z))
    footprint = float(lifted.slice(GROUND_CONTACT).area()) if v[:, 2].min() <= ground_z + GROUND_CONTACT else 0.0
    return StateMeasures(
        height=float(top[2]), highest_point=(float(top[0]), float(top[1]), float(top[2])), shadow_area=shadow,
        footprint_area=footprint, covered_area=max(0.0, shadow - footprint), volume=float(solid.volume()),
    )


def closest_point(solid: m3d.Manifold, point: np.ndarray | list[float]) -> tuple[np.ndarray, float, bool]:
    """Closest surface point (3,), distance (m, unsigned) and whether ``point : (3,)`` is inside the solid."""
    v, f = from_manifold(solid)
    tri = v[f]
    p = np.broadcast_to(np.asarray(point, dtype=np.float64), (len(tri), 3))
    cp = closest_points_on_triangles(np.ascontiguousarray(p), tri[:, 0], tri[:, 1], tri[:, 2])
    d2 = np.sum((p - cp) ** 2, axis=1)
    i = int(np.argmin(d2))
    inside = _inside(solid, np.asarray(point, dtype=np.float64))
    return cp[i], float(np.sqrt(d2[i])), inside


def _inside(solid: m3d.Manifold, point: np.ndarray) -> bool:
    lo, hi = np.asarray(solid.bounding_box()).reshape(2, 3)
    if np.any(point < lo) or np.any(point > hi):
        return False
    probe = (float(point[0]) + 1.2345678e-7, float(point[1]) + 2.3456789e-7, float(hi[2]) + 1.0)
    hits = solid.ray_cast((probe[0], probe[1], float(point[2])), probe)
    return len(hits) % 2 == 1


def tilt(quaternion: np.ndarray | list[float]) -> float:
    """Nozzle tilt (rad) from vertical of a TCP quaternion x, y, z, w."""
    return tilt_of(quaternion)
