"""Pre-collection of random plays into a replay buffer on disk (the paper: 1000 random plays).

The buffer is a compressed ``.npz`` of flat transitions (``obs``, ``next_obs``, ``actions``,
``rewards``, ``terminated``) plus a JSON side-car; it is independent of the number of parallel
sessions, so any run -- SAC or TD3, any ``n_envs`` -- can start from it (:func:`fill_replay_buffer`).
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.vec_env import VecEnv
from tqdm import tqdm

from agent.cases import CASE_A, Case
from agent.logs import PlayRecorder

logger = logging.getLogger(__name__)


@dataclass
class Transitions:
    obs: np.ndarray  # (n, obs size) float32: 144 in case A, the encoder's size in case B
    next_obs: np.ndarray  # (n, obs size) float32
    actions: np.ndarray  # (n, action size) float32: 6 in case A, 7 in case B
    rewards: np.ndarray  # (n,) float32
    terminated: np.ndarray  # (n,) bool

    def __len__(self) -> int:
        return len(self.rewards)

    def save(self, path: str | Path, meta: dict[str, Any] | None = None) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(
            path,
            obs=self.obs,
            next_obs=self.next_obs,
            actions=self.actions,
            rewards=self.rewards,
            terminated=self.terminated,
        )
        path = path if path.suffix == ".npz" else path.with_name(path.name + ".npz")
        path.with_suffix(".json").write_text(json.dumps({"transitions": len(self), **(meta or {})}, indent=2))
        return path

    @classmethod
    def load(cls, path: str | Path) -> Transitions:
        with np.load(path) as data:
            return cls(**{k: data[k] for k in ("obs", "next_obs", "actions", "rewards", "terminated")})


def collect_random(
    venv: VecEnv,
    plays: int,
    seed: int = 0,
    plays_csv: Path | None = None,
    progress: bool = True,
    case: Case = CASE_A,
) -> tuple[Transitions, dict[str, Any]]:
    """Run ``plays`` episodes of uniformly random actions over ``venv`` (of ``case``'s env); return the
    transitions and figures (the case's sums and maxima over the plays, speeds)."""
    import time

    rng = np.random.default_rng(seed)
    n = venv.num_envs
    action_shape = tuple(venv.action_space.shape or ())
    venv.seed(seed)
    obs = np.asarray(venv.reset())
    buf: dict[str, list[Any]] = {k: [] for k in ("obs", "next_obs", "actions", "rewards", "terminated")}
    recorder = PlayRecorder(plays_csv, phase="random", case=case) if plays_csv is not None else None
    done_plays, steps, t0 = 0, 0, time.perf_counter()
    stats: dict[str, Any] = {key: 0 for key in case.precollect_sums}
    stats.update({key: 0.0 for key in case.precollect_maxes})
    seconds: dict[str, float] = {}
    bar = tqdm(total=plays, desc="random plays", unit="play", disable=not progress)
    while done_plays < plays:
        actions = rng.uniform(-1.0, 1.0, size=(n, *action_shape)).astype(np.float32)
        next_obs_raw, rewards, dones, infos = venv.step(actions)
        next_obs = np.asarray(next_obs_raw)
        steps += n
        real_next = next_obs.copy()
        for i, info in enumerate(infos):
            if dones[i] and "terminal_observation" in info:
                real_next[i] = info["terminal_observation"]
            terminated = bool(dones[i]) and not info.get("TimeLimit.truncated", False)
            buf["obs"].append(obs[i])
            buf["next_obs"].append(real_next[i])
            buf["actions"].append(actions[i])
            buf["rewards"].append(np.float32(rewards[i]))
            buf["terminated"].append(np.bool_(terminated))
            play = info.get("play")
            if play is not None and done_plays < plays:
                done_plays += 1
                bar.update(1)
                for key in case.precollect_sums:
                    stats[key] += int(play.get(key, 0))
                for key in case.precollect_maxes:
                    stats[key] = max(stats[key], float(play.get(key, 0)))
                for key, value in play.get("seconds", {}).items():
                    seconds[key] = seconds.get(key, 0.0) + float(value)
                if recorder is not None:
                    recorder.record(play, steps)
        obs = next_obs
    bar.close()
    if recorder is not None:
        recorder.close()
    elapsed = time.perf_counter() - t0
    data = Transitions(
        obs=np.asarray(buf["obs"], dtype=np.float32),
        next_obs=np.asarray(buf["next_obs"], dtype=np.float32),
        actions=np.asarray(buf["actions"], dtype=np.float32),
        rewards=np.asarray(buf["rewards"], dtype=np.float32),
        terminated=np.asarray(buf["terminated"], dtype=bool),
    )
    figures = {"plays": done_plays, "actions": steps, "seconds": elapsed, "n_envs": n, **stats}
    #: summed over the sessions: scene phases (check, planning, physics, measure, total) and the client round trip
    figures["mean_ms_per_action"] = {k: 1e3 * v / max(1, steps) for k, v in sorted(seconds.items())}
    figures["actions_per_s"] = steps / elapsed if elapsed > 0 else float("nan")
    logger.info("collected %d random plays (%d actions) in %.1f s", done_plays, steps, elapsed)
    return data, figures


def play_ends(data: Transitions, k: int) -> np.ndarray:
    """``(n,)`` bool: where a play ends in ``data`` laid out ``k`` sessions to a row (as it was collected and as it
    is added): terminated, or its next observation is not the observation of the same session's next row (a play
    cut by its length, or rows that do not follow on), or the last row. What an n-step target must not sum across."""
    n = (len(data) // k) * k
    ends = np.asarray(data.terminated[:n], dtype=bool).copy()
    follows = np.all(data.next_obs[:n - k] == data.obs[k:n], axis=tuple(range(1, data.obs.ndim)))
    ends[:n - k] |= ~follows
    ends[n - k:] = True
    return ends


def fill_replay_buffer(rb: ReplayBuffer, data: Transitions) -> int:
    """Add the transitions to an SB3 replay buffer, ``rb.n_envs`` at a time; returns how many were added. A play's
    end that was not a termination (:func:`play_ends`) is added as SB3 adds a time limit's (done, and
    ``TimeLimit.truncated``): one-step targets still bootstrap there, n-step ones stop."""
    k = rb.n_envs
    rows = len(data) // k
    ends = play_ends(data, k)
    for r in range(rows):
        sl = slice(r * k, (r + 1) * k)
        term = np.asarray(data.terminated[sl], dtype=bool)
        infos = [{"TimeLimit.truncated": bool(ends[r * k + i] and not term[i])} for i in range(k)]
        rb.add(
            data.obs[sl],
            data.next_obs[sl],
            data.actions[sl],
            data.rewards[sl],
            ends[sl].astype(np.float32),
            infos,
        )
    return rows * k
