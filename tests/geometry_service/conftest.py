"""Shared states and candidates of the geometry tests (metres; the TCP points down unless said)."""

from __future__ import annotations

import numpy as np
import pytest

from geometry_service.lib.booleans import PrintState
from geometry_service.lib.scenarios import DOWN

BLOCK = 0.09  # the default segment and block edge


def block_state(size: tuple[float, float, float] = (BLOCK, BLOCK, BLOCK),
                centre: tuple[float, float, float] | None = None, yaw: float = 0.0) -> PrintState:
    """One block standing on z = 0 (centred at the origin in x, y unless told)."""
    frame = np.eye(4)
    c, s = np.cos(yaw), np.sin(yaw)
    frame[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    frame[:3, 3] = centre if centre is not None else (0.0, 0.0, size[2] / 2)
    return PrintState.from_boxes(np.array([size]), np.array([frame]))


@pytest.fixture
def block() -> PrintState:
    return block_state()


@pytest.fixture
def down() -> np.ndarray:
    return DOWN.copy()
