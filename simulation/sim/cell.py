"""The UR10 cell: robot on the table, virtual safety planes, the block source, the home pose, collision checks.

Frames: the world frame is the robot's base frame; the table top is ``z = 0``. With the paper's action
ranges (axis 1 within +-90 deg) the UR10's DH chain (``a2 < 0``) reaches into ``x < 0``: the robot looks
along -x, so its front plane is at the smallest x and its left is -y.

The cell knows nothing about what the robot holds or builds: a task gives it an optional ``payload`` box
held at the TCP (a block; a print candidate later) and sets the *dynamic* obstacles (what the agent placed)
as boxes or a mesh. A check classifies a pose like the paper's staged re-planning:
``self`` (robot or payload against the robot), else ``static`` (table, safety planes, block source), else
``dynamic`` (placed objects), else ``none``.

The cell owns its own pybullet client, separate from any physics world, so that checking poses never
disturbs a simulation.
"""

from __future__ import annotations

import contextlib
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pybullet as p

from simulation.sim.ur10 import ARM_JOINTS, TCP_OFFSET, Joints, UR10Spec, dh_fk, load, tcp_offset_of

log = logging.getLogger(__name__)

COLLISION_CLASSES = ("none", "self", "static", "dynamic")
#: penetration (m) beyond which a contact counts as a collision: touching (a block set down exactly on a
#: tower top) does not
PENETRATION_TOL = 1e-3


@dataclass(frozen=True)
class CellSpec:
    """Geometry of the cell (metres, radians). Planes are given by their coordinate; they are thick slabs
    reaching away from the workspace, so a link beyond a plane collides as well as one crossing it."""

    table_size: tuple[float, float] = (2.0, 2.0)
    table_center: tuple[float, float] = (-0.6, 0.0)
    plane_front_x: float = -1.55
    plane_back_x: float = 0.45
    plane_left_y: float = -0.95
    plane_right_y: float = 0.95
    plane_top_z: float = 1.75
    #: the block source: a static box (centre, full size); by default right under the home TCP
    source_center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    source_size: tuple[float, float, float] = (0.3, 0.3, 0.0)
    #: clearance between the held payload's bottom and the source's top at home
    source_clearance: float = 0.12
    #: whether the cell has the block source at all (case A has; the printing cell of case B has none)
    block_source: bool = True
    #: the home pose: the TCP points down, to the robot's left, over the block source
    home: tuple[float, ...] = (math.pi / 2, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0)
    #: the joint box the planner searches
    planning_lower: tuple[float, ...] = (-math.pi,) * 6
    planning_upper: tuple[float, ...] = (math.pi,) * 6
    #: pairs of robot links that touch by construction (never a self-collision)
    ignored_self_pairs: tuple[tuple[str, str], ...] = (
        ("base_link", "upper_arm"),
        ("payload", "finger_left"),
        ("payload", "finger_right"),
        ("payload", "gripper_body"),
    )
    #: finger half-opening when holding the payload (touching a 12 cm block) and when open
    grip_closed: float = 0.06
    grip_open: float = 0.07

    def source_box(self, payload: tuple[float, float, float] | None) -> tuple[np.ndarray, np.ndarray]:
        """Centre and full size of the block source; the default (zero height) stands under the home TCP."""
        if self.source_size[2] > 0:
            return np.asarray(self.source_center, float), np.asarray(self.source_size, float)
        tcp = dh_fk(self.home, tcp_offset=TCP_OFFSET)[:3, 3]
        half_payload = 0.5 * max(payload) if payload else 0.0
        top = tcp[2] - half_payload - self.source_clearance
        size = np.array([self.source_size[0], self.source_size[1], top])
        return np.array([tcp[0], tcp[1], top / 2]), size


@dataclass(frozen=True)
class CollisionResult:
    """``cls`` is one of :data:`COLLISION_CLASSES`; ``hits`` names what was hit (``"table"``, ``"dynamic:3"``,
    ``"self:upper_arm/payload"``)."""

    cls: str
    hits: tuple[str, ...] = field(default_factory=tuple)

    @property
    def free(self) -> bool:
        return self.cls == "none"


