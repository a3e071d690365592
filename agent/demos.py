"""A goal env's plays by the planner, kept as whole episodes for a learner's replay buffer (issue 35).

Why: Hindsight Experience Replay relabels what a play built, but a learner whose own plays never put two prints side
by side never sees a canopy built, relabelled or not (its learned "canopy" is a leaning column:
``bench/results/issue35_her/``). The planner (:class:`agent.planner.CemPlanner`) builds the training briefs with the
true model; its plays, put in the replay buffer before the first update, are demonstrations in the sense of Nair et
al. (2018, "Overcoming exploration in reinforcement learning with demonstrations": DDPG with HER and a buffer of
demonstrations solved block stacking). Only the buffer is filled here: the learner's loss is SAC's.

The file is a compressed ``.npz`` of flat per-step arrays -- the goal dict's keys twice (``obs_<key>``,
``next_obs_<key>``), ``actions``, ``rewards``, ``terminated``, ``truncated``, and ``episode`` (the play's index) --
with a JSON side-car (``kind: "goal_episodes"``, the env, briefs and the figures). A play's last step is
``terminated`` (the env ended it on success) or ``truncated`` (the brief's ``max_actions``, or the planner ended it
early), so the buffer closes the episode there; a truncated step keeps its bootstrap (SB3's timeout handling).

``deepbuilder precollect --planner`` writes it; ``deepbuilder train --buffer FILE`` fills the buffer from it
(:func:`fill_goal_buffer`: SB3's ``HerReplayBuffer`` or ``DictReplayBuffer``, one env).
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agent.errors import BadEpisodes

logger = logging.getLogger(__name__)

KIND = "goal_episodes"
GOAL_KEYS = ("observation", "achieved_goal", "desired_goal")


@dataclass
class Episodes:
    """Per-step arrays of whole plays, in play order. ``obs[key]`` and ``next_obs[key]`` ``(n, size)`` float32 for
    each of :data:`GOAL_KEYS`; ``actions`` ``(n, action size)`` float32; ``rewards`` ``(n,)`` float32;
    ``terminated``, ``truncated`` ``(n,)`` bool; ``episode`` ``(n,)`` int64."""

    obs: dict[str, np.ndarray]
    next_obs: dict[str, np.ndarray]
    actions: np.ndarray
    rewards: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    episode: np.ndarray

    def __len__(self) -> int:
        return len(self.rewards)

    @property
    def plays(self) -> int:
        return len(np.unique(self.episode))

    def save(self, path: str | Path, meta: dict[str, Any] | None = None) -> Path:
        path = Path(path)
        path = path if path.suffix == ".npz" else path.with_name(path.name + ".npz")
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {f"obs_{k}": v for k, v in self.obs.items()} | {f"next_obs_{k}": v for k, v in self.next_obs.items()}
        arrays.update(actions=self.actions, rewards=self.rewards, terminated=self.terminated,
                      truncated=self.truncated, episode=self.episode)
        np.savez_compressed(path, **arrays)  # type: ignore[arg-type]
        side = {"kind": KIND, "transitions": len(self), "plays": self.plays, **(meta or {})}
        path.with_suffix(".json").write_text(json.dumps(side, indent=2))
        return path

    @classmethod
    def load(cls, path: str | Path) -> Episodes:
        with np.load(path) as data:
            missing = [k for k in ("actions", "rewards", "terminated", "truncated", "episode",
                                   *(f"obs_{g}" for g in GOAL_KEYS)) if k not in data.files]
            if missing:
                raise BadEpisodes(f"expected a goal env's episodes ({', '.join(missing)} missing), got {path} with "
                                f"{', '.join(sorted(data.files))}: write one with deepbuilder precollect --planner")
            return cls(obs={g: data[f"obs_{g}"] for g in GOAL_KEYS}, next_obs={g: data[f"next_obs_{g}"] for g in
                                                                               GOAL_KEYS},
                       actions=data["actions"], rewards=data["rewards"], terminated=data["terminated"],
                       truncated=data["truncated"], episode=data["episode"])


def is_episodes_file(path: str | Path) -> bool:
    """Whether ``path``'s side-car names it a goal env's episodes (else a flat buffer of ``agent.precollect``)."""
    side = Path(path).with_suffix(".json")
    try:
        return bool(json.loads(side.read_text()).get("kind") == KIND)
    except (OSError, ValueError):
        return False


def record_play(env: Any, seed: int, actions: Sequence[Sequence[float]], brief: Any = None,
                episode: int = 0) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """``actions`` acted on ``env`` (a printing goal env, unwrapped) from its reset of ``seed``: the steps (each a
    dict of the arrays of :class:`Episodes`) and the last info. The last step is marked ``truncated`` when the env
    did not end the play (the planner stopped early)."""
    obs, info = env.reset(seed=seed, options={"brief": brief} if brief is not None else None)
    steps: list[dict[str, Any]] = []
    for a in actions:
        action = np.asarray(a, dtype=np.float32)
        nxt, reward, terminated, truncated, info = env.step(action)
        steps.append({"obs": obs, "next_obs": nxt, "action": action, "reward": np.float32(reward),
                      "terminated": bool(terminated), "truncated": bool(truncated), "episode": episode})
        obs = nxt
        if terminated or truncated:
            break
    if steps and not (steps[-1]["terminated"] or steps[-1]["truncated"]):
        steps[-1]["truncated"] = True
    return steps, info


def stack(steps: Sequence[dict[str, Any]]) -> Episodes:
    """The steps of :func:`record_play` (several plays, in order) as :class:`Episodes`."""
    if not steps:
        raise BadEpisodes("expected at least one step to keep, got none (every plan was empty)")
    return Episodes(
        obs={g: np.asarray([s["obs"][g] for s in steps], dtype=np.float32) for g in GOAL_KEYS},
        next_obs={g: np.asarray([s["next_obs"][g] for s in steps], dtype=np.float32) for g in GOAL_KEYS},
        actions=np.asarray([s["action"] for s in steps], dtype=np.float32),
        rewards=np.asarray([s["reward"] for s in steps], dtype=np.float32),
        terminated=np.asarray([s["terminated"] for s in steps], dtype=bool),
        truncated=np.asarray([s["truncated"] for s in steps], dtype=bool),
        episode=np.asarray([s["episode"] for s in steps], dtype=np.int64))


def collect_planner(env: Any, seeds: Sequence[int], *, successful_only: bool = False,
                    **planner_kwargs: Any) -> tuple[Episodes, dict[str, Any]]:
    """The planner's plan of each of ``seeds`` (the env's reset draws the brief) acted again and recorded; with
    ``successful_only`` the failed plans are left out. Returns the episodes and figures (plays planned and kept,
    successes per brief, simulated actions, seconds)."""
    from agent.planner import CemPlanner

    env = env.unwrapped
    steps: list[dict[str, Any]] = []
    per_brief: dict[str, list[int]] = {}
    simulated, kept, t0 = 0, 0, time.perf_counter()
    with CemPlanner(env, **planner_kwargs) as planner:
        for seed in seeds:
            result = planner.plan(int(seed))
            simulated += result.simulated
            name = str(result.info.get("play", {}).get("brief", env.goal.brief.name if env.goal else ""))
            per_brief.setdefault(name, []).append(int(result.success))
            if successful_only and not result.success:
                continue
            play, _ = record_play(env, int(seed), result.actions, episode=kept)
            if play:
                steps += play
                kept += 1
            logger.info("seed %d (%s): %s, %d actions", seed, name, "built" if result.success else "failed",
                        len(result.actions))
    figures = {"planned": len(seeds), "kept": kept, "transitions": len(steps), "simulated": simulated,
               "seconds": time.perf_counter() - t0,
               "success": {k: float(np.mean(v)) for k, v in sorted(per_brief.items())},
               "plays_per_brief": {k: len(v) for k, v in sorted(per_brief.items())}}
    return stack(steps), figures


def fill_goal_buffer(rb: Any, data: Episodes) -> int:
    """Add the episodes to an SB3 dict replay buffer of one env (``HerReplayBuffer`` keeps them as episodes and
    relabels them like the learner's own plays); returns the transitions added."""
    if rb.n_envs != 1:
        raise BadEpisodes(f"expected a learner of one env (--n-envs 1) to start from episodes, got {rb.n_envs} envs")
    for key in GOAL_KEYS:
        want = tuple(rb.obs_shape[key]) if hasattr(rb, "obs_shape") else None
        got = tuple(data.obs[key].shape[1:])
        if want is not None and want != got:
            raise BadEpisodes(f"expected {key} of shape {want} as the env gives, got {got} in the episodes: they "
                            "were planned on another env or config")
    if tuple(data.actions.shape[1:]) != (rb.action_dim,):
        raise BadEpisodes(f"expected actions of {rb.action_dim} values, got {data.actions.shape[1:]} in the episodes")
    for i in range(len(data)):
        truncated = bool(data.truncated[i])
        rb.add({k: v[i:i + 1] for k, v in data.obs.items()}, {k: v[i:i + 1] for k, v in data.next_obs.items()},
               data.actions[i:i + 1], data.rewards[i:i + 1], np.asarray([bool(data.terminated[i]) or truncated]),
               [{"TimeLimit.truncated": truncated}])
    return len(data)
