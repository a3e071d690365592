"""Tool-path invariants, and no failure over a few hundred random printable candidates."""

from __future__ import annotations

import math

import numpy as np
import pytest

from geometry_service.errors import GeometryInputError, NotPrintable
from geometry_service.lib.booleans import PrintState
from geometry_service.lib.candidate import Candidate, invert, to_frame
from geometry_service.lib.mesh import from_manifold
from geometry_service.lib.printability import Printability, evaluate
from geometry_service.lib.scenarios import grow_state, random_supported_candidate
from geometry_service.lib.sdf import exact_signed_distance
from geometry_service.lib.tolerances import PrintParams
from geometry_service.lib.toolpath import ToolPath, plan
from tests.geometry_service.conftest import BLOCK

INSIDE_TOL = 1e-7


def check_invariants(result: Printability, path: ToolPath, params: PrintParams) -> None:
    """Every waypoint inside the segment and at its layer's top; layers one layer height apart; the path starts at
    the action pose and ends straight up from the last bead, above the segment (not back through it); lengths and
    time add up."""
    assert np.allclose(path.positions[0], result.candidate.position) and not path.extrude[0]
    assert path.layer[-1] == -1 and not path.extrude[-1]
    assert path.extrude.any()
    local = to_frame(path.positions, invert(path.layer_frame))
    on_layers = path.layer >= 0
    assert np.allclose(local[on_layers, 2], path.layer_heights[path.layer[on_layers]], atol=1e-9)
    seg_top = float(result.segment_layer.bounding_box()[5])
    assert np.allclose(local[-1, :2], local[-2, :2]) and local[-1, 2] == pytest.approx(seg_top + params.retract_height)
    if path.layer_count > 1:  # the tip rides a layer height above the bottom of its layer: at the layer's top
        seg_bottom = float(result.segment_layer.bounding_box()[2])
        assert path.layer_heights[0] == pytest.approx(seg_bottom + params.layer_height, abs=1e-9)
    if path.layer_count > 1:
        assert np.all(np.diff(path.layer_heights) > 0)
        assert np.allclose(np.round(np.diff(path.layer_heights) / params.layer_height), 1)  # no layer skipped
    seg = result.segment_world()
    assert seg is not None
    v, f = from_manifold(seg)
    d = exact_signed_distance(path.positions[on_layers], v, f)
    assert d.max() <= INSIDE_TOL, f"waypoint {int(np.argmax(d))} lies {d.max():.3g} m outside the segment"
    step = np.linalg.norm(np.diff(path.positions, axis=0), axis=1)
    assert path.extrude_length == pytest.approx(step[path.extrude[1:]].sum())
    assert path.path_length == pytest.approx(step.sum())
    assert path.print_time == pytest.approx(path.extrude_length / params.feed_rate
                                            + path.travel_length / params.travel_rate)
    assert path.volume == pytest.approx(result.segment_volume)


def test_half_on_block_tool_path(block: PrintState, down: np.ndarray) -> None:
    params = PrintParams()
    r = evaluate(block.solid, Candidate.at([BLOCK / 2, 0.0, BLOCK + BLOCK / 2 - 0.01], down, 0.4), params)
    path = plan(r, params)
    check_invariants(r, path, params)
    height = BLOCK - 0.01 + params.embed_depth  # the segment rises from its support to the candidate's top
    assert path.layer_count == pytest.approx(height / params.layer_height, abs=1)
    # the first layer is the support only; the top layers cover the whole candidate: the outline grows
    first = path.positions[path.layer == 0]
    last = path.positions[path.layer == path.layer_count - 1]
    assert np.ptp(first[:, 0]) < np.ptp(last[:, 0])


def test_layer_height_is_honoured(block: PrintState, down: np.ndarray) -> None:
    for lh in (0.002, 0.005):
        params = PrintParams(layer_height=lh)
        r = evaluate(block.solid, Candidate.at([0.0, 0.0, BLOCK + BLOCK / 2 - 0.02], down), params)
        path = plan(r, params)
        assert np.allclose(np.diff(path.layer_heights), lh)
        check_invariants(r, path, params)


def test_not_printable_has_no_tool_path(block: PrintState, down: np.ndarray) -> None:
    r = evaluate(block.solid, Candidate.at([0.0, 0.0, 1.0], down))
    with pytest.raises(NotPrintable, match="no_intersection"):
        plan(r)


def test_absurd_slicing_parameters_are_refused(block: PrintState, down: np.ndarray) -> None:
    params = PrintParams(layer_height=1e-6)
    r = evaluate(block.solid, Candidate.at([0.0, 0.0, BLOCK + BLOCK / 2 - 0.02], down), params)
    with pytest.raises(GeometryInputError, match="at most"):
        plan(r, params)


def test_random_printable_candidates_never_fail() -> None:
    """A few hundred random supported candidates on grown states: every printable one gets a valid tool path
    (the paper's script failed on about 5 %)."""
    rng = np.random.default_rng(20261212)
    params = PrintParams()
    printable = failures = 0
    for s in range(6):
        state = grow_state(np.random.default_rng(s), segments=6)
        for _ in range(50):
            cand = random_supported_candidate(rng, state, max_tilt=math.radians(50))
            r = evaluate(state.solid, cand, params)
            if not r.printable:
                continue
            printable += 1
            try:
                path = plan(r, params)
            except NotPrintable:
                failures += 1
                continue
            if printable % 10 == 0:  # the full invariants (slow reference distances) on every tenth
                check_invariants(r, path, params)
            else:
                assert path.extrude.any() and path.layer_count >= 1
    assert printable >= 150, f"expected most random supported candidates to print, got {printable} of 300"
    assert failures == 0, f"{failures} of {printable} printable candidates gave no tool path"
    print(f"{printable} printable of 300 random supported candidates, {failures} tool-path failures")
