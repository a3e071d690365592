"""Case B built to a brief: a goal-conditioned printing env in Gymnasium's goal convention (issue 35).

* Observation: ``Dict`` of ``observation`` (the printing env's: by default the ``heights16`` height field with its
  noise), ``achieved_goal`` (the same height field without noise, in units of the play volume's height: what was
  built) and ``desired_goal`` (the brief's goal as a height map: :func:`agent.briefs.checks.desired_map`).
* Action: the printing env's; by default the structure-relative pose action (``action_mode: pose``,
  ``pose_height: structure``).
* Goals: each reset draws a brief from ``briefs`` (library names, families, splits: :func:`agent.briefs.select`, or
  brief objects) and a concrete goal from it (its placements drawn from the env's seeded generator).
* Reward: :meth:`PrintingGoalEnv.compute_reward` of the achieved and desired goals, vectorised (Hindsight
  Experience Replay recomputes it for relabelled goals): ``dense`` -- minus the goal distance
  (:func:`agent.briefs.checks.goal_distance`); ``sparse`` -- 0 when every required cell is met, else -1. The step
  reward is exactly ``compute_reward(achieved, desired, info)``.
* Episode: ends terminated when the goal vectors are met and the exact check agrees (``terminate_on_success``; a
  height map cannot tell a bridge from a ledge), else truncated after the brief's ``max_actions`` (the largest of the
  briefs' unless given). At the end the exact check runs on the state mesh (:func:`agent.briefs.checks.check`):
  ``info["brief"]`` and, in ``info["play"]``, ``brief_success``,
  ``brief_distance``, ``brief`` and ``brief_kind``; ``info["is_success"]`` is the goal vectors' verdict on every
  step and the exact check's on the last.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import numpy as np
from gymnasium import spaces

from agent import briefs as briefs_mod
from agent.briefs import checks
from agent.briefs.models import AnyBrief, Goal
from agent.envs.backends import Backend
from agent.envs.printing import PrintingEnv
from agent.errors import WorkerFault
from agent.rewards_printing import PrintRewardFn

#: the scene config a goal env starts from (a brief's ``scene`` and the caller's ``config`` go over it)
GOAL_CONFIG: dict[str, Any] = {"action_mode": "pose", "pose_height": "structure", "encoder": "heights16"}
GoalReward = Literal["dense", "sparse"]


def merged_scene(chosen: list[AnyBrief]) -> dict[str, Any]:
    """The scene keys the briefs need; a ValueError when two briefs want different values of one key (the scene's
    config is fixed for an instance)."""
    out: dict[str, Any] = {}
    for b in chosen:
        for k, v in b.scene.items():
            if k in out and out[k] != v:
                raise ValueError(f"expected briefs that agree on the scene's {k!r}, got {out[k]!r} and {v!r} "
                                 f"({b.name}): train them in separate envs")
            out[k] = v
    return out


class PrintingGoalEnv(PrintingEnv):
    metadata = {"render_modes": []}

    def __init__(
        self,
        backend: Literal["http", "local"] | Backend = "http",
        manager_url: str = "http://127.0.0.1:8000",
        session: str | None = None,
        token: str | None = None,
        config: dict[str, Any] | None = None,
        briefs: str | list[str] | list[AnyBrief] = "train:column",
        goal_reward: GoalReward = "dense",
        terminate_on_success: bool = True,
        max_actions: int | None = None,
        obs_noise_std: float = 0.01,
        timeout_s: float = 60.0,
        reset_retries: int = 5,
        retry_pause_s: float = 1.0,
        session_dir: str | Path | None = None,
        observe: str = "encoded",
        reward: str | dict[str, Any] = "paper",
        reward_fn: PrintRewardFn | None = None,
    ) -> None:
        if goal_reward not in ("dense", "sparse"):
            raise ValueError(f"expected goal_reward dense or sparse, got {goal_reward!r}")
        if isinstance(briefs, list) and briefs and not isinstance(briefs[0], str):
            chosen: list[AnyBrief] = list(briefs)
        else:
            chosen = briefs_mod.select(briefs)  # type: ignore[arg-type]
        self.briefs = chosen
        cfg = {**GOAL_CONFIG, **merged_scene(chosen), **(config or {})}
        if any(b.structural for b in chosen):
            cfg.setdefault("fe_analysis", True)  # the scene's FE gives the structural verdict
        encoder = str(cfg["encoder"])
        if not (encoder.startswith("heights") and encoder[7:].isdigit()):
            raise ValueError(f"expected a heights encoder (heights16) for the goal env (its goals are height maps), "
                             f"got encoder {encoder!r}")
        self.cells = int(encoder[7:])
        self._raw = np.zeros(self.cells * self.cells, dtype=np.float32)
        steps = max_actions if max_actions is not None else max(b.max_actions for b in chosen)
        super().__init__(backend=backend, manager_url=manager_url, session=session, token=token, config=cfg,
                         max_actions=steps, obs_noise_std=obs_noise_std, reward=reward, reward_fn=reward_fn,
                         timeout_s=timeout_s, reset_retries=reset_retries, retry_pause_s=retry_pause_s,
                         session_dir=session_dir, observe=observe)
        self.goal_reward: GoalReward = goal_reward
        self.terminate_on_success = terminate_on_success
        k = self.cells * self.cells
        inner = self.observation_space
        assert isinstance(inner, spaces.Box)
        self._inner: spaces.Box = inner
        goal_box = spaces.Box(-1.0, np.inf, shape=(k,), dtype=np.float32)
        self.observation_space = spaces.Dict({  # type: ignore[assignment]
            "observation": self._inner,
            "achieved_goal": goal_box,
            "desired_goal": spaces.Box(-1.0, np.inf, shape=(k,), dtype=np.float32),
        })
        self.goal: Goal | None = None
        self._desired = np.zeros(k, dtype=np.float32)

    # -- goals ----------------------------------------------------------------------------------------------
    def _observe_values(self, values: np.ndarray) -> np.ndarray:
        raw = np.asarray(values, dtype=np.float64).reshape(-1)[: self.cells * self.cells]
        if raw.shape == self._raw.shape:
            self._raw = (raw / float(self.scene_cfg.volume_height)).astype(np.float32)
        obs = np.asarray(values, dtype=np.float64).reshape(-1)
        if obs.shape == (self.n_encoded,):
            self._encoded = obs
            obs = np.concatenate([obs, self._extras()])
        if obs.shape != self._inner.shape:
            raise WorkerFault(f"expected an observation of {self._inner.shape} values, got {obs.shape}")
        if self.obs_noise_std > 0:
            obs = obs + self.np_random.normal(0.0, self.obs_noise_std, size=obs.shape)
        return obs.astype(np.float32)

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> Any:
        """The step reward of ``achieved_goal``, ``desired_goal`` (``(k,)`` or ``(..., k)``): a float or an array
        of the leading shape. ``info`` is not read."""
        if self.goal_reward == "dense":
            r = -checks.goal_distance(achieved_goal, desired_goal, self.scene_cfg.volume_height)
        else:
            r = checks.goal_met(achieved_goal, desired_goal, self.scene_cfg.volume_height).astype(np.float64) - 1.0
        return float(r) if np.ndim(r) == 0 else r

    def _dict(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        return {"observation": obs, "achieved_goal": self._raw.copy(), "desired_goal": self._desired.copy()}

    def goal_cells(self) -> list[list[float]]:
        """``(k, 2)``: each goal value's cell centre x, y in the pose action's field units (``(x - centre) / half the
        field's size``), in the goal maps' x-major order (``agent.goal_features`` reads the maps at an action)."""
        xs, ys = checks.cell_centres(self.scene_cfg, self.cells)
        (cx, cy), (sx, sy) = self.scene_cfg.field_center, self.scene_cfg.field_size
        gx, gy = np.meshgrid((xs - cx) / (sx / 2), (ys - cy) / (sy / 2), indexing="ij")
        return np.stack([gx.reshape(-1), gy.reshape(-1)], axis=1).tolist()

    def set_goal(self, goal: Goal) -> None:
        """Put ``goal`` in place of the drawn one (after a reset; a planner or ``deepbuilder design`` states it)."""
        self.goal = goal
        self._desired = checks.desired_map(goal, self.scene_cfg, self.cells)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None  # type: ignore[override]
              ) -> tuple[dict[str, np.ndarray], dict]:
        obs, info = super().reset(seed=seed, options=options)
        brief = self.briefs[int(self.np_random.integers(len(self.briefs)))]
        if options and options.get("brief") is not None:
            brief = options["brief"] if not isinstance(options["brief"], str) else briefs_mod.load(options["brief"])
        self.set_goal(briefs_mod.draw(brief, self.np_random, info["blocks"]))
        assert self.goal is not None
        info["goal"] = self.goal.as_dict()
        return self._dict(obs), info

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:  # type: ignore[override]
        obs, _, _, truncated, info = super().step(action)
        achieved = self._raw.copy()
        reward = self.compute_reward(achieved, self._desired, info)
        met = bool(checks.goal_met(achieved, self._desired, self.scene_cfg.volume_height))
        info["is_success"] = met
        info["goal_distance"] = float(checks.goal_distance(achieved, self._desired, self.scene_cfg.volume_height))
        result: checks.Check | None = None
        if met and self.terminate_on_success and not info.get("instance_restarted"):
            result = self.check_now(info)  # the goal vectors are a height map: the exact check decides
        terminated = result is not None and result.success
        if terminated or truncated:
            if "play" not in info:
                info["play"] = dict(
                    self._play, actions=self._drops, final_height=info["height_after"],
                    final_covered_area=info["covered_area_after"], final_segments=info["segment_count"],
                    abandoned=False, **{f"final_{k}": info[k] for k in ("segments_on_structure", "segments_on_table",
                                                                         "tallest_height", "tallest_covered_area",
                                                                         "tallest_segments")})
            info["play"]["return"] = self._goal_return + reward
            if not info.get("instance_restarted"):
                result = result or self.check_now(info)
                info["brief"] = result.as_dict()
                info["is_success"] = result.success
                info["play"].update(brief=self.goal.brief.name if self.goal else "", brief_kind=self.goal.kind
                                    if self.goal else "", brief_success=result.success,
                                    brief_distance=result.distance, goal_distance=info["goal_distance"])
        self._goal_return += reward
        return self._dict(obs), float(reward), bool(terminated), bool(truncated and not terminated), info

    def check_now(self, info: dict[str, Any] | None = None) -> checks.Check:
        """The exact check of the goal on the structure as it is now (one ``state_mesh`` call)."""
        if self.goal is None:
            raise ValueError("expected a reset before the brief's check, got none")
        mesh = self.backend.call("state_mesh", {})
        cols = checks.read_columns(mesh["vertices"], mesh["faces"], self.scene_cfg)
        return checks.check(self.goal, cols, self.scene_cfg, checks.structural_holds(info or {}))

    @property
    def _goal_return(self) -> float:
        return float(self._play.get("goal_return", 0.0))

    @_goal_return.setter
    def _goal_return(self, value: float) -> None:
        self._play["goal_return"] = value
