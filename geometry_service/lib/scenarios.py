"""Reproducible states and candidates for tests, benchmarks and the worker's random starts.

``random_blocks`` lays cuboid blocks on the ground; ``random_supported_candidate`` draws an action above a
random part of a state (the kind of action an agent that learned to print near the structure makes);
``grow_state`` prints random supported candidates until the state has the requested number of segments.
"""

from __future__ import annotations

import math

import numpy as np

from geometry_service.lib.booleans import PrintState
from geometry_service.lib.candidate import Candidate, matrix_to_quat, quat_to_matrix
from geometry_service.lib.printability import evaluate
from geometry_service.lib.tolerances import DEFAULT_SEGMENT_SIZE, PrintParams

#: TCP pointing straight down (180 deg about x)
DOWN = np.array([1.0, 0.0, 0.0, 0.0])


def tilted_down(tilt: float, azimuth: float) -> np.ndarray:
    """Quaternion of a TCP whose z axis is ``tilt`` rad from straight down, leaning towards ``azimuth``."""
    axis = np.array([-math.sin(azimuth), math.cos(azimuth), 0.0])
    c, s = math.cos(tilt / 2), math.sin(tilt / 2)
    lean = np.array([axis[0] * s, axis[1] * s, axis[2] * s, c])
    return matrix_to_quat(quat_to_matrix(lean) @ quat_to_matrix(DOWN))


def random_blocks(rng: np.random.Generator, count: int = 3, spread: float = 0.3,
                  size: tuple[float, float, float] = DEFAULT_SEGMENT_SIZE) -> PrintState:
    """``count`` blocks of ``size`` standing on z = 0 within a ``spread`` square, random yaw."""
    frames = np.repeat(np.eye(4)[None], count, axis=0)
    for t in frames:
        yaw = rng.uniform(-math.pi, math.pi)
        t[:3, :3] = quat_to_matrix([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])
        t[:3, 3] = [*rng.uniform(-spread / 2, spread / 2, 2), size[2] / 2]
    return PrintState.from_boxes(np.tile(np.asarray(size), (count, 1)), frames)


def random_supported_candidate(rng: np.random.Generator, state: PrintState, max_tilt: float = math.radians(40),
                               size: tuple[float, float, float] = DEFAULT_SEGMENT_SIZE) -> Candidate:
    """A candidate centred above a random top point of ``state``, overlapping it by 2-40 mm."""
    lo, hi = np.asarray(state.solid.bounding_box()).reshape(2, 3)
    for _ in range(100):
        xy = rng.uniform(lo[:2], hi[:2])
        hits = state.solid.ray_cast((xy[0], xy[1], hi[2] + 1.0), (xy[0], xy[1], lo[2] - 1.0))
        if hits:
            top = float(hits[0].position[2])
            break
    else:
        xy, top = 0.5 * (lo[:2] + hi[:2]), hi[2]
    q = tilted_down(rng.uniform(0.0, max_tilt), rng.uniform(-math.pi, math.pi))
    offset = rng.uniform(-0.5, 0.5, 2) * np.asarray(size[:2])
    centre = [xy[0] + offset[0], xy[1] + offset[1], top + size[2] / 2 - rng.uniform(0.002, 0.04)]
    return Candidate.at(centre, q, rng.uniform(-math.pi, math.pi), size)


def grow_state(rng: np.random.Generator, segments: int = 30, blocks: int = 3,
               params: PrintParams | None = None) -> PrintState:
    """Print random supported candidates on ``blocks`` random blocks until ``segments`` were added."""
    state = random_blocks(rng, blocks)
    added = 0
    for _ in range(segments * 50):
        if added == segments:
            break
        result = evaluate(state.solid, random_supported_candidate(rng, state), params)
        if result.printable:
            state = state.add(result)
            added += 1
    return state
