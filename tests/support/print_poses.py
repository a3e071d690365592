"""Actions of the ``printing`` scene that put the nozzle where a test wants it (closed-form IK, both action modes).

``print_action(cfg, x, y, z)`` (:func:`simulation.sim.printing_cell.action_at`) is the 7-value action whose TCP
(the nozzle tip) points straight down at ``(x, y, z)`` (metres, robot base frame, table top at z = 0), the
candidate unturned; the candidate (a cuboid centred at the TCP) then reaches ``segment_size[2] / 2`` below it.
``above_block(cfg, block, overlap)`` puts the candidate's bottom ``overlap`` into the top of an initial block as the
reset reply describes it.
"""

from __future__ import annotations

from typing import Any

from simulation.sim.printing_cell import action_at
from simulation.worker.scenes.printing_spec import PrintingConfig


def print_action(cfg: PrintingConfig, x: float, y: float, z: float, rotation: float = 0.0) -> list[float]:
    """The action (both modes) with the nozzle straight down at (x, y, z) and the candidate turned ``rotation``."""
    try:
        return action_at(cfg, x, y, z, rotation)
    except ValueError as exc:
        raise AssertionError(str(exc)) from None


def above_block(cfg: PrintingConfig, block: dict[str, Any], overlap: float = 0.01, dx: float = 0.0,
                dy: float = 0.0) -> list[float]:
    """The action printing onto the top of ``block`` (a reset reply's ``blocks`` entry), shifted by (dx, dy)."""
    x, y, zc = block["position"]
    top = zc + block["size"][2] / 2
    return print_action(cfg, x + dx, y + dy, top + cfg.segment_size[2] / 2 - overlap)
