"""Random pre-collection throughput: plays of 20 random actions with N parallel sessions.

Target (issue 3): 1000 plays = 20,000 actions with 2 parallel sessions in <= 10 minutes. This runs a
shorter budget and extrapolates linearly (the per-play cost does not grow with the number of plays:
every play starts from an empty table).

    .venv/bin/python bench/agent_precollect.py --plays 40 --n-envs 2 --backend http
    .venv/bin/python bench/agent_precollect.py --plays 40 --n-envs 2 --backend local
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import torch
from agent_common import command_line, machine, manager

from agent.precollect import collect_random
from agent.vec import make_vec_env


def run(backend: str, plays: int, n_envs: int, seed: int) -> dict[str, Any]:
    def go(env_id: str, kwargs: dict[str, Any]) -> dict[str, Any]:
        venv = make_vec_env(env_id, n_envs, kwargs, session=f"bench-pre-{backend}", seed=seed)
        try:
            _, figures = collect_random(venv, plays, seed=seed, progress=False)
        finally:
            venv.close()
        return figures

    if backend == "http":
        with manager() as (url, token):
            figures = go("deepbuilder/BlockStacking-v0", {"manager_url": url, "token": token})
    else:
        figures = go("deepbuilder/BlockStackingLocal-v0", {})
    figures["backend"] = backend
    figures["s_per_action"] = figures["seconds"] / figures["actions"]
    figures["extrapolated_1000_plays_min"] = figures["seconds"] / figures["plays"] * 1000 / 60
    return figures


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--plays", type=int, default=40)
    ap.add_argument("--n-envs", type=int, default=2)
    ap.add_argument("--backend", choices=("http", "local"), default="http")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    torch.set_num_threads(1)
    fig = run(args.backend, args.plays, args.n_envs, args.seed)
    print(f"# {command_line()}  ({machine()})")
    print(json.dumps(fig, indent=2))
    print(
        f"{fig['backend']}: {fig['plays']} plays / {fig['actions']} actions with {fig['n_envs']} sessions in "
        f"{fig['seconds']:.1f} s = {1e3 * fig['s_per_action']:.1f} ms per action; "
        f"1000 plays extrapolated: {fig['extrapolated_1000_plays_min']:.1f} min (target <= 10 min)"
    )


if __name__ == "__main__":
    main()
