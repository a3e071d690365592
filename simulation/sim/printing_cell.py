"""The printing cell of case B: the UR10 cell of case A with a print head instead of the gripper, no block source.

It maps an action to joints and a TCP pose, and classes a pose like the original's staged re-planning: the first
hit in the order ``self`` (the robot against itself), ``table``, ``walls_ceiling`` (the five safety planes),
``state`` (the printed structure, a triangle mesh), else ``none``.

Actions (7 values in [-1, 1]; values outside are clipped by the caller):

* ``joints`` (the paper, 3.2.4): ``q = centre + a[:6] * span`` (axes 1-3 +-45 deg, 4-6 +-90 deg by default),
  ``a[6]`` the candidate's rotation about TCP z (+-90 deg).
* ``pose``: ``a[0:3]`` the TCP position over the play field and ``pose_z_range``; ``a[3:5]`` the nozzle's lean,
  mapped onto the disc of radius ``max_tilt`` (tilt = max_tilt * min(1, |(a3, a4)|), towards atan2(a4, a3));
  ``a[5]`` the TCP's yaw about the vertical (it picks the wrist's turn, not the candidate's shape); ``a[6]`` the
  candidate's rotation. The joints come from the closed-form IK (:mod:`simulation.sim.ur_ik`), the solution
  nearest the centre pose; none within the joint limits -> the pose is unreachable. With ``pose_height:
  "structure"`` ``a[2]`` is instead how deep the candidate sinks (``pose_embed_range``) below where it first
  touches what lies under it -- the structure, else the table -- when lowered vertically: every height of the
  action then meets what it prints on, as case A's structure-relative drop meets what the block lands on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from geometry_service.lib.candidate import rot_z
from geometry_service.lib.mesh import tops_under
from geometry_service.lib.toolpath import ToolPath
from simulation.sim.cell import Cell, CellSpec, CollisionResult
from simulation.sim.pose_action import DOWN, PoseRange, box_corners, box_underside, held_box_extent
from simulation.sim.tool_sweep import SweepResult, ToolSweep
from simulation.sim.ur10 import quat_from_matrix
from simulation.sim.ur_ik import ik_nearest
from simulation.worker.scenes.printing_spec import PrintingConfig

PRINT_COLLISION_CLASSES = ("none", "self", "table", "walls_ceiling", "state")
#: per side, the vertical lines over the candidate's footprint on which ``pose_height="structure"`` finds where it
#: first touches what lies under it (9 x 9 lines: 1.1-1.6 cm apart for a 9 cm segment)
UNDERSIDE_SAMPLES = 9


@dataclass(frozen=True)
class ActionPose:
    """An action resolved: ``joints : (6,)`` (None when the IK found no solution), ``tcp : (4, 4)`` (the requested
    pose in pose mode, the forward kinematics in joints mode) and the candidate's ``rotation`` (rad)."""

    joints: np.ndarray | None
    tcp: np.ndarray
    rotation: float

    @property
    def position(self) -> np.ndarray:
        return self.tcp[:3, 3].copy()

    @property
    def quaternion(self) -> np.ndarray:
        return quat_from_matrix(self.tcp[:3, :3])


def pose_range(cfg: PrintingConfig) -> PoseRange:
    """The poses of ``cfg``'s pose mode."""
    (fx, fy), (sx, sy), (z0, z1) = cfg.field_center, cfg.field_size, cfg.pose_z_range
    return PoseRange((fx, fy), (sx, sy), (z0, z1), math.radians(cfg.max_tilt_deg), math.radians(cfg.yaw_span_deg))


def action_at(cfg: PrintingConfig, x: float, y: float, z: float, rotation: float = 0.0) -> list[float]:
    """The 7-value action (either mode of ``cfg``, a ``PrintingConfig``) whose nozzle points straight down with
    its tip at ``(x, y, z)`` (m, base frame) and the candidate turned by ``rotation`` (rad); for scripted prints,
    tests and benchmarks. Raises ValueError when the pose lies outside the action's range."""
    rot = rotation / math.radians(cfg.rotation_span_deg)
    if cfg.pose_height == "structure":  # the config allows it with the pose action only
        raise ValueError("expected pose_height table (a TCP height), got structure: its height value is a depth "
                         "into what lies under the candidate (action_into)")
    if cfg.action_mode == "pose":
        a = [*pose_range(cfg).action_at(x, y, z), rot]
    else:
        from simulation.sim.ur10 import NOZZLE_TCP_OFFSET

        tcp = np.eye(4)
        tcp[:3, :3] = DOWN
        tcp[:3, 3] = [x, y, z]
        centre = np.asarray(cfg.centre_pose)
        span = np.radians(np.asarray(cfg.joint_span_deg))
        q = ik_nearest(tcp, NOZZLE_TCP_OFFSET, centre, centre - span, centre + span)
        if q is None:
            raise ValueError(f"expected a pose the joint action reaches from the centre pose, got {(x, y, z)}")
        a = [*((q - centre) / span).tolist(), rot]
    if max(abs(v) for v in a) > 1.0 + 1e-9:
        raise ValueError(f"expected {(x, y, z)} within the action's range, got the action {a}")
    return [float(min(1.0, max(-1.0, v))) for v in a]


