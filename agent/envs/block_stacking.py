"""The block stacking env (case study A): a UR10 drops up to 20 blocks to build a tower.

* Action: 6 joint values in [-1, 1] (the scene maps them to angles: axes 1-2 +-90 deg, 3-6 +-180 deg), or the
  pose action's 6 (the scene config's ``action_mode``). ``straight_down=True`` (pose actions only) keeps the first
  three -- x, y and the height (or, with ``pose_height="structure"``, the held block's clearance) -- and drops the
  block straight down and unturned: the lean and the yaw are 0, which the scripted oracle and the best constant hold
  anyway, so that a learner does not have to learn them (:data:`STRAIGHT_DOWN_VALUES`).
* Observation: the 12 x 12 height field of the play field, divided by ``height_scale_m`` and
  flattened to 144 values, plus Gaussian noise of ``obs_noise_std`` (the paper adds noise to the
  state against over-fitting to the empty table; noise comes from the env's seeded RNG). ``observe="heights+tip"``
  appends the tallest stack's top (:data:`TIP_VALUES`: x and y normalised over the play field as the pose action
  spans it, so that pointing a pose action at the top repeats these two values; its height / ``height_scale_m``;
  its blocks / ``max_drops``), noised alike: the stack's place read directly instead of found in 144 heights.
* Reward: :func:`agent.rewards.shaped_reward` of the step's info with the constants of ``reward`` (a preset name
  of :data:`agent.rewards.PRESETS`, ``paper`` by default, or a mapping of :class:`agent.rewards.RewardParams`
  fields), or any ``reward_fn``.
* Episode: ``max_drops`` actions (20, as in the paper), ended by truncation; never terminated.
* Faults: a restarted instance (409) or a worker that does not answer ends the episode by
  truncation with ``info["instance_restarted"]`` / ``info["worker_fault"]``; the next ``reset``
  opens the session's instance again. A training run never dies of a worker fault.

The env is split like panda-gym: the *sim* is the scene behind a backend, the *task* is the
reward function, the env composes them.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from pathlib import Path
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from agent.envs import scene_api
from agent.envs.backends import Backend, HttpBackend, LocalBackend
from agent.errors import InstanceRestarted, InvalidAction, WorkerFault
from agent.rewards import RewardFn, RewardParams, make_reward_fn, reward_params, spare_drops_bonus

logger = logging.getLogger(__name__)

OBS_LOW, OBS_HIGH = -1.0, 2.0
OBSERVATIONS = scene_api.OBSERVATIONS
#: values the tip adds: x, y (over the field, [-1, 1]), height, blocks
TIP_VALUES = 4
#: the scene's action values
ACTION_VALUES = 6
#: the action values with ``straight_down``: x, y, the height or clearance (the lean and the yaw held at 0)
STRAIGHT_DOWN_VALUES = 3


class BlockStackingEnv(gym.Env[np.ndarray, np.ndarray]):
    metadata = {"render_modes": []}

    def __init__(
        self,
        backend: Literal["http", "local"] | Backend = "http",
        manager_url: str = "http://127.0.0.1:8000",
        session: str | None = None,
        token: str | None = None,
        config: dict[str, Any] | None = None,
        max_drops: int = 20,
        obs_noise_std: float = 0.01,
        height_scale_m: float = scene_api.HEIGHT_SCALE_M,
        reward_fn: RewardFn | None = None,
        reward: str | dict[str, Any] = "paper",
        timeout_s: float = 60.0,
        reset_retries: int = 5,
        retry_pause_s: float = 1.0,
        session_dir: str | Path | None = None,
        scene_target: str = scene_api.SCENE_TARGET,
        scene: str = scene_api.SCENE,
        observe: str = "heights",
        success_stack: int | None = None,
        straight_down: bool = False,
    ) -> None:
        super().__init__()
        if straight_down and (config or {}).get("action_mode") != "pose":
            raise ValueError("expected the pose action (config action_mode 'pose') with straight_down, got action_mode "
                             f"{(config or {}).get('action_mode', 'joints')!r}")
        if observe not in OBSERVATIONS:
            raise ValueError(f"expected observe one of {list(OBSERVATIONS)}, got {observe!r}")
        if max_drops < 1:
            raise ValueError(f"expected max_drops >= 1, got {max_drops}")
        if obs_noise_std < 0:
            raise ValueError(f"expected obs_noise_std >= 0, got {obs_noise_std}")
        if success_stack is not None and success_stack < 1:
            raise ValueError(f"expected success_stack >= 1 blocks (or None), got {success_stack}")
        #: a play ends as a success (terminated) once the tallest stack has this many blocks (None: never; the
        #: paper's). At the robot's reach every further drop collides and is penalised, so that without it the
        #: reward prefers a lower stack with fewer collisions (bench/case_a_noise.py)
        self.success_stack = success_stack
        #: the action is x, y and the height or clearance; the lean and the yaw are 0
        self.straight_down = bool(straight_down)
        self.session = session or f"agent-{id(self):x}"
        if backend == "http":
            self.backend: Backend = HttpBackend(
                manager_url=manager_url,
                session=self.session,
                scene=scene,
                config=config,
                token=token,
                timeout_s=timeout_s,
            )
        elif backend == "local":
            self.backend = LocalBackend(config=config, session_dir=session_dir, scene_target=scene_target)
        elif isinstance(backend, str):
            raise ValueError(f"expected backend 'http' or 'local', got {backend!r}")
        else:
            self.backend = backend
        self.max_drops = max_drops
        self.obs_noise_std = float(obs_noise_std)
        self.height_scale_m = float(height_scale_m)
        params = None if reward_fn else reward_params(reward)
        if params is not None and params.spare_drops and success_stack is None:
            raise ValueError("expected a success_stack with the reward's spare_drops (it pays at a success), got "
                             "none")
        #: the reward's constants (None with a ``reward_fn`` of the caller's: no spare-drops bonus then)
        self.reward_params: RewardParams | None = params
        self.reward_fn: RewardFn = reward_fn or make_reward_fn(params or reward_params(reward))
        self.reset_retries = reset_retries
        self.retry_pause_s = retry_pause_s
        self.observe = observe
        #: the scene config the env was made with (as given: the scene fills in its defaults)
        self.config: dict[str, Any] = dict(config or {})
        cfg = config or {}
        self._field_center = np.asarray(cfg.get(scene_api.FIELD_CENTER_KEY, scene_api.FIELD_CENTER_M), dtype=float)
        self._field_half = 0.5 * np.asarray(cfg.get(scene_api.FIELD_SIZE_KEY, scene_api.FIELD_SIZE_M), dtype=float)
        n = scene_api.GRID[0] * scene_api.GRID[1] + (TIP_VALUES if observe == "heights+tip" else 0)
        self.observation_space = spaces.Box(OBS_LOW, OBS_HIGH, shape=(n,), dtype=np.float32)
        #: the action's values (``ACTION_VALUES``; ``STRAIGHT_DOWN_VALUES`` with ``straight_down``)
        self.action_values = STRAIGHT_DOWN_VALUES if self.straight_down else ACTION_VALUES
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self.action_values,), dtype=np.float32)
        self._needs_open = True
        self._drops = 0
        self._obs = np.zeros(n, dtype=np.float32)
        self._play: dict[str, Any] = {}
        #: timings of the last step as the scene reported them, plus the client's round trip
        self.last_timings: dict[str, float] = {}

    # -- observation --------------------------------------------------------------------------
    def _observe(self, height_field: np.ndarray, tip: tuple[float, ...] = (), blocks: int = 0) -> np.ndarray:
        obs = height_field.reshape(-1) / self.height_scale_m
        if self.observe == "heights+tip":
            # no tip in the reply: the empty field's (its centre, on the table)
            xyz = np.asarray(tip if len(tip) == 3 else (*self._field_center, 0.0), dtype=np.float64)
            xy = (xyz[:2] - self._field_center) / self._field_half
            obs = np.concatenate([obs, xy, [xyz[2] / self.height_scale_m, blocks / self.max_drops]])
        if self.obs_noise_std > 0:
            obs = obs + self.np_random.normal(0.0, self.obs_noise_std, size=obs.shape)
        return np.clip(obs, OBS_LOW, OBS_HIGH).astype(np.float32)

    # -- gymnasium API ------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        scene_seed = int(self.np_random.integers(0, 2**31 - 1))
        content = self._reset_scene(scene_seed)
        self._drops = 0
        self._play = {"return": 0.0, "collisions": 0, "growths": 0, "max_tower_height": 0.0, "max_stack_blocks": 0,
                      "seconds": {}}
        self._obs = self._observe(scene_api.height_field_of(content), *scene_api.tip_of(content))
        return self._obs.copy(), {"scene_seed": scene_seed}

    def _reset_scene(self, scene_seed: int) -> Any:
        last: Exception | None = None
        for attempt in range(self.reset_retries + 1):
            try:
                if self._needs_open:
                    self.backend.open()
                    self._needs_open = False
                return self.backend.call(scene_api.RESET_COMMAND, {scene_api.SEED_ARG: scene_seed})
            except (InstanceRestarted, WorkerFault) as exc:
                last = exc
                self._needs_open = True
                logger.warning("session %s: reset attempt %d failed: %s", self.session, attempt + 1, exc)
                time.sleep(self.retry_pause_s * min(2**attempt, 30))
        raise WorkerFault(f"expected a reset within {self.reset_retries + 1} attempts, last error: {last}")

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (self.action_values,):
            raise InvalidAction(f"expected {self.action_values} action values, got shape {np.shape(action)}")
        if not np.all(np.isfinite(a)):
            raise InvalidAction(f"expected finite action values, got {a.tolist()}")
        if self.straight_down:
            a = np.concatenate([a, np.zeros(ACTION_VALUES - STRAIGHT_DOWN_VALUES)])
        self._drops += 1
        content, abandoned, rtt = self._call_step(scene_api.STEP_COMMAND, {scene_api.ACTION_ARG: a.tolist()},
                                                  "drops")
        if abandoned is not None:
            return self._obs.copy(), 0.0, False, True, abandoned
        step = scene_api.parse_step(content)
        self._add_timings(step.timings, rtt)
        terms = self.reward_fn(step)
        terminated = self.success_stack is not None and step.stack_blocks >= self.success_stack
        if terminated and self.reward_params is not None and self.reward_params.spare_drops:
            spare = spare_drops_bonus(self.max_drops - self._drops, self.reward_params)
            terms = dataclasses.replace(terms, total=terms.total + spare, spare=spare)
        self._obs = self._observe(step.height_field, step.tower_tip, step.stack_blocks)
        self._play["return"] += terms.total
        self._play["collisions"] += int(step.collided)
        self._play["growths"] += int(step.grew)
        self._play["max_tower_height"] = max(self._play["max_tower_height"], step.tower_height)
        self._play["max_stack_blocks"] = max(self._play["max_stack_blocks"], step.stack_blocks)
        info = step.as_info()
        del info["timings"]  # wall-clock figures differ run to run; see ``last_timings``
        info["reward_terms"] = terms.as_dict()
        info["instance_restarted"] = False
        truncated = not terminated and self._drops >= self.max_drops
        info["success"] = bool(terminated)
        if terminated or truncated:
            info["play"] = dict(
                self._play, drops=self._drops, final_tower_height=step.tower_height,
                final_stack_blocks=step.stack_blocks, abandoned=False, success=bool(terminated),
            )
        return self._obs.copy(), float(terms.total), terminated, truncated, info

    def _call_step(self, command: str, args: dict[str, Any], count_key: str
                   ) -> tuple[Any, dict[str, Any] | None, float]:
        """The scene's reply to one step, None and the round trip (s); or None, the info of an abandoned episode
        and 0 when the instance was restarted or the worker does not answer. ``count_key`` names the play's action
        count (``drops``, ``actions``)."""
        t0 = time.perf_counter()
        try:
            content = self.backend.call(command, args)
        except (InstanceRestarted, WorkerFault) as exc:
            restarted = isinstance(exc, InstanceRestarted)
            logger.warning("session %s: episode abandoned (%s)", self.session, exc)
            self._needs_open = True
            info: dict[str, Any] = {"instance_restarted": restarted, "worker_fault": None if restarted else str(exc)}
            info["play"] = dict(self._play, **{count_key: self._drops}, abandoned=True)
            return None, info, 0.0
        return content, None, time.perf_counter() - t0

    def _add_timings(self, timings: dict[str, float], rtt: float) -> None:
        """The scene's stage times of this step and the client's round trip ``rtt``, summed over the play too."""
        self.last_timings = dict(timings, client_round_trip_s=rtt)
        seconds = self._play["seconds"]
        for key, value in self.last_timings.items():
            seconds[key] = seconds.get(key, 0.0) + value

    def save_images(self, dest: str | Path) -> Path | None:
        """The session's screenshots (when the scene config switched them on) as a zip at ``dest``."""
        return self.backend.images(Path(dest))

    def close(self) -> None:
        self.backend.close()
        super().close()
