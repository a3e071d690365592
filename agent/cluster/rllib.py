"""RLlib's SAC as a second learner over a Ray cluster (issue 13; SB3/SBX stay the default, ``agent.train``).

RLlib spreads its env runners over the cluster as actors. Each env here is the repo's HTTP env pointed at the
instance manager of the node its runner landed on (:func:`node_env`: the runner's node id -> that node's
``NodeManager`` actor -> its manager's URL), so simulation workers stay local to their node and supervised there,
as with :class:`agent.cluster.vec.ClusterVecEnv`. Settings: the paper's (``agent.cases``: learning rate, network,
gamma, batch, tau, gradient steps per action as RLlib's ``training_intensity``); RLlib's own replay buffer, its
learner in the driver.

Differences from the SB3 path, said here so that nobody compares them blindly: no pre-collected random plays (the
first ``learning_starts`` steps are the policy's own), RLlib's episode bookkeeping and its ``progress.csv`` columns,
no ``deepbuilder eval``/``plot`` of its checkpoints. RLlib 2.60 pins gymnasium 1.2.2 (the project's pin follows it).

    deepbuilder train --cluster auto --learner rllib --env deepbuilder/BlockStacking-v0 --n-envs 4 --plays 3000
"""

from __future__ import annotations

import csv
import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

logger = logging.getLogger(__name__)

#: the name the env creator is registered under with RLlib
ENV_NAME = "deepbuilder-cluster-http"


def node_env(env_config: Any) -> Any:
    """RLlib's env creator (runs in an env runner): the HTTP env ``env_config["env_id"]`` on this node's manager."""
    import gymnasium as gym
    import ray

    import agent.envs  # noqa: F401  (registration in the runner's process)
    from agent.cluster.errors import NoManagers
    from agent.cluster.nodes import manager_handle

    node_id = ray.get_runtime_context().get_node_id()
    handle = manager_handle(node_id)
    if handle is None:
        raise NoManagers(f"expected an instance manager on node {node_id[:12]} (ensure_managers first), got none")
    url = ray.get(handle.info.remote()).url
    index = (getattr(env_config, "worker_index", 0), getattr(env_config, "vector_index", 0))
    session = f"{env_config['session']}-{index[0]}-{index[1]}"
    kwargs = dict(env_config.get("env_kwargs", {}))
    if env_config.get("token"):
        kwargs.setdefault("token", env_config["token"])
    logger.info("env runner %s on node %s: session %s on %s", index, node_id[:12], session, url)
    return gym.make(env_config["env_id"], manager_url=url, session=session, **kwargs)


@dataclass
class RllibSacConfig:
    """What :func:`train_sac` runs: ``plays`` episodes' worth of actions (``actions_per_play`` each) from
    ``env_runners`` runners; the paper's settings for ``env_id``'s case unless overridden in ``overrides``."""

    env_id: str
    out: str
    plays: int = 3000
    env_runners: int = 2
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    token: str | None = None
    session: str = "rllib"
    seed: int = 0
    learning_starts: int = 1000
    buffer_size: int = 1_000_000
    #: env steps sampled per RLlib iteration (one progress row each)
    steps_per_iteration: int = 200
    #: the paper's settings replaced by name (``learning_rate``, ``net_arch``, ``gamma``, ``batch_size``, ``tau``, ...)
    overrides: dict[str, Any] = field(default_factory=dict)


def build_sac(cfg: RllibSacConfig) -> Any:
    """The RLlib SAC algorithm of ``cfg`` (Ray connected, a manager on every node: ``ensure_managers``)."""
    from ray.rllib.algorithms.sac import SACConfig
    from ray.tune.registry import register_env

    from agent.cases import case_of

    register_env(ENV_NAME, node_env)
    case = case_of(cfg.env_id)
    paper = {**case.paper_settings("sac", cfg.env_kwargs), **cfg.overrides}
    lr = float(paper["learning_rate"])
    config = (
        SACConfig()
        .environment(ENV_NAME, env_config={"env_id": cfg.env_id, "env_kwargs": cfg.env_kwargs, "token": cfg.token,
                                           "session": cfg.session})
        .env_runners(num_env_runners=cfg.env_runners, num_envs_per_env_runner=1, rollout_fragment_length=1,
                     num_cpus_per_env_runner=1)
        .training(actor_lr=lr, critic_lr=lr, alpha_lr=lr, gamma=float(paper["gamma"]), tau=float(paper["tau"]),
                  train_batch_size_per_learner=int(paper["batch_size"]),
                  training_intensity=float(paper["sac_gradient_steps_per_action"]) * int(paper["batch_size"]),
                  num_steps_sampled_before_learning_starts=cfg.learning_starts,
                  replay_buffer_config={"type": "PrioritizedEpisodeReplayBuffer", "capacity": cfg.buffer_size,
                                        "alpha": 0.0, "beta": 0.0})  # uniform, as SB3's buffer
        .rl_module(model_config={"fcnet_hiddens": list(paper["net_arch"]), "fcnet_activation": "relu"})
        .reporting(min_sample_timesteps_per_iteration=cfg.steps_per_iteration,
                   min_time_s_per_iteration=0)
        .debugging(seed=cfg.seed)
    )
    return config.build_algo()


def train_sac(cfg: RllibSacConfig) -> dict[str, Any]:
    """Train until ``plays * actions_per_play`` env steps; ``progress.csv`` (one row per iteration) and the final
    checkpoint in ``cfg.out``. Returns the summary (steps, episodes, seconds, checkpoint, nodes used)."""
    from agent.cases import case_of

    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    target = cfg.plays * case_of(cfg.env_id).actions_of(cfg.env_kwargs)
    algo = build_sac(cfg)
    t0 = time.perf_counter()
    steps = episodes = 0
    rows: list[dict[str, Any]] = []
    try:
        while steps < target:
            result = algo.train()
            runners = result.get("env_runners", {})
            steps = int(runners.get("num_env_steps_sampled_lifetime", steps))
            episodes = int(runners.get("num_episodes_lifetime", episodes))
            learner = result.get("learners", {}).get("default_policy", {})
            rows.append({"iteration": len(rows) + 1, "env_steps": steps, "episodes": episodes,
                         "episode_return_mean": _finite(runners.get("episode_return_mean")),
                         "qf_loss": _finite(learner.get("qf_loss")),
                         "seconds": round(time.perf_counter() - t0, 3)})
            _write_progress(out / "progress.csv", rows)
        checkpoint = algo.save_to_path(str((out / "checkpoint").resolve()))
    finally:
        algo.stop()
    return {"env_steps": steps, "episodes": episodes, "iterations": len(rows), "seconds": time.perf_counter() - t0,
            "checkpoint": str(checkpoint), "target_steps": target}


def _finite(v: Any) -> float | None:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _write_progress(path: Path, rows: list[dict[str, Any]]) -> None:
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
