"""Case A built to a goal: a goal-conditioned block stacking env in Gymnasium's goal convention (issue 35).

A goal is a stack of ``blocks`` blocks whose top stands at a point ``(x, y)`` of the play field (m, table frame).

* Observation: ``Dict`` of ``observation`` (the block stacking env's, by default ``heights+tip``: the 144 heights and
  the tallest stack's top, noised), ``achieved_goal`` and ``desired_goal``: 3 values each, without noise -- the
  tallest stack's top x, y normalised over the play field as the tip observation and the pose action are (so that a
  pose action with these two values drops at the goal), and its blocks / ``max_drops`` (the tip observation's
  count); the empty field reads as its centre with 0 blocks. The achieved goal is the *tallest* stack's: a goal stack
  counts while no other stack on the field stands taller.
* Action: the block stacking env's; by default the structure-relative pose action (``action_mode: pose``,
  ``pose_height: structure``: x, y over the field, the held block's clearance above what is there).
* Goals: each reset draws ``blocks`` from ``goal_blocks`` (an int or an inclusive ``(lo, hi)``) and, unless
  ``goal_xy`` fixes it, ``(x, y)`` uniformly over the inner ``goal_region`` of the field (a fraction of its half
  extent) where the robot can build that many blocks (:data:`REACH_BLOCKS`, with ``goal_reach``), from the env's
  seeded generator. ``reset(options={"goal": {"x": .., "y": .., "blocks": ..}})`` (any of the three) states one;
  :meth:`BlockStackingGoalEnv.set_goal` too.
* Reward: :meth:`BlockStackingGoalEnv.compute_reward` of the achieved and desired goals, vectorised (Hindsight
  Experience Replay recomputes it for relabelled goals): ``sparse`` -- 0 when the top is within ``xy_tolerance_m``
  of the goal's x, y (half a block by default) and the stack has at least the goal's blocks, else -1; ``dense`` --
  minus the distance to that: the x, y distance beyond the tolerance over the field's mean half extent plus the
  missing blocks over the goal's blocks (0 when met). The step reward is exactly ``compute_reward(achieved, desired,
  info)``; the paper's shaped terms stay in ``info["reward_terms"]``.
* Episode: terminated when the goal is met (``terminate_on_success``), else truncated after ``max_drops``.
  ``info["is_success"]`` and ``info["goal_distance"]`` on every step; the play (``info["play"]``) adds ``goal_x``,
  ``goal_y``, ``goal_blocks``, ``goal_success``, ``goal_distance`` and ``shaped_return`` (its ``return`` is the goal
  reward's).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Literal

import numpy as np
from gymnasium import spaces

from agent.envs import scene_api
from agent.envs.backends import Backend
from agent.envs.block_stacking import BlockStackingEnv

#: the scene config a goal env starts from (the caller's ``config`` goes over it)
GOAL_CONFIG: dict[str, Any] = {"action_mode": "pose", "pose_height": "structure"}
GoalReward = Literal["dense", "sparse"]
#: the most blocks a stack drop by drop at a point reaches (the structure action at the least clearance, the default
#: scene), measured on a grid of the default field at normalised x (rows), y (columns) of -0.75 .. 0.75 in steps of
#: 0.25 (x = -0.70 + 0.48 a_x, y = 0.48 a_y m): the robot reaches higher nearer its base (+x). Beyond 0.75 stacks fall
#: off or meet the robot; a goal point uses the least of the grid points around it.
REACH_BLOCKS = np.array([
    [6, 7, 7, 7, 7, 7, 6],
    [8, 8, 9, 9, 9, 8, 8],
    [9, 10, 10, 10, 10, 10, 9],
    [10, 11, 11, 11, 11, 11, 10],
    [11, 11, 12, 12, 12, 11, 11],
    [12, 12, 12, 12, 12, 12, 12],
    [12, 12, 12, 13, 12, 12, 12],
])
REACH_GRID_X_M = scene_api.FIELD_CENTER_M[0] + 0.5 * scene_api.FIELD_SIZE_M[0] * np.linspace(-0.75, 0.75, 7)
REACH_GRID_Y_M = scene_api.FIELD_CENTER_M[1] + 0.5 * scene_api.FIELD_SIZE_M[1] * np.linspace(-0.75, 0.75, 7)
GOAL_VALUES = 3


def reach_blocks(x: float, y: float, block_height_m: float = scene_api.BLOCK_HEIGHT_M) -> int:
    """The blocks (of ``block_height_m``) the robot stacks at ``(x, y)`` (m) by :data:`REACH_BLOCKS`: the least of the
    grid points around it (the point itself on one); 0 outside the grid."""
    gx, gy = REACH_GRID_X_M, REACH_GRID_Y_M
    if not (gx[0] - 1e-9 <= x <= gx[-1] + 1e-9 and gy[0] - 1e-9 <= y <= gy[-1] + 1e-9):
        return 0
    rows, cols = _around(gx, x), _around(gy, y)
    least = int(REACH_BLOCKS[rows[0]:rows[1] + 1, cols[0]:cols[1] + 1].min())
    return int(least * scene_api.BLOCK_HEIGHT_M / block_height_m + 1e-9)


def _around(grid: np.ndarray, v: float, eps: float = 1e-9) -> tuple[int, int]:
    """The first and last index of the grid points next to ``v`` on either side (one point when ``v`` is one)."""
    lo = int(np.flatnonzero(grid <= v + eps)[-1])
    hi = int(np.flatnonzero(grid >= v - eps)[0])
    return min(lo, hi), max(lo, hi)


class BlockStackingGoalEnv(BlockStackingEnv):
    metadata = {"render_modes": []}

    def __init__(
        self,
        backend: Literal["http", "local"] | Backend = "http",
        config: dict[str, Any] | None = None,
        goal_blocks: int | tuple[int, int] | list[int] = (3, 11),
        goal_xy: tuple[float, float] | list[float] | None = None,
        goal_region: float = 0.75,
        goal_reach: bool = True,
        goal_reward: GoalReward = "sparse",
        xy_tolerance_m: float = 0.06,
        terminate_on_success: bool = True,
        max_drops: int = 20,
        observe: str = "heights+tip",
        **kwargs: Any,
    ) -> None:
        """``kwargs``: the block stacking env's others (``manager_url``, ``session``, ``token``, ``obs_noise_std``,
        ``reward``, ...); a goal ends the play, so not its ``success_stack``."""
        if "success_stack" in kwargs:
            raise ValueError("expected no success_stack with a goal env (its goal ends the play), got "
                             f"{kwargs['success_stack']}")
        if goal_reward not in ("dense", "sparse"):
            raise ValueError(f"expected goal_reward dense or sparse, got {goal_reward!r}")
        if not 0.0 < goal_region <= 1.0:
            raise ValueError(f"expected goal_region in (0, 1] (a fraction of the field's half extent), got "
                             f"{goal_region}")
        if xy_tolerance_m <= 0:
            raise ValueError(f"expected xy_tolerance_m > 0, got {xy_tolerance_m}")
        lo, hi = (goal_blocks, goal_blocks) if isinstance(goal_blocks, int) else tuple(goal_blocks)
        if not 1 <= lo <= hi <= max_drops:
            raise ValueError(f"expected goal_blocks 1 <= lo <= hi <= max_drops ({max_drops}), got {goal_blocks}")
        cfg = {**GOAL_CONFIG, **(config or {})}
        super().__init__(backend=backend, config=cfg, max_drops=max_drops, observe=observe, success_stack=None,
                         **kwargs)
        self.goal_blocks = (int(lo), int(hi))
        self.goal_region = float(goal_region)
        self.goal_reach = goal_reach
        self.goal_reward: GoalReward = goal_reward
        self.xy_tolerance_m = float(xy_tolerance_m)
        self.terminate_on_success = terminate_on_success
        size = cfg.get("block_size", (0.12, 0.12, scene_api.BLOCK_HEIGHT_M))
        self.block_height_m = float(size[2])
        self.fixed_xy = None if goal_xy is None else self._checked_xy(float(goal_xy[0]), float(goal_xy[1]))
        inner = self.observation_space
        assert isinstance(inner, spaces.Box)
        goal_box = spaces.Box(np.array([-2.0, -2.0, 0.0], np.float32), np.array([2.0, 2.0, 4.0], np.float32),
                              dtype=np.float32)
        self.observation_space = spaces.Dict({  # type: ignore[assignment]
            "observation": inner, "achieved_goal": goal_box,
            "desired_goal": spaces.Box(goal_box.low, goal_box.high, dtype=np.float32)})
        self._achieved = np.zeros(GOAL_VALUES, dtype=np.float32)
        self._desired = np.zeros(GOAL_VALUES, dtype=np.float32)
        #: the goal in the table frame: x, y (m) and blocks
        self.goal: dict[str, Any] = {}

    # -- goals ----------------------------------------------------------------------------------------------
    def _normalised(self, x: float, y: float, blocks: float) -> np.ndarray:
        xy = (np.array([x, y]) - self._field_center) / self._field_half
        return np.array([*np.clip(xy, -2.0, 2.0), min(4.0, blocks / self.max_drops)], dtype=np.float32)

    def _checked_xy(self, x: float, y: float) -> tuple[float, float]:
        a = (np.array([x, y]) - self._field_center) / self._field_half
        if not np.all(np.abs(a) <= 1.0 + 1e-9):
            lo, hi = self._field_center - self._field_half, self._field_center + self._field_half
            raise ValueError(f"expected a goal x, y on the play field (x {lo[0]:.3f}..{hi[0]:.3f}, y {lo[1]:.3f}.."
                             f"{hi[1]:.3f} m), got ({x}, {y})")
        return x, y

    def _observe(self, height_field: np.ndarray, tip: tuple[float, ...] = (), blocks: int = 0) -> np.ndarray:
        xyz = tip if len(tip) == 3 else (*self._field_center, 0.0)
        self._achieved = self._normalised(float(xyz[0]), float(xyz[1]), blocks)
        return super()._observe(height_field, tip, blocks)

    def _met_and_distance(self, achieved: np.ndarray, desired: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a = np.asarray(achieved, dtype=np.float64)
        d = np.asarray(desired, dtype=np.float64)
        dxy = (a[..., :2] - d[..., :2]) * self._field_half
        dist = np.hypot(dxy[..., 0], dxy[..., 1])
        n_a, n_d = np.rint(a[..., 2] * self.max_drops), np.rint(d[..., 2] * self.max_drops)
        met = (dist <= self.xy_tolerance_m + 1e-9) & (n_a >= n_d)
        far = np.maximum(0.0, dist - self.xy_tolerance_m) / float(np.mean(self._field_half))
        missing = np.maximum(0.0, n_d - n_a) / np.maximum(n_d, 1.0)
        return met, np.where(met, 0.0, far + missing)

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> Any:
        """The step reward of ``achieved_goal``, ``desired_goal`` (``(3,)`` or ``(..., 3)``): a float or an array
        of the leading shape. ``info`` is not read."""
        met, distance = self._met_and_distance(achieved_goal, desired_goal)
        r = -distance if self.goal_reward == "dense" else met.astype(np.float64) - 1.0
        return float(r) if np.ndim(r) == 0 else r

    def set_goal(self, x: float, y: float, blocks: int) -> None:
        """Put the goal (x, y in m on the field, ``blocks`` >= 1) in place of the drawn one (after a reset)."""
        x, y = self._checked_xy(float(x), float(y))
        if int(blocks) < 1:
            raise ValueError(f"expected a goal of >= 1 blocks, got {blocks}")
        reachable = reach_blocks(x, y, self.block_height_m) >= int(blocks)
        self.goal = {"x": x, "y": y, "blocks": int(blocks), "reachable": bool(reachable)}
        self._desired = self._normalised(x, y, int(blocks))

    def draw_goal(self, blocks: int | None = None, fixed: bool = False) -> tuple[float, float, int]:
        """A goal from the env's generator: its blocks from ``goal_blocks`` (unless given), its x, y from ``goal_xy``
        (or the field's centre with ``fixed``) or uniformly over the inner ``goal_region`` of the field where the
        robot builds that many (:func:`reach_blocks`, with ``goal_reach``)."""
        rng = self.np_random
        n = int(rng.integers(self.goal_blocks[0], self.goal_blocks[1] + 1)) if blocks is None else int(blocks)
        if fixed or self.fixed_xy is not None:
            x, y = self.fixed_xy if self.fixed_xy is not None else self._field_center
            return float(x), float(y), n
        for _ in range(1000):
            x, y = self._field_center + rng.uniform(-1.0, 1.0, 2) * self.goal_region * self._field_half
            if not self.goal_reach or reach_blocks(float(x), float(y), self.block_height_m) >= n:
                return float(x), float(y), n
        raise ValueError(f"expected a point of the field's inner {self.goal_region} where the robot stacks {n} blocks "
                         f"(agent.envs.goal_stacking.REACH_BLOCKS), found none: ask for fewer blocks, or goal_reach "
                         f"False")

    def _dict(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        return {"observation": obs, "achieved_goal": self._achieved.copy(), "desired_goal": self._desired.copy()}

    # -- gymnasium API ----------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None  # type: ignore[override]
              ) -> tuple[dict[str, np.ndarray], dict]:
        obs, info = super().reset(seed=seed, options=options)
        given: Mapping[str, Any] = (options or {}).get("goal") or {}
        unknown = sorted(set(given) - {"x", "y", "blocks"})
        if unknown:
            raise ValueError(f"expected goal options among ['blocks', 'x', 'y'], got {unknown}")
        if "x" in given and "y" in given:  # a stated point: no draw of one (nor a refusal beyond the reach)
            n = int(given.get("blocks", self.draw_goal(fixed=True)[2]))
            x, y = float(given["x"]), float(given["y"])
        else:
            x, y, n = self.draw_goal(given.get("blocks"))
        self.set_goal(float(given.get("x", x)), float(given.get("y", y)), n)
        self._play["shaped_return"] = 0.0
        info["goal"] = dict(self.goal)
        return self._dict(obs), info

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool,  # type: ignore[override]
                                                 dict[str, Any]]:
        goal_return = self._play.get("return", 0.0)
        obs, shaped, _, truncated, info = super().step(action)
        achieved = self._achieved.copy()
        reward = float(self.compute_reward(achieved, self._desired, info))
        met, distance = self._met_and_distance(achieved, self._desired)
        self._play["return"] = goal_return + reward  # the base summed the shaped reward: the goal reward's instead
        self._play["shaped_return"] = self._play.get("shaped_return", 0.0) + shaped
        info["is_success"] = bool(met)
        info["goal_distance"] = float(distance)
        abandoned = bool(info.get("play", {}).get("abandoned"))
        terminated = bool(met) and self.terminate_on_success and not abandoned
        info["success"] = bool(met)
        if terminated and "play" not in info:
            info["play"] = dict(self._play, drops=self._drops, final_tower_height=info["tower_height"],
                                final_stack_blocks=info["stack_blocks"], abandoned=False)
        if "play" in info:
            info["play"].update({"return": self._play["return"], "shaped_return": self._play["shaped_return"],
                                 "success": bool(met), "goal_success": bool(met), "goal_distance": float(distance),
                                 "goal_x": self.goal.get("x"), "goal_y": self.goal.get("y"),
                                 "goal_blocks": self.goal.get("blocks")})
        return self._dict(obs), reward, terminated, bool(truncated and not terminated), info
