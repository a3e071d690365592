"""Scripted case A policies under each reward preset: which behaviour a reward pays most for.

A learner that optimises its reward well can still build low stacks when the reward pays more for something else.
This script plays hand-written policies with the structure-relative pose action (``--action structure``) on the
held-out evaluation seeds and scores every play under every reward preset at once (the rewards are client-side
functions of the same step info, :mod:`agent.rewards`):

- ``constant``: the middle of the action box every drop (the reproduce report's constant baseline: the field's
  centre, the middle clearance);
- ``tip``: every drop at the tallest stack's top (x, y of the tip observation, ``--observe heights+tip``), the least
  clearance: it stacks
  until the UR10's reach ends the stack, and every drop after that collides;
- ``tip-then-spread``: ``tip`` until the stack has ``--cap`` blocks or a drop collided, then each further block on
  its own free spot of the field (a 4 x 4 grid of drop points away from the stack);
- ``spread``: every block on its own free spot from the first drop (no stack at all).

Run: .venv/bin/python bench/case_a_scripted.py [--episodes 10] [--cap 8]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import agent.envs  # noqa: F401  (registers the ids)
from agent.envs import scene_api
from agent.reproduce import EVAL_SEED
from agent.rewards import PRESETS, make_reward_fn, reward_params

#: drop points (normalised over the field) for blocks set apart from the stack
SPOTS = [(x, y) for x in (-0.75, -0.25, 0.25, 0.75) for y in (-0.75, -0.25, 0.25, 0.75)]


class Scorer:
    """A reward function for the env that also scores each step under every preset (``totals``)."""

    def __init__(self) -> None:
        self.fns = {name: make_reward_fn(reward_params(name)) for name in PRESETS}
        self.totals = dict.fromkeys(PRESETS, 0.0)

    def __call__(self, step: scene_api.StepInfo) -> Any:
        terms = {name: fn(step) for name, fn in self.fns.items()}
        for name, t in terms.items():
            self.totals[name] += t.total
        return terms["paper"]


def play(env: Any, scorer: Scorer, policy: str, seed: int, cap: int) -> dict[str, Any]:
    scorer.totals = dict.fromkeys(PRESETS, 0.0)
    env.reset(seed=seed)
    tip_xy = np.zeros(2)
    stacking = policy in ("tip", "tip-then-spread")
    spots = list(SPOTS)
    info: dict[str, Any] = {}
    collisions = 0
    for _ in range(env.max_drops):
        if policy == "constant":
            xy = np.zeros(2)
        elif stacking:
            xy = tip_xy
        else:
            if not spots:  # every spot taken: a second layer on the spots
                spots = list(SPOTS)
            far = [s for s in spots if np.hypot(*(np.asarray(s) - tip_xy)) > 0.4] or spots
            xy = np.asarray(far[0])
            spots.remove(far[0])
        clearance = 0.0 if policy == "constant" else -1.0
        a = np.array([xy[0], xy[1], clearance, 0.0, 0.0, 0.0], dtype=np.float32)
        obs, _, _, _, info = env.step(a)
        collisions += int(info["collided"])
        if stacking and info["stack_blocks"] > 0:
            tip_xy = obs[-4:-2].astype(np.float64)  # the tip observation: x, y as the action spans the field
        if policy == "tip-then-spread" and stacking and (info["stack_blocks"] >= cap or info["collided"]):
            stacking = False
    return {"blocks": info["stack_blocks"], "collisions": collisions, **scorer.totals}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--cap", type=int, default=8, help="tip-then-spread: stop stacking at this many blocks")
    ap.add_argument("--policies", nargs="+", default=["constant", "tip", "tip-then-spread", "spread"])
    args = ap.parse_args()
    scorer = Scorer()
    env = gym.make("deepbuilder/BlockStackingLocal-v0", reward_fn=scorer, obs_noise_std=0.0, session="scripted",
                   observe="heights+tip", config={"action_mode": "pose", "pose_height": "structure"}).unwrapped
    names = list(PRESETS)
    print(f"## scripted case A policies, structure action, {args.episodes} held-out seeds from {EVAL_SEED}\n")
    print("| policy | final stack (mean) | collisions per play | " + " | ".join(f"return: {n}" for n in names)
          + " | s per play |")
    print("|---|---|---|" + "---|" * len(names) + "---|")
    try:
        for policy in args.policies:
            t0 = time.perf_counter()
            rows = [play(env, scorer, policy, EVAL_SEED + k, args.cap) for k in range(args.episodes)]
            dt = (time.perf_counter() - t0) / args.episodes
            means = {k: float(np.mean([r[k] for r in rows])) for k in ("blocks", "collisions", *names)}
            print(f"| {policy} | {means['blocks']:.2f} | {means['collisions']:.2f} | "
                  + " | ".join(f"{means[n]:.2f}" for n in names) + f" | {dt:.1f} |", flush=True)
    finally:
        env.close()
    print(f"\ncommand: .venv/bin/python bench/case_a_scripted.py --episodes {args.episodes} --cap {args.cap}"
          + (f" --policies {' '.join(args.policies)}" if args.policies != ap.get_default("policies") else ""))


if __name__ == "__main__":
    main()
