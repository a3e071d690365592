"""The UR10 and its gripper as static pybullet bodies, one per link, moved to a pose but never simulated.

In a physics world the arm is kinematic: it holds a pose while blocks fall. A pybullet multibody with
massless links costs 40-200 us per step even with nothing near it (measured here, see
``bench/RESULTS.md``); static bodies cost next to nothing, are exactly as immovable, and collide
with blocks the same way. The shapes are those of :mod:`simulation.sim.ur10`'s URDF, placed with
:func:`simulation.sim.ur10.link_frames`.
"""

from __future__ import annotations

from collections.abc import Iterable

import pybullet as p

from simulation.sim.ur10 import Joints, Shape, arm_shapes, link_frames, quat_from_matrix, tool_shapes

_KINDS = {"box": p.GEOM_BOX, "cylinder": p.GEOM_CYLINDER, "capsule": p.GEOM_CAPSULE, "mesh": p.GEOM_MESH}
_COLORS = {"gripper_body": (0.15, 0.15, 0.17, 1.0), "finger_left": (0.2, 0.2, 0.22, 1.0),
           "finger_right": (0.2, 0.2, 0.22, 1.0), "base_link": (0.3, 0.3, 0.32, 1.0)}


def shape_arrays(shapes: Iterable[Shape]) -> dict[str, list]:
    """The keyword lists of ``createCollisionShapeArray`` / ``createVisualShapeArray`` for ``shapes`` (mesh shapes
    by file: their convex hull)."""
    out: dict[str, list] = {"shapeTypes": [], "radii": [], "halfExtents": [], "lengths": [], "positions": [],
                            "orientations": [], "fileNames": [], "meshScales": []}
    for sh in shapes:
        out["shapeTypes"].append(_KINDS[sh.kind])
        out["fileNames"].append(sh.file)
        out["meshScales"].append([1.0, 1.0, 1.0])
        if sh.kind in ("box", "mesh"):
            out["radii"].append(0.0)
            out["halfExtents"].append([v / 2 for v in sh.size])
            out["lengths"].append(0.0)
        else:
            out["radii"].append(sh.size[0])
            out["halfExtents"].append([0.0, 0.0, 0.0])
            out["lengths"].append(sh.size[1])
        out["positions"].append(list(sh.center))
        out["orientations"].append(list(p.getQuaternionFromEuler(sh.rpy)))  # URDF rpy: extrinsic x-y-z
    return out


class ArmBodies:
    """Static bodies for the base, the six arm links, the gripper body and the two fingers."""

    def __init__(self, client: int, *, lateral_friction: float = 0.6, restitution: float = 0.1) -> None:
        self.client = client
        self.bodies: dict[str, int] = {}
        for name, shapes in {**arm_shapes(), **tool_shapes(None)}.items():
            a = shape_arrays(shapes)
            col = p.createCollisionShapeArray(
                shapeTypes=a["shapeTypes"], radii=a["radii"], halfExtents=a["halfExtents"], lengths=a["lengths"],
                collisionFramePositions=a["positions"], collisionFrameOrientations=a["orientations"],
                physicsClientId=client)
            color = _COLORS.get(name, (0.7, 0.72, 0.75, 1.0))
            vis = p.createVisualShapeArray(
                shapeTypes=a["shapeTypes"], radii=a["radii"], halfExtents=a["halfExtents"], lengths=a["lengths"],
                rgbaColors=[color] * len(shapes), visualFramePositions=a["positions"],
                visualFrameOrientations=a["orientations"], physicsClientId=client)
            body = p.createMultiBody(0.0, col, vis, physicsClientId=client)
            p.changeDynamics(body, -1, lateralFriction=lateral_friction, restitution=restitution,
                             physicsClientId=client)
            self.bodies[name] = body
        self.ids = frozenset(self.bodies.values())
        #: the bodies a released payload starts next to
        self.gripper_ids = [self.bodies[n] for n in ("gripper_body", "finger_left", "finger_right", "wrist_3_link")]

    def set_pose(self, q: Joints, grip: float) -> None:
        """Place the links for joints ``q : (6,)`` with the fingers at half-opening ``grip`` (m)."""
        frames = link_frames(q, grip)
        for name, body in self.bodies.items():
            t = frames[name]
            p.resetBasePositionAndOrientation(body, t[:3, 3].tolist(), quat_from_matrix(t[:3, :3]).tolist(),
                                              physicsClientId=self.client)

    def touching(self, bodies: Iterable[int]) -> set[int]:
        """Those of ``bodies`` in contact with the arm (after a step or a collision detection)."""
        wanted = set(bodies)
        hit: set[int] = set()
        for arm in self.ids:
            hit |= {pt[2] for pt in p.getContactPoints(bodyA=arm, physicsClientId=self.client)} & wanted
        return hit
