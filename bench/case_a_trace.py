"""Drop by drop: where a case A policy aims against the observed tip, and what its critic says there (issue 30).

For a run (``deepbuilder train`` / ``reproduce``, case A with the structure action and ``observe: heights+tip``; its
latest checkpoint), plays on held-out seeds with the deterministic policy; at each drop one line: the tallest stack's
blocks, the observed tip's x, y (the action's units, half fields from the centre), the aim's distance from the tip,
the clearance value, the stack after the drop (C: collided), and the critic's lower value of the policy's drop, of
the same drop on the tip, and of the best of an x, y grid over the field (the policy's other values kept) with that
point's distance from the tip. A policy that leaves a stack it was building shows here as a jump in the distance; a
critic that lures it as a grid maximum far from the tip.

    .venv/bin/python bench/case_a_trace.py RUN [--episodes 2] [--first-seed 100000] [--grid 21]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
for p in (HERE, HERE.parent):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

from case_a_aim import load_tip_run, xy_grid  # noqa: E402  (bench/ on the path)


def trace(run: Path, episodes: int, first_seed: int, grid: int) -> list[str]:
    import gymnasium as gym

    from agent.critic_select import critic_values
    from agent.envs.block_stacking import BlockStackingEnv

    cfg, model, tip_at = load_tip_run(run, "case_a_trace")
    gx, gy = xy_grid(grid)
    env = gym.make(cfg["env_id"], **cfg["env_kwargs"])
    max_drops = env.unwrapped.max_drops if isinstance(env.unwrapped, BlockStackingEnv) else 20
    lines = [f"# {' '.join(['bench/case_a_trace.py', str(run), '--episodes', str(episodes)])}", "",
             "| seed | blocks | tip x, y | aim - tip | clearance | after | Q(policy) | Q(tip) | Q grid max | its "
             "distance from the tip |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    try:
        for seed in range(first_seed, first_seed + episodes):
            obs, _ = env.reset(seed=seed)
            done, info = False, dict[str, Any]()
            while not done:
                a, _ = model.predict(obs, deterministic=True)
                a = np.asarray(a, dtype=np.float32)
                tip = np.asarray(obs[tip_at:tip_at + 2], dtype=np.float32)
                at_tip = a.copy()
                at_tip[:2] = tip
                acts = np.repeat(a[None], len(gx), 0)
                acts[:, 0], acts[:, 1] = gx, gy
                q = critic_values(model, obs, np.concatenate([np.stack([a, at_tip]), acts]).astype(np.float32))
                k = int(np.argmax(q[2:]))
                blocks = round(float(obs[-1]) * max_drops)
                obs, _, term, trunc, info = env.step(a)
                done = term or trunc
                after = f"{info['stack_blocks']}{' C' if info['collided'] else ''}"
                lines.append(f"| {seed} | {blocks} | {tip[0]:+.2f}, {tip[1]:+.2f} | {np.hypot(*(a[:2] - tip)):.3f} | "
                             f"{a[2]:+.2f} | {after} | "
                             f"{q[0]:.2f} | {q[1]:.2f} | {q[2 + k]:.2f} | "
                             f"{np.hypot(gx[k] - tip[0], gy[k] - tip[1]):.2f} |")
    finally:
        env.close()
    return lines


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", type=Path)
    p.add_argument("--episodes", type=int, default=2)
    p.add_argument("--first-seed", type=int, default=100_000)
    p.add_argument("--grid", type=int, default=21, help="x, y values per axis of the critic's grid")
    args = p.parse_args(argv)
    if not (args.run / "run.json").is_file():
        print(f"case_a_trace: expected a run folder with run.json, got {args.run}", file=sys.stderr)
        return 2
    print("\n".join(trace(args.run, args.episodes, args.first_seed, args.grid)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
