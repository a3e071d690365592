"""Evaluation: stacks over M deterministic episodes of a trained policy (or of random actions).

The tower of an episode is its tallest connected stack on the play field (the scene's stack measure, in
blocks); the height of the highest stacked block top is reported beside it (m, and in 8 cm layers)."""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from agent.envs import scene_api

logger = logging.getLogger(__name__)


def load_policy(
    model_path: str | Path, algo: str | None = None, device: str = "cpu", backend: str | None = None
) -> Any:
    """A saved model of any backend; ``algo`` and ``backend`` are read from the run's ``run.json`` when not given.

    ``model_path`` is a run folder or a ``model.zip`` (a run's ``checkpoint/model.zip`` finds its ``run.json``
    two folders up). A run.json without ``backend`` is an sb3 run; so is a bare model.zip without ``backend``."""
    from agent import learners

    path = Path(model_path)
    run_dir = path if path.is_dir() else path.parent.parent
    if path.is_dir():  # a run folder
        path = path / "checkpoint" / "model.zip"
    run_json = run_dir / "run.json"
    if run_json.exists() and (algo is None or backend is None):
        run = json.loads(run_json.read_text())
        algo = algo or run["algo"]
        backend = backend or run.get("backend", "sb3")
    if algo is None:
        raise ValueError(f"expected --algo sac|td3 for {path} (no run.json next to it)")
    return learners.algo_class(backend or "sb3", algo).load(path, device=device)


def evaluate(
    model: Any | None,
    env_id: str = "deepbuilder/BlockStackingLocal-v0",
    env_kwargs: dict[str, Any] | None = None,
    episodes: int = 10,
    seed: int = 1000,
    deterministic: bool = True,
) -> dict[str, Any]:
    """Run ``episodes`` plays; ``model=None`` draws uniformly random actions (the baseline).

    Returns per-episode rows and a summary; tower heights in m and in blocks (height / 8 cm)."""
    import agent.envs  # noqa: F401  (registration)

    torch.set_num_threads(1)
    env = gym.make(env_id, **(env_kwargs or {}))
    rows: list[dict[str, Any]] = []
    try:
        env.action_space.seed(seed)
        for ep in range(episodes):
            obs, _ = env.reset(seed=seed + ep)
            done = False
            info: dict[str, Any] = {}
            while not done:
                if model is None:
                    action = env.action_space.sample()
                else:
                    action, _ = model.predict(obs, deterministic=deterministic)
                obs, _, terminated, truncated, info = env.step(action)
                done = terminated or truncated
            play = info.get("play", {})
            final_h = float(play.get("final_tower_height", play.get("max_tower_height", 0.0)))
            rows.append(
                {
                    "episode": ep,
                    "seed": seed + ep,
                    "return": float(play.get("return", 0.0)),
                    "final_stack_blocks": int(play.get("final_stack_blocks", 0)),
                    "max_stack_blocks": int(play.get("max_stack_blocks", 0)),
                    "final_tower_height_m": final_h,
                    "max_tower_height_m": float(play.get("max_tower_height", 0.0)),
                    "final_height_layers": scene_api.tower_blocks(final_h),
                    "collisions": int(play.get("collisions", 0)),
                    "growths": int(play.get("growths", 0)),
                    "abandoned": bool(play.get("abandoned", False)),
                }
            )
    finally:
        env.close()
    def mean(key: str) -> float:
        return float(np.mean([r[key] for r in rows])) if rows else 0.0

    summary = {
        "episodes": len(rows),
        "deterministic": deterministic,
        "policy": "random" if model is None else type(model).__name__,
        "mean_return": mean("return"),
        "mean_final_stack_blocks": mean("final_stack_blocks"),
        "median_final_stack_blocks": float(np.median([r["final_stack_blocks"] for r in rows])) if rows else 0.0,
        "mean_max_stack_blocks": mean("max_stack_blocks"),
        "max_stack_blocks": int(max((r["max_stack_blocks"] for r in rows), default=0)),
        "mean_final_tower_height_m": mean("final_tower_height_m"),
        "mean_max_tower_height_m": mean("max_tower_height_m"),
        "mean_collisions": mean("collisions"),
    }
    logger.info("eval: %s", summary)
    return {"summary": summary, "episodes": rows}
