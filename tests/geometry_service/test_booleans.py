"""Union volumes by inclusion-exclusion; the state stays watertight as it grows."""

from __future__ import annotations

import numpy as np
import pytest

from geometry_service.lib.booleans import PrintState, union
from geometry_service.lib.candidate import Candidate
from geometry_service.lib.mesh import box, check_mesh, from_manifold
from geometry_service.lib.printability import evaluate
from geometry_service.lib.scenarios import grow_state
from tests.geometry_service.conftest import BLOCK


def test_union_volume_is_state_plus_segment_minus_overlap(block: PrintState) -> None:
    rng = np.random.default_rng(3)
    for _ in range(10):
        t = np.eye(4)
        t[:3, 3] = rng.uniform(-0.06, 0.06, 3) + np.array([0, 0, BLOCK / 2])
        other = box(rng.uniform(0.02, 0.1, 3), t)
        overlap = (block.solid ^ other).volume()
        u = union(block.solid, other)
        assert u.volume() == pytest.approx(block.volume + other.volume() - overlap, rel=1e-9)
        check_mesh(*from_manifold(u))  # watertight, manifold, outward


def test_adding_a_printed_segment(block: PrintState, down: np.ndarray) -> None:
    r = evaluate(block.solid, Candidate.at([BLOCK / 2, 0.0, BLOCK + BLOCK / 2 - 0.01], down))
    grown = block.add(r)
    seg = r.segment_world()
    assert seg is not None
    overlap = (block.solid ^ seg).volume()
    assert overlap == pytest.approx(0.0, abs=1e-12)  # the segment is what the state lacks
    assert grown.volume == pytest.approx(block.volume + r.segment_volume - overlap, rel=1e-9)
    assert len(grown.boxes) == 2 and not grown.exact_boxes
    check_mesh(*grown.mesh())


def test_grown_state_is_a_valid_mesh() -> None:
    state = grow_state(np.random.default_rng(7), segments=12)
    assert len(state.boxes) == 15
    check_mesh(*state.mesh())
    blocks = 3 * BLOCK**3
    assert state.volume > blocks  # printed segments add volume
