"""Joint-space motion planners chosen by name: OMPL's BiTRRT (the paper's) and RRTConnect.

BiTRRT comes from the small pybind11 extension ``simulation.planning._bitrrt`` (built by
``native/bitrrt/build.sh`` against Debian's OMPL 1.5, because the ompl 2.0.1 wheel has no BiTRRT binding);
RRTConnect comes from the ompl 2.0.1 wheel. Both answer the same question -- is there a collision-free
path from ``start`` to ``goal`` -- and return the unsmoothed path: the scene needs existence, not a nice path.

Both stop after ``max_iterations`` planner iterations (so that a seed gives the same answer) or after
``timeout`` seconds, whichever comes first.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from importlib import import_module
from types import ModuleType
from typing import Any

import numpy as np

from simulation.planning.errors import PlannerUnavailable, UnknownPlanner

log = logging.getLogger(__name__)

#: planner names accepted by :func:`plan`
PLANNERS: tuple[str, ...] = ("BiTRRT", "RRTConnect")

BUILD_HINT = "build it with `native/bitrrt/build.sh` (needs Debian libompl-dev and pybind11)"

Validity = Callable[[Sequence[float]], bool]
#: a vector ``(dof,)``: a sequence or an array
Vector = Sequence[float] | np.ndarray


@dataclass(frozen=True)
class PlanResult:
    """What a planner found. ``path : (n, dof) float`` from start to goal, empty when not solved."""

    planner: str
    solved: bool
    path: np.ndarray
    iterations: int
    seconds: float
    status: str = ""
    extra: dict[str, Any] = field(default_factory=dict)


def bitrrt_module() -> ModuleType:
    """The compiled BiTRRT binding, or :class:`PlannerUnavailable` saying how to build it."""
    try:
        return import_module("simulation.planning._bitrrt")
    except ImportError as exc:
        raise PlannerUnavailable(
            f"expected the compiled BiTRRT extension simulation/planning/_bitrrt*.so, got none ({exc}); {BUILD_HINT}",
        ) from exc


def bitrrt_available() -> bool:
    try:
        bitrrt_module()
    except PlannerUnavailable:
        return False
    return True


def plan(
    planner: str,
    lower: Vector,
    upper: Vector,
    start: Vector,
    goal: Vector,
    is_valid: Validity,
    *,
    max_iterations: int = 20000,
    timeout: float = 5.0,
    resolution: float = 0.01,
    seed: int = 0,
    range: float = 0.0,
    connection_range: float = 0.0,
) -> PlanResult:
    """Plan a path ``start -> goal`` in the box ``[lower, upper]`` (each ``(dof,) float``).

    ``is_valid(q)`` says whether joint vector ``q`` is collision-free; ``resolution`` is the motion-checking
    step as a fraction of the space's extent (OMPL's convention). ``range`` is the longest tree extension
    (rad; 0: OMPL's default, a fifth of the extent). ``connection_range`` (BiTRRT only; 0: OMPL's default of
    ten checking steps) is how near the two trees must come before BiTRRT tries to join them."""
    dims = {len(lower), len(upper), len(start), len(goal)}
    if len(dims) != 1:
        raise ValueError(f"expected lower, upper, start, goal of one length, got lengths {sorted(dims)}")
    if planner not in PLANNERS:
        raise UnknownPlanner(f"expected a planner in {list(PLANNERS)}, got {planner!r}")
    for what, q in (("start", start), ("goal", goal)):
        # OMPL would wait for a valid goal sample until the termination condition: answer at once instead
        if not is_valid([float(v) for v in q]):
            return PlanResult(planner, False, np.zeros((0, len(lower))), 0, 0.0, f"invalid {what} state")
    if planner == "BiTRRT":
        return _plan_bitrrt(lower, upper, start, goal, is_valid, max_iterations, timeout, resolution, seed,
                            range, connection_range)
    if planner == "RRTConnect":
        return _plan_rrtconnect(lower, upper, start, goal, is_valid, max_iterations, timeout, resolution, seed,
                                range)
    raise UnknownPlanner(f"expected a planner in {list(PLANNERS)}, got {planner!r}")


def _plan_bitrrt(
    lower: Vector,
    upper: Vector,
    start: Vector,
    goal: Vector,
    is_valid: Validity,
    max_iterations: int,
    timeout: float,
    resolution: float,
    seed: int,
    range_: float,
    connection_range: float,
) -> PlanResult:
    out = bitrrt_module().plan(
        list(map(float, lower)),
        list(map(float, upper)),
        list(map(float, start)),
        list(map(float, goal)),
        is_valid,
        max_iterations=max_iterations,
        timeout=timeout,
        resolution=resolution,
        seed=seed & 0xFFFFFFFF,
        range=range_,
        connection_range=connection_range,
    )
    path = np.asarray(out["path"], dtype=np.float64).reshape(-1, len(lower))
    return PlanResult("BiTRRT", bool(out["solved"]), path, int(out["iterations"]), float(out["seconds"]), out["status"])


def _plan_rrtconnect(
    lower: Vector,
    upper: Vector,
    start: Vector,
    goal: Vector,
    is_valid: Validity,
    max_iterations: int,
    timeout: float,
    resolution: float,
    seed: int,
    range_: float,
) -> PlanResult:
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    dof = len(lower)
    # The wheel's seed is process-wide; OMPL logs an error when it is changed after sampling began.
    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    ou.RNG.setSeed(seed & 0x7FFFFFFF or 1)
    ou.setLogLevel(ou.LogLevel.LOG_WARN)
    space = ob.RealVectorStateSpace(dof)
    bounds = ob.RealVectorBounds(dof)
    for i in range(dof):
        bounds.setLow(i, float(lower[i]))
        bounds.setHigh(i, float(upper[i]))
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    si.setStateValidityChecker(lambda s: bool(is_valid([s[i] for i in range(dof)])))
    si.setStateValidityCheckingResolution(resolution)
    si.setup()
    s, g = space.allocState(), space.allocState()
    for i in range(dof):
        s[i], g[i] = float(start[i]), float(goal[i])
    pdef = ob.ProblemDefinition(si)
    pdef.setStartAndGoalStates(s, g)
    planner = og.RRTConnect(si)
    if range_ > 0:
        planner.setRange(range_)
    planner.setProblemDefinition(pdef)
    planner.setup()
    count = [0]
    deadline = time.perf_counter() + timeout

    def stop() -> bool:
        count[0] += 1
        return count[0] > max_iterations or time.perf_counter() > deadline

    t0 = time.perf_counter()
    status = planner.solve(ob.PlannerTerminationCondition(stop))
    seconds = time.perf_counter() - t0
    solved = bool(pdef.hasExactSolution())
    path = np.zeros((0, dof))
    if solved:
        geo = pdef.getSolutionPath()
        path = np.array([[geo.getState(k)[i] for i in range(dof)] for k in range(geo.getStateCount())])
    return PlanResult("RRTConnect", solved, path, count[0] - 1, seconds, str(status))
