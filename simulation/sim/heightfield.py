"""The 12 x 12 height field over the play field, measured by casting rays straight down.

``heights[i, j]`` is the height (metres above the table top) of the highest surface under
the centre of cell ``(i, j)``: ``i`` counts along x, ``j`` along y, both from the field's
minimum corner. Rays that hit nothing (or only ignored bodies) give 0.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import pybullet as p

from geometry_service.lib.tolerances import RAY_HEIGHT_QUANTUM


@dataclass(frozen=True)
class PlayField:
    """A rectangle on the table split into ``cells`` (nx, ny) cells; heights are relative to ``table_z``."""

    center_xy: tuple[float, float] = (0.0, 0.0)
    size_xy: tuple[float, float] = (1.2, 1.2)
    cells: tuple[int, int] = (12, 12)
    table_z: float = 0.0
    #: rays start this high above the table (above anything that can stand on it)
    ray_height: float = 3.0

    def cell_centers(self) -> np.ndarray:
        """Return ``centers : (nx, ny, 2) float``, the x, y of each cell centre."""
        nx, ny = self.cells
        x0 = self.center_xy[0] - self.size_xy[0] / 2
        y0 = self.center_xy[1] - self.size_xy[1] / 2
        xs = x0 + (np.arange(nx) + 0.5) * (self.size_xy[0] / nx)
        ys = y0 + (np.arange(ny) + 0.5) * (self.size_xy[1] / ny)
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        return np.stack([gx, gy], axis=-1)

    def contains(self, x: float, y: float) -> bool:
        return (abs(x - self.center_xy[0]) <= self.size_xy[0] / 2
                and abs(y - self.center_xy[1]) <= self.size_xy[1] / 2)


def height_field(client: int, field: PlayField, *, ignore: Iterable[int] = (), max_passes: int = 4) -> np.ndarray:
    """Return ``heights : (nx, ny) float64`` of the highest surface under each cell centre.

    Bodies in ``ignore`` (a robot arm hanging over the field) are looked through: a ray that
    hits one of their links is cast again from just below that link's bounding box, up to
    ``max_passes`` times.
    """
    heights = heights_at(client, field.cell_centers().reshape(-1, 2), table_z=field.table_z,
                         ray_height=field.ray_height, ignore=ignore, max_passes=max_passes)
    return heights.reshape(field.cells)


def heights_at(client: int, xy: np.ndarray, *, table_z: float = 0.0, ray_height: float = 3.0,
               ignore: Iterable[int] = (), max_passes: int = 4) -> np.ndarray:
    """Return ``heights : (n,) float64``, the height above ``table_z`` of the highest surface under each point
    ``xy : (n, 2) float`` (0 where a ray hits nothing but ignored bodies; bodies in ``ignore`` are looked
    through as in :func:`height_field`), rounded to ``RAY_HEIGHT_QUANTUM`` (0.1 um) so that the result does not
    depend on whether an ignored body stood in a ray's way."""
    ignored = set(ignore)
    n = len(xy)
    top = table_z + ray_height
    bottom = table_z - 0.01
    # plain Python lists from here: per-element numpy access cost more than the ray casts (measured)
    pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2).tolist()
    start_z = [top] * n
    heights = [0.0] * n
    todo = list(range(n))
    for _ in range(max_passes):
        if not todo:
            break
        froms = [(pts[k][0], pts[k][1], start_z[k]) for k in todo]
        tos = [(pts[k][0], pts[k][1], bottom) for k in todo]
        hits = p.rayTestBatch(froms, tos, physicsClientId=client)
        again = []
        for k, hit in zip(todo, hits, strict=True):
            body, link, z = hit[0], hit[1], hit[3][2]
            if body < 0:
                continue
            if body in ignored:
                aabb_min, _ = p.getAABB(body, link, physicsClientId=client)
                start_z[k] = min(z, aabb_min[2]) - 1e-4
                again.append(k)
                continue
            h = round((z - table_z) / RAY_HEIGHT_QUANTUM) * RAY_HEIGHT_QUANTUM
            heights[k] = h if h > 0.0 else 0.0
        todo = again
    return np.array(heights, dtype=np.float64)
