"""Case B without seeding, the single-block sweep (issue 30): per position, how many segments each policy prints on
the block, why its prints fail there, and whether >= 8 segments on the block are possible at all.

The sweep is :func:`agent.baselines.block_sweep`'s: one 9 cm block (yaw 0) at each of ``--grid`` x ``--grid``
positions over the field (:func:`agent.baselines.sweep_positions`), seed 0 otherwise, 30 actions a play, the
structure-relative pose action and the env kwargs of ``bench/sense_baselines.py --no-seed --run ...`` (the first
run's; without a run, the same settings with the ``encoded+objects+last`` observation of the b30 runs). Played:

* ``oracle (yaws only)`` -- :class:`agent.baselines.PrintOracle` with ``ORACLE_YAWS_ONLY`` (straight down over the
  top, the yaws tried in turn: the oracle of the first sweep) and ``oracle`` -- with ``ORACLE_VARIANTS`` (a lean and
  a step toward the robot's base where a straight print fails);
* every ``--run LABEL=RUN_DIR`` (the trained model, deterministic).

Per policy and position it counts each action's outcome from the scene's reply: printed, ``collision
<class>:<hits>`` (the arm against itself, the table, the walls or the structure), ``unreachable`` (no IK solution
within the joint limits, no collision), ``toolpath_failed`` (the print tool cannot follow the tool path) or
``printability:<reason>`` (the print is not supported enough).

``--search`` adds a search on the true simulation at every position where the yaws-only oracle printed fewer than
``--build`` segments on the block (``--search-all``: at all): greedy, one action at a time, from the scene's
``snapshot`` -- every candidate of a fixed set around the top of the structure on the block (a step of 0, 3 or 6 cm
in 8 directions, a lean of 0-0.6 toward the base or 0.3 away, yaws 0 and 1; 1 cm deep: 136) is acted, read and undone
(``restore``), and the one that prints with the lowest top is committed (a wide, low structure keeps the arm's
reach for later prints); it ends when no candidate prints. Its count is a lower bound of what the position allows.

Run: .venv/bin/python bench/case_b_sweep_probe.py [--grid 5] [--build 8] [--search] [--search-all]
     [--run SAC_s50=/work/runs/b30_field_utd/sac_s50 ...] [--out bench/results/case_b_sense/sweep_probe.json]
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import agent.envs  # noqa: F401  (registers the ids)
from agent.baselines import ORACLE_DEPTH, ORACLE_VARIANTS, ORACLE_YAWS_ONLY, ModelPolicy, Policy, PrintOracle
from agent.cases import CASE_B
from agent.envs import printing_api
from simulation.sim.printing_cell import action_into
from simulation.worker.scenes.printing_spec import PrintingConfig

#: the env kwargs of the b30 runs (/work/runs/b30_field_utd/*/run.json), without seeding
DEFAULT_KW: dict[str, Any] = {
    "config": {"encoder": "heights16", "seed_on_table": False, "action_mode": "pose", "pose_height": "structure"},
    "observe": "encoded+objects+last", "reward": {"proximity_when": "printable"}}
#: the search's candidates around the top: steps (m), their directions (deg from the direction to the base), leans
#: (action units) with their direction (deg from the direction to the base), yaws (action units)
STEPS = (0.0, 0.03, 0.06)
DIRECTIONS = (0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0)
LEANS = ((0.0, 0.0), (0.3, 0.0), (0.6, 0.0), (0.3, 180.0))
YAWS = (0.0, 1.0)


def outcome(info: dict[str, Any]) -> str:
    """An action's outcome class from its reply (the env's step info or a parsed step's ``as_info``)."""
    if info.get("printable") and not info.get("toolpath_failed"):
        return "printed"
    if info.get("collision") not in (None, "none"):
        hits = ",".join(h.partition(":")[2] or h for h in info.get("collision_hits") or ())
        return f"collision {info['collision']} ({hits})"
    if not info.get("reachable", True):
        return "unreachable"
    if info.get("toolpath_failed"):
        return "toolpath_failed"
    return f"printability:{info.get('printability_reason')}"


