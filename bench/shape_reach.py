"""What IoU the printing scene's segments can reach on the shape briefs (issue 35): a greedy search that places one
segment at a time, every candidate tried on the true model (``snapshot`` / ``restore``) and scored by the exact
check's IoU (:func:`agent.briefs.checks.check`), the best one committed while it raises the IoU.

The candidates of a step (a lattice around the target, not the whole field): over every target box, the nozzle
straight down over the box's centre and offsets ``--offsets`` (m) along the box's axes (a square lattice), the
candidate turned to the box's yaw, at each TCP yaw of ``--yaws`` (action units: the print head's side, which the
tool sweep checks against what stands near) and sunk each depth of ``--depths`` (m) into what lies under it;
``--lean`` adds the nozzle leant by that action value towards / away from the box along its axes. The candidate's
world yaw is ``(a[5] - a[6]) * 90 deg`` (measured: a printed segment's corners; a cube repeats every 90 deg).

``--mode construct``: hand-made builds of the wall and the stair that keep the printing scene's rules (measured by
``--mode rules``: a neighbour that stands taller than a segment's first layer keeps 11 mm from it, and whatever
stands beside a segment's first layer is lower than the print head's underside, 8 cm over the tip: the segment
printed first is sunk 1 cm), each step tried at the TCP yaws in turn until it prints; the best IoU of the
programs per seed. ``--mode rules``: on one wall seed, a segment sunk ``d0`` beside the target's first box, then
one at the second box moved away by a gap -- printed or not (the block moved off with ``--config``'s
``block_positions``).

Run: .venv/bin/python bench/shape_reach.py --briefs shape-wall,shape-stair --seeds 100000,100001 [--steps 16]
     [--offsets 0,0.03] [--yaws -1,-0.5,0,0.5,1] [--depths 0.003,0.01,0.02] [--out bench/results/shape_reach.json]
     [--mode greedy|construct|rules]
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import agent.envs  # noqa: F401  (registration)
from agent import briefs as briefs_mod
from agent.briefs.models import Goal


def floats(text: str) -> list[float]:
    return [float(v) for v in text.split(",") if v.strip()]


def candidates(goal: Goal, cfg: Any, offsets: list[float], yaws: list[float], depths: list[float],
               lean: float = 0.0) -> np.ndarray:
    """``(k, 7)`` structure-relative actions over the target's boxes (the module doc)."""
    from simulation.sim.printing_cell import action_into

    offs = sorted({o * s for o in offsets for s in (-1.0, 1.0)})
    leans = [(0.0, 0.0)] + ([(lean, 0.0), (-lean, 0.0), (0.0, lean), (0.0, -lean)] if lean else [])
    out = []
    for x, y, _, _, _, _, psi in goal.boxes:
        c, s = math.cos(psi), math.sin(psi)
        for du, dv in itertools.product(offs, offs):
            px, py = x + c * du - s * dv, y + s * du + c * dv
            for y5, d, (lu, lv) in itertools.product(yaws, depths, leans):
                rot = (y5 * math.pi / 2 - psi + math.pi / 4) % (math.pi / 2) - math.pi / 4  # the cube's yaw mod 90
                try:
                    a = action_into(cfg, px, py, d, rot)
                except ValueError:
                    continue
                a[5] = y5
                a[3], a[4] = lu * c - lv * s, lu * s + lv * c
                out.append(a)
    return np.clip(np.asarray(out, dtype=np.float64), -1.0, 1.0)


def iou_of(env: Any, info: dict[str, Any]) -> float:
    return float(env.check_now(info).details["iou"])


