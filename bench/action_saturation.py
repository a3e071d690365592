"""Where a policy's deterministic actions sit in the action box: saturated at its bounds, or inside (issue 30).

A SAC / TD3 actor squashes its output with tanh; a mean driven past the bound sits at +-1, where tanh's gradient
vanishes and the policy stays. For each run folder (its final model, or a ``model.zip`` inside a run folder), this
plays ``--episodes`` deterministic episodes on held-out seeds through the run's own env (run.json) and prints, per
action value, the mean and the share of values with ``|a| > --bound``, beside the episode's score (case A: the final
stack; case B: segments printed).

Run: .venv/bin/python bench/action_saturation.py RUN [RUN ...] [--episodes 5] [--seed 100000] [--bound 0.95]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def saturation(model_path: Path, episodes: int, seed: int, bound: float) -> dict[str, object]:
    """The run's deterministic actions over ``episodes`` plays: per-value mean and saturated share, and the scores."""
    import gymnasium as gym

    import agent.envs  # noqa: F401  (registration)
    from agent.cases import case_of
    from agent.evaluate import load_policy

    run_dir = model_path if model_path.is_dir() else model_path.parent.parent
    cfg = json.loads((run_dir / "run.json").read_text())
    model = load_policy(model_path)
    case = case_of(cfg["env_id"])
    env = gym.make(cfg["env_id"], **cfg["env_kwargs"])
    actions: list[np.ndarray] = []
    scores: list[float] = []
    try:
        for ep in range(episodes):
            obs, _ = env.reset(seed=seed + ep)
            done = False
            info: dict = {}
            while not done:
                action, _ = model.predict(obs, deterministic=True)
                actions.append(np.asarray(action, dtype=np.float64).ravel())
                obs, _, terminated, truncated, info = env.step(action)
                done = terminated or truncated
            row = case.eval_row(info.get("play", {}))
            scores.append(float(row[case.score]))
    finally:
        env.close()
    a = np.stack(actions)
    return {"run": str(model_path), "actions": len(a), "mean": a.mean(axis=0).round(2).tolist(),
            "saturated": (np.abs(a) > bound).mean(axis=0).round(2).tolist(),
            "saturated_all": float((np.abs(a) > bound).mean()), "score": float(np.mean(scores))}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", type=Path, help="run folders (final model) or model.zip files in run folders")
    p.add_argument("--episodes", type=int, default=5)
    p.add_argument("--seed", type=int, default=100000, help="the first held-out seed (reproduce's)")
    p.add_argument("--bound", type=float, default=0.95, help="|a| above this counts as saturated")
    args = p.parse_args()
    print(f"# {' '.join(sys.argv)}\n")
    print(f"| run | score (mean of {args.episodes}) | values with abs(a) > {args.bound} | per value: share > bound "
          "| per value: mean |")
    print("|---|---|---|---|---|")
    for run in args.runs:
        r = saturation(run, args.episodes, args.seed, args.bound)
        print(f"| {r['run']} | {r['score']:.2f} | {r['saturated_all']:.0%} | {r['saturated']} | {r['mean']} |",
              flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
