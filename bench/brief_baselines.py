"""Building to a brief (issue 35): per brief, on held-out seeds (from 100000), random actions, the best constant
action (the cross-entropy method on training seeds 0.., scored on the held-out ones; and the best constant in the
goal's frame, ``anchored_constant``: a fixed offset from where the goal lacks, the constant of a ``--goal-anchor``
learner), the brief family's scripted
policy, the planner on the true model (snapshot / restore), and any trained goal-env runs. Reported per policy and
brief: the exact check's success rate with a Wilson 95 % interval, the median distance, actions, segments and
simulated actions (the planner's trials and committed acts; for the others their actions).

Every policy plays the goal env in this process (``deepbuilder/PrintingGoalLocal-v0``, the structure-relative
pose action, ``heights16``), or on the instance manager at ``--manager-url`` (``deepbuilder/PrintingGoal-v0``; the
token from ``$DEEPBUILDER_TOKEN``); ``--run LABEL=RUN_DIR`` adds a trained run (its run.json's env kwargs but the
briefs). ``--step-on-fail`` also plays the scripted policy and each constant with
:class:`agent.baselines.StepOnFail` (the print moved a cell and farther after one that printed nothing; the retry
``bench/brief_learners.py --step-on-fail`` gives a learner). ``--instances N`` gives the planner N - 1 helper envs
that share its trials (the same plan; in parallel on the manager, taking turns in this process): ``seconds`` has the
planner's wall time per brief.

Run: .venv/bin/python bench/brief_baselines.py [--briefs held_out:column,held_out:canopy] [--episodes 10]
     [--select 2] [--no-constant] [--policies planner] [--population 8 --iterations 2] [--score check]
     [--restarts 2 --planner-seed 0] [--beam 12] [--instances 2 --manager-url http://127.0.0.1:8000]
     [--run HER=runs/her/s0 ...] [--step-on-fail] [--out bench/results/brief_baselines.json]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from functools import partial
from pathlib import Path
from typing import Any

import gymnasium as gym

import agent.envs  # noqa: F401  (registration)
from agent import briefs as briefs_mod
from agent.baselines import ConstantPolicy, ModelPolicy, RandomPolicy, StepOnFail
from agent.goal_anchor import AnchoredConstantPolicy
from agent.goal_baselines import HELD_OUT_SEED, BriefOracle, best_constant_goal, brief_rows, summary
from agent.planner import CemPlanner

POLICIES = ("random", "scripted", "best_constant", "anchored_constant", "planner")


def per_segment(rows: list[dict[str, Any]], brief: str, policy: str) -> float:
    """The simulated actions of every play of ``policy`` on ``brief`` over the segments they built (NaN: none)."""
    mine = [r for r in rows if r["brief"] == brief and r["policy"] == policy]
    built = sum(r["segments"] for r in mine)
    return sum(r["simulated"] for r in mine) / built if built else float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("--briefs", default="held_out:column,held_out:canopy")
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--select", type=int, default=2, help="training seeds per constant of the CEM search")
    ap.add_argument("--no-constant", action="store_true")
    ap.add_argument("--policies", default=",".join(POLICIES),
                    help=f"which of {', '.join(POLICIES)} to play (comma-separated; trained runs always)")
    ap.add_argument("--population", type=int, default=8)
    ap.add_argument("--iterations", type=int, default=2)
    ap.add_argument("--score", choices=("check", "goal"), default="check",
                    help="the planner's score: the exact check plus the goal vectors, or the goal vectors alone")
    ap.add_argument("--restarts", type=int, default=2, help="the planner's plans again from the reset on failure")
    ap.add_argument("--planner-seed", type=int, default=0, help="the planner's sampling seed")
    ap.add_argument("--beam", type=int, default=12,
                    help="the width of the planner's beam over partial builds for shape briefs (0: the CEM alone)")
    ap.add_argument("--instances", type=int, default=1, help="the planner's scenes (its env and N - 1 helpers)")
    ap.add_argument("--manager-url", default=None, help="play on this instance manager instead of in this process")
    ap.add_argument("--config", default='{"material": "ninjaflex"}')
    ap.add_argument("--run", action="append", default=[], metavar="LABEL=RUN_DIR")
    ap.add_argument("--step-on-fail", action="store_true", help="also play the scripted policy and each constant with "
                    "the print moved after one that printed nothing (agent.baselines.StepOnFail)")
    ap.add_argument("--out", default="bench/results/brief_baselines.json")
    args = ap.parse_args()
    wanted = {p.strip() for p in args.policies.split(",") if p.strip()}
    if not wanted <= set(POLICIES):
        ap.error(f"expected --policies of {', '.join(POLICIES)}, got {args.policies!r}")
    if args.instances < 1:
        ap.error(f"expected --instances 1 or more, got {args.instances}")
    chosen = briefs_mod.select(args.briefs)
    seeds = list(range(HELD_OUT_SEED, HELD_OUT_SEED + args.episodes))
    rows: list[dict[str, Any]] = []
    timings: dict[str, float] = {}

    def make(brief: Any, k: int) -> Any:
        kwargs: dict[str, Any] = {"briefs": [brief], "config": json.loads(args.config)}
        if args.manager_url is None:
            return gym.make("deepbuilder/PrintingGoalLocal-v0", **kwargs).unwrapped
        return gym.make("deepbuilder/PrintingGoal-v0", manager_url=args.manager_url,
                        token=os.environ.get("DEEPBUILDER_TOKEN"), session=f"brief-baselines-{brief.name}-{k}",
                        **kwargs).unwrapped

    for brief in chosen:
        env: Any = make(brief, 1)
        helpers: list[Any] = []
        try:
            policies: list[Any] = [p for p in (RandomPolicy(7, 0), BriefOracle(env.scene_cfg)) if p.name in wanted]
            if not args.no_constant and "best_constant" in wanted:
                t0 = time.perf_counter()
                const = ConstantPolicy(best_constant_goal(env, list(range(args.select))))
                const.name = "best_constant"
                timings[f"cem_constant_{brief.name}"] = time.perf_counter() - t0
                policies.append(const)
            if not args.no_constant and "anchored_constant" in wanted:  # the constant of a --goal-anchor learner
                t0 = time.perf_counter()
                cells = env.goal_cells()
                best = best_constant_goal(env, list(range(args.select)),
                                          policy_of=partial(AnchoredConstantPolicy, cells=cells))
                anchored = AnchoredConstantPolicy(best, cells)
                anchored.name = "anchored_constant"
                timings[f"cem_anchored_constant_{brief.name}"] = time.perf_counter() - t0
                policies.append(anchored)
            for item in args.run:
                label, _, run_dir = item.partition("=")
                from agent.evaluate import load_policy

                policies.append(ModelPolicy(load_policy(run_dir), name=label))
            if args.step_on_fail:
                policies += [StepOnFail(p) for p in policies
                             if p.name in ("scripted", "best_constant", "anchored_constant")]
            for policy in policies:
                t0 = time.perf_counter()
                rows += brief_rows(env, policy, seeds)
                timings[f"{policy.name}_{brief.name}"] = time.perf_counter() - t0
            if "planner" in wanted:
                helpers += [make(brief, k) for k in range(2, args.instances + 1)]
                with CemPlanner(env, population=args.population, iterations=args.iterations, score=args.score,
                                restarts=args.restarts, seed=args.planner_seed, helpers=helpers,
                                beam=args.beam) as planner:
                    t0 = time.perf_counter()
                    rows += [planner.plan(s).row(s) for s in seeds]
                    timings[f"planner_{brief.name}"] = time.perf_counter() - t0
        finally:
            for h in helpers:
                h.close()
            env.close()
    table = summary(rows)
    for r in table:
        r["simulated_per_segment"] = per_segment(rows, r["brief"], r["policy"])
    print("| brief | policy | success [95 % CI] | distance | actions | segments | simulated actions | "
          "simulated per segment |")
    print("|---|---|---|---|---|---|---|---|")
    for r in table:
        print(f"| {r['brief']} | {r['policy']} | {r['success']:.2f} [{r['success_lo']:.2f}, {r['success_hi']:.2f}] "
              f"| {r['distance']:.3f} | {r['actions']:.1f} | {r['segments']:.1f} | {r['simulated']:.1f} "
              f"| {r['simulated_per_segment']:.1f} |")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"command": " ".join(["bench/brief_baselines.py", *[f"{k}={v}" for k, v in
                                                                                  vars(args).items()]]),
                               "episodes": args.episodes, "seeds": seeds, "summary": table, "rows": rows,
                               "seconds": timings}, indent=2))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
