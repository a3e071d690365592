"""Learning benchmark: SAC vs. TD3 for a fixed budget of plays, eval tower heights (a benchmark, not a test).

1. pre-collect ``--random-plays`` random plays (or load ``--buffer``),
2. train SAC and TD3 from that buffer for ``--plays`` plays each (paper defaults, in-process scene),
3. evaluate each over ``--eval-episodes`` deterministic episodes, plus a random-policy baseline,
4. write ``<out>/summary.json`` and ``<out>/curves.png`` (SAC | TD3 side by side, like Fig. 4/5).

Target (issue 3): SAC towers of >= 5 blocks within 3000 plays; the paper's SAC reached 3 blocks.

    .venv/bin/python bench/agent_learning.py --random-plays 1000 --plays 3000 --out runs/bench_learning
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import torch
from agent_common import command_line, machine

from agent.evaluate import evaluate, load_policy
from agent.plots import plot_runs
from agent.precollect import collect_random
from agent.train import TrainConfig, train
from agent.vec import make_vec_env

ENV = "deepbuilder/BlockStackingLocal-v0"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--random-plays", type=int, default=1000)
    ap.add_argument("--buffer", default=None, help="an existing pre-collected .npz instead of collecting")
    ap.add_argument("--plays", type=int, default=3000, help="training plays per algorithm")
    ap.add_argument("--algos", default="sac,td3")
    ap.add_argument("--n-envs", type=int, default=2)
    ap.add_argument("--eval-episodes", type=int, default=10)
    ap.add_argument("--checkpoint-every", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="runs/bench_learning")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    summary: dict[str, Any] = {"command": command_line(), "machine": machine(), "started": time.ctime()}

    buffer = args.buffer
    if buffer is None:
        venv = make_vec_env(ENV, args.n_envs, {}, session="bench-random", seed=args.seed)
        try:
            data, figures = collect_random(venv, args.random_plays, seed=args.seed,
                                           plays_csv=out / "random.plays.csv", progress=False)
        finally:
            venv.close()
        buffer = str(data.save(out / "random.npz", meta=figures))
        summary["precollect"] = figures
    summary["random_policy_eval"] = evaluate(None, ENV, {}, episodes=args.eval_episodes)["summary"]

    runs: dict[str, str] = {}
    for algo in args.algos.split(","):
        run_dir = out / algo
        t0 = time.perf_counter()
        cfg = TrainConfig(algo=algo, run_dir=str(run_dir), env_id=ENV, n_envs=args.n_envs, plays=args.plays,
                          seed=args.seed, session=f"bench-{algo}", buffer=buffer,
                          checkpoint_every=args.checkpoint_every, progress_bar=False)
        result = train(cfg, resume=(run_dir / "checkpoint" / "model.zip").exists())
        result["train_seconds"] = time.perf_counter() - t0
        result["eval"] = evaluate(load_policy(run_dir), ENV, {}, episodes=args.eval_episodes)["summary"]
        summary[algo] = result
        runs[algo.upper()] = str(run_dir)
        (out / "summary.json").write_text(json.dumps(summary, indent=2))
    summary["curves"] = str(plot_runs(runs, out / "curves.png"))
    summary["finished"] = time.ctime()
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(f"# {command_line()}  ({machine()})")
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