class Cell:
    """A collision world of the cell. ``payload`` is the full size of a box held at the TCP, or None; ``tool`` the
    gripper (case A) or the print head's ``nozzle`` (case B, whose TCP is the nozzle tip). The block source is sized
    for ``source_for`` (default: the payload), so that a cell without a payload can stand in the same world as one
    with it (the execution's sim robot after a release)."""

    def __init__(self, spec: CellSpec = CellSpec(), *, payload: tuple[float, float, float] | None = None,
                 tool: str = "gripper", source_for: tuple[float, float, float] | None = None) -> None:
        self.spec = spec
        self.payload = payload
        self.source_for = source_for if source_for is not None else payload
        self.tool = tool
        self.tcp_offset = tcp_offset_of(tool)
        self.client = p.connect(p.DIRECT)
        c = self.client
        self.robot = load(c, UR10Spec(payload=payload, massless=True, tool=tool), self_collision=True)
        self.links: dict[str, int] = {"base_link": -1}
        self.joints: dict[str, int] = {}
        for j in range(p.getNumJoints(self.robot, physicsClientId=c)):
            info = p.getJointInfo(self.robot, j, physicsClientId=c)
            self.joints[info[1].decode()] = j
            self.links[info[12].decode()] = j
        self.link_names = {v: k for k, v in self.links.items()}
        self.arm = [self.joints[name] for name in ARM_JOINTS]
        for a, b in spec.ignored_self_pairs:
            if a in self.links and b in self.links:
                p.setCollisionFilterPair(self.robot, self.robot, self.links[a], self.links[b], 0, physicsClientId=c)
        self.static: dict[int, str] = {}
        self._build_static()
        self._dynamic: list[int] = []
        self._dynamic_keys: list[tuple[float, float, float] | None] = []
        self._dynamic_shapes: dict[tuple[float, float, float], int] = {}
        if tool == "gripper":
            self.set_grip(spec.grip_closed if payload else spec.grip_open)
        self._q: tuple[float, ...] | None = None

    # -- building -----------------------------------------------------------------------------------------
    def _static_box(self, name: str, center: Sequence[float] | np.ndarray, size: Sequence[float] | np.ndarray) -> int:
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=[s / 2 for s in size], physicsClientId=self.client)
        body = p.createMultiBody(0.0, col, -1, list(center), physicsClientId=self.client)
        self.static[body] = name
        return body

    def _build_static(self) -> None:
        s, slab = self.spec, 1.0
        tx, ty = s.table_center
        sx, sy = s.table_size
        self.table = self._static_box("table", (tx, ty, -slab / 2), (sx, sy, slab))
        p.setCollisionFilterPair(self.robot, self.table, -1, -1, 0, physicsClientId=self.client)
        span, height = 6.0, 6.0
        self._static_box("plane_front", (s.plane_front_x - slab / 2, 0, 0), (slab, span, height))
        self._static_box("plane_back", (s.plane_back_x + slab / 2, 0, 0), (slab, span, height))
        self._static_box("plane_left", (0, s.plane_left_y - slab / 2, 0), (span, slab, height))
        self._static_box("plane_right", (0, s.plane_right_y + slab / 2, 0), (span, slab, height))
        self._static_box("plane_top", (0, 0, s.plane_top_z + slab / 2), (span, span, slab))
        if not s.block_source:
            return
        center, size = s.source_box(self.source_for)
        self.source_center, self.source_size = center, size
        self._static_box("block_source", center, size)

    def set_grip(self, half_opening: float) -> None:
        for name in ("finger_left_joint", "finger_right_joint"):
            p.resetJointState(self.robot, self.joints[name], half_opening, physicsClientId=self.client)

    # -- dynamic obstacles -----------------------------------------------------------------------------------
    def set_dynamic_boxes(self, sizes: Sequence[Sequence[float]], poses: np.ndarray) -> None:
        """Make the placed objects ``len(sizes)`` boxes: ``sizes : (n, 3)`` full extents,
        ``poses : (n, 7)`` position then quaternion (x, y, z, w). Replaces earlier dynamic obstacles
        (bodies of the same size are moved rather than rebuilt)."""
        c = self.client
        pool: dict[tuple[float, float, float] | None, list[int]] = {}
        for body, key in zip(self._dynamic, self._dynamic_keys, strict=True):
            pool.setdefault(key, []).append(body)
        bodies: list[int] = []
        keys: list[tuple[float, float, float] | None] = []
        for size, pose in zip(sizes, np.asarray(poses, dtype=float).reshape(-1, 7), strict=True):
            key = (float(size[0]), float(size[1]), float(size[2]))
            if pool.get(key):
                body = pool[key].pop(0)
                p.resetBasePositionAndOrientation(body, pose[:3].tolist(), pose[3:].tolist(), physicsClientId=c)
            else:
                if key not in self._dynamic_shapes:
                    self._dynamic_shapes[key] = p.createCollisionShape(
                        p.GEOM_BOX, halfExtents=[k / 2 for k in key], physicsClientId=c)
                body = p.createMultiBody(0.0, self._dynamic_shapes[key], -1, pose[:3].tolist(), pose[3:].tolist(),
                                         physicsClientId=c)
            bodies.append(body)
            keys.append(key)
        for left in pool.values():
            for body in left:
                p.removeBody(body, physicsClientId=c)
        self._dynamic, self._dynamic_keys = bodies, keys

    def set_dynamic_mesh(self, vertices: np.ndarray, faces: np.ndarray,
                         rgba: tuple[float, float, float, float] | None = None) -> None:
        """Make the placed objects one static triangle mesh: ``vertices : (n, 3)``, ``faces : (m, 3)``; with
        ``rgba`` it is visible to the renderer too (for screenshots of the cell's own client)."""
        self.clear_dynamic()
        if len(faces) == 0:
            return
        v = np.asarray(vertices, float).tolist()
        idx = np.asarray(faces, int).reshape(-1).tolist()
        col = p.createCollisionShape(p.GEOM_MESH, vertices=v, indices=idx, physicsClientId=self.client)
        vis = -1
        if rgba is not None:
            vis = p.createVisualShape(p.GEOM_MESH, vertices=v, indices=idx, rgbaColor=list(rgba),
                                      physicsClientId=self.client)
        self._dynamic.append(p.createMultiBody(0.0, col, vis, [0, 0, 0], physicsClientId=self.client))
        self._dynamic_keys.append(None)

    def clear_dynamic(self) -> None:
        for body in self._dynamic:
            p.removeBody(body, physicsClientId=self.client)
        self._dynamic, self._dynamic_keys = [], []

    @property
    def dynamic_count(self) -> int:
        return len(self._dynamic)

    @property
    def dynamic_bodies(self) -> tuple[int, ...]:
        """The pybullet bodies of the placed objects (one, the mesh, after :meth:`set_dynamic_mesh`)."""
        return tuple(self._dynamic)

    # -- queries --------------------------------------------------------------------------------------------
    def set_joints(self, q: Joints) -> None:
        values = q.tolist() if isinstance(q, np.ndarray) else [float(v) for v in q]  # the same floats
        p.resetJointStatesMultiDof(self.robot, self.arm, [[v] for v in values], physicsClientId=self.client)

    def _touching(self, q: Joints) -> tuple[list[tuple[Any, ...]], list[int]]:
        """The robot at ``q`` after a collision pass: its contact points deeper than ``PENETRATION_TOL`` with itself
        or a static body, and the placed bodies it meets that deep (first seen first; :meth:`_penetrates` confirms)."""
        self.set_joints(q)
        p.performCollisionDetection(physicsClientId=self.client)
        fixed: list[tuple[Any, ...]] = []
        dynamic: list[int] = []
        for pt in p.getContactPoints(bodyA=self.robot, physicsClientId=self.client):
            if pt[8] > -PENETRATION_TOL:
                continue
            other = pt[2]
            if other == self.robot or other in self.static:
                fixed.append(pt)
            elif other not in dynamic:
                dynamic.append(other)
        return fixed, dynamic

    def check(self, q: Joints) -> CollisionResult:
        """Classify joint vector ``q : (6,)`` (holding the payload, if any) -- see the module doc."""
        fixed, dynamic_bodies = self._touching(q)
        hits_self: list[str] = []
        hits_static: list[str] = []
        hits_dynamic: list[str] = []
        for pt in fixed:
            if pt[2] == self.robot:
                names = sorted((self.link_names[pt[3]], self.link_names[pt[4]]))
                hits_self.append("self:" + "/".join(names))
            else:
                hits_static.append(self.static[pt[2]])
        for other in dynamic_bodies:
            if self._penetrates(other):
                hits_dynamic.append(f"dynamic:{self._dynamic.index(other) if other in self._dynamic else other}")
        for cls, hits in (("self", hits_self), ("static", hits_static), ("dynamic", hits_dynamic)):
            if hits:
                return CollisionResult(cls, tuple(sorted(set(hits))))
        return CollisionResult("none")

    def _penetrates(self, body: int) -> bool:
        """A contact with a placed object confirmed by a fresh distance query. The contact manifolds of
        ``performCollisionDetection`` persist between checks, and against a triangle mesh they keep points from
        earlier poses or report an edge's depth along its tilted normal: measured, a nozzle 0.1 mm clear of a printed
        wall was reported 1.6 mm deep, one 0.5 mm above a block 2 mm deep."""
        pts = p.getClosestPoints(self.robot, body, 0.0, physicsClientId=self.client)
        return any(pt[8] <= -PENETRATION_TOL for pt in pts)

    def is_valid(self, q: Joints) -> bool:
        """True when ``q`` is collision-free (the planner's validity callback): :meth:`check`'s answer from the same
        queries in the same order, without naming the hits (issue 34: a tenth of a check)."""
        fixed, dynamic = self._touching(q)
        penetrating = [self._penetrates(body) for body in dynamic]  # every one confirmed, as check does
        return not fixed and not any(penetrating)

    def tcp_pose(self, q: Joints) -> np.ndarray:
        """``(4, 4)`` TCP pose in the world frame from the DH chain."""
        return dh_fk(q, tcp_offset=self.tcp_offset)

    def close(self) -> None:
        with contextlib.suppress(p.error):
            p.disconnect(physicsClientId=self.client)
