"""Does the print tool clear the built state and the table along a whole tool path?

P1 checks the robot at the action pose only, and the printability measure of the geometry library looks at the
candidate alone; neither sees the nozzle's side run into material beside the segment that rises above the layer
being printed (a wall next to the new segment, taller than its first layers), nor a tilted tool dip into the table.
The robot executing the path would (found by ``bench/execution_sim.py``: 11 of 110 scripted case B actions ran the
nozzle into the structure). This module sweeps the print tool (the nozzle's cylinder and cone tip and the print
head's box, the geometry of :func:`simulation.sim.ur10.tool_shapes`, in the TCP frame) along the path, against the
state mesh (a free body in the cell's pybullet client) and the table (in closed form); the arm above the head is
not swept (the execution backend checks the whole robot on every control state).

Cost, kept low in three steps:

1. The table: the tool does not turn along a path, so how far it reaches below its tip is one number per path
   (:meth:`ToolSweep.drop`); a way point lower than that is a hit. No query.
2. The state, filtered: in the layer frame (z = the build direction, the nozzle along +z from its tip) a move can
   only touch state triangles that reach above its tip within the nozzle's radius of it (or the head's half
   diagonal, above the nozzle). Moves with none are clear without a query: every move of a segment printed on top
   of what is there.
3. The flagged moves by conservative advancement: the tool only translates, so a placement with clearance ``d``
   certifies every placement within ``d`` plus the tolerance of it; the next one is the first outside that ball,
   and at most :data:`SWEEP_STEP` on where the clearance is smaller (a wall grazed: a corner between two
   placements is then missed by at most ``step^2 / (8 r)`` = 0.4 mm for the nozzle).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet as p

from geometry_service.lib.candidate import invert, to_frame
from geometry_service.lib.toolpath import ToolPath
from simulation.sim.arm_bodies import shape_arrays
from simulation.sim.cell import PENETRATION_TOL
from simulation.sim.ur10 import (
    NOZZLE_CONE_LENGTH,
    NOZZLE_LENGTH,
    NOZZLE_RADIUS,
    NOZZLE_TCP_OFFSET,
    NOZZLE_TIP_RADIUS,
    PRINT_HEAD_BODY,
    tool_shapes,
)

#: longest distance (m) between two tool placements along a move where the clearance is smaller
SWEEP_STEP = 0.006
#: distance (m) up to which a placement's clearance is measured: a larger one certifies longer stretches but costs more
#: per query (measured over 198 sweeps: 0.005 -> 23 ms, 0.015 -> 17, 0.03 -> 18, 0.05 -> 23 per sweep, loaded)
QUERY_DISTANCE = 0.02
#: how much farther (m) than their geometry pybullet's shapes reach (collision margins: measured 2 mm for the
#: nozzle's cylinder and cone against a mesh): the filter widens the tool by this much, so as to never clear a move
#: that a query would find in contact
ENGINE_MARGIN = 0.0025
#: where the tool body waits between sweeps: far below the table
PARK = (0.0, 0.0, -10.0)


@dataclass(frozen=True)
class SweepResult:
    """``clear`` when the tool penetrates nothing by more than the cell's tolerance. Otherwise ``waypoint`` is the
    first way point whose incoming move hits (the tool path's index), ``hit`` what (``"state"`` or ``"table"``) and
    ``depth`` the penetration (m, positive). ``placements``: tool poses queried (0 when the filter cleared all)."""

    clear: bool
    waypoint: int = -1
    hit: str = ""
    depth: float = 0.0
    placements: int = 0

    def as_dict(self) -> dict[str, object]:
        return {"clear": self.clear, "waypoint": self.waypoint, "hit": self.hit, "depth_m": self.depth,
                "placements": self.placements}


class ToolSweep:
    """The print tool as a free collision body in pybullet client ``client``; ``table`` is the table's body."""

    def __init__(self, client: int, table: int, step: float = SWEEP_STEP, tolerance: float = PENETRATION_TOL) -> None:
        self.client, self.table, self.step, self.tolerance = client, table, float(step), float(tolerance)
        a = shape_arrays([s for part in tool_shapes(tool="nozzle").values() for s in part])
        # the shapes are given in the flange frame; the body's frame is the TCP, NOZZLE_TCP_OFFSET further on z
        shape = p.createCollisionShapeArray(
            shapeTypes=a["shapeTypes"], radii=a["radii"], halfExtents=a["halfExtents"], lengths=a["lengths"],
            fileNames=a["fileNames"], meshScales=a["meshScales"],
            collisionFramePositions=[[x, y, z - NOZZLE_TCP_OFFSET] for x, y, z in a["positions"]],
            collisionFrameOrientations=a["orientations"], physicsClientId=client)
        self.body = p.createMultiBody(0.0, shape, -1, PARK, physicsClientId=client)
        # radius of the head around the nozzle axis (half its diagonal) and the tool's reach above the tip
        self._head_radius = 0.5 * math.hypot(PRINT_HEAD_BODY[0], PRINT_HEAD_BODY[1])
        self._reach = NOZZLE_LENGTH + PRINT_HEAD_BODY[2]

    def check(self, path: ToolPath, state: int | None, vertices: np.ndarray | None = None,
              faces: np.ndarray | None = None) -> SweepResult:
        """Sweep the tool along ``path`` against the state body ``state`` (None: no state) whose triangles are
        ``vertices : (n, 3)`` and ``faces : (m, 3)`` (world frame, the same mesh as the body), and the table."""
        pos = np.asarray(path.positions, dtype=np.float64)
        if len(pos) < 2:
            return SweepResult(True)
        table = self._table_hit(pos, path)
        flagged = np.zeros(len(pos) - 1, dtype=bool)
        if state is not None and vertices is not None and faces is not None and len(faces):
            to_layer = invert(path.layer_frame)
            local = to_frame(pos, to_layer)
            lo, hi = np.minimum(local[:-1], local[1:]), np.maximum(local[:-1], local[1:])  # the tip over each move
            tri = to_frame(np.asarray(vertices, dtype=np.float64), to_layer)[np.asarray(faces, dtype=np.int64)]
            flagged = self._near_state(lo, hi, tri.min(axis=1), tri.max(axis=1))
        if table is not None:
            flagged[table - 1:] = False  # a state hit counts only before the table's
        moves = np.flatnonzero(flagged)
        res = SweepResult(True)
        if len(moves) and state is not None:
            try:
                res = self._sweep(pos, moves, [float(v) for v in path.quaternion], state)
            finally:  # parked out of the cell, where the robot's own checks never meet it
                p.resetBasePositionAndOrientation(self.body, PARK, (0.0, 0.0, 0.0, 1.0), physicsClientId=self.client)
        if res.clear and table is not None:
            depth = self.drop(path) - float(pos[table, 2]) if path.layer_frame[2, 2] >= 0.0 else float("inf")
            return SweepResult(False, table, "table", depth, res.placements)
        return res

    def drop(self, path: ToolPath) -> float:
        """How far (m) the tool reaches below its tip at ``path``'s tilt: the rim of the tip's flat, of the cone's
        base, or the head's lowest corner (taken at its half diagonal: an upper bound)."""
        cos_t = float(path.layer_frame[2, 2])  # the build direction's z: from the tip up the nozzle
        sin_t = math.sqrt(max(0.0, 1.0 - cos_t**2))
        return max(NOZZLE_TIP_RADIUS * sin_t, NOZZLE_RADIUS * sin_t - NOZZLE_CONE_LENGTH * cos_t,
                   self._head_radius * sin_t - NOZZLE_LENGTH * cos_t)

    def _table_hit(self, pos: np.ndarray, path: ToolPath) -> int | None:
        """The first way point (> 0) at which the tool reaches into the table (top z = 0) deeper than the
        tolerance, or None. Moves are straight and the tool does not turn: a move's lowest reach is at an end."""
        if path.layer_frame[2, 2] < 0.0:  # the nozzle pointing up: the head is below the tip
            return 1
        deep = np.flatnonzero(self.drop(path) - pos[1:, 2] > self.tolerance)
        return int(deep[0]) + 1 if len(deep) else None

    def _near_state(self, lo: np.ndarray, hi: np.ndarray, tmin: np.ndarray, tmax: np.ndarray) -> np.ndarray:
        """Moves (tip bounds ``lo, hi : (k, 3)``, layer frame) with a triangle (bounds ``tmin, tmax : (m, 3)``)
        that rises above the tip within the nozzle's radius, or within the head's radius above the nozzle."""
        # a hit needs the engine's distance below -tolerance: geometry closer than the margin less the tolerance
        m = ENGINE_MARGIN - self.tolerance
        top = self._reach + ENGINE_MARGIN
        out = np.zeros(len(lo), dtype=bool)
        # first the triangles near the path at all: above its lowest tip, within the head's radius of its bounds
        r = self._head_radius + ENGINE_MARGIN
        near = ((tmax[:, 2] > lo[:, 2].min() - m) & (tmin[:, 2] < hi[:, 2].max() + top)
                & np.all(tmax[:, :2] > lo[:, :2].min(axis=0) - r, axis=1)
                & np.all(tmin[:, :2] < hi[:, :2].max(axis=0) + r, axis=1))
        if not near.any():
            return out
        tmin, tmax = tmin[near], tmax[near]
        cand = (tmax[None, :, 2] > lo[:, None, 2] - m) & (tmin[None, :, 2] < hi[:, None, 2] + top)
        if not cand.any():
            return out
        for radius, z_from in ((NOZZLE_RADIUS, lo[:, None, 2]), (self._head_radius, lo[:, None, 2] + NOZZLE_LENGTH)):
            radius += ENGINE_MARGIN
            xy = np.all((tmax[None, :, :2] > lo[:, None, :2] - radius) & (tmin[None, :, :2] < hi[:, None, :2] + radius),
                        axis=2)
            out |= np.any(cand & xy & (tmax[None, :, 2] > z_from - m), axis=1)
        return out

    def _sweep(self, pos: np.ndarray, moves: np.ndarray, quat: list[float], state: int) -> SweepResult:
        """Conservative advancement along the flagged moves (module doc, step 3)."""
        placements = 0
        centre, radius = pos[0], -1.0  # the last placement and the ball of placements it certifies
        for i in moves:
            a, b = pos[i], pos[i + 1]
            length = float(np.linalg.norm(b - a))
            u = (b - a) / length if length > 0 else np.zeros(3)
            s = _exit(a, u, centre, radius)
            while s <= length:
                here = a + u * s
                placements += 1
                d = self._clearance(here, quat, state)
                if d < -self.tolerance:
                    return SweepResult(False, int(i + 1), "state", -d, placements)
                centre, radius = here, d + self.tolerance
                if length - s <= radius:
                    break
                s = min(length, s + max(radius, self.step))
        return SweepResult(True, placements=placements)

    def _clearance(self, position: np.ndarray, quat: list[float], state: int) -> float:
        """The tool's signed distance (m) to the state at ``position``, capped at :data:`QUERY_DISTANCE`."""
        p.resetBasePositionAndOrientation(self.body, position.tolist(), quat, physicsClientId=self.client)
        pts = p.getClosestPoints(self.body, state, QUERY_DISTANCE, physicsClientId=self.client)
        return float(min((pt[8] for pt in pts), default=QUERY_DISTANCE))

    def close(self) -> None:
        """Remove the tool body (the client stays)."""
        p.removeBody(self.body, physicsClientId=self.client)


def _exit(a: np.ndarray, u: np.ndarray, centre: np.ndarray, radius: float) -> float:
    """Where the ray ``a + u s`` (``s >= 0``) leaves the ball (``centre``, ``radius``): 0 when ``a`` is outside."""
    w = a - centre
    c = float(w @ w) - radius * radius
    if radius <= 0.0 or c > 0.0:
        return 0.0
    b = float(w @ u)
    return -b + math.sqrt(max(0.0, b * b - c))
