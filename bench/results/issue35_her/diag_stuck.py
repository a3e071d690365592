"""Mean actions of a trained goal model on held-out canopy seeds, step by step: why a play prints nothing.

Run (a tree of code 90a5646): python bench/results/issue35_her/diag_stuck.py /work/runs/gf_pilot/her_s0
"""

import sys

import gymnasium as gym
import numpy as np

import agent.envs  # noqa: F401  (registration)
from agent import briefs
from agent.evaluate import load_policy

model = load_policy(sys.argv[1])
env = gym.make("deepbuilder/PrintingGoalLocal-v0", briefs=[briefs.load("canopy-heldout")],
               config={"material": "ninjaflex"}).unwrapped
for seed in (100000, 100002, 100005):
    obs, info = env.reset(seed=seed)
    print("seed", seed, "goal", info["goal"].get("params"))
    for _ in range(4):
        action, _ = model.predict(obs, deterministic=True)
        obs, _, _, _, step = env.step(action)
        print("  action", np.round(action, 2), {k: step.get(k) for k in (
            "printable", "printability_reason", "toolpath_failed", "collided", "tcp_tilt", "segment_count")})
