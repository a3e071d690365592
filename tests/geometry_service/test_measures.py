"""Height, covered (overhanging) area, footprint, closest point, tilt."""

from __future__ import annotations

import math

import numpy as np
import pytest

from geometry_service.lib.booleans import PrintState
from geometry_service.lib.measures import closest_point, measure_state, tilt
from geometry_service.lib.scenarios import tilted_down
from tests.geometry_service.conftest import BLOCK, block_state


def test_block_measures(block: PrintState) -> None:
    m = measure_state(block.solid)
    assert m.height == pytest.approx(BLOCK)
    assert m.footprint_area == pytest.approx(BLOCK * BLOCK, rel=1e-5)
    assert m.covered_area == pytest.approx(0.0, abs=1e-6)  # standing on the ground covers nothing
    assert m.volume == pytest.approx(BLOCK**3)


def test_overhang_counts_as_covered_area() -> None:
    base = block_state()
    beam = block_state((0.3, BLOCK, 0.03), centre=(0.1, 0.0, BLOCK + 0.015 - 0.001))  # a cantilever on the block
    state = PrintState(base.solid + beam.solid)
    m = measure_state(state.solid)
    assert m.height == pytest.approx(BLOCK + 0.03 - 0.001)
    assert m.footprint_area == pytest.approx(BLOCK * BLOCK, rel=1e-5)
    assert m.covered_area == pytest.approx(0.3 * BLOCK - BLOCK * BLOCK, rel=1e-4)


def test_closest_point_and_distance(block: PrintState) -> None:
    cp, d, inside = closest_point(block.solid, [0.0, 0.0, 0.5])
    assert np.allclose(cp, [0.0, 0.0, BLOCK]) and d == pytest.approx(0.5 - BLOCK) and not inside
    cp, d, inside = closest_point(block.solid, [0.2, 0.2, BLOCK / 2])
    assert np.allclose(cp, [BLOCK / 2, BLOCK / 2, BLOCK / 2]) and d == pytest.approx(math.hypot(0.155, 0.155))
    _, d, inside = closest_point(block.solid, [0.0, 0.0, 0.04])
    assert inside and d == pytest.approx(0.04)


def test_tilt_of_pose() -> None:
    for deg in (0, 20, 45, 80):
        assert tilt(tilted_down(math.radians(deg), 0.7)) == pytest.approx(math.radians(deg), abs=1e-9)
    assert tilt([0.0, 0.0, 0.0, 1.0]) == pytest.approx(math.pi)  # identity: the nozzle points straight up
