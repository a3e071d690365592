"""Which goal frame a constant plays best in (issue 35): the best constant (CEM on training seeds 0-1, as
``bench/brief_baselines.py``) in the frame of each anchor -- the lack's centroid (``--goal-anchor``'s), the lacking
cell nearest that centroid, the centroid weighted by the shortfall^4 -- played plain and with
:class:`agent.baselines.StepOnFail` on the held-out seeds (from 100000). A frame whose constant meets a brief more
often would be worth a learner's anchor.

Run: .venv/bin/python bench/brief_anchor_frames.py [--briefs held_out:canopy,held_out:column] [--episodes 20]
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from functools import partial
from typing import Any

import gymnasium as gym
import numpy as np

import agent.envs  # noqa: F401  (registration)
from agent import briefs as briefs_mod
from agent.baselines import StepOnFail
from agent.goal_anchor import AnchoredConstantPolicy, lack_centroid, lack_shortfall
from agent.goal_baselines import HELD_OUT_SEED, best_constant_goal, brief_rows

Anchor = Callable[[Any, np.ndarray], np.ndarray]


def nearest_lacking(obs: Any, cells: np.ndarray) -> np.ndarray:
    """``(2,)``: the lacking cell (field units) nearest the lack's centroid (the centroid when nothing lacks)."""
    c, s = lack_centroid(obs, cells), lack_shortfall(obs)
    idx = np.flatnonzero(s > 0)
    return c if not len(idx) else np.asarray(cells[idx[np.argmin(np.linalg.norm(cells[idx] - c, axis=1))]])


def weighted(obs: Any, cells: np.ndarray, power: float = 4.0) -> np.ndarray:
    """``(2,)``: the centroid of the cells weighted by their shortfall^power (field units)."""
    w = lack_shortfall(obs) ** power
    return np.asarray(w @ cells / max(float(w.sum()), 1e-12))


ANCHORS: dict[str, Anchor] = {"centroid": lack_centroid, "nearest lacking cell": nearest_lacking,
                              "shortfall^4 centroid": weighted}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--briefs", default="held_out:canopy,held_out:column")
    ap.add_argument("--episodes", type=int, default=20)
    args = ap.parse_args()
    seeds = list(range(HELD_OUT_SEED, HELD_OUT_SEED + args.episodes))
    print("| brief | anchor | plain | stepped on fail |\n|---|---|---|---|")
    for brief in briefs_mod.select(args.briefs):
        env: Any = gym.make("deepbuilder/PrintingGoalLocal-v0", briefs=[brief],
                            config={"material": "ninjaflex"}).unwrapped
        try:
            cells = np.asarray(env.goal_cells())
            for name, fn in ANCHORS.items():
                best = best_constant_goal(env, [0, 1], policy_of=partial(AnchoredConstantPolicy, cells=cells,
                                                                             anchor=fn))
                rates = []
                for step in (False, True):
                    policy: Any = AnchoredConstantPolicy(best, cells, anchor=fn)
                    policy = StepOnFail(policy) if step else policy
                    rates.append(np.mean([r["success"] for r in brief_rows(env, policy, seeds)]))
                print(f"| {brief.name} | {name} | {rates[0]:.2f} | {rates[1]:.2f} |", flush=True)
        finally:
            env.close()
    print(f"\ncommand: .venv/bin/python bench/brief_anchor_frames.py --briefs {args.briefs} --episodes {args.episodes}")


if __name__ == "__main__":
    main()
