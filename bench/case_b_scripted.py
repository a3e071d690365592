"""Scripted case B policies under each reward: which behaviour a reward pays most for.

A learner that optimises its reward well still prints nothing when the reward pays more for something else. This
script plays hand-written policies in the printing scene (in-process, the scene's defaults: ``ninjaflex``,
``cp4``) on the held-out evaluation seeds and scores every play under every reward at once (the rewards are
client-side functions of the same step info, :mod:`agent.rewards_printing`):

- ``random``: uniform random actions (the reproduce report's random baseline);
- ``constant``: the middle of the action box every action (the reproduce report's constant baseline: with the
  joint action the centre pose, nozzle down 0.25 m over the field's centre; it prints nothing);
- ``columns``: a tower: segments stacked on the first initial block, each 1 cm into the last one (nozzle straight
  down, closed-form IK), until the column leaves the action's range or stops printing, then the next block; after
  the last column it hovers upright 12 cm beside the top of the last segment it printed (or 5 cm over it; the
  first of these poses the action reaches and that does not collide, else the constant action), collecting what
  proximity pays without running into its own tower;
- ``table``: with permission to seed only, one segment per spot of a grid over the play field, on the table (a
  low spread, what the first SAC smoke run learned); the constant action when the spots are used up.

Rewards: ``paper`` (the default), ``paper+printable`` (``{"proximity_when": "printable"}``: proximity paid only
with a printable candidate) and ``original`` (the authors' code's shaping). The reward a learner is given should
rank ``columns`` first.

With ``--mode structure`` (the pose action with ``pose_height: "structure"``: the height value is the candidate's
depth into what lies under it) the columns and the table spread print 1 cm (0.5 cm) deep wherever they stand; every
action meets what lies under it, so there is no hover: the columns' last pose (the shallowest depth over the top)
collides; the constant action prints a column where the field's centre meets a block or free table (with
permission to seed) and nothing where the print head would run into a block beside it.

Run: .venv/bin/python bench/case_b_scripted.py [--episodes 10] [--mode joints|pose|structure]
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
from agent.envs.printing_api import PrintStepInfo
from agent.reproduce import EVAL_SEED
from agent.rewards_printing import PrintRewardTerms, make_print_reward_fn
from simulation.sim.printing_cell import action_at, action_into
from simulation.worker.scenes.printing_spec import PrintingConfig

REWARDS: dict[str, Any] = {"paper": "paper", "paper+printable": {"proximity_when": "printable"},
                           "original": "original"}
POLICIES = ("random", "constant", "columns", "table")
#: ``--mode``: the scene config of each action parameterisation
MODES: dict[str, dict[str, str]] = {"joints": {"action_mode": "joints"}, "pose": {"action_mode": "pose"},
                                    "structure": {"action_mode": "pose", "pose_height": "structure"}}
OVERLAP = 0.01


class Scorer:
    """The env's reward function: scores each step under every reward (``totals``), returns the paper's."""

    def __init__(self) -> None:
        self.fns = {name: make_print_reward_fn(spec) for name, spec in REWARDS.items()}
        self.totals = dict.fromkeys(REWARDS, 0.0)

    def __call__(self, step: PrintStepInfo) -> PrintRewardTerms:
        terms = {name: fn(step) for name, fn in self.fns.items()}
        for name, t in terms.items():
            self.totals[name] += t.total
        return terms["paper"]


class Scripted:
    """The next action of a scripted policy, from the reset's blocks and the last step's info."""

    def __init__(self, policy: str, cfg: PrintingConfig, blocks: list[dict[str, Any]], rng: np.random.Generator):
        self.policy, self.cfg, self.rng = policy, cfg, rng
        self.relative = cfg.pose_height == "structure"
        self.columns = [(b["position"][0], b["position"][1], b["position"][2] + b["size"][2] / 2) for b in blocks]
        cx, cy = cfg.field_center
        sx, sy = cfg.field_size
        self.spots = [(cx + u * sx / 2, cy + v * sy / 2) for u in np.linspace(-0.8, 0.8, 6)
                      for v in np.linspace(-0.8, 0.8, 5)]
        self.pending: tuple[int, float] | None = None  # the column printed on last, and its top after the print
        self.hovers: list[list[float]] = []  # poses beside the last print's top, tried in turn after the columns
        self.hovering = False

    def action(self) -> list[float]:
        h = float(self.cfg.segment_size[2])
        if self.policy == "random":
            return self.rng.uniform(-1, 1, 7).tolist()
        if self.policy == "columns":
            while self.columns:
                x, y, top = self.columns[0]
                try:
                    a = (action_into(self.cfg, x, y, OVERLAP) if self.relative
                         else action_at(self.cfg, x, y, top + h / 2 - OVERLAP))
                except ValueError:  # the column grew out of the action's range
                    self.columns.pop(0)
                    continue
                self.pending = (0, top + h - OVERLAP)
                return a
            self.hovering = bool(self.hovers)
            return self.hovers[0] if self.hovers else [0.0] * 7
        if self.policy == "table" and self.cfg.seed_on_table:
            while self.spots:
                x, y = self.spots.pop(0)
                try:
                    return (action_into(self.cfg, x, y, 0.005) if self.relative
                            else action_at(self.cfg, x, y, h / 2 - 0.005))
                except ValueError:
                    continue
        return [0.0] * 7

    def after(self, info: dict[str, Any]) -> None:
        if self.hovering and (info["collided"] or not info["reachable"]):
            self.hovers.pop(0)
        self.hovering = False
        if self.pending is None:
            return
        k, top = self.pending
        self.pending = None
        if info["printable"] and not info["toolpath_failed"]:
            x, y, _ = self.columns[k]
            self.columns[k] = (x, y, top)
            self.hovers = []
            if self.relative:
                self.hovers.append(action_into(self.cfg, x, y, self.cfg.pose_embed_range[0]))
                return
            for dx, dy, z in ((0.12, 0, top - 0.04), (-0.12, 0, top - 0.04), (0, 0.12, top - 0.04),
                              (0, -0.12, top - 0.04), (0, 0, top + 0.05)):
                try:
                    self.hovers.append(action_at(self.cfg, x + dx, y + dy, z))
                except ValueError:
                    continue
        else:  # this column stopped printing: the next block
            self.columns.pop(k)


def play(env: Any, scorer: Scorer, cfg: PrintingConfig, policy: str, seed: int) -> dict[str, Any]:
    scorer.totals = dict.fromkeys(REWARDS, 0.0)
    _, start = env.reset(seed=seed)
    script = Scripted(policy, cfg, list(start["blocks"]), np.random.default_rng(seed))
    done, info = False, {}
    while not done:
        _, _, terminated, truncated, info = env.step(np.asarray(script.action(), dtype=np.float32))
        script.after(info)
        done = terminated or truncated
    p = info["play"]
    return {"segments": p["final_segments"], "height_gain": p["final_height"] - p["start_height"],
            "area_gain": p["final_covered_area"] - p["start_covered_area"], "collisions": p["collisions"],
            **{f"R_{k}": v for k, v in scorer.totals.items()}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, default=10, help="held-out seeds per policy and setting")
    ap.add_argument("--mode", choices=tuple(MODES), default="joints", help="the action parameterisation")
    args = ap.parse_args()
    print(f"## case B, scripted policies ({args.mode} action), {args.episodes} held-out episodes each "
          f"(seeds {EVAL_SEED}..): mean per play\n")
    print("| seed_on_table | policy | segments | height gain (cm) | covered-area gain (cm^2) | collisions | "
          + " | ".join(f"return, {k}" for k in REWARDS) + " |")
    print("|---|---|---|---|---|---|" + "---|" * len(REWARDS))
    t0 = time.perf_counter()
    for seed_on_table in (True, False):
        config = {**MODES[args.mode], "seed_on_table": seed_on_table}
        cfg = PrintingConfig(**config)
        scorer = Scorer()
        env = gym.make("deepbuilder/PrintingLocal-v0", config=config, reward_fn=scorer)
        try:
            for policy in POLICIES:
                if policy == "table" and not seed_on_table:
                    continue
                rows = [play(env, scorer, cfg, policy, EVAL_SEED + k) for k in range(args.episodes)]
                m = {key: float(np.mean([r[key] for r in rows])) for key in rows[0]}
                print(f"| {'yes' if seed_on_table else 'no'} | {policy} | {m['segments']:.1f} | "
                      f"{m['height_gain'] * 100:.1f} | {m['area_gain'] * 1e4:.0f} | {m['collisions']:.1f} | "
                      + " | ".join(f"{m[f'R_{k}']:.2f}" for k in REWARDS) + " |", flush=True)
        finally:
            env.close()
    print(f"\n{time.perf_counter() - t0:.0f} s; command: .venv/bin/python bench/case_b_scripted.py --episodes "
          f"{args.episodes} --mode {args.mode}")


if __name__ == "__main__":
    main()