def greedy(env: Any, seed: int, brief: Any, steps: int, offsets: list[float], yaws: list[float],
           depths: list[float], lean: float) -> dict[str, Any]:
    env.reset(seed=seed, options={"brief": brief})
    goal = env.goal
    cands = candidates(goal, env.scene_cfg, offsets, yaws, depths, lean)
    current, tried = 0.0, 0
    trace: list[float] = []
    actions: list[list[float]] = []
    info: dict[str, Any] = {}
    t0 = time.perf_counter()
    for _ in range(steps):
        snap = int(env.backend.call("snapshot", {})["snapshot"])
        scores = []
        for a in cands:
            _, _, _, _, inf = env.step(a.astype(np.float32))
            scores.append(iou_of(env, inf) if inf.get("segment_count", 0) > len(actions) else -1.0)
            env.backend.call("restore", {"snapshot": snap})
        tried += len(cands)
        k = int(np.argmax(scores))
        if scores[k] <= current + 1e-6:
            env.backend.call("restore", {"snapshot": snap, "drop": True})
            break
        env.backend.call("restore", {"snapshot": snap, "drop": True})
        _, _, _, _, info = env.step(cands[k].astype(np.float32))
        current = iou_of(env, info)
        actions.append([round(float(v), 4) for v in cands[k]])
        trace.append(round(current, 4))
        print(f"  {brief.name} seed {seed} step {len(actions)}: iou {current:.4f} "
              f"(printed {sum(s >= 0 for s in scores)}/{len(cands)}) {time.perf_counter() - t0:.0f} s", flush=True)
    check = env.check_now(info)
    within = trace[: brief.max_actions]
    return {"brief": brief.name, "seed": seed, "iou": current, "iou_within_max_actions": max(within, default=0.0),
            "max_actions": brief.max_actions, "success": check.success, "trace": trace, "actions": actions,
            "candidates": len(cands), "tried": tried, "seconds": round(time.perf_counter() - t0, 1),
            "blocks": [[round(b.x, 4), round(b.y, 4), round(b.top, 4)] for b in goal.blocks],
            "boxes": [[round(v, 4) for v in b] for b in goal.boxes]}


def _place(env: Any, goal: Goal, box: int, du: float, depth: float) -> dict[str, Any] | None:
    """A segment over target box ``box``'s centre moved ``du`` (m) along its axis and sunk ``depth``, tried at the
    TCP yaws in turn until one prints: its step info, None when none printed (the scene as before)."""
    from agent.shape_planner import tries_at

    x, y, _, _, _, _, yaw = goal.boxes[box]
    before = len(env.backend.call("state", {})["segments"])
    snap = int(env.backend.call("snapshot", {})["snapshot"])
    for a in tries_at(env.scene_cfg, x + math.cos(yaw) * du, y + math.sin(yaw) * du, yaw, depth):
        info = env.step(np.asarray(a, dtype=np.float32))[-1]
        if int(info.get("segment_count", 0)) > before:
            return dict(info)
        env.backend.call("restore", {"snapshot": snap})
    return None


def programs(name: str) -> dict[str, list[tuple[int, float, float]]]:
    """The hand-made builds of a brief: steps (target box, move along its axis (m), depth (m))."""
    out: dict[str, list[tuple[int, float, float]]] = {}
    for gap, low in itertools.product((0.011, 0.013), (0.01, 0.011)):
        if name == "shape-wall":  # the middle first, sunk; the sides a gap off it
            out[f"middle first, gap {gap}, low {low}"] = [(1, 0.0, low), (0, -gap, 0.003), (2, gap, 0.003)]
            out[f"from one end, gap {gap}, low {low}"] = [(1, gap, low), (0, 0.0, low), (2, 2 * gap, 0.003)]
        elif name == "shape-stair":  # the bottom layer (sunk where a neighbour follows), then up
            out[f"top step flush, gap {gap}, low {low}"] = [(1, -gap, low), (2, 0.0, low), (0, -2 * gap, 0.003),
                                                            (1, -gap, 0.012), (2, 0.0, 0.003), (2, 0.0, 0.003)]
            out[f"centred, gap {gap}, low {low}"] = [(1, 0.0, low), (2, gap, low), (0, -gap, 0.003),
                                                     (1, 0.0, 0.012), (2, gap, 0.003), (2, gap, 0.003)]
    return out


