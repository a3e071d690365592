"""Benchmark: P2 planning from home in the UR10 cell on goals whose straight joint path is blocked.

Random collision-free action poses (holding a block) whose straight segment from home collides: the cases
where the planner has to search. BiTRRT with OMPL's defaults, BiTRRT with the scene's settings (range 0.5 rad,
connection range 3 rad) and RRTConnect (ompl wheel), same goals, same iteration budget.

    .venv/bin/python bench/stacking_planning.py [--goals 30]
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from simulation.planning import plan
from simulation.planning.home import bisection_order as _bisection_order
from simulation.sim.cell import Cell
from simulation.worker.scenes.block_stacking import ACTION_SPAN

RESOLUTION = 0.003


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--goals", type=int, default=30)
    args = ap.parse_args()
    cell = Cell(payload=(0.12, 0.12, 0.08))
    s = cell.spec
    home = np.array(s.home)
    extent = float(np.linalg.norm(np.subtract(s.planning_upper, s.planning_lower)))
    rng = np.random.default_rng(0)

    def straight_free(b: np.ndarray) -> bool:
        n = max(1, math.ceil(float(np.linalg.norm(b - home)) / (RESOLUTION * extent)))
        return all(cell.is_valid(home + (b - home) * k / n) for k in _bisection_order(n))

    goals: list[np.ndarray] = []
    while len(goals) < args.goals:
        q = rng.uniform(-1, 1, 6) * ACTION_SPAN
        if cell.is_valid(q) and not straight_free(q):
            goals.append(q)
    calls = [0]

    def valid(q: Sequence[float]) -> bool:
        calls[0] += 1
        return cell.is_valid(q)

    variants = {
        "BiTRRT, OMPL defaults": ("BiTRRT", {}),
        "BiTRRT, range 0.5, connection range 3.0 (scene default)": ("BiTRRT", {"range": 0.5,
                                                                              "connection_range": 3.0}),
        "RRTConnect (ompl 2.0.1 wheel), default range": ("RRTConnect", {}),
    }
    lines = [f"command: {' '.join([Path(sys.executable).name, *sys.argv])}",
             f"{len(goals)} goals with a blocked straight path; budget 5000 iterations / 3 s; resolution {RESOLUTION}",
             "", "| planner | solved | ms p50 | ms mean | ms max | validity checks p50 | iterations p50 |",
             "|---|---|---|---|---|---|---|"]
    for name, (planner, kw) in variants.items():
        rows = []
        for i, q in enumerate(goals):
            calls[0] = 0
            r = plan(planner, s.planning_lower, s.planning_upper, home, q, valid, max_iterations=5000, timeout=3.0,
                     resolution=RESOLUTION, seed=i + 1, **kw)
            rows.append((r.seconds * 1e3, calls[0], r.iterations, r.solved))
        a = np.array(rows, dtype=float)
        lines.append(f"| {name} | {int(a[:, 3].sum())}/{len(goals)} | {np.median(a[:, 0]):.1f} | {a[:, 0].mean():.1f} "
                     f"| {a[:, 0].max():.0f} | {np.median(a[:, 1]):.0f} | {np.median(a[:, 2]):.0f} |")
    cell.close()
    print("\n".join(lines))


if __name__ == "__main__":
    main()
