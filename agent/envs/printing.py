"""The printing env (case study B): a UR10 with a print head prints up to 30 segments onto a structure.

* Action: 7 values in [-1, 1] (the scene maps them: the paper's 6 joint offsets + the candidate's rotation, or
  with ``config={"action_mode": "pose"}`` TCP position + bounded tilt + yaw + rotation).
* Observation: the scene's encoding of the 64^3 SDF of the structure (``encoder`` in the scene config: ``cp4``
  by default, 768 values; ``cae144`` with the shipped weights, 144 values), plus Gaussian noise of
  ``obs_noise_std`` (the paper adds noise to the state; it comes from the env's seeded RNG). The size follows the
  encoder (:func:`observation_size`).
* Reward: :func:`agent.rewards_printing.print_reward` (preset ``paper``; ``reward="original"`` for the authors'
  code's shaping, a mapping of :class:`~agent.rewards_printing.PrintRewardParams` fields over a preset such as
  ``{"proximity_when": "printable"}``, or any ``reward_fn``).
* Episode: ``max_actions`` (30, the paper), ended by truncation; never terminated.
* Faults as in case A (:class:`agent.envs.block_stacking.BlockStackingEnv`, whose reset retries and backends this
  env shares): a restarted instance or a silent worker ends the episode by truncation.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any, Literal

import numpy as np
from gymnasium import spaces

from agent.envs import printing_api
from agent.envs.backends import Backend
from agent.envs.block_stacking import BlockStackingEnv
from agent.errors import InvalidAction, WorkerFault
from agent.rewards_printing import PrintRewardFn, make_print_reward_fn

logger = logging.getLogger(__name__)

#: the encoders' output sizes for an SDF of ``shape`` (the scene's ``simulation.state.encoders``)
_CP_RANKS = {"cp1": 1, "cp4": 4, "cp12": 12}
_CAE_SIZES = {"cae144": 144, "cae256": 256}


def observation_size(encoder: str, sdf_shape: tuple[int, int, int] = (64, 64, 64)) -> int:
    """Values in the observation of ``encoder`` for an SDF grid of ``sdf_shape``."""
    if encoder in _CP_RANKS:
        return sum(sdf_shape) * _CP_RANKS[encoder]
    if encoder in _CAE_SIZES:
        return _CAE_SIZES[encoder]
    if encoder.startswith("heights") and encoder[7:].isdigit():
        return int(encoder[7:]) ** 2
    if encoder == "raw":
        return int(np.prod(sdf_shape))
    raise ValueError(f"expected an encoder in {[*_CP_RANKS, *_CAE_SIZES, 'raw', 'heights16']} for the env (it needs an "
                     f"observation), got {encoder!r}")


class PrintingEnv(BlockStackingEnv):
    metadata = {"render_modes": []}

    def __init__(
        self,
        backend: Literal["http", "local"] | Backend = "http",
        manager_url: str = "http://127.0.0.1:8000",
        session: str | None = None,
        token: str | None = None,
        config: dict[str, Any] | None = None,
        max_actions: int = 30,
        obs_noise_std: float = 0.01,
        reward: str | dict[str, Any] = "paper",
        reward_fn: PrintRewardFn | None = None,
        timeout_s: float = 60.0,
        reset_retries: int = 5,
        retry_pause_s: float = 1.0,
        session_dir: str | Path | None = None,
    ) -> None:
        cfg = dict(config or {})
        cfg.setdefault("encoder", "cp4")
        super().__init__(backend=backend, manager_url=manager_url, session=session, token=token, config=cfg,
                         max_drops=max_actions, obs_noise_std=obs_noise_std, timeout_s=timeout_s,
                         reset_retries=reset_retries, retry_pause_s=retry_pause_s, session_dir=session_dir,
                         scene_target=printing_api.SCENE_TARGET, scene=printing_api.SCENE)
        self.print_reward_fn: PrintRewardFn = reward_fn or make_print_reward_fn(reward)
        shape = tuple(cfg.get("sdf_shape", (64, 64, 64)))
        n = observation_size(str(cfg["encoder"]), shape)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(printing_api.ACTION_SIZE,), dtype=np.float32)
        self._obs = np.zeros(n, dtype=np.float32)

    def _observe_values(self, values: np.ndarray) -> np.ndarray:
        obs = np.asarray(values, dtype=np.float64).reshape(-1)
        if obs.shape != self.observation_space.shape:
            raise WorkerFault(f"expected an observation of {self.observation_space.shape} values, got {obs.shape}")
        if self.obs_noise_std > 0:
            obs = obs + self.np_random.normal(0.0, self.obs_noise_std, size=obs.shape)
        return obs.astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super(BlockStackingEnv, self).reset(seed=seed)
        scene_seed = int(self.np_random.integers(0, 2**31 - 1))
        content = self._reset_scene(scene_seed)
        start = printing_api.parse_reset(content)
        self._drops = 0
        self._play = {"return": 0.0, "collisions": 0, "printed": 0, "max_height": start.height,
                      "start_height": start.height, "start_covered_area": start.covered_area, "seconds": {}}
        self._obs = self._observe_values(start.observation)
        return self._obs.copy(), {"scene_seed": scene_seed, "blocks": list(start.blocks)}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (printing_api.ACTION_SIZE,):
            raise InvalidAction(f"expected {printing_api.ACTION_SIZE} action values, got shape {np.shape(action)}")
        if not np.all(np.isfinite(a)):
            raise InvalidAction(f"expected finite action values, got {a.tolist()}")
        self._drops += 1
        content, abandoned, rtt = self._call_step(printing_api.STEP_COMMAND,
                                                  {printing_api.ACTION_ARG: a.tolist()}, "actions")
        if abandoned is not None:
            return self._obs.copy(), 0.0, False, True, abandoned
        step = printing_api.parse_step(content)
        self._add_timings(step.timings, rtt)
        terms = self.print_reward_fn(step)
        if len(step.observation):
            self._obs = self._observe_values(step.observation)
        self._play["return"] += terms.total
        self._play["collisions"] += int(step.collided)
        self._play["printed"] += int(step.printable and not step.toolpath_failed)
        self._play["max_height"] = max(self._play["max_height"], step.height_after)
        info = step.as_info()
        info["reward_terms"] = terms.as_dict()
        info["instance_restarted"] = False
        truncated = self._drops >= self.max_drops
        if truncated:
            info["play"] = dict(
                self._play, actions=self._drops, final_height=step.height_after,
                final_covered_area=step.covered_area_after, final_segments=step.segment_count, abandoned=False,
            )
        return self._obs.copy(), float(terms.total), False, truncated, info