def play_counted(env: Any, policy: Policy, seed: int) -> tuple[dict[str, Any], Counter[str], float]:
    """One play of ``policy`` (as :func:`agent.baselines.play`) and the count of its actions' outcomes; an action of
    an oracle with no column left (it repeats its last action) counts as ``no column left``; and how far (m, x-y) the
    first action's nozzle was from the first block's centre."""
    obs, info = env.reset(seed=seed)
    policy.reset(obs, info)
    block = info["blocks"][0]["position"]
    counts: Counter[str] = Counter()
    first = math.nan
    done = False
    while not done:
        a = policy.act(obs)
        idle = isinstance(policy, PrintOracle) and policy.current is None
        obs, _, terminated, truncated, info = env.step(a)
        policy.after(info)
        counts["no column left" if idle else outcome(info)] += 1
        if math.isnan(first) and info.get("tcp_pose") is not None:
            first = math.hypot(info["tcp_pose"][0] - block[0], info["tcp_pose"][1] - block[1])
        done = terminated or truncated
    return dict(info.get("play", {})), counts, first


def candidates(cfg: PrintingConfig, top: tuple[float, ...]) -> list[np.ndarray]:
    """The search's actions around ``top`` (x, y of the structure's top, m): those inside the action's range."""
    x, y = float(top[0]), float(top[1])
    r = math.hypot(x, y)
    base = math.atan2(-y / r, -x / r)  # the direction toward the robot's base
    out = []
    for step, turn, (lean, lean_turn), yaw in itertools.product(STEPS, DIRECTIONS, LEANS, YAWS):
        if step == 0.0 and turn != 0.0:
            continue
        d = base + math.radians(turn)
        try:
            a = action_into(cfg, x + step * math.cos(d), y + step * math.sin(d), ORACLE_DEPTH)
        except ValueError:
            continue
        ld = base + math.radians(lean_turn)
        a[3], a[4], a[5] = lean * math.cos(ld), lean * math.sin(ld), yaw
        out.append(np.asarray(a, dtype=np.float64))
    return out


