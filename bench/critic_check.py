"""Does a trained run's critic believe its own returns? For each saved model of an sbx SAC / TD3 run (a ``deepbuilder
train`` or ``reproduce`` seed folder), the smaller critic's value of the first state and the policy's action,
Q(s0, pi(s0)), beside the discounted return that deterministic play from there then got, on a few held-out starts.
A critic far above the returns it leads to is overestimating, and a policy that follows it declines (issue 30).

    .venv/bin/python bench/critic_check.py RUN_SEED_DIR MODEL.zip [MODEL.zip ...] [--algo td3|sac] [--starts 4]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym

import agent.envs  # noqa: F401  (registers the ids)
from agent.reproduce import EVAL_SEED


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("run", type=Path, help="a seed's run folder (its run.json has the env and the discount)")
    ap.add_argument("models", nargs="+", type=Path)
    ap.add_argument("--algo", choices=("sac", "td3"), default="td3")
    ap.add_argument("--starts", type=int, default=4)
    args = ap.parse_args()
    from sbx import SAC, TD3

    meta = json.loads((args.run / "run.json").read_text())
    gamma = float(meta.get("gamma") or 0.99)
    env = gym.make(meta["env_id"], **meta["env_kwargs"])
    learner = {"sac": SAC, "td3": TD3}[args.algo]
    try:
        for path in args.models:
            model = learner.load(str(path))
            qs, returns = [], []
            for seed in range(EVAL_SEED, EVAL_SEED + args.starts):
                obs, _ = env.reset(seed=seed)
                action, _ = model.predict(obs, deterministic=True)
                p = model.policy
                q = p.qf.apply(p.qf_state.params, obs[None].astype(np.float32), action[None].astype(np.float32))
                qs.append(float(np.min(np.asarray(q))))
                rewards, done = [], False
                while not done:
                    obs, r, terminated, truncated, _ = env.step(action)
                    rewards.append(float(r))
                    done = terminated or truncated
                    if not done:
                        action, _ = model.predict(obs, deterministic=True)
                returns.append(sum(r * gamma**k for k, r in enumerate(rewards)))
            print(f"{path}: Q(s0, pi) {np.round(qs, 2).tolist()}, discounted return {np.round(returns, 2).tolist()}, "
                  f"mean Q / mean return {np.mean(qs) / max(np.mean(returns), 1e-9):.2f}")
    finally:
        env.close()
    print(f"\ncommand: .venv/bin/python bench/critic_check.py {args.run} {' '.join(map(str, args.models))} --algo "
          f"{args.algo} --starts {args.starts}")


if __name__ == "__main__":
    main()
