"""The best state-independent policy of case B: one action repeated for a whole play, chosen over the play field.

A learner whose action barely moves with the state (``bench/policy_spread.py`` found SAC's at 0.01-0.02 per value
after 200 plays) is at best the best constant action. This script finds that bound for the structure-relative pose
action (``pose_height: "structure"``, permission to seed by default): the nozzle straight down over each spot of a
``--grid`` x ``--grid`` grid over the play field, the candidate sunk ``--depth`` into what lies under it, repeated
for 30 actions (a column wherever nothing is near enough for the print head to hit). Every spot is played on
``--select`` selection seeds (0, 1, ..; not the held-out ones), and the ``--top`` best spots by mean segments are then
played on the held-out evaluation seeds of ``deepbuilder reproduce`` (``agent.reproduce.EVAL_SEED`` ..), so that the
figure is not chosen on the seeds it is reported on. Scene defaults otherwise (``ninjaflex``); the observation is
``cp1`` (the cheapest encoder: nothing here reads it). Returns under the print-gated reward
(``{"proximity_when": "printable"}``, the reward of the 200-play plans).

Run: .venv/bin/python bench/case_b_constant.py [--grid 5] [--select 3] [--top 3] [--episodes 10] [--no-seed]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import agent.envs  # noqa: F401  (registers the ids)
from agent.reproduce import EVAL_SEED
from agent.reproduce_report import interval
from simulation.sim.printing_cell import action_into
from simulation.worker.scenes.printing_spec import PrintingConfig

REWARD = {"proximity_when": "printable"}


def play(env: Any, action: np.ndarray, seed: int) -> dict[str, float]:
    """One play of ``action`` repeated from the reset of ``seed``: segments printed, height gain, return."""
    env.reset(seed=seed)
    done, info, ret = False, {}, 0.0
    while not done:
        _, r, terminated, truncated, info = env.step(action)
        ret += float(r)
        done = terminated or truncated
    p = info["play"]
    return {"segments": float(p["printed"]), "height_gain": p["final_height"] - p["start_height"],
            "collisions": float(p["collisions"]), "return": ret}


def spots(cfg: PrintingConfig, k: int, depth: float) -> list[tuple[float, float, np.ndarray]]:
    """``(u, v, action)`` for a ``k`` x ``k`` grid of spots at 90 % of the play field's half-extents."""
    (cx, cy), (sx, sy) = cfg.field_center, cfg.field_size
    out = []
    for u in np.linspace(-0.9, 0.9, k):
        for v in np.linspace(-0.9, 0.9, k):
            a = action_into(cfg, cx + u * sx / 2, cy + v * sy / 2, depth)
            out.append((float(u), float(v), np.asarray(a, dtype=np.float32)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--grid", type=int, default=5, help="spots per side of the play field")
    ap.add_argument("--select", type=int, default=3, help="selection seeds per spot (0, 1, ..)")
    ap.add_argument("--top", type=int, default=3, help="best spots played on the held-out seeds")
    ap.add_argument("--episodes", type=int, default=10, help="held-out seeds")
    ap.add_argument("--depth", type=float, default=0.01, help="the candidate's depth into what lies under it, m")
    ap.add_argument("--no-seed", action="store_true", help="without permission to seed (seed_on_table false)")
    args = ap.parse_args()
    config = {"action_mode": "pose", "pose_height": "structure", "encoder": "cp1",
              "seed_on_table": not args.no_seed}
    cfg = PrintingConfig(**config)
    env = gym.make("deepbuilder/PrintingLocal-v0", config=config, reward=REWARD)
    t0 = time.perf_counter()
    try:
        grid = spots(cfg, args.grid, args.depth)
        ranked = []
        for u, v, a in grid:
            rows = [play(env, a, s) for s in range(args.select)]
            ranked.append((float(np.mean([r["segments"] for r in rows])), u, v, a))
        ranked.sort(key=lambda t: -t[0])
        print(f"## case B, constant structure-relative actions (nozzle down, {args.depth * 100:.1f} cm deep), "
              f"seed_on_table {not args.no_seed}\n")
        print(f"selection ({args.select} seeds per spot), mean segments by spot (u, v over the field's half-extents):")
        table = {(u, v): m for m, u, v, _ in ranked}
        us = sorted({u for _, u, _, _ in ranked})
        print("| v \\ u | " + " | ".join(f"{u:+.2f}" for u in us) + " |")
        print("|---|" + "---|" * len(us))
        for v in sorted(us, reverse=True):
            print(f"| {v:+.2f} | " + " | ".join(f"{table[(u, v)]:.1f}" for u in us) + " |")
        print(f"\nthe best {args.top} spots on the held-out seeds {EVAL_SEED}..{EVAL_SEED + args.episodes - 1}:\n")
        print("| spot (u, v) | selection mean | held-out median segments [95 % CI] | mean | height gain (cm) | "
              "collisions | return |")
        print("|---|---|---|---|---|---|---|")
        for m, u, v, a in ranked[: args.top]:
            rows = [play(env, a, EVAL_SEED + k) for k in range(args.episodes)]
            seg = np.array([r["segments"] for r in rows])
            med, lo, hi = interval(seg, "median")
            print(f"| ({u:+.2f}, {v:+.2f}) | {m:.1f} | {med:.1f} [{lo:.1f}, {hi:.1f}] | {seg.mean():.2f} | "
                  f"{np.mean([r['height_gain'] for r in rows]) * 100:.1f} | "
                  f"{np.mean([r['collisions'] for r in rows]):.1f} | {np.mean([r['return'] for r in rows]):.2f} |",
                  flush=True)
    finally:
        env.close()
    flags = (f"--grid {args.grid} --select {args.select} --top {args.top} --episodes {args.episodes} "
             f"--depth {args.depth}")
    print(f"\n{time.perf_counter() - t0:.0f} s; command: .venv/bin/python bench/case_b_constant.py {flags}"
          + (" --no-seed" if args.no_seed else ""))


if __name__ == "__main__":
    main()
