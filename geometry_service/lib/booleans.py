"""Booleans (manifold3d: about 0.2 ms per union here) and the state a printing episode grows.

The worker keeps one :class:`PrintState` per episode and calls, per action,
``evaluate(state.solid, candidate)`` -> ``toolpath.plan(result)`` -> ``state = state.add(result)`` ->
``state.sdf(grid)``: no JSON on the way, the solid stays a manifold3d object (and keeps the collider manifold3d
builds on its first boolean, so every further candidate on the same state costs about 1 ms less). The state also
keeps its parts as oriented boxes (the initial blocks, and each printed segment's candidate box, which bounds the
segment); the SDF itself uses the exact mesh path, because the analytic union of boxes is centimetres off inside
overlaps and printed segments are not boxes (bench/geometry_sdf.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import manifold3d as m3d
import numpy as np

from geometry_service.lib.mesh import box, from_manifold, to_manifold
from geometry_service.lib.printability import Printability
from geometry_service.lib.sdf import Grid, mesh_sdf_grid
from geometry_service.lib.tolerances import MeshLimits


def union(a: m3d.Manifold, b: m3d.Manifold) -> m3d.Manifold:
    """Watertight union of two solids."""
    return a + b


def intersection(a: m3d.Manifold, b: m3d.Manifold) -> m3d.Manifold:
    return a ^ b


def difference(a: m3d.Manifold, b: m3d.Manifold) -> m3d.Manifold:
    return a - b


@dataclass(frozen=True)
class OrientedBox:
    """A cuboid ``size : (3,)`` centred at the origin of ``frame : (4, 4)`` (frame maps box to world)."""

    size: np.ndarray
    frame: np.ndarray


@dataclass
class PrintState:
    """The structure being printed: a world-frame solid plus the boxes it was made of (when known).

    ``exact_boxes`` is True while the solid is exactly the union of ``boxes`` (a state of blocks only); a
    printed segment has missing corners, so after :meth:`add` the boxes only bound the solid."""

    solid: m3d.Manifold
    boxes: list[OrientedBox] = field(default_factory=list)
    exact_boxes: bool = False

    @classmethod
    def from_mesh(cls, vertices: np.ndarray, faces: np.ndarray, limits: MeshLimits | None = None) -> PrintState:
        """A state from arbitrary triangles (checked: see :func:`mesh.check_mesh`)."""
        return cls(to_manifold(vertices, faces, limits, what="state mesh"))

    @classmethod
    def from_boxes(cls, sizes: np.ndarray, frames: np.ndarray) -> PrintState:
        """A state of blocks: sizes : (k, 3); frames : (k, 4, 4)."""
        boxes = [OrientedBox(np.asarray(s, dtype=np.float64), np.asarray(t, dtype=np.float64))
                 for s, t in zip(sizes, frames, strict=True)]
        solid = m3d.Manifold.batch_boolean([box(b.size, b.frame) for b in boxes], m3d.OpType.Add)
        return cls(solid, boxes, exact_boxes=True)

    def add(self, result: Printability) -> PrintState:
        """The state with the printed segment of a printable ``result`` united (a new state)."""
        addition = result.addition_world()
        if not result.printable or addition is None:
            return self
        boxes = [*self.boxes, OrientedBox(result.candidate.size, result.candidate.layer_frame)]
        return PrintState(union(self.solid, addition), boxes, exact_boxes=False)

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """``vertices : (n, 3)`` and ``faces : (m, 3)`` of the solid."""
        return from_manifold(self.solid)

    @property
    def volume(self) -> float:
        return float(self.solid.volume())

    def sdf(self, grid: Grid) -> np.ndarray:
        """Signed distance on ``grid`` (shape), negative inside: the general mesh path (see :mod:`sdf`)."""
        return mesh_sdf_grid(*self.mesh(), grid)
