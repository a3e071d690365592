"""Actions that put the TCP where a test wants it: numerical IK within the action ranges of case A.

``action_at(x, y, z)`` is the normalised 6-joint action whose TCP points straight down at ``(x, y, z)`` (metres,
robot base frame, table top at z = 0); a held block's centre is at the TCP. Seeded restarts make it the same
action every run.
"""

from __future__ import annotations

import numpy as np

from simulation.sim.ur10 import solve_ik
from simulation.worker.scenes.block_stacking import ACTION_SPAN

DOWN = np.diag([1.0, -1.0, -1.0])  # TCP z pointing down
STARTS = ([0, -1.0, 1.5, -2.0, -1.57, 0], [0, -0.5, 1.0, -2.0, -1.57, 0], [0.5, -1.3, 1.9, -2.2, -1.57, 0])
#: the home-corner action: the TCP over the block source beside the robot (a block lands on the source)
SOURCE_ACTION = [1.0, -1.0, 0.5, -0.5, -0.5, 0.0]


def joints_at(x: float, y: float, z: float, rotation: np.ndarray = DOWN) -> np.ndarray:
    """Joints putting the TCP at (x, y, z) with ``rotation : (3, 3)``, within the action ranges."""
    rng = np.random.default_rng(0)
    starts = [*STARTS, *(rng.uniform(-1, 1, 6) * ACTION_SPAN for _ in range(30))]
    for q0 in starts:
        q, residual = solve_ik((x, y, z), rotation, q0, lower=-ACTION_SPAN, upper=ACTION_SPAN)
        if residual < 1e-5:
            return q
    raise AssertionError(f"no IK solution for {(x, y, z)}")


def action_at(x: float, y: float, z: float) -> list[float]:
    """The action (normalised joints) putting the TCP, pointing down, at (x, y, z)."""
    return (joints_at(x, y, z) / ACTION_SPAN).tolist()