def greedy_search(env: Any, seed: int) -> dict[str, Any]:
    """The greedy search from the reset of ``seed``: per committed action, every candidate tried from a snapshot
    (acted, read, undone) and the printing one with the lowest top committed through the env."""
    backend, cfg = env.unwrapped.backend, env.unwrapped.scene_cfg
    _, info = env.reset(seed=seed)
    top: tuple[float, ...] = tuple(info["blocks"][0]["position"])
    trials = 0
    last_fail: Counter[str] = Counter()
    done, committed = False, 0
    while not done:
        snap = int(backend.call("snapshot", {})["snapshot"])
        best: tuple[float, np.ndarray] | None = None
        fails: Counter[str] = Counter()
        for a in candidates(cfg, top):
            step = printing_api.parse_step(backend.call(printing_api.STEP_COMMAND,
                                                        {printing_api.ACTION_ARG: a.tolist()})).as_info()
            backend.call("restore", {"snapshot": snap})
            trials += 1
            kind = outcome(step)
            if kind == "printed" and (best is None or step["height_after"] < best[0]):
                best = (float(step["height_after"]), a)
            elif kind != "printed":
                fails[kind] += 1
        backend.call("restore", {"snapshot": snap, "drop": True})
        if best is None:  # nothing prints: the search ends here (the play's measures as they stand)
            last_fail = fails
            break
        _, _, terminated, truncated, info = env.step(best[1].astype(np.float32))
        committed += 1
        if info.get("block_tops"):
            top = tuple(info["block_tops"][0])
        done = terminated or truncated
    segments = int(info.get("segments_on_structure", 0))
    return {"segments_on_block": segments, "committed": committed, "trials": trials,
            "top_m": float(top[2]) if len(top) > 2 else 0.0, "last_step_failures": dict(last_fail)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--grid", type=int, default=5, help="sweep positions per side")
    ap.add_argument("--build", type=int, default=8, help="segments on the block that count as building")
    ap.add_argument("--run", action="append", default=[], metavar="LABEL=RUN_DIR", help="a trained policy")
    ap.add_argument("--search", action="store_true", help="search where a policy built fewer than --build")
    ap.add_argument("--search-all", action="store_true", help="search at every position")
    ap.add_argument("--out", default=None, help="write every row as JSON")
    args = ap.parse_args()
    from agent.baselines import sweep_positions
    from agent.evaluate import load_policy

    runs = {item.partition("=")[0]: Path(item.partition("=")[2]) for item in args.run}
    kw = DEFAULT_KW
    if runs:
        run = json.loads((next(iter(runs.values())) / "run.json").read_text())
        kw = {k: v for k, v in run["env_kwargs"].items() if k not in ("manager_url", "token", "session", "backend")}
        kw["config"] = {**kw.get("config", {}), "seed_on_table": False}
    cfg = PrintingConfig(**kw["config"])
    old = PrintOracle(cfg, ORACLE_YAWS_ONLY)
    old.name = "oracle (yaws only)"
    policies: list[Policy] = [old, PrintOracle(cfg, ORACLE_VARIANTS)]
    policies += [ModelPolicy(load_policy(rd), name=label) for label, rd in runs.items()]
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    for x, y in sweep_positions(cfg, args.grid):
        env = gym.make(CASE_B.local_env, **{**kw, "config": {**kw["config"], "block_positions": [(x, y, 0.0)]}})
        try:
            row: dict[str, Any] = {"x": x, "y": y, "segments": {}, "tallest_m": {}, "outcomes": {}, "first_aim_m": {}}
            for p in policies:
                result, counts, row["first_aim_m"][p.name] = play_counted(env, p, 0)
                ev = CASE_B.eval_row(result)
                row["segments"][p.name] = int(ev["segments_on_blocks"])
                row["tallest_m"][p.name] = float(ev["tallest_height_m"])
                row["outcomes"][p.name] = dict(counts)
            if args.search_all or (args.search and row["segments"][old.name] < args.build):
                row["search"] = greedy_search(env, 0)
        finally:
            env.close()
        rows.append(row)
        print(f"{x:.3f} {y:.3f} " + " ".join(f"{v:2d}" for v in row["segments"].values())
              + (f" search {row['search']['segments_on_block']}" if "search" in row else ""), file=sys.stderr)
    names = [p.name for p in policies]
    searched = any("search" in r for r in rows)
    print(f"## case B, no seeding: the single-block sweep ({args.grid} x {args.grid}, block 9 cm, yaw 0, seed 0), "
          "segments on the block\n")
    print("| x (m) | y (m) | " + " | ".join(names) + (" | greedy search |" if searched else " |"))
    print("|---|---|" + "---|" * (len(names) + searched))
    for r in rows:
        cells = [f"**{v}**" if v < args.build else str(v) for v in r["segments"].values()]
        s = ([str(r["search"]["segments_on_block"]) if "search" in r else ""] if searched else [])
        print(f"| {r['x']:.3f} | {r['y']:.3f} | " + " | ".join(cells + s) + " |")
    print(f"| built (>= {args.build}) | | " + " | ".join(
        f"{sum(r['segments'][n] >= args.build for r in rows)} / {len(rows)}" for n in names)
        + (" | |" if searched else " |"))
    print(f"\n### outcomes of the 30 actions (summed over the positions where the policy built fewer "
          f"than {args.build}, and over all positions)\n")
    print(f"| policy | positions < {args.build} | outcomes there | outcomes, all positions | first aim's distance from "
          f"the block (cm, mean): where < {args.build}, where >= {args.build} |")
    print("|---|---|---|---|---|")
    for n in names:
        low = [r for r in rows if r["segments"][n] < args.build]
        high = [r for r in rows if r["segments"][n] >= args.build]
        there: Counter[str] = sum((Counter(r["outcomes"][n]) for r in low), Counter())
        every: Counter[str] = sum((Counter(r["outcomes"][n]) for r in rows), Counter())
        aims = [f"{100 * np.mean([r['first_aim_m'][n] for r in rs]):.1f}" if rs else "-" for rs in (low, high)]
        print(f"| {n} | {len(low)} | " + ", ".join(f"{k} {v}" for k, v in there.most_common()) + " | "
              + ", ".join(f"{k} {v}" for k, v in every.most_common()) + f" | {aims[0]}, {aims[1]} |")
    if searched:
        print("\n### greedy search: what no candidate could print at its last step\n")
        print("| x (m) | y (m) | segments on the block | committed | trials | top (cm) | last step's failures |")
        print("|---|---|---|---|---|---|---|")
        for r in rows:
            if "search" in r:
                s = r["search"]
                print(f"| {r['x']:.3f} | {r['y']:.3f} | {s['segments_on_block']} | {s['committed']} | {s['trials']} | "
                      f"{100 * s['top_m']:.1f} | " + ", ".join(f"{k} {v}" for k, v in
                                                           Counter(s["last_step_failures"]).most_common()) + " |")
    flags = (" --search" if args.search else "") + (" --search-all" if args.search_all else "")
    print(f"\n{time.perf_counter() - t0:.0f} s; command: .venv/bin/python bench/case_b_sweep_probe.py --grid "
          f"{args.grid} --build {args.build}{flags}" + "".join(f" --run {r}" for r in args.run))
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
