"""The print tool swept along real tool paths in a real pybullet cell: what it must hit and what it must not."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import replace

import numpy as np
import pybullet as p
import pytest

from geometry_service.lib.candidate import Candidate
from geometry_service.lib.mesh import box, from_manifold
from geometry_service.lib.printability import evaluate
from geometry_service.lib.scenarios import DOWN
from geometry_service.lib.toolpath import ToolPath, plan
from simulation.sim.cell import Cell, CellSpec
from simulation.sim.tool_sweep import PARK, ToolSweep
from simulation.sim.ur10 import NOZZLE_RADIUS

BLOCK = 0.09
X0, Y0 = -0.75, 0.0  # over the play field
SEG = (0.03, 0.03, 0.03)


def _block(x: float, y: float, height: float = BLOCK) -> object:
    t = np.eye(4)
    t[:3, 3] = (x, y, height / 2)
    return box((BLOCK, BLOCK, height), t)


@pytest.fixture
def cell() -> Iterator[Cell]:
    c = Cell(CellSpec(block_source=False), tool="nozzle")
    yield c
    c.close()


def _path_on_block(state: object, quat: np.ndarray = DOWN, dx: float = 0.0) -> ToolPath:
    """The tool path of a 30 mm segment on the support block's top, ``dx`` from its centre, 5 mm into it."""
    cand = Candidate.at([X0 + dx, Y0, BLOCK + SEG[2] / 2 - 0.005], quat, 0.0, SEG)
    result = evaluate(state, cand)
    assert result.printable, result.reason
    return plan(result)


def _sweep(cell: Cell, state: object, path: ToolPath) -> object:
    v, f = from_manifold(state)
    cell.set_dynamic_mesh(v, f)
    return ToolSweep(cell.client, cell.table).check(path, cell.dynamic_bodies[0], v, f)


def test_printing_on_top_is_clear_without_a_single_query(cell: Cell) -> None:
    state = _block(X0, Y0)
    res = _sweep(cell, state, _path_on_block(state))
    assert res.clear and res.placements == 0  # nothing rises above the nozzle tip anywhere along the path


def test_a_taller_neighbour_within_the_nozzle_radius_is_hit(cell: Cell) -> None:
    """The segment on the block's edge, a taller block 5 mm beside it: the nozzle's side runs into that wall."""
    gap = 0.005
    state = _block(X0, Y0) + _block(X0 + BLOCK + gap, Y0, height=2 * BLOCK)
    path = _path_on_block(state, dx=BLOCK / 2 - SEG[0] / 2)
    res = _sweep(cell, state, path)
    assert not res.clear and res.hit == "state" and res.depth > 1e-3
    # the move that hits ends within a nozzle radius of the wall (x = X0 + BLOCK / 2 + gap), above the support
    wall = X0 + BLOCK / 2 + gap
    assert wall - path.positions[res.waypoint][0] < NOZZLE_RADIUS + 0.01
    assert 0 < res.placements < 200


def test_a_neighbour_no_taller_than_the_support_is_not_hit(cell: Cell) -> None:
    state = _block(X0, Y0) + _block(X0 + BLOCK + 0.005, Y0, height=BLOCK - 0.01)
    res = _sweep(cell, state, _path_on_block(state, dx=BLOCK / 2 - SEG[0] / 2))
    assert res.clear


def test_a_tilted_nozzle_lays_its_cone_along_the_table_a_tip_below_it_is_hit(cell: Cell) -> None:
    """Printing on the table (the permission to seed), the nozzle tilted by 40 deg: its 45 deg cone tip stays clear
    of the table. The same path lowered 5 mm puts the tip into the table: hit."""
    slab = box((2.0, 2.0, 0.02), np.array([[1, 0, 0, -0.6], [0, 1, 0, 0], [0, 0, 1, -0.01], [0, 0, 0, 1.0]]))
    tilted = np.asarray(p.getQuaternionFromEuler([math.pi - math.radians(40), 0.0, 0.0]))
    assert 180 - math.degrees(2 * math.acos(abs(tilted[3]))) == pytest.approx(40.0)
    cand = Candidate.at([X0, Y0, SEG[2] / 2 - 0.005], tilted, 0.0, SEG)
    result = evaluate(slab, cand)
    assert result.printable, result.reason
    path = plan(result)
    sweep = ToolSweep(cell.client, cell.table)
    assert sweep.check(path, None).clear
    lowered = replace(path, positions=path.positions - np.array([0.0, 0.0, 0.005]))
    res = sweep.check(lowered, None)
    assert not res.clear and res.hit == "table" and res.depth > 1e-3


def test_the_tool_is_parked_after_a_sweep(cell: Cell) -> None:
    """The free tool body never stays where the robot's own checks could meet it."""
    state = _block(X0, Y0) + _block(X0 + BLOCK + 0.005, Y0, height=2 * BLOCK)
    path = _path_on_block(state, dx=BLOCK / 2 - SEG[0] / 2)
    v, f = from_manifold(state)
    cell.set_dynamic_mesh(v, f)
    sweep = ToolSweep(cell.client, cell.table)
    assert not sweep.check(path, cell.dynamic_bodies[0], v, f).clear
    pos, _ = p.getBasePositionAndOrientation(sweep.body, physicsClientId=cell.client)
    assert np.allclose(pos, PARK)
    assert cell.check(cell.spec.home).free
