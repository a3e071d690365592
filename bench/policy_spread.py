"""Does a trained policy look at its observation? The spread of its deterministic actions over held-out states.

A policy that scores like the constant action may simply be one: its mean action the same whatever the state. For
each run of a ``deepbuilder reproduce`` folder, this loads the last checkpoint, resets the plan's env on the
held-out evaluation seeds (no observation noise), and prints the standard deviation of the deterministic action
over those observations (over the action values: the mean, the largest and each) beside the mean action. A spread
near zero (against the action box's [-1, 1]) says the policy ignores the state.

    .venv/bin/python bench/policy_spread.py runs/case-b --algo sac [--episodes 10] [--best]

``--best``: the model each run's ``best.json`` names (a plan with ``--select-episodes``) instead of the last checkpoint.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import agent.envs  # noqa: F401  (registers the ids)
from agent.reproduce import EVAL_SEED


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("folder", type=Path, help="a deepbuilder reproduce folder")
    ap.add_argument("--algo", default="sac")
    ap.add_argument("--episodes", type=int, default=10, help="held-out resets")
    ap.add_argument("--best", action="store_true", help="the model best.json names, not the last checkpoint")
    args = ap.parse_args()
    plan = json.loads((args.folder / "reproduce.json").read_text())
    if plan.get("backend") == "sbx":
        import sbx as lib
    else:
        import stable_baselines3 as lib  # type: ignore[no-redef]
    algo = getattr(lib, args.algo.upper())
    kwargs = dict(plan["env_kwargs"])
    kwargs.pop("reward", None)
    env = gym.make(plan["env_id"], obs_noise_std=0.0, **kwargs)
    obs = [env.reset(seed=EVAL_SEED + k)[0] for k in range(args.episodes)]
    env.close()
    print(f"command: .venv/bin/python bench/policy_spread.py {args.folder} --algo {args.algo} "
          f"--episodes {args.episodes}" + (" --best" if args.best else ""))
    for run in sorted(args.folder.glob(f"{args.algo}_s*")):
        ckpt, label = run / "checkpoint" / "model.zip", run.name
        if args.best:
            best = json.loads((run / "best.json").read_text()) if (run / "best.json").exists() else {}
            ckpt, label = run / str(best.get("model")), f"{run.name} (play {best.get('play')})"
        if not ckpt.is_file():
            continue
        model = algo.load(ckpt, device="cpu")
        acts = np.array([model.predict(o, deterministic=True)[0] for o in obs])
        spread, mean = acts.std(axis=0), [round(float(v), 2) for v in acts.mean(axis=0)]
        print(f"{label}: spread of the deterministic action over {len(obs)} held-out states: mean "
              f"{spread.mean():.4f}, largest {spread.max():.4f}, per value {[round(float(v), 2) for v in spread]}; "
              f"mean action {mean}")


if __name__ == "__main__":
    main()
