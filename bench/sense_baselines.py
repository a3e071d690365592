"""Both cases measured so that a fixed pattern cannot pass: learned policies beside random, the best constant
action and a scripted oracle that reads the state, on held-out seeds, and (case B) a sweep of one block over the
field (issue 30).

Case A (``--case a``): the structure-relative pose action with the tip observation (``--observe heights+tip``), the
``net`` reward; the empty field (the paper's) or ``--stacks MIN MAX`` stacks already standing (``initial_stacks``,
1-3 blocks each), where building on what stands is the best move. Reported: the final and the largest stack (the
tightened measure: flat layers, only the bottom block on the field), collisions, return. The oracle drops every
block on the tallest stack's top.

Case B (the default):
Every policy plays the structure-relative pose action (``--action structure``) on the same held-out evaluation
seeds (``agent.reproduce.EVAL_SEED`` ..). Reported per policy (median with a 95 % bootstrap interval over the
episodes, and means): the tallest connected structure inside the play field (height, segments, whether on a block),
the segments on the initial blocks and on the table, the share of the printed volume outside the field, the
segments printed. The best constant is searched by the cross-entropy method on ``--select`` training seeds (0, 1,
..) and scored on the held-out ones (``agent.baselines.best_constant``). The sweep places one block in turn at each
point of a ``--grid`` x ``--grid`` grid over the field (seed 0 otherwise) and counts where each policy builds on it
(>= ``--build`` segments on the block) -- a fixed aim builds only where the block happens to stand under it.

``--run LABEL=RUN_DIR`` adds a trained policy (its run.json's env kwargs, in this process); every policy is played
with the first run's env kwargs when there is one (its observation), else the structure action with ``heights16``.

Run: .venv/bin/python bench/sense_baselines.py [--case a [--stacks 1 3]] [--no-seed] [--episodes 20] [--select 2]
     [--grid 5] [--run TD3=runs/x/td3_s0 ...] [--out bench/results/case_b_sense.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import agent.envs  # noqa: F401  (registers the ids)
from agent.baselines import (
    CemResult,
    ConstantPolicy,
    ModelPolicy,
    Policy,
    PrintOracle,
    RandomPolicy,
    StackOracle,
    best_constant,
    block_sweep,
    rows_of,
    sweep_positions,
)
from agent.cases import CASE_A, CASE_B, Case
from agent.reproduce import EVAL_SEED
from agent.reproduce_report import interval
from simulation.worker.scenes.printing_spec import PrintingConfig

COLUMNS_A = (("final_stack_blocks", "final stack (blocks)", 1.0), ("max_stack_blocks", "largest stack (blocks)", 1.0),
             ("collisions", "collisions", 1.0), ("return", "return", 1.0))
COLUMNS = (("tallest_height_m", "tallest structure in the field (cm)", 100.0),
           ("tallest_segments", "its segments", 1.0),
           ("segments_on_blocks", "segments on blocks", 1.0),
           ("segments_on_table", "segments on the table", 1.0),
           ("final_segments", "segments printed", 1.0),
           ("outside_share", "volume outside the field (%)", 100.0))


def env_kwargs(args: argparse.Namespace, runs: dict[str, Path]) -> dict[str, Any]:
    if args.case == "a":
        config: dict[str, Any] = {"action_mode": "pose", "pose_height": "structure"}
        if args.stacks:
            config.update(initial_stacks=list(args.stacks))
        return {"config": config, "observe": "heights+tip", "reward": "net"}
    if runs:
        first = next(iter(runs.values()))  # a run folder, or a model inside one (snapshots/play_N.zip)
        run = json.loads(((first if first.is_dir() else first.parent.parent) / "run.json").read_text())
        kw = {k: v for k, v in run["env_kwargs"].items() if k not in ("manager_url", "token", "session", "backend")}
        kw.setdefault("config", {})
        kw["config"] = {**kw["config"], "seed_on_table": not args.no_seed}
        return kw
    return {"config": {"action_mode": "pose", "pose_height": "structure", "encoder": "heights16",
                       "seed_on_table": not args.no_seed}, "reward": {"proximity_when": "printable"}}


def cell(rows: list[dict[str, Any]], key: str, scale: float) -> str:
    x = np.array([float(r[key]) for r in rows]) * scale
    med, lo, hi = interval(x, "median")
    return f"{med:.1f} [{lo:.1f}, {hi:.1f}] ({x.mean():.1f})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", choices=("a", "b"), default="b")
    ap.add_argument("--stacks", type=int, nargs=2, default=None, metavar=("MIN", "MAX"),
                    help="case a: stacks already standing at the reset (initial_stacks)")
    ap.add_argument("--no-seed", action="store_true", help="without permission to seed (seed_on_table false)")
    ap.add_argument("--episodes", type=int, default=20, help="held-out seeds")
    ap.add_argument("--select", type=int, default=2, help="training seeds per constant action in the search")
    ap.add_argument("--iterations", type=int, default=5, help="cross-entropy rounds")
    ap.add_argument("--population", type=int, default=12, help="constant actions per round")
    ap.add_argument("--score", default=None, help="the column the constant is searched by (default: "
                    "tallest_height_m with seeding, segments_on_blocks without)")
    ap.add_argument("--grid", type=int, default=5, help="sweep positions per side (0: no sweep)")
    ap.add_argument("--build", type=int, default=8, help="sweep: segments on the block that count as building")
    ap.add_argument("--run", action="append", default=[], metavar="LABEL=RUN_DIR", help="a trained policy")
    ap.add_argument("--constant-from", default=None, metavar="JSON", help="take the best constant from an earlier "
                    "--out file instead of searching it again")
    ap.add_argument("--out", default=None, help="write every row as JSON")
    args = ap.parse_args()
    runs = {item.partition("=")[0]: Path(item.partition("=")[2]) for item in args.run}
    kw = env_kwargs(args, runs)
    case: Case = CASE_A if args.case == "a" else CASE_B
    local, columns = case.local_env, COLUMNS_A if args.case == "a" else COLUMNS
    size = 6 if args.case == "a" else 7
    cfg = PrintingConfig(**kw["config"]) if args.case == "b" else None
    score = args.score or ("final_stack_blocks" if args.case == "a" else
                           "segments_on_blocks" if args.no_seed else "tallest_height_m")
    t0 = time.perf_counter()
    env = gym.make(local, **kw)
    seeds = [EVAL_SEED + k for k in range(args.episodes)]
    try:
        if args.constant_from:
            saved = json.loads(Path(args.constant_from).read_text())["cem"]
            cem = CemResult(np.asarray(saved["action"], dtype=np.float32), float(saved["score"]),
                            tuple(tuple(h) for h in saved["history"]))
        else:
            print(f"searching the best constant by {score} on training seeds 0..{args.select - 1}", file=sys.stderr)
            cem = best_constant(env, case, list(range(args.select)), score, size=size, iterations=args.iterations,
                                population=args.population,
                                progress=lambda i, m, b: print(f"  round {i}: mean {m:.3f}, best {b:.3f}",
                                                               file=sys.stderr))
        oracle: Policy = StackOracle() if cfg is None else PrintOracle(cfg)
        policies: list[Policy] = [RandomPolicy(size, seed=0), ConstantPolicy(np.zeros(size)), oracle]
        best = ConstantPolicy(cem.action)
        best.name = "best constant"
        policies.insert(2, best)
        policies[1].name = "middle constant"
        from agent.evaluate import load_policy

        for label, rd in runs.items():
            policies.append(ModelPolicy(load_policy(rd), name=label))
        rows = {p.name: rows_of(env, p, seeds, case) for p in policies}
    finally:
        env.close()
    sweep: dict[str, list[dict[str, Any]]] = {}
    if args.grid > 0 and cfg is not None:
        def make(positions: list[tuple[float, float, float]]) -> Any:
            return gym.make(local, **{**kw, "config": {**kw["config"], "block_positions": positions}})

        swept = [p for p in policies if p.name != "random"]
        sweep = block_sweep(make, swept, sweep_positions(cfg, args.grid), case, seed=0)
    setting = (f"stacks standing {args.stacks}" if args.stacks else "the empty field") if args.case == "a" else (
        "no seeding" if args.no_seed else "seeding allowed")
    print(f"## case {args.case.upper()}, {setting}: {args.episodes} held-out seeds (from {EVAL_SEED}); median "
          "[95 % bootstrap] (mean)\n")
    print(f"best constant (by {score} on seeds 0..{args.select - 1}, {args.iterations} x {args.population}): "
          f"{np.round(cem.action, 3).tolist()}, training score {cem.score:.3f}\n")
    print("| policy | " + " | ".join(h for _, h, _ in columns) + " |")
    print("|---|" + "---|" * len(columns))
    for name, rs in rows.items():
        print(f"| {name} | " + " | ".join(cell(rs, k, s) for k, _, s in columns) + " |")
    if sweep:
        n = args.grid ** 2
        print(f"\nsweep: one block at each of {n} positions over the field (seed 0 otherwise)\n")
        print(f"| policy | positions with >= {args.build} segments on the block | segments on the block (mean) | "
              "tallest structure (cm, mean) |")
        print("|---|---|---|---|")
        for name, rs in sweep.items():
            built = sum(r["segments_on_blocks"] >= args.build for r in rs)
            print(f"| {name} | {built} / {n} | {np.mean([r['segments_on_blocks'] for r in rs]):.2f} | "
                  f"{100 * np.mean([r['tallest_height_m'] for r in rs]):.1f} |")
    print(f"\n{time.perf_counter() - t0:.0f} s; command: .venv/bin/python bench/sense_baselines.py --case {args.case}"
          + (f" --stacks {args.stacks[0]} {args.stacks[1]}" if args.stacks else "")
          + (" --no-seed" if args.no_seed else "") + f" --episodes {args.episodes} --select {args.select} --grid "
          f"{args.grid}" + (f" --constant-from {args.constant_from}" if args.constant_from else "")
          + "".join(f" --run {r}" for r in args.run))
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps({"cem": {"action": cem.action.tolist(), "score": cem.score,
                                                      "history": cem.history}, "rows": rows, "sweep": sweep},
                                             indent=1))


if __name__ == "__main__":
    main()
