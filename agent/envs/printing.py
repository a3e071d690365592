"""The printing env (case study B): a UR10 with a print head prints up to 30 segments onto a structure.

* Action: 7 values in [-1, 1] (the scene maps them: the paper's 6 joint offsets + the candidate's rotation, or
  with ``config={"action_mode": "pose"}`` TCP position + bounded tilt + yaw + rotation).
* Observation: the scene's encoding of the 64^3 SDF of the structure (``encoder`` in the scene config: ``cp4``
  by default, 768 values; ``cae144`` with the shipped weights, 144 values), plus Gaussian noise of
  ``obs_noise_std`` (the paper adds noise to the state; it comes from the env's seeded RNG). The size follows the
  encoder (:func:`observation_size`). ``observe="encoded+objects"`` appends what the paper's sensing gives as
  objects (:func:`objects_vector`): per initial block where it stands and where the top of the structure on it
  is, and the top of the tallest structure on the field -- so that a policy can aim at a block without decoding
  the block's position from the height field or the SDF. ``observe="encoded+objects+last"`` appends, after the
  objects, what the last action did: printed (1/0), collided (1/0) and its values (the agent's, clipped; all 0
  after a reset) -- an attempt that prints nothing leaves the structure as it was, so without it a deterministic
  policy sees the same state again and repeats the failed action to the end of the play.
* ``aim="block"`` (with the structure-relative pose action): an object-centric action of 8 values -- the first
  chooses an initial block (its range split evenly over the blocks that stand, in the scene's order), the next two
  an offset of up to :data:`AIM_REACH` (m) from the top of the structure on that block, the last five are the scene
  action's depth, lean, yaw and rotation. The env turns it into the scene's 7 values (``info["scene_action"]``); a
  constant action then prints on whichever block its choice falls on, so choosing *which* block (the lowest, one
  still in reach) is what a policy must read the state for.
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
from simulation.worker.scenes.printing_spec import PrintingConfig

logger = logging.getLogger(__name__)

OBSERVATIONS = printing_api.OBSERVATIONS
AIMS = printing_api.AIMS
#: values per block slot in the objects, and those of the tallest structure's top
BLOCK_VALUES = 6
TALLEST_VALUES = 3
#: aim "block": the largest offset (m) of the print from the top of the chosen block's structure, per axis (a
#: segment's width: far enough to overhang the block's edge, not to reach a neighbour's)
AIM_REACH = 0.09


def aimed_action(a: np.ndarray, blocks: list[Any], block_tops: tuple[tuple[float, ...], ...],
                 cfg: PrintingConfig) -> tuple[np.ndarray, int]:
    """The scene's 7-value action ``(x, y, depth, lean x, lean y, yaw, rotation)`` and the chosen block's index for
    a block-aimed action ``a : (8,)`` (``aim="block"``): ``a[0]`` picks block ``floor((a[0] + 1) / 2 * n)`` of the
    ``n`` that stand, ``a[1:3]`` offset the print by up to :data:`AIM_REACH` from the top of the structure on it
    (``block_tops``, m; the block's centre before the first reply), clipped to the field; ``a[3:]`` pass through.
    With no block the offset is from the field's centre (index -1)."""
    (fx, fy), (sx, sy) = cfg.field_center, cfg.field_size
    out = np.empty(printing_api.ACTION_SIZE, dtype=np.float64)
    k, tx, ty = -1, 0.0, 0.0
    if blocks:
        k = min(int((float(a[0]) + 1.0) / 2.0 * len(blocks)), len(blocks) - 1)
        top = block_tops[k] if k < len(block_tops) else blocks[k]["position"]
        tx, ty = (float(top[0]) - fx) / (sx / 2), (float(top[1]) - fy) / (sy / 2)
    out[0] = np.clip(tx + float(a[1]) * AIM_REACH / (sx / 2), -1.0, 1.0)
    out[1] = np.clip(ty + float(a[2]) * AIM_REACH / (sy / 2), -1.0, 1.0)
    out[2:] = a[3:]
    return out, k


def objects_vector(blocks: list[Any], block_tops: tuple[tuple[float, ...], ...], tallest_top: tuple[float, ...],
                   cfg: PrintingConfig, slots: int) -> np.ndarray:
    """``(slots * 6 + 3,)`` float32: per block slot (the scene's order; empty slots all 0) present (1), the block's
    centre x, y and the top x, y, z of the structure standing on it; then the tallest structure's top x, y, z.
    x and y are in field units ((x - centre) / half the field's size: -1..1 over the field), z in units of the play
    volume's height. ``blocks``: the reset's block dicts (``position``); ``block_tops``, ``tallest_top``: the last
    reply's (m)."""
    (fx, fy), (sx, sy), vz = cfg.field_center, cfg.field_size, cfg.volume_height

    def xyz(p: tuple[float, ...] | list[float]) -> list[float]:
        return [(float(p[0]) - fx) / (sx / 2), (float(p[1]) - fy) / (sy / 2), float(p[2]) / vz]

    out = np.zeros(slots * BLOCK_VALUES + TALLEST_VALUES, dtype=np.float32)
    for k, block in enumerate(blocks[:slots]):
        centre = block["position"]
        top = block_tops[k] if k < len(block_tops) else (*centre[:2], 2 * float(centre[2]))
        out[k * BLOCK_VALUES:(k + 1) * BLOCK_VALUES] = [1.0, *xyz(centre)[:2], *xyz(top)]
    if len(tallest_top) == 3:
        out[slots * BLOCK_VALUES:] = xyz(tallest_top)
    return out

#: the encoders' output sizes for an SDF of ``shape`` (the scene's ``simulation.state.encoders``)
_CP_RANKS = {"cp1": 1, "cp4": 4, "cp12": 12, "cp4t": 4}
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
        observe: str = "encoded",
        aim: str = "field",
    ) -> None:
        if observe not in OBSERVATIONS:
            raise ValueError(f"expected observe one of {list(OBSERVATIONS)}, got {observe!r}")
        if aim not in AIMS:
            raise ValueError(f"expected aim one of {list(AIMS)}, got {aim!r}")
        cfg = dict(config or {})
        cfg.setdefault("encoder", "cp4")
        self.scene_cfg = PrintingConfig(**cfg)  # the scene's defaults (field, volume); refuses a bad config early
        if aim == "block" and not (self.scene_cfg.action_mode == "pose" and self.scene_cfg.pose_height == "structure"):
            raise ValueError(f"expected the structure-relative pose action for aim 'block' (action_mode pose, "
                             f"pose_height structure; --action structure), got {self.scene_cfg.action_mode} with "
                             f"{self.scene_cfg.pose_height}")
        self.aim = aim
        positions = self.scene_cfg.block_positions
        # as many slots as blocks may stand: a policy trained on 1-3 drawn blocks reads a sweep's placed one
        self.slots = max(self.scene_cfg.initial_blocks[1], len(positions or ()))
        self._blocks: list[Any] = []
        self._block_tops: tuple[tuple[float, ...], ...] = ()
        self._tallest_top: tuple[float, ...] = ()
        self._encoded: np.ndarray | None = None  # the scene's last encoded state (the observation without extras)
        super().__init__(backend=backend, manager_url=manager_url, session=session, token=token, config=cfg,
                         max_drops=max_actions, obs_noise_std=obs_noise_std, timeout_s=timeout_s,
                         reset_retries=reset_retries, retry_pause_s=retry_pause_s, session_dir=session_dir,
                         scene_target=printing_api.SCENE_TARGET, scene=printing_api.SCENE)
        self.observe = observe  # after the base's, which sets case A's
        self.print_reward_fn: PrintRewardFn = reward_fn or make_print_reward_fn(reward)
        shape = tuple(cfg.get("sdf_shape", (64, 64, 64)))
        self.n_encoded = observation_size(str(cfg["encoder"]), shape)
        self.action_size = printing_api.ACTION_SIZE + (1 if aim == "block" else 0)
        self._last = np.zeros(2 + self.action_size, dtype=np.float32)
        n = self.n_encoded + len(self._extras())
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self.action_size,), dtype=np.float32)
        self._obs = np.zeros(n, dtype=np.float32)

    def _extras(self) -> np.ndarray:
        """What ``observe`` appends to the encoded state: the objects, and the last action's outcome."""
        parts = []
        if self.observe.startswith("encoded+objects"):
            parts.append(objects_vector(self._blocks, self._block_tops, self._tallest_top, self.scene_cfg,
                                        self.slots))
        if self.observe.endswith("+last"):
            parts.append(self._last)
        return np.concatenate(parts) if parts else np.zeros(0, dtype=np.float32)

    def _observe_values(self, values: np.ndarray) -> np.ndarray:
        obs = np.asarray(values, dtype=np.float64).reshape(-1)
        if obs.shape == (self.n_encoded,):
            self._encoded = obs
            obs = np.concatenate([obs, self._extras()])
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
        self._last = np.zeros_like(self._last)
        self._blocks, self._block_tops, self._tallest_top = list(start.blocks), start.block_tops, start.tallest_top
        self._play = {"return": 0.0, "collisions": 0, "printed": 0, "max_height": start.height,
                      "start_height": start.height, "start_covered_area": start.covered_area,
                      "start_tallest_height": start.tallest_height, "blocks": len(start.blocks), "seconds": {}}
        self._obs = self._observe_values(start.observation)
        return self._obs.copy(), {"scene_seed": scene_seed, "blocks": list(start.blocks)}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (self.action_size,):
            raise InvalidAction(f"expected {self.action_size} action values, got shape {np.shape(action)}")
        if not np.all(np.isfinite(a)):
            raise InvalidAction(f"expected finite action values, got {a.tolist()}")
        aimed: int | None = None
        clipped = np.clip(a, -1.0, 1.0)
        if self.aim == "block":
            a, aimed = aimed_action(clipped, self._blocks, self._block_tops, self.scene_cfg)
        self._drops += 1
        content, abandoned, rtt = self._call_step(printing_api.STEP_COMMAND,
                                                  {printing_api.ACTION_ARG: a.tolist()}, "actions")
        if abandoned is not None:
            return self._obs.copy(), 0.0, False, True, abandoned
        step = printing_api.parse_step(content)
        self._add_timings(step.timings, rtt)
        terms = self.print_reward_fn(step)
        if step.block_tops:
            self._block_tops, self._tallest_top = step.block_tops, step.tallest_top
        printed = bool(step.printable and not step.toolpath_failed)
        self._last = np.concatenate([[float(printed), float(step.collided)], clipped]).astype(np.float32)
        if len(step.observation):
            self._obs = self._observe_values(step.observation)
        elif self.observe.endswith("+last") and self._encoded is not None:
            self._obs = self._observe_values(self._encoded)
        self._play["return"] += terms.total
        self._play["collisions"] += int(step.collided)
        self._play["printed"] += int(printed)
        self._play["max_height"] = max(self._play["max_height"], step.height_after)
        info = step.as_info()
        info["reward_terms"] = terms.as_dict()
        info["instance_restarted"] = False
        if aimed is not None:
            info["scene_action"], info["aimed_block"] = a.tolist(), aimed
        truncated = self._drops >= self.max_drops
        if truncated:
            info["play"] = dict(
                self._play, actions=self._drops, final_height=step.height_after,
                final_covered_area=step.covered_area_after, final_segments=step.segment_count, abandoned=False,
                **{f"final_{k}": v for k, v in step.build_info().items() if k not in ("tallest_top", "block_tops")},
                # the FE measures of the structure at the end (NaN: the scene's fe_analysis was off)
                final_fe_max_displacement=step.fe_max_displacement, final_fe_utilisation=step.fe_utilisation,
            )
        return self._obs.copy(), float(terms.total), False, truncated, info
