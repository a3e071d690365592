"""Trained goal learners on held-out briefs (issue 35), several training seeds per arm: each run's model plays every
brief on the held-out seeds (from 100000, as ``bench/brief_baselines.py``); reported per arm and brief, the success
rate of each training seed, their median with a 95 % percentile-bootstrap interval over the seeds, the pooled rate
with its Wilson interval, and the median segments; with ``--pair A,B`` the per-seed difference A - B (same training
seeds) and the ratio of the medians.

An arm is ``LABEL=PATTERN`` with ``{seed}`` in the run folder's path; ``--at N`` plays the model kept at play N
(``RUN/at_N``, a folder with run.json and checkpoint/model.zip) instead of the run's last checkpoint. Each arm plays
the goal env with its runs' observation and scene config (run.json), ``--config`` over it.

Run: .venv/bin/python bench/brief_learners.py --arm HER=runs/her_s{seed} --arm SAC=runs/sac_s{seed} --seeds 0-4
     [--at 500] [--briefs held_out:column,held_out:canopy] [--episodes 20] [--pair HER,SAC]
     [--stochastic | --resample-on-fail | --step-on-fail] [--out bench/results/brief_learners.json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import agent.envs  # noqa: F401  (registration)
from agent import briefs as briefs_mod
from agent.baselines import ModelPolicy, StepOnFail
from agent.critic_select import CriticSelect
from agent.evaluate import load_policy
from agent.goal_baselines import HELD_OUT_SEED, brief_rows, wilson
from agent.reproduce_report import interval


def seeds_of(text: str) -> list[int]:
    """``"0-4"`` or ``"0,2,5"`` -> the seeds."""
    if "-" in text and "," not in text:
        lo, hi = (int(v) for v in text.split("-"))
        return list(range(lo, hi + 1))
    return [int(v) for v in text.split(",")]


def arm_kwargs(run: Path, config: dict[str, Any]) -> dict[str, Any]:
    """The goal env's kwargs of a run (its run.json's ``observe`` and ``config``, ``config`` over them; not its
    briefs, reward or episode length): the observation its model was trained on."""
    trained = json.loads((run / "run.json").read_text()).get("env_kwargs", {})
    out: dict[str, Any] = {"config": {**trained.get("config", {}), **config}}
    if trained.get("observe"):
        out["observe"] = trained["observe"]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--arm", action="append", required=True, metavar="LABEL=PATTERN")
    ap.add_argument("--seeds", default="0-4")
    ap.add_argument("--at", type=int, default=None, help="the model kept at this play (RUN/at_N)")
    ap.add_argument("--briefs", default="held_out:column,held_out:canopy")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--config", default='{"material": "ninjaflex"}')
    ap.add_argument("--pair", default=None, metavar="A,B")
    ap.add_argument("--stochastic", action="store_true", help="sample the policies' actions (SAC's squashed "
                    "Gaussian; torch seeded 0) instead of their means")
    ap.add_argument("--resample-on-fail", action="store_true", help="the mean actions, but a sampled one after a "
                    "step that printed nothing (agent.baselines.ModelPolicy)")
    ap.add_argument("--step-on-fail", action="store_true", help="the mean actions, the print moved a cell and "
                    "farther after a step that printed nothing (agent.baselines.StepOnFail)")
    ap.add_argument("--critic-select", default=None, metavar="K,SIGMA,ITERS", help="the mean action chosen by the "
                    "model's critic among it and K candidates around it (agent.critic_select.CriticSelect)")
    ap.add_argument("--out", default="bench/results/brief_learners.json")
    args = ap.parse_args()
    select: tuple[int, float, int] | None = None
    try:
        if args.critic_select:
            k, sigma, its = args.critic_select.split(",")
            select = (int(k), float(sigma), int(its))
    except ValueError:
        ap.error(f"expected --critic-select K,SIGMA,ITERS (e.g. 64,0.1,2), got {args.critic_select}")
    if args.step_on_fail and (args.stochastic or args.resample_on_fail):
        ap.error("expected one retry: --step-on-fail, --resample-on-fail or --stochastic, got more")
    arms = dict(a.split("=", 1) for a in args.arm)
    seeds, chosen = seeds_of(args.seeds), briefs_mod.select(args.briefs)
    episodes = list(range(HELD_OUT_SEED, HELD_OUT_SEED + args.episodes))
    rows: list[dict[str, Any]] = []
    if args.stochastic or args.resample_on_fail:
        import torch

        torch.manual_seed(0)
    for brief in chosen:
        for label, pattern in arms.items():
            env: Any = gym.make("deepbuilder/PrintingGoalLocal-v0", briefs=[brief],
                                **arm_kwargs(Path(pattern.format(seed=seeds[0])), json.loads(args.config))).unwrapped
            try:
                for seed in seeds:
                    run = Path(pattern.format(seed=seed))
                    if args.at is not None:
                        run = run / f"at_{args.at}"
                    model = load_policy(run)
                    if select:
                        model = CriticSelect(model, select[0], select[1], select[2], seed=seed)
                    policy: Any = ModelPolicy(model, name=label, deterministic=not args.stochastic,
                                              resample_on_fail=args.resample_on_fail)
                    if args.step_on_fail:
                        policy = StepOnFail(policy)
                        policy.name = label
                    rows += [{**r, "arm": label, "train_seed": seed} for r in brief_rows(env, policy, episodes)]
            finally:
                env.close()
    table = []
    for brief in chosen:
        for label in arms:
            rs = [r for r in rows if r["arm"] == label and r["brief"] == brief.name]
            per_seed = np.array([np.mean([r["success"] for r in rs if r["train_seed"] == s]) for s in seeds])
            med, lo, hi = interval(per_seed, "median")
            k = int(sum(r["success"] for r in rs))
            plo, phi = wilson(k, len(rs))
            table.append({"brief": brief.name, "arm": label, "per_seed": per_seed.round(3).tolist(), "median": med,
                          "median_lo": lo, "median_hi": hi, "pooled": k / len(rs), "pooled_lo": plo,
                          "pooled_hi": phi, "segments": float(np.median([r["segments"] for r in rs]))})
    at = (f"at play {args.at}" if args.at is not None else "last checkpoint") + (
        ", sampled actions" if args.stochastic else ", the mean actions" + (
            ", sampled after a step that printed nothing" if args.resample_on_fail else
            ", moved a cell and farther after a step that printed nothing" if args.step_on_fail else "")) + (
        f", chosen by the critic ({args.critic_select})" if args.critic_select else "")
    print(f"### {at}; {len(seeds)} training seeds x {args.episodes} held-out episodes per brief\n")
    print("| brief | arm | success per training seed | median [95 % CI] | pooled [Wilson 95 %] | segments |")
    print("|---|---|---|---|---|---|")
    for t in table:
        print(f"| {t['brief']} | {t['arm']} | {', '.join(f'{v:.2f}' for v in t['per_seed'])} | {t['median']:.2f} "
              f"[{t['median_lo']:.2f}, {t['median_hi']:.2f}] | {t['pooled']:.2f} [{t['pooled_lo']:.2f}, "
              f"{t['pooled_hi']:.2f}] | {t['segments']:.1f} |")
    pairs = []
    if args.pair:
        a, b = args.pair.split(",")
        for brief in chosen:
            ta, tb = ({t["arm"]: t for t in table if t["brief"] == brief.name}[x] for x in (a, b))
            diff = np.array(ta["per_seed"]) - np.array(tb["per_seed"])
            mean_diff = float(diff.mean())
            ratio = ta["median"] / tb["median"] if tb["median"] > 0 else float("inf")
            pairs.append({"brief": brief.name, "a": a, "b": b, "diff_per_seed": diff.round(3).tolist(),
                          "mean_diff": mean_diff, "higher_on": int((diff > 0).sum()), "ratio_of_medians": ratio})
            print(f"\n{brief.name}: {a} - {b} per seed {', '.join(f'{d:+.2f}' for d in diff)} (mean "
                  f"{mean_diff:+.2f}, higher on {int((diff > 0).sum())} of {len(diff)}); ratio of medians "
                  f"{ratio:.2f}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"command": "bench/brief_learners.py " + " ".join(
        f"--{k} {v}" for k, v in vars(args).items() if v is not None), "episodes": episodes, "seeds": seeds,
        "table": table, "pairs": pairs, "rows": rows}, indent=2, default=float))
    print(f"\nwrote {out}\ncommand: .venv/bin/python bench/brief_learners.py " + " ".join(
        f"--arm {a}" for a in args.arm) + f" --seeds {args.seeds}" + (f" --at {args.at}" if args.at else "")
        + f" --briefs {args.briefs} --episodes {args.episodes}" + (f" --pair {args.pair}" if args.pair else "")
        + (" --stochastic" if args.stochastic else "") + (" --resample-on-fail" if args.resample_on_fail else "")
        + (" --step-on-fail" if args.step_on_fail else "")
        + (f" --critic-select {args.critic_select}" if args.critic_select else ""))


if __name__ == "__main__":
    main()
