"""Which of a case A policy's errors cost blocks, and does its critic see them? (issue 30)

For each run (a folder of ``deepbuilder train`` / ``reproduce``: ``run.json`` and ``checkpoint/model.zip``, case A
with the structure action and ``observe: heights+tip``), on held-out seeds:

1. **Ablations.** The deterministic policy's plays with parts of its action replaced by the scripted oracle's
   (:class:`agent.baselines.GoalStackOracle`: x, y on the observed tip of the tallest stack, the lowest clearance,
   no lean, no yaw): ``none`` (the policy as it is), ``lean`` (lean zeroed), ``yaw``, ``lean+yaw``, ``xy`` (x, y
   on the tip), ``xy+lean+yaw``. The final stack of each says which error costs blocks.
2. **The critic's landscape.** At every drop of the unaltered plays, the critic (the lower of the twin Qs) over a
   grid of x, y (the policy's other values kept): where its maximum lies against the tip, and how much it says
   aiming at the tip is worth against the policy's own aim (``Q(tip) - Q(policy)``, in reward units, beside
   ``Q(policy)``). A flat landscape gives the actor no gradient toward precision.

Distances are in field units (the action's and the tip observation's: half the field's extent is 1). The critic is
read by :func:`agent.critic_select.critic_values` (sbx SAC / TD3 / TQC, TQC's quantiles averaged, and sb3's); a
CrossQ run's landscape (its critic needs batch statistics) is skipped (``-``).

    .venv/bin/python bench/case_a_aim.py RUN [RUN ...] [--episodes 10] [--first-seed 100000] [--grid 41]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

#: the ablations: which of the action's values take the oracle's
MODES = ("none", "lean", "yaw", "lean+yaw", "xy", "xy+lean+yaw")


def _oracle_parts(a: np.ndarray, obs: np.ndarray, mode: str, tip_at: int) -> np.ndarray:
    a = np.array(a, dtype=np.float32, copy=True)
    if "lean" in mode and a.size == 6:  # a straight-down action (3 values) has neither lean nor yaw
        a[3:5] = 0.0
    if "yaw" in mode and a.size == 6:
        a[5] = 0.0
    if "xy" in mode:
        a[:2] = obs[tip_at:tip_at + 2]
    return a


def _q(model: Any, obs: np.ndarray, acts: np.ndarray) -> np.ndarray | None:
    """The lower twin Q of ``acts : (n, 6)`` at ``obs`` (:func:`agent.critic_select.critic_values`), or None for a
    learner without a critic it reads."""
    from agent.critic_select import critic_values

    try:
        return critic_values(model, obs, np.asarray(acts, dtype=np.float32))
    except TypeError:
        return None


def load_tip_run(run: Path, script: str) -> tuple[dict[str, Any], Any, int]:
    """A case A run with the tip observation (the case A probes' common start): its run.json, its latest model and
    where the tip's x, y start in the observation; ``SystemExit`` naming ``script`` for another run."""
    import agent.envs  # noqa: F401  (registers the env ids)
    from agent.envs import scene_api
    from agent.evaluate import load_policy

    cfg = json.loads((run / "run.json").read_text())
    if cfg["env_kwargs"].get("observe") != "heights+tip":
        raise SystemExit(f"{script}: expected a case A run with observe heights+tip, got {cfg['env_kwargs']}")
    return cfg, load_policy(run), scene_api.GRID[0] * scene_api.GRID[1]


def xy_grid(grid: int) -> tuple[np.ndarray, np.ndarray]:
    """The x and y values ``(grid**2,)`` of a ``grid`` x ``grid`` grid over the field (action units, [-1, 1])."""
    g = np.linspace(-1.0, 1.0, grid)
    gx, gy = np.meshgrid(g, g, indexing="ij")
    return gx.ravel(), gy.ravel()


def measure(run: Path, episodes: int, first_seed: int, grid: int) -> dict[str, Any]:
    import gymnasium as gym

    cfg, model, tip_at = load_tip_run(run, "case_a_aim")
    gx, gy = xy_grid(grid)
    env = gym.make(cfg["env_id"], **cfg["env_kwargs"])
    finals: dict[str, list[int]] = {m: [] for m in MODES}
    land: list[dict[str, float]] = []
    try:
        for mode in MODES:
            for seed in range(first_seed, first_seed + episodes):
                obs, _ = env.reset(seed=seed)
                done, info = False, dict[str, Any]()
                while not done:
                    a, _ = model.predict(obs, deterministic=True)
                    if mode == "none":
                        acts = np.repeat(np.asarray(a, dtype=np.float32)[None], len(gx), 0)
                        acts[:, 0], acts[:, 1] = gx, gy
                        q = _q(model, obs, acts)
                        if q is not None:
                            tip = np.asarray(obs[tip_at:tip_at + 2], dtype=np.float64)
                            at_tip = np.asarray(a, dtype=np.float32).copy()
                            at_tip[:2] = tip
                            pair = _q(model, obs, np.stack([np.asarray(a, dtype=np.float32), at_tip]))
                            q_pol, q_tip = (float("nan"),) * 2 if pair is None else (pair[0], pair[1])
                            k = int(np.argmax(q))
                            land.append({"policy_tip": float(np.hypot(*(np.asarray(a[:2]) - tip))),
                                         "argmax_tip": float(np.hypot(gx[k] - tip[0], gy[k] - tip[1])),
                                         "q_policy": float(q_pol), "q_tip_minus_policy": float(q_tip - q_pol),
                                         "q_max_minus_policy": float(q[k] - q_pol)})
                    obs, _, term, trunc, info = env.step(_oracle_parts(a, obs, mode, tip_at))
                    done = term or trunc
                finals[mode].append(int(info["play"]["final_stack_blocks"]))
    finally:
        env.close()
    out: dict[str, Any] = {"run": str(run), "finals": {m: float(np.mean(v)) for m, v in finals.items()},
                           "per_seed": finals}
    if land:
        out["landscape"] = {k: float(np.median([r[k] for r in land])) for k in land[0]}
        out["landscape"]["drops"] = len(land)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--first-seed", type=int, default=100_000)
    p.add_argument("--grid", type=int, default=41, help="x, y values per axis of the critic's landscape")
    p.add_argument("--json", type=Path, default=None, help="write the figures here too")
    args = p.parse_args(argv)
    for r in args.runs:
        if not (r / "run.json").is_file():
            print(f"case_a_aim: expected a run folder with run.json, got {r}", file=sys.stderr)
            return 2
    rows = [measure(r, args.episodes, args.first_seed, args.grid) for r in args.runs]
    print(f"# {' '.join(['bench/case_a_aim.py', *map(str, args.runs), '--episodes', str(args.episodes)])}\n")
    print("| run | " + " | ".join(MODES) + " | median aim error (policy - tip) | critic argmax - tip | "
          "Q(policy) | Q(tip) - Q(policy) | Q max - Q(policy) |")
    print("|---" * (len(MODES) + 6) + "|")
    for r in rows:
        ls = r.get("landscape", {})
        cells = [f"{r['finals'][m]:.1f}" for m in MODES]
        cells += [f"{ls[k]:.3f}" if k in ls else "-" for k in ("policy_tip", "argmax_tip")]
        cells += [f"{ls[k]:.2f}" if k in ls else "-" for k in ("q_policy", "q_tip_minus_policy",
                                                                "q_max_minus_policy")]
        print(f"| {r['run']} | " + " | ".join(cells) + " |")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
