"""Printability invariants: each refusal has its own reason; a half-supported segment loses its corner."""

from __future__ import annotations

import math

import numpy as np
import pytest

from geometry_service.lib.booleans import PrintState
from geometry_service.lib.candidate import Candidate, tilt_of
from geometry_service.lib.measures import _inside
from geometry_service.lib.printability import evaluate
from geometry_service.lib.scenarios import tilted_down
from tests.geometry_service.conftest import BLOCK, block_state

HALF = BLOCK / 2
OVERLAP = 0.01


def half_on_block(q: np.ndarray, rotation: float = 0.0) -> Candidate:
    """Centred over the block's +x edge, sinking 10 mm into its top."""
    return Candidate.at([HALF, 0.0, BLOCK + HALF - OVERLAP], q, rotation)


def test_down_pose_has_no_tilt_and_layer_frame_is_upright(down: np.ndarray) -> None:
    c = half_on_block(down)
    assert tilt_of(down) == pytest.approx(0.0, abs=1e-9)
    assert np.allclose(c.layer_frame[:3, 2], [0, 0, 1])  # build direction is up when the nozzle points down


def test_floating_candidate_not_printable(block: PrintState, down: np.ndarray) -> None:
    r = evaluate(block.solid, Candidate.at([0.0, 0.0, 0.5], down))
    assert (r.printable, r.reason, r.ratio) == (False, "no_intersection", 0.0)


def test_grazing_candidate_intersection_too_small(block: PrintState, down: np.ndarray) -> None:
    r = evaluate(block.solid, Candidate.at([0.0, 0.0, BLOCK + HALF - 1e-4], down))
    assert not r.printable and r.reason == "intersection_too_small"
    assert r.intersection_volume > 0


def test_lateral_candidate_not_printable(down: np.ndarray) -> None:
    tall = block_state((BLOCK, BLOCK, 0.3))
    r = evaluate(tall.solid, Candidate.at([BLOCK - OVERLAP, 0.0, 0.15], down))
    assert not r.printable and r.reason == "lateral_attachment"
    assert r.contact_area == pytest.approx(BLOCK * BLOCK, rel=1e-6)  # the block's side face inside the candidate
    assert r.support_area == pytest.approx(0.0, abs=1e-12)


def test_tilted_60_deg_not_printable(block: PrintState) -> None:
    q = tilted_down(math.radians(60), 0.3)
    r = evaluate(block.solid, half_on_block(q))
    assert not r.printable and r.reason == "tilt_exceeded"
    assert r.tilt == pytest.approx(math.radians(60), abs=1e-9)


def test_tilted_30_deg_still_printable(block: PrintState) -> None:
    r = evaluate(block.solid, Candidate.at([0.0, 0.0, BLOCK + HALF - 0.02], tilted_down(math.radians(30), 1.0)))
    assert r.printable, r.reason


def test_state_overhanging_inside_candidate_blocks(down: np.ndarray) -> None:
    lower = block_state()
    slab = block_state((0.3, 0.3, 0.03), centre=(0.0, 0.0, 0.165))
    state = PrintState(lower.solid + slab.solid)
    r = evaluate(state.solid, Candidate.at([0.0, 0.0, BLOCK + HALF - OVERLAP], down))
    assert not r.printable and r.reason == "blocked"
    assert r.blocking_area > 0


def test_half_on_block_printable_with_missing_corner(block: PrintState, down: np.ndarray) -> None:
    r = evaluate(block.solid, half_on_block(down))
    assert r.printable and r.reason == "ok"
    assert r.support_area == pytest.approx(HALF * BLOCK, rel=1e-6)  # the block's top inside the candidate
    assert r.contact_area == pytest.approx(OVERLAP * BLOCK, rel=1e-6)  # the block's side face inside it
    assert r.intersection_volume == pytest.approx(HALF * BLOCK * OVERLAP, rel=1e-6)
    assert 0 < r.ratio < 1 and r.ratio == pytest.approx(1 - r.intersection_volume / BLOCK**3)
    seg = r.segment_world()
    assert seg is not None
    above = BLOCK + 0.002
    top = BLOCK + BLOCK - OVERLAP - 0.002
    assert _inside(seg, np.array([0.0, 0.0, above]))  # on the support
    assert not _inside(seg, np.array([BLOCK - 0.002, 0.0, above]))  # the missing corner: unsupported bottom
    assert _inside(seg, np.array([BLOCK - 0.002, 0.0, top]))  # grown out to the full candidate at the top
    assert not _inside(seg, np.array([0.0, 0.0, BLOCK - 0.002]))  # nothing printed inside the state
    full_above = BLOCK * BLOCK * (BLOCK - OVERLAP)
    assert 0.5 * full_above < r.segment_volume < full_above


def test_ratio_falls_as_intersection_grows(block: PrintState, down: np.ndarray) -> None:
    ratios = []
    for sink in (0.005, 0.02, 0.04):
        r = evaluate(block.solid, Candidate.at([0.0, 0.0, BLOCK + HALF - sink], down))
        assert r.printable
        ratios.append(r.ratio)
    assert ratios[0] > ratios[1] > ratios[2]


def test_rotation_turns_the_candidate_about_the_nozzle(block: PrintState, down: np.ndarray) -> None:
    # a candidate 5 mm beside the block's +x face touches it only when turned by 45 deg (its corner reaches)
    c0 = Candidate.at([BLOCK + 0.005, 0.0, BLOCK + HALF - OVERLAP], down, 0.0)
    c45 = Candidate.at([BLOCK + 0.005, 0.0, BLOCK + HALF - OVERLAP], down, math.pi / 4)
    assert evaluate(block.solid, c0).reason == "no_intersection"
    assert evaluate(block.solid, c45).intersection_volume > 0
