"""Behaviour cloning of the planner's plays alone (issue 35): the goal learner's policy (``--goal-features`` SAC)
fitted to the planned episodes' actions by regression, no reinforcement learning, saved as a run folder that
``bench/brief_learners.py`` and ``deepbuilder design --model`` play. The reference for what the demonstrations
carry to held-out briefs by imitation alone, beside the learners that start from them (``train --buffer``,
``--demo-bc``).

    .venv/bin/python bench/brief_clone.py --episodes data/planned.npz --out runs/clone_s0 [--steps 3000] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch as th


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", required=True, help="planned episodes (deepbuilder precollect --planner)")
    ap.add_argument("--out", required=True, help="the run folder to write (run.json, checkpoint/model.zip)")
    ap.add_argument("--steps", type=int, default=3000, help="regression steps")
    ap.add_argument("--batch", type=int, default=128)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    th.set_num_threads(1)
    th.manual_seed(args.seed)
    np.random.seed(args.seed)

    from agent.demos import Episodes
    from agent.train import TrainConfig, build_model
    from agent.vec import make_vec_env

    side = json.loads(Path(args.episodes).with_suffix(".json").read_text())
    data = Episodes.load(args.episodes)
    kwargs = {k: v for k, v in side["env_kwargs"].items() if k != "session"}
    out = Path(args.out)
    cfg = TrainConfig(algo="sac", env_id=side["env"], run_dir=str(out), env_kwargs=kwargs, goal_features=True,
                      plays=0, seed=args.seed, learning_rate=1e-4, progress_bar=False)
    venv = make_vec_env(cfg.env_id, 1, cfg.env_kwargs, session="clone", seed=args.seed)
    try:
        model: Any = build_model(cfg, venv)
    finally:
        venv.close()
    actor = model.actor
    opt = th.optim.Adam(actor.parameters(), lr=args.lr)
    obs = {k: th.as_tensor(v) for k, v in data.obs.items()}
    target = th.as_tensor(data.actions)
    n, t0, losses = len(target), time.perf_counter(), []
    for _ in range(args.steps):
        idx = th.as_tensor(np.random.randint(0, n, size=min(args.batch, n)))
        loss = ((actor({k: v[idx] for k, v in obs.items()}, deterministic=True) - target[idx]) ** 2).sum(1).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    with th.no_grad():
        full = float(((actor(obs, deterministic=True) - target) ** 2).sum(1).mean())
    (out / "checkpoint").mkdir(parents=True, exist_ok=True)
    model.save(out / "checkpoint" / "model.zip", exclude=["replay_buffer"])
    cfg.save(out / "run.json")
    print(json.dumps({"out": str(out), "transitions": n, "steps": args.steps, "seconds": time.perf_counter() - t0,
                      "loss_first": float(np.mean(losses[:50])), "loss_last": float(np.mean(losses[-50:])),
                      "loss_all": full}))


if __name__ == "__main__":
    main()
