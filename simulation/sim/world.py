"""A pybullet world with a table and box-shaped blocks, and rest detection.

Everything takes the physics client id explicitly (``client``), so several worlds can
live in one process. Arrays: ``positions : (n, 3) float``, ``quaternions : (n, 4) float``
(x, y, z, w), ``poses : (n, 7) float`` = position then quaternion.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pybullet as p

#: pybullet's default step; contact between stacked blocks is tuned for it -- keep it.
TIME_STEP = 1.0 / 240.0
GRAVITY = -9.81


@dataclass(frozen=True)
class TableSpec:
    """A static box whose top face lies at ``top_z``, centred at ``center_xy``."""

    size_xy: tuple[float, float] = (1.6, 1.6)
    center_xy: tuple[float, float] = (0.0, 0.0)
    top_z: float = 0.0
    thickness: float = 0.05
    lateral_friction: float = 0.6
    restitution: float = 0.1


@dataclass(frozen=True)
class BlockSpec:
    """A box block. ``size`` is the full extent (x, y, z) in metres (default 12 x 12 x 8 cm)."""

    size: tuple[float, float, float] = (0.12, 0.12, 0.08)
    mass: float = 0.25
    lateral_friction: float = 0.6
    restitution: float = 0.1
    rolling_friction: float = 0.0
    spinning_friction: float = 0.001
    color: tuple[float, float, float, float] = (0.85, 0.6, 0.35, 1.0)


@dataclass(frozen=True)
class RestResult:
    """Outcome of :func:`step_until_rest`: ``rested`` is False when the step cap was hit."""

    rested: bool
    steps: int

    @property
    def sim_time_s(self) -> float:
        return self.steps * TIME_STEP


def connect(*, gui: bool = False) -> int:
    """Start a physics client (DIRECT unless ``gui``) with gravity and the default step; return its id."""
    client = p.connect(p.GUI if gui else p.DIRECT)
    p.setGravity(0.0, 0.0, GRAVITY, physicsClientId=client)
    p.setTimeStep(TIME_STEP, physicsClientId=client)
    return client


def disconnect(client: int) -> None:
    """Close a client; safe to call twice."""
    with contextlib.suppress(p.error):
        p.disconnect(physicsClientId=client)


def create_table(client: int, spec: TableSpec = TableSpec()) -> int:
    """Add the static table; return its body id."""
    half = (spec.size_xy[0] / 2, spec.size_xy[1] / 2, spec.thickness / 2)
    col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client)
    vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=(0.55, 0.55, 0.6, 1.0), physicsClientId=client)
    body = p.createMultiBody(
        baseMass=0.0, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis,
        basePosition=(spec.center_xy[0], spec.center_xy[1], spec.top_z - spec.thickness / 2),
        physicsClientId=client,
    )
    p.changeDynamics(body, -1, lateralFriction=spec.lateral_friction, restitution=spec.restitution,
                     physicsClientId=client)
    return body


def create_floor(client: int, z: float, *, lateral_friction: float = 0.6, restitution: float = 0.1) -> int:
    """Add a static infinite plane at height ``z`` (blocks that fall off the table land on it)."""
    col = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=client)
    body = p.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=col, basePosition=(0.0, 0.0, z),
                             physicsClientId=client)
    p.changeDynamics(body, -1, lateralFriction=lateral_friction, restitution=restitution, physicsClientId=client)
    return body


def penetrations(client: int, body: int, others: Sequence[int], *, tolerance: float = 1e-3) -> list[int]:
    """Return the bodies among ``others`` that ``body`` penetrates deeper than ``tolerance`` metres."""
    hit = []
    for other in others:
        if other == body:
            continue
        points = p.getClosestPoints(body, other, distance=0.0, physicsClientId=client)
        if any(pt[8] < -tolerance for pt in points):
            hit.append(other)
    return hit


def create_block(
    client: int,
    spec: BlockSpec,
    position: Sequence[float],
    quaternion: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
) -> int:
    """Add one dynamic block with its centre at ``position : (3,)``; return its body id."""
    half = tuple(s / 2 for s in spec.size)
    col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client)
    vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=spec.color, physicsClientId=client)
    body = p.createMultiBody(
        baseMass=spec.mass, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis,
        basePosition=tuple(position), baseOrientation=tuple(quaternion), physicsClientId=client,
    )
    p.changeDynamics(
        body, -1, lateralFriction=spec.lateral_friction, restitution=spec.restitution,
        rollingFriction=spec.rolling_friction, spinningFriction=spec.spinning_friction,
        activationState=p.ACTIVATION_STATE_ENABLE_SLEEPING, physicsClientId=client,
    )
    return body


def remove_bodies(client: int, bodies: Sequence[int]) -> None:
    """Remove the given bodies from the world."""
    for body in bodies:
        p.removeBody(body, physicsClientId=client)


def body_poses(client: int, bodies: Sequence[int]) -> np.ndarray:
    """Return ``poses : (n, 7) float64``: position (3) then quaternion (x, y, z, w) per body."""
    out = np.empty((len(bodies), 7), dtype=np.float64)
    for i, body in enumerate(bodies):
        pos, quat = p.getBasePositionAndOrientation(body, physicsClientId=client)
        out[i, :3] = pos
        out[i, 3:] = quat
    return out


def body_speeds(client: int, bodies: Sequence[int]) -> np.ndarray:
    """Return ``speeds : (n, 2) float64``: linear (m/s) and angular (rad/s) speed per body."""
    out = np.empty((len(bodies), 2), dtype=np.float64)
    for i, body in enumerate(bodies):
        lin, ang = p.getBaseVelocity(body, physicsClientId=client)
        out[i, 0] = math.sqrt(lin[0] * lin[0] + lin[1] * lin[1] + lin[2] * lin[2])
        out[i, 1] = math.sqrt(ang[0] * ang[0] + ang[1] * ang[1] + ang[2] * ang[2])
    return out


def step_until_rest(
    client: int,
    bodies: Sequence[int],
    *,
    max_steps: int = 1200,
    min_steps: int = 24,
    check_every: int = 8,
    linear_tol: float = 0.005,
    angular_tol: float = 0.05,
    quiet_checks: int = 4,
) -> RestResult:
    """Step the world until every body in ``bodies`` rests, or ``max_steps`` steps have run.

    A body rests when its linear speed is below ``linear_tol`` (m/s) and its angular speed
    below ``angular_tol`` (rad/s); the world rests after ``quiet_checks`` consecutive checks
    (one every ``check_every`` steps) in which all bodies rest. Never fewer than ``min_steps``.
    """
    steps = 0
    quiet = 0
    while steps < max_steps:
        n = min(check_every, max_steps - steps)
        for _ in range(n):
            p.stepSimulation(physicsClientId=client)
        steps += n
        if not bodies:
            if steps >= min_steps:
                return RestResult(True, steps)
            continue
        speeds = body_speeds(client, bodies)
        if bool(np.all(speeds[:, 0] < linear_tol)) and bool(np.all(speeds[:, 1] < angular_tol)):
            quiet += 1
            if quiet >= quiet_checks and steps >= min_steps:
                return RestResult(True, steps)
        else:
            quiet = 0
    return RestResult(False, steps)


def fault_reason(
    poses: np.ndarray,
    bounds_min: Sequence[float],
    bounds_max: Sequence[float],
) -> str | None:
    """Say why a world is faulty, or ``None``: NaN/inf in ``poses : (n, 7)``, or a body whose
    position left the box ``bounds_min : (3,)`` .. ``bounds_max : (3,)`` (flew off)."""
    if poses.size == 0:
        return None
    if not np.all(np.isfinite(poses)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(poses), axis=1))[0])
        return f"non-finite pose of body #{bad}: {poses[bad].tolist()}"
    lo = np.asarray(bounds_min, dtype=np.float64)
    hi = np.asarray(bounds_max, dtype=np.float64)
    outside = np.any((poses[:, :3] < lo) | (poses[:, :3] > hi), axis=1)
    if np.any(outside):
        bad = int(np.flatnonzero(outside)[0])
        return (f"body #{bad} left the world: expected a position within {lo.tolist()}..{hi.tolist()}, "
                f"got {poses[bad, :3].round(3).tolist()}")
    return None
