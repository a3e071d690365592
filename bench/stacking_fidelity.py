"""Fidelity and cost of the physics shortcuts: the same drop episodes with each shortcut and without any.

The reference steps every body at 1/240 s until the next action (no closed-form fall, no sleeping).
Each variant is compared on the outcome of every action (stuck, grew, collapsed, block count), the tower
height and the final block positions; a chaos baseline (the reference with the actions moved by
``--nudge``, about 1 mm at the TCP) shows how much those differ for a change nobody would call a change.

    .venv/bin/python bench/stacking_fidelity.py [--episodes 5] [--nudge 3e-4]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from stacking_act import drop_actions  # a sibling script: run these as `python bench/<name>.py`

from simulation.worker.scenes.base import NoArgs
from simulation.worker.scenes.block_stacking import ActArgs, BlockStackingConfig, BlockStackingScene, ResetArgs

KEYS = ("stuck", "grew", "collapsed", "block_count")
VARIANTS: dict[str, dict[str, Any]] = {
    "reference (no shortcut)": {"analytic_fall": False, "sleep_at_rest": False},
    "sleep at rest (default)": {"analytic_fall": False, "sleep_at_rest": True},
    "sleep + 6 quiet checks": {"analytic_fall": False, "sleep_at_rest": True, "rest_checks": 6},
    "closed-form fall": {"analytic_fall": True, "sleep_at_rest": False},
}


def episode(cfg: dict[str, Any], actions: list[list[float]], seed: int) -> tuple[list[dict], np.ndarray]:
    scene = BlockStackingScene(BlockStackingConfig.model_validate(cfg), Path(tempfile.mkdtemp()))
    try:
        scene.reset(ResetArgs(seed=seed))
        infos = [scene.act(ActArgs(action=a)) for a in actions]
        return infos, np.asarray(scene.state(NoArgs())["blocks"])
    finally:
        scene.close()


def compare(ref: list[tuple[list[dict], np.ndarray]], runs: list[tuple[list[dict], np.ndarray]]) -> str:
    same = total = 0
    heights, moved, physics = [], [], []
    for (a, pa), (b, pb) in zip(ref, runs, strict=True):
        for x, y in zip(a, b, strict=True):
            total += 1
            same += all(x[k] == y[k] for k in KEYS)
            heights.append(abs(x["tower_height_after"] - y["tower_height_after"]))
            if y["dropped"]:
                physics.append(y["time_s"]["physics"])
        if pa.shape == pb.shape and len(pa):
            moved.append(float(np.abs(pa[:, :3] - pb[:, :3]).max()))
    return (f"| {same}/{total} | {max(heights) * 1000:.1f} | {np.mean(heights) * 1000:.2f} | "
            f"{np.median(moved) * 1000 if moved else float('nan'):.1f} | {np.median(physics) * 1000:.2f} |")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--nudge", type=float, default=3e-4, help="action change of the chaos baseline")
    args = ap.parse_args()
    rng = np.random.default_rng(42)
    plays = [drop_actions(20, rng) for _ in range(args.episodes)]
    runs = {name: [episode(cfg, acts, e) for e, acts in enumerate(plays)] for name, cfg in VARIANTS.items()}
    nudged = [[[v + args.nudge * (1 if v < 0 else -1) for v in a] for a in acts] for acts in plays]
    runs[f"chaos baseline: reference, actions +-{args.nudge:g}"] = [
        episode(VARIANTS["reference (no shortcut)"], acts, e) for e, acts in enumerate(nudged)]
    ref = runs["reference (no shortcut)"]
    lines = [f"command: {' '.join([Path(sys.executable).name, *sys.argv])}",
             f"{args.episodes} episodes of 20 drops over the play field, each variant against the reference", "",
             "| variant | same outcome | tower height diff max (mm) | mean (mm) | final positions diff, "
             "episode max, median (mm) | physics p50 per drop (ms) |", "|---|---|---|---|---|---|"]
    for name, r in runs.items():
        lines.append(f"| {name} " + compare(ref, r))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
