"""Benchmark: how many planner iterations the searches of random case A actions need, and what the failures cost.

Seeded uniformly random actions through the real ``block_stacking`` scene (a reset every 20 actions, as a play),
with a high iteration budget and no practical time limit: for every collision-free action, whether the straight
segment sufficed, the iterations a successful search took, and the iterations and seconds of the searches that
found nothing. The scene's ``plan_max_iterations`` default is chosen from these figures.

    .venv/bin/python bench/stacking_plan_budget.py [--actions 3000] [--budget 5000] [--seed 21]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time

import numpy as np

from simulation.worker.scenes.block_stacking import ActArgs, BlockStackingConfig, BlockStackingScene, ResetArgs


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--actions", type=int, default=3000)
    ap.add_argument("--budget", type=int, default=5000, help="plan_max_iterations for the measurement")
    ap.add_argument("--seed", type=int, default=21)
    args = ap.parse_args()
    cfg = BlockStackingConfig.model_validate({"plan_max_iterations": args.budget, "plan_timeout_s": 60.0})
    scene = BlockStackingScene(cfg, tempfile.mkdtemp())
    rng = np.random.default_rng(args.seed)
    free = direct = 0
    solved: list[int] = []
    failed: list[tuple[int, float]] = []
    t0 = time.perf_counter()
    try:
        for k in range(args.actions):
            if k % 20 == 0:
                scene.reset(ResetArgs(seed=k))
            info = scene.act(ActArgs(action=rng.uniform(-1, 1, 6).tolist()))
            if info["collision"] != "none":
                continue
            free += 1
            plan = info["plan"]
            if plan["direct"]:
                direct += 1
            elif plan["solved"]:
                solved.append(int(plan["iterations"]))
            else:
                failed.append((int(plan["iterations"]), float(plan["seconds"])))
    finally:
        scene.close()
    wall = time.perf_counter() - t0
    its = np.array(solved) if solved else np.zeros(1)
    print(f"command: {' '.join(sys.argv)}")
    print(f"{args.actions} random actions in {wall:.1f} s ({1e3 * wall / args.actions:.1f} ms each): "
          f"{free} collision-free, {direct} by the straight segment, {len(solved)} searched and solved, "
          f"{len(failed)} searched without a path")
    print(f"iterations of the solved searches: p50 {np.percentile(its, 50):.0f}, p90 {np.percentile(its, 90):.0f}, "
          f"p99 {np.percentile(its, 99):.0f}, max {its.max():.0f}; over 500: {int((its > 500).sum())}, "
          f"over 1000: {int((its > 1000).sum())}")
    fail_s = sum(s for _, s in failed)
    print(f"searches without a path: {len(failed)}, {fail_s:.1f} s in all ({100 * fail_s / wall:.0f} % of the wall "
          f"time), {fail_s / max(1, len(failed)):.2f} s each at a budget of {args.budget}")


if __name__ == "__main__":
    main()
