"""Free fall in closed form: move a falling body straight down to just above the first contact.

A body released at rest falls without turning: only gravity acts until something touches it. If ``d`` is its
smallest distance to every other body, a downward translation by less than ``d`` cannot make it touch
anything, so the body is moved down by ``d - margin`` and given the speed of a fall of that height,
``v' = sqrt(v^2 + 2 g h)``; repeated until it is within ``near`` of something. Contact itself is left to
the 1/240 s physics steps. Nothing is skipped while the body is still turning or moving sideways (it
touched the gripper), so the shortcut changes no outcome.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import pybullet as p

from simulation.sim.world import GRAVITY

#: stop the shortcut this close (m) to the nearest body, and keep this margin when moving
NEAR = 0.015
MARGIN = 0.008
#: the body must be this far (m) from the robot before the shortcut starts; steps allowed to get there
CLEAR_OF_ROBOT = 0.02
MAX_CLEARING_STEPS = 90
#: lateral (m/s) and angular (rad/s) speeds below which the motion counts as a pure vertical fall
STILL = 1e-3
SEARCH = 5.0


def _min_distance(client: int, body: int, others: Sequence[int], limit: float) -> float:
    best = limit
    for other in others:
        for pt in p.getClosestPoints(body, other, distance=best, physicsClientId=client):
            best = min(best, pt[8])
    return best


def fall_until_near(client: int, body: int, obstacles: Sequence[int], robot: Sequence[int] = ()) -> tuple[float, int]:
    """Let ``body`` clear the ``robot`` bodies with physics steps, then fall in closed form; return
    (metres skipped, steps). ``obstacles`` are every other body it could land on (table, floor, blocks)."""
    steps = 0
    if robot:
        while _min_distance(client, body, robot, CLEAR_OF_ROBOT) < CLEAR_OF_ROBOT:
            if steps >= MAX_CLEARING_STEPS:
                return 0.0, steps
            p.stepSimulation(physicsClientId=client)
            steps += 1
    everything = [*obstacles, *robot]
    skipped = 0.0
    for _ in range(50):
        lin, ang = p.getBaseVelocity(body, physicsClientId=client)
        if math.hypot(lin[0], lin[1]) > STILL or math.sqrt(sum(w * w for w in ang)) > STILL or lin[2] > STILL:
            break
        d = _min_distance(client, body, everything, SEARCH)
        if d <= NEAR:
            break
        h = d - MARGIN
        pos, quat = p.getBasePositionAndOrientation(body, physicsClientId=client)
        vz = -math.sqrt(lin[2] * lin[2] + 2.0 * -GRAVITY * h)
        p.resetBasePositionAndOrientation(body, (pos[0], pos[1], pos[2] - h), quat, physicsClientId=client)
        p.resetBaseVelocity(body, (0.0, 0.0, vz), (0.0, 0.0, 0.0), physicsClientId=client)
        skipped += h
    return skipped, steps
