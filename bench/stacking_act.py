"""Benchmark: one block_stacking action in-process, split into P1 check, P2 planning, physics and measurement.

Two action sets: uniform random actions in [-1, 1]^6 (what pre-collection sends: most collide at P1), and
"drops": actions whose TCP points down over the play field at random spots and heights (every one is
planned and simulated). Episodes of 20 actions, reset between episodes.

    .venv/bin/python bench/stacking_act.py [--episodes 10] [--planner BiTRRT]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from simulation.sim.ur10 import solve_ik
from simulation.worker.scenes.block_stacking import (
    ACTION_SPAN,
    ActArgs,
    BlockStackingConfig,
    BlockStackingScene,
    ResetArgs,
)

DOWN = np.diag([1.0, -1.0, -1.0])
PARTS = ("check", "planning", "physics", "measure", "total")


def drop_actions(n: int, rng: np.random.Generator) -> list[list[float]]:
    """``n`` actions whose TCP points straight down at random spots over the scene's play field (its default
    ``field_center`` and ``field_size``: 0.96 m x 0.96 m around (-0.70, 0.0) on the table, z = 0) and 0.1-0.8 m
    above the table, found by IK within the action ranges; spots the arm cannot reach that way are skipped."""
    cfg = BlockStackingConfig()
    (cx, cy), (sx, sy) = cfg.field_center, cfg.field_size
    out: list[list[float]] = []
    starts = [np.array([0, -1.0, 1.5, -2.0, -1.57, 0]), np.array([0, -0.5, 1.0, -2.0, -1.57, 0])]
    while len(out) < n:
        x, y = rng.uniform(cx - sx / 2, cx + sx / 2), rng.uniform(cy - sy / 2, cy + sy / 2)
        z = rng.uniform(0.1, 0.8)
        for q0 in [*starts, rng.uniform(-1, 1, 6) * ACTION_SPAN]:
            q, res = solve_ik((x, y, z), DOWN, q0, lower=-ACTION_SPAN, upper=ACTION_SPAN)
            if res < 1e-5:
                out.append((q / ACTION_SPAN).tolist())
                break
    return out


def run(scene: BlockStackingScene, episodes: list[list[list[float]]], seed: int) -> list[dict]:
    infos = []
    for e, actions in enumerate(episodes):
        scene.reset(ResetArgs(seed=seed + e))
        for a in actions:
            infos.append(scene.act(ActArgs(action=a)))
    return infos


def report(name: str, infos: list[dict], wall: float) -> list[str]:
    t = {k: np.array([i["time_s"][k] for i in infos]) * 1e3 for k in PARTS}
    dropped = [i for i in infos if i["dropped"]]
    classes = {c: sum(i["collision"] == c for i in infos) for c in ("none", "self", "static", "dynamic")}
    lines = [f"### {name}: {len(infos)} actions, {wall:.1f} s wall, {len(infos) / wall:.1f} actions/s",
             f"collision classes {classes}; reachable {sum(i['reachable'] for i in infos)}, "
             f"dropped {len(dropped)}, direct paths {sum(i['plan']['direct'] for i in dropped)}, "
             f"stuck {sum(i['stuck'] for i in infos)}, grew {sum(i['grew'] for i in infos)}",
             "", "| part (ms) | p50 | p90 | mean |", "|---|---|---|---|"]
    for k in PARTS:
        lines.append(f"| {k} | {np.median(t[k]):.2f} | {np.percentile(t[k], 90):.2f} | {t[k].mean():.2f} |")
    if dropped:
        steps = np.array([i["physics"]["steps"] for i in dropped])
        skipped = np.array([i["physics"]["fall_skipped_m"] for i in dropped])
        td = {k: np.array([i["time_s"][k] for i in dropped]) * 1e3 for k in PARTS}
        lines += ["", f"dropped actions only ({len(dropped)}): " + ", ".join(
            f"{k} p50 {np.median(td[k]):.2f} ms" for k in PARTS),
            f"physics steps p50 {np.median(steps):.0f} (p90 {np.percentile(steps, 90):.0f}); "
            f"free fall computed in closed form p50 {np.median(skipped) * 100:.1f} cm"]
    return lines


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--planner", default="BiTRRT")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    scene = BlockStackingScene(BlockStackingConfig(planner=args.planner), Path(tempfile.mkdtemp()))
    out = [f"command: {' '.join([Path(sys.executable).name, *sys.argv])}", f"planner: {args.planner}", ""]
    try:
        random_eps = [rng.uniform(-1, 1, (20, 6)).tolist() for _ in range(args.episodes)]
        t0 = time.perf_counter()
        infos = run(scene, random_eps, args.seed)
        out += [*report("uniform random actions", infos, time.perf_counter() - t0), ""]
        drop_eps = [drop_actions(20, rng) for _ in range(max(1, args.episodes // 2))]
        t0 = time.perf_counter()
        infos = run(scene, drop_eps, args.seed + 1000)
        out += report("drops over the play field", infos, time.perf_counter() - t0)
    finally:
        scene.close()
    print("\n".join(out))


if __name__ == "__main__":
    main()