def action_into(cfg: PrintingConfig, x: float, y: float, depth: float, rotation: float = 0.0) -> list[float]:
    """The 7-value action of ``cfg``'s structure-relative pose mode (``pose_height="structure"``) whose nozzle
    points straight down over ``(x, y)`` (m, base frame) with the candidate, turned by ``rotation`` (rad), sunk
    ``depth`` (m) into what lies under it. Raises ValueError outside that mode or the action's range."""
    if cfg.pose_height != "structure":
        raise ValueError(f"expected action_mode pose with pose_height structure, got {cfg.action_mode} with "
                         f"{cfg.pose_height}")
    e0, e1 = cfg.pose_embed_range
    a = pose_range(cfg).action_at(x, y, 0.0)
    a[2] = 2 * (depth - e0) / (e1 - e0) - 1
    a.append(rotation / math.radians(cfg.rotation_span_deg))
    if max(abs(v) for v in a) > 1.0 + 1e-9:
        raise ValueError(f"expected {(x, y)} and depth {depth} within the action's range, got the action {a}")
    return [float(min(1.0, max(-1.0, v))) for v in a]


class PrintCell:
    """The collision world of the printing cell and the action mapping (``cfg`` is a ``PrintingConfig``)."""

    def __init__(self, cfg: PrintingConfig) -> None:
        self.cfg = cfg
        self.spec = CellSpec(block_source=False)
        self.cell = Cell(self.spec, tool="nozzle")
        self.centre = np.asarray(cfg.centre_pose, dtype=np.float64)
        self.span = np.radians(np.asarray(cfg.joint_span_deg, dtype=np.float64))
        self.rotation_span = math.radians(cfg.rotation_span_deg)
        self.mode: str = cfg.action_mode
        self.poses = pose_range(cfg)
        self._sweep: ToolSweep | None = None
        self._state: tuple[np.ndarray, np.ndarray] | None = None

    # -- actions ------------------------------------------------------------------------------------------
    def resolve(self, a: np.ndarray) -> ActionPose:
        """The joints, TCP pose and candidate rotation of a clipped action ``a : (7,)``."""
        rotation = float(a[6]) * self.rotation_span
        if self.mode == "joints":
            q = self.centre + a[:6] * self.span
            # the same configuration within the planner's box (+-pi): a joint turned by 2 pi is the same pose
            q = np.arctan2(np.sin(q), np.cos(q))
            return ActionPose(q, self.cell.tcp_pose(q), rotation)
        tcp = self.poses.tcp(a)
        if self.cfg.pose_height == "structure":
            tcp[2, 3] = self._over_structure(tcp, rotation, float(a[2]))
        q = ik_nearest(tcp, self.cell.tcp_offset, self.centre, self.spec.planning_lower, self.spec.planning_upper)
        return ActionPose(q, tcp, rotation)

    def _over_structure(self, tcp: np.ndarray, rotation: float, a_height: float) -> float:
        """The TCP's z (m) that sinks the candidate the action's depth (``a_height`` in [-1, 1] over
        ``pose_embed_range``) below where it first touches what lies under it when lowered vertically, for ``tcp :
        (4, 4)`` (its x, y and lean) and the candidate's ``rotation`` (rad). What lies under it is the state mesh
        as last set, else the table (z = 0), read straight from the mesh (:func:`tops_under`)."""
        turn = tcp[:3, :3] @ rot_z(rotation)
        grid, _ = held_box_extent(turn, self.cfg.segment_size, samples=UNDERSIDE_SAMPLES)
        offsets = np.vstack([grid, box_corners(turn, self.cfg.segment_size)[:, :2]])  # on a plane a corner touches
        below = box_underside(turn, self.cfg.segment_size, offsets)
        hit = ~np.isnan(below)
        # straight down onto the state mesh itself (exact): rays in the physics world saw the arm where it last
        # stood and looked through it from below a link's box, which could start them inside a block (a print on a
        # block went to the table, or not, as the arm's last pose had it)
        if self._state is not None:
            under = tops_under(*self._state, offsets[hit] + tcp[:2, 3])
        else:
            under = np.zeros(int(hit.sum()))
        e0, e1 = self.cfg.pose_embed_range
        depth = e0 + 0.5 * (e1 - e0) * (a_height + 1.0)
        return float(np.max(under - below[hit])) - depth

    # -- checks -------------------------------------------------------------------------------------------
    def check(self, q: np.ndarray) -> CollisionResult:
        """The pose's class in :data:`PRINT_COLLISION_CLASSES` (first hit in that order) and what was hit."""
        res = self.cell.check(q)
        if res.cls == "static":
            table = tuple(h for h in res.hits if h == "table")
            if table:
                return CollisionResult("table", table)
            return CollisionResult("walls_ceiling", res.hits)
        if res.cls == "dynamic":
            return CollisionResult("state", res.hits)
        return res

    def set_state_mesh(self, vertices: np.ndarray, faces: np.ndarray) -> None:
        """The structure as the obstacle of P1 and P2 (``vertices : (n, 3)``, ``faces : (m, 3)``), visible."""
        self.cell.set_dynamic_mesh(vertices, faces, rgba=(0.93, 0.55, 0.25, 1.0))
        self._state = (np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64))

    def sweep(self, path: ToolPath) -> SweepResult:
        """The print tool swept along ``path`` against the state (as last set) and the table."""
        if self._sweep is None:
            self._sweep = ToolSweep(self.cell.client, self.cell.table)
        bodies = self.cell.dynamic_bodies
        if not bodies or self._state is None:
            return self._sweep.check(path, None)
        return self._sweep.check(path, bodies[0], *self._state)

    def close(self) -> None:
        self.cell.close()
