"""P2 of both case studies: a joint-space path from the home pose to an action's pose.

When the straight joint-space segment is collision-free (checked at the planner's resolution, coarse to fine in
OMPL's bisection order) it *is* a path and is used (``direct``); otherwise the configured planner searches
(BiTRRT by default), seeded per action so that a seeded episode repeats.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np

from simulation.planning.planners import plan


class PlanSettings(Protocol):
    """The planning fields a scene's config carries (both built-in scenes' configs have them), read only."""

    @property
    def planner(self) -> str: ...
    @property
    def plan_max_iterations(self) -> int: ...
    @property
    def plan_timeout_s(self) -> float: ...
    @property
    def plan_resolution(self) -> float: ...
    @property
    def plan_range(self) -> float: ...
    @property
    def plan_connection_range(self) -> float: ...
    @property
    def plan_direct_first(self) -> bool: ...


def bisection_order(n: int) -> list[int]:
    """Indices 1..n, coarse first (n, n/2, n/4, 3n/4, ...), as OMPL's discrete motion validator checks."""
    order, seen = [n], {n}
    step = n
    while step > 1:
        step = max(1, step // 2)
        for k in range(step, n, step):
            if k not in seen:
                seen.add(k)
                order.append(k)
    return order


def segment_free(is_valid: Callable[[Sequence[float]], bool], a: np.ndarray, b: np.ndarray, resolution: float,
                 extent: float) -> bool:
    """The straight joint segment ``a -> b`` (each ``(6,)``) is free at ``resolution`` (a fraction of ``extent``,
    the planning box's diagonal), checked coarse to fine."""
    n = max(1, math.ceil(float(np.linalg.norm(b - a)) / (resolution * extent)))
    return all(is_valid(a + (b - a) * (k / n)) for k in bisection_order(n))


def plan_from_home(cfg: PlanSettings, home: np.ndarray, q: np.ndarray, lower: tuple[float, ...],
                   upper: tuple[float, ...], is_valid: Callable[[Sequence[float]], bool], seed: int, *,
                   keep_path: bool = False) -> dict[str, Any]:
    """The reply's ``plan`` dict: planner, direct, solved, iterations, waypoints, seconds (and ``path`` when
    ``keep_path``), for a path from ``home`` to ``q`` within the joint box ``lower..upper``."""
    t0 = time.perf_counter()
    extent = float(np.linalg.norm(np.subtract(upper, lower)))
    if cfg.plan_direct_first and segment_free(is_valid, home, q, cfg.plan_resolution, extent):
        path = np.stack([home, q])
        out: dict[str, Any] = {"planner": cfg.planner, "direct": True, "solved": True, "iterations": 0}
    else:
        res = plan(cfg.planner, lower, upper, home, q, is_valid, max_iterations=cfg.plan_max_iterations,
                   timeout=cfg.plan_timeout_s, resolution=cfg.plan_resolution, seed=seed & 0xFFFFFFFF,
                   range=cfg.plan_range, connection_range=cfg.plan_connection_range)
        path = res.path
        out = {"planner": res.planner, "direct": False, "solved": res.solved, "iterations": res.iterations}
    out["waypoints"] = len(path)
    out["seconds"] = time.perf_counter() - t0
    if keep_path:
        out["path"] = np.asarray(path).tolist()
    return out
