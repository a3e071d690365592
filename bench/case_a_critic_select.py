"""Does a case A run's critic know better than its actor? (issue 30, stop 47)

For each run (``deepbuilder train`` / ``reproduce``, case A with the structure action and ``observe: heights+tip``),
on held-out seeds:

1. **The critic's choice.** The final stack of the deterministic policy, and of the action its own critic rates best
   near the mean (:class:`agent.critic_select.CriticSelect`) for each ``--select K,SIGMA,ITERS``.
2. **The critic on the oracle's plays.** Plays driven by the scripted oracle's drop (the actor's clearance, x, y on
   the observed tip, no lean, no yaw: ``bench/case_a_aim.py``'s ``xy+lean+yaw``, which stacks 11); at every drop the
   critic's value of the actor's mean, of its choice (the first ``--select``) and of the oracle's drop: the share of
   drops where it rates the oracle's drop at least as high as each, and the medians.

    .venv/bin/python bench/case_a_critic_select.py RUN [RUN ...] [--episodes 10] [--oracle-episodes 5]
        [--select 64,0.3,2 --select 256,0.5,3 --select 64,0.1,2]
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

from case_a_aim import _oracle_parts, load_tip_run  # noqa: E402  (bench/ on the path)


def _parse(text: str) -> tuple[int, float, int]:
    try:
        k, sigma, its = text.split(",")
        return int(k), float(sigma), int(its)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected K,SIGMA,ITERS (e.g. 64,0.1,2), got {text}") from None


def measure(run: Path, episodes: int, oracle_episodes: int, selects: list[tuple[int, float, int]],
            first_seed: int) -> dict[str, Any]:
    import gymnasium as gym

    from agent.critic_select import CriticSelect, critic_values
    from agent.evaluate import evaluate

    cfg, model, tip_at = load_tip_run(run, "case_a_critic_select")
    out: dict[str, Any] = {"run": str(run), "finals": {}}
    for label, policy in [("mean", model), *((",".join(map(str, s)), CriticSelect(model, *s)) for s in selects)]:
        r = evaluate(policy, cfg["env_id"], cfg["env_kwargs"], episodes=episodes, seed=first_seed)
        out["finals"][label] = float(r["summary"]["mean_final_stack_blocks"])
    chooser = CriticSelect(model, *selects[0])
    env = gym.make(cfg["env_id"], **cfg["env_kwargs"])
    qs = []
    try:
        for seed in range(first_seed, first_seed + oracle_episodes):
            obs, _ = env.reset(seed=seed)
            done = False
            while not done:
                a = np.asarray(model.predict(obs, deterministic=True)[0], dtype=np.float32)
                oracle = _oracle_parts(a, obs, "xy+lean+yaw", tip_at)
                chosen = chooser.predict(obs)[0]
                qs.append(critic_values(model, obs, np.stack([a, chosen, oracle]).astype(np.float32)))
                obs, _, term, trunc, _ = env.step(oracle)
                done = term or trunc
    finally:
        env.close()
    q = np.asarray(qs)
    out["oracle_plays"] = {"drops": len(q), "q_mean": float(np.median(q[:, 0])), "q_chosen": float(np.median(q[:, 1])),
                           "q_oracle": float(np.median(q[:, 2])),
                           "oracle_at_least_mean": float(np.mean(q[:, 2] >= q[:, 0])),
                           "oracle_at_least_chosen": float(np.mean(q[:, 2] >= q[:, 1]))}
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--oracle-episodes", type=int, default=5)
    p.add_argument("--first-seed", type=int, default=100_000)
    p.add_argument("--select", type=_parse, action="append", default=None, metavar="K,SIGMA,ITERS")
    args = p.parse_args(argv)
    selects = args.select or [(64, 0.3, 2), (256, 0.5, 3), (64, 0.1, 2)]
    for r in args.runs:
        if not (r / "run.json").is_file():
            p.error(f"expected a run folder with run.json, got {r}")
    rows = [measure(r, args.episodes, args.oracle_episodes, selects, args.first_seed) for r in args.runs]
    labels = list(rows[0]["finals"])
    print(f"# bench/case_a_critic_select.py {' '.join(map(str, args.runs))} --episodes {args.episodes} "
          f"--oracle-episodes {args.oracle_episodes} " + " ".join(f"--select {s}" for s in labels[1:]) + "\n")
    print("| run | final stack: " + " | ".join(labels) + " | oracle's drops | median Q mean / chosen / oracle | "
          "oracle >= mean | oracle >= chosen |")
    print("|---" * (len(labels) + 5) + "|")
    for r in rows:
        o = r["oracle_plays"]
        print(f"| {r['run']} | " + " | ".join(f"{r['finals'][k]:.1f}" for k in labels)
              + f" | {o['drops']} | {o['q_mean']:.2f} / {o['q_chosen']:.2f} / {o['q_oracle']:.2f} | "
              f"{o['oracle_at_least_mean']:.2f} | {o['oracle_at_least_chosen']:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
