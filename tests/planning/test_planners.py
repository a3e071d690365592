"""Planners by name: BiTRRT (compiled OMPL 1.5 binding) and RRTConnect (ompl wheel) on real problems."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from simulation.planning import PLANNERS, PlannerUnavailable, UnknownPlanner, bitrrt_available, plan
from simulation.sim.cell import Cell

ROOT = Path(__file__).resolve().parents[2]
LO, HI = (-3.0, -3.0), (3.0, 3.0)


def wall(q) -> bool:
    """A wall at |x| < 0.5 with a gap only for y > 2.5."""
    return not (abs(q[0]) < 0.5 and q[1] < 2.5)


def enclosed(q) -> bool:
    """The goal (2, 0) sits inside a closed ring 0.5 < r < 0.8 around it."""
    return not (0.5 < math.hypot(q[0] - 2.0, q[1]) < 0.8)


def test_bitrrt_is_built() -> None:
    assert bitrrt_available(), "run native/bitrrt/build.sh before the tests"


@pytest.mark.parametrize("name", PLANNERS)
def test_finds_a_path_around_a_wall(name: str) -> None:
    res = plan(name, LO, HI, (-2.0, 0.0), (2.0, 0.0), wall, max_iterations=20000, timeout=5.0, seed=3)
    assert res.solved and res.planner == name
    assert np.allclose(res.path[0], (-2, 0)) and np.allclose(res.path[-1], (2, 0))
    # every segment is valid at a fine step; the path must pass through the gap
    for a, b in zip(res.path[:-1], res.path[1:], strict=True):
        for t in np.linspace(0, 1, 50):
            assert wall(a + (b - a) * t)
    assert res.path[:, 1].max() > 2.5


@pytest.mark.parametrize("name", PLANNERS)
def test_fails_on_an_unreachable_goal(name: str) -> None:
    res = plan(name, LO, HI, (-2.0, 0.0), (2.0, 0.0), enclosed, max_iterations=3000, timeout=5.0, seed=1)
    assert not res.solved
    assert len(res.path) == 0


def test_bitrrt_is_reproducible_per_seed() -> None:
    a = plan("BiTRRT", LO, HI, (-2.0, 0.0), (2.0, 0.0), wall, seed=11)
    b = plan("BiTRRT", LO, HI, (-2.0, 0.0), (2.0, 0.0), wall, seed=11)
    c = plan("BiTRRT", LO, HI, (-2.0, 0.0), (2.0, 0.0), wall, seed=12)
    assert np.array_equal(a.path, b.path) and a.iterations == b.iterations
    assert not np.array_equal(a.path, c.path)


def test_iteration_budget_bounds_the_search() -> None:
    res = plan("BiTRRT", LO, HI, (-2.0, 0.0), (2.0, 0.0), enclosed, max_iterations=50, seed=1)
    assert not res.solved and res.iterations == 50


def test_unknown_planner_and_bad_lengths() -> None:
    with pytest.raises(UnknownPlanner, match="BiTRRT"):
        plan("PRM*", LO, HI, (0, 0), (1, 1), wall)
    with pytest.raises(ValueError, match="one length"):
        plan("BiTRRT", LO, HI, (0, 0, 0), (1, 1), wall)


def test_callback_errors_propagate() -> None:
    def broken(q) -> bool:
        raise RuntimeError("validity checker broke")

    with pytest.raises(RuntimeError, match="validity checker broke"):
        plan("BiTRRT", LO, HI, (-2.0, 0.0), (2.0, 0.0), broken)


def test_missing_extension_says_how_to_build_it() -> None:
    code = (
        "import sys; sys.modules['simulation.planning._bitrrt'] = None\n"
        "from simulation.planning import plan, PlannerUnavailable\n"
        "try:\n    plan('BiTRRT', (0,), (1,), (0,), (1,), lambda q: True)\n"
        "except PlannerUnavailable as e:\n    print('ERR', e.status, e.detail)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert "ERR 503" in out.stdout and "native/bitrrt/build.sh" in out.stdout, out.stderr
    assert issubclass(PlannerUnavailable, Exception)


@pytest.fixture(scope="module")
def cell():
    c = Cell(payload=(0.12, 0.12, 0.08))
    yield c
    c.close()


@pytest.mark.parametrize("name", PLANNERS)
def test_ur10_plan_from_home_around_a_pillar(cell: Cell, name: str) -> None:
    goal = np.array([0.0, -1.0, 1.5, -2.0, -1.57, 0.0])  # gripper down over the play field
    home = np.array(cell.spec.home)
    # a pillar on the straight joint-space line between home and goal
    mid = cell.tcp_pose((home + goal) / 2)[:3, 3]
    cell.set_dynamic_boxes([(0.25, 0.25, 0.25)], np.array([[*mid, 0, 0, 0, 1]]))
    try:
        assert not cell.is_valid((home + goal) / 2)
        res = plan(name, cell.spec.planning_lower, cell.spec.planning_upper, home, goal, cell.is_valid,
                   max_iterations=20000, timeout=20.0, resolution=0.003, seed=5)
        assert res.solved
        assert np.allclose(res.path[0], home) and np.allclose(res.path[-1], goal)
        assert all(cell.is_valid(q) for q in res.path)
    finally:
        cell.clear_dynamic()


def test_ur10_goal_in_collision_is_not_solved(cell: Cell) -> None:
    goal = (0.0, math.pi / 2, 0.0, 0.0, 0.0, 0.0)  # into the table
    res = plan("BiTRRT", cell.spec.planning_lower, cell.spec.planning_upper, cell.spec.home, goal, cell.is_valid,
               max_iterations=500, seed=1)
    assert not res.solved and res.status == "invalid goal state"


def test_bitrrt_connection_range_is_honoured(cell: Cell) -> None:
    goal = np.array([0.0, -1.0, 1.5, -2.0, -1.57, 0.0])
    home = np.array(cell.spec.home)
    mid = cell.tcp_pose((home + goal) / 2)[:3, 3]
    cell.set_dynamic_boxes([(0.25, 0.25, 0.25)], np.array([[*mid, 0, 0, 0, 1]]))
    try:
        runs = {
            cr: plan("BiTRRT", cell.spec.planning_lower, cell.spec.planning_upper, home, goal, cell.is_valid,
                     max_iterations=20000, timeout=20.0, resolution=0.003, seed=5, range=0.5, connection_range=cr)
            for cr in (0.0, 3.0)
        }
    finally:
        cell.clear_dynamic()
    assert runs[0.0].solved and runs[3.0].solved
    # OMPL's default joins the trees only within ten checking steps (0.46 rad here): many more iterations
    assert runs[3.0].iterations < runs[0.0].iterations