def construct(env: Any, seed: int, brief: Any) -> dict[str, Any]:
    env.reset(seed=seed, options={"brief": brief})
    goal = env.goal
    start = int(env.backend.call("snapshot", {})["snapshot"])
    best: dict[str, Any] = {"iou": -1.0}
    for label, prog in programs(brief.name).items():
        env.backend.call("restore", {"snapshot": start})
        printed = ""
        info_: dict[str, Any] = {}
        for box, du, depth in prog:
            got = _place(env, goal, box, du, depth)
            printed += "P" if got is not None else "-"
            info_ = got if got is not None else info_
        iou = float(env.check_now(info_).details["iou"])
        if iou > best["iou"]:
            best = {"iou": iou, "program": label, "printed": printed}
    return {"brief": brief.name, "seed": seed, **best, "success": best["iou"] >= brief.iou,
            "blocks": [[round(b.x, 4), round(b.y, 4)] for b in goal.blocks]}


def rules(env: Any, seed: int, brief: Any) -> list[dict[str, Any]]:
    env.reset(seed=seed, options={"brief": brief})
    goal = env.goal
    start = int(env.backend.call("snapshot", {})["snapshot"])
    out = []
    for d0 in (0.003, 0.005, 0.007, 0.01, 0.015):
        env.backend.call("restore", {"snapshot": start})
        first = _place(env, goal, 0, 0.0, d0) is not None
        snap = int(env.backend.call("snapshot", {})["snapshot"])
        for gap in (0.0, 0.01, 0.011, 0.012, 0.02, 0.04):
            env.backend.call("restore", {"snapshot": snap})
            out.append({"seed": seed, "first_depth": d0, "first_top": round(0.09 - d0, 4), "first_printed": first,
                        "gap": gap, "second_printed": _place(env, goal, 1, gap, 0.003) is not None})
            print(out[-1], flush=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("--briefs", default="shape-wall,shape-stair,shape-arch-heldout,shape-overhang-heldout")
    ap.add_argument("--seeds", default="100000,100001,100002")
    ap.add_argument("--steps", type=int, default=16)
    ap.add_argument("--offsets", default="0,0.03")
    ap.add_argument("--yaws", default="-1,-0.5,0,0.5,1")
    ap.add_argument("--depths", default="0.003,0.01,0.02")
    ap.add_argument("--lean", type=float, default=0.0)
    ap.add_argument("--config", default='{"material": "ninjaflex"}')
    ap.add_argument("--out", default="bench/results/shape_reach.json")
    ap.add_argument("--mode", choices=("greedy", "construct", "rules"), default="greedy")
    args = ap.parse_args()
    rows: list[dict[str, Any]] = []
    for brief in briefs_mod.select(args.briefs):
        env: Any = gym.make("deepbuilder/PrintingGoalLocal-v0", briefs=[brief],
                            config=json.loads(args.config)).unwrapped
        try:
            for seed in (int(s) for s in args.seeds.split(",")):
                if args.mode == "rules":
                    rows += rules(env, seed, brief)
                    continue
                if args.mode == "construct":
                    rows.append(construct(env, seed, brief))
                    print(rows[-1], flush=True)
                    continue
                rows.append(greedy(env, seed, brief, args.steps, floats(args.offsets), floats(args.yaws),
                                   floats(args.depths), args.lean))
                r = rows[-1]
                print(f"{r['brief']} seed {seed}: iou {r['iou']:.4f} (within {r['max_actions']} actions "
                      f"{r['iou_within_max_actions']:.4f}) success {r['success']}, {len(r['actions'])} segments, "
                      f"{r['tried']} trials, {r['seconds']} s", flush=True)
        finally:
            env.close()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"command": vars(args), "rows": rows}, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
