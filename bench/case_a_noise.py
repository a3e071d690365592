"""Case A's decline, checked without a learner: what a stacking policy earns under the action noise a learner
samples with (issue 30).

SAC trains on sampled actions. If the return of a stacking policy falls with that noise while a policy that
builds low does not, a learner that maximises its return under its own noise drifts toward low stacks, and its
mean action (what the evaluation plays) follows. This script plays two scripted policies with Gaussian noise of
std ``sigma`` added to every action value (clipped to [-1, 1]), on the held-out seeds, with the structure-relative
pose action, the tip observation and the ``net`` reward:

- ``oracle``: every drop on the tallest stack's top, the least clearance (``agent.baselines.StackOracle``);
- ``low``: the oracle until the stack has ``--cap`` blocks, then each block on its own free spot of the field.

With ``--success-stack N`` a play ends as a success once the stack has N blocks (the env's ``success_stack``):
no drop after the robot's reach is penalised.

Run: .venv/bin/python bench/case_a_noise.py [--episodes 5] [--sigmas 0 0.05 0.1 0.2 0.3] [--cap 3]
     [--success-stack 11]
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
from agent.baselines import StackOracle
from agent.reproduce import EVAL_SEED

#: drop points (normalised over the field) for blocks set apart from the stack
SPOTS = [(x, y) for x in (-0.75, -0.25, 0.25, 0.75) for y in (-0.75, -0.25, 0.25, 0.75)]


def play(env: Any, policy: str, sigma: float, seed: int, cap: int) -> dict[str, float]:
    rng = np.random.default_rng(seed)
    obs, info = env.reset(seed=seed)
    oracle = StackOracle()
    oracle.reset(obs, info)
    spots = list(SPOTS)
    ret = 0.0
    for _ in range(env.unwrapped.max_drops):
        a = oracle.act(obs)
        if policy == "low" and info.get("stack_blocks", 0) >= cap:
            far = [s for s in spots if np.hypot(s[0] - a[0], s[1] - a[1]) > 0.4] or spots or SPOTS
            a = np.array([far[0][0], far[0][1], -1.0, 0, 0, 0], dtype=np.float32)
            if far[0] in spots:
                spots.remove(far[0])
        a = np.clip(a + rng.normal(0.0, sigma, a.shape), -1.0, 1.0).astype(np.float32)
        obs, r, terminated, truncated, info = env.step(a)
        ret += float(r)
        if terminated or truncated:
            break
    p = info["play"]
    return {"return": ret, "stack": float(p["final_stack_blocks"]), "collisions": float(p["collisions"])}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--sigmas", type=float, nargs="+", default=[0.0, 0.05, 0.1, 0.2, 0.3])
    ap.add_argument("--cap", type=int, default=3, help="low: the stack it stops at")
    ap.add_argument("--success-stack", type=int, default=None, help="end a play as a success at this stack")
    ap.add_argument("--reward", default="net", help="a preset name or JSON of agent.rewards.RewardParams")
    args = ap.parse_args()
    reward = json.loads(args.reward) if args.reward.lstrip().startswith("{") else args.reward
    env = gym.make("deepbuilder/BlockStackingLocal-v0", observe="heights+tip", obs_noise_std=0.0, reward=reward,
                   config={"action_mode": "pose", "pose_height": "structure"}, success_stack=args.success_stack)
    t0 = time.perf_counter()
    print(f"## case A under action noise: {args.episodes} held-out seeds (from {EVAL_SEED}), mean per play\n")
    print("| sigma | oracle: return | oracle: final stack | oracle: collisions | low: return | low: final stack | "
          "low: collisions |")
    print("|---|---|---|---|---|---|---|")
    try:
        for sigma in args.sigmas:
            m = {}
            for policy in ("oracle", "low"):
                rows = [play(env, policy, sigma, EVAL_SEED + k, args.cap) for k in range(args.episodes)]
                m[policy] = {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}
            print(f"| {sigma:.2f} | " + " | ".join(f"{m[p]['return']:.2f} | {m[p]['stack']:.1f} | "
                                                  f"{m[p]['collisions']:.1f}" for p in ("oracle", "low")) + " |",
                  flush=True)
    finally:
        env.close()
    print(f"\n{time.perf_counter() - t0:.0f} s; command: .venv/bin/python bench/case_a_noise.py --episodes "
          f"{args.episodes} --sigmas {' '.join(str(s) for s in args.sigmas)} --cap {args.cap} --reward '{args.reward}'"
          + (f" --success-stack {args.success_stack}" if args.success_stack else ""))


if __name__ == "__main__":
    main()
