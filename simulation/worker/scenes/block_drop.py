"""``block_drop``: the physics world of case study A without the robot.

A table (top at z = 0) over a floor, and 12 x 12 x 8 cm blocks dropped at given poses and
simulated until they rest. The state is the block poses plus the 12 x 12 height field over
the play field. Screenshots (TinyRenderer) go to the session's directory.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import pybullet as p

from services.errors import InvalidInput
from services.schemas import Pose
from simulation.sim import world
from simulation.sim.heightfield import PlayField, height_field
from simulation.sim.render import Camera, render_rgb, save_png
from simulation.worker.scenes.base import NoArgs, Scene, SceneConfig, command
from simulation.worker.scenes.block_drop_spec import (  # re-exported: the models live in the spec
    SPEC,
    BlockDropConfig,
    DropArgs,
    ResetArgs,
    ScreenshotArgs,
)


class BlockDropScene(Scene):
    spec = SPEC  # name, description, Config and the commands' args and docs

    def __init__(self, config: SceneConfig, session_dir: Any) -> None:
        super().__init__(config, session_dir)
        assert isinstance(config, BlockDropConfig)
        self.cfg = config
        self.client = world.connect()
        self.table_spec = world.TableSpec(size_xy=config.table_size, lateral_friction=config.friction,
                                          restitution=config.restitution)
        self.block_spec = world.BlockSpec(size=config.block_size, mass=config.block_mass,
                                          lateral_friction=config.friction, restitution=config.restitution)
        self.field = PlayField(size_xy=config.field_size, cells=config.field_cells)
        self.table = world.create_table(self.client, self.table_spec)
        self.floor = world.create_floor(self.client, -config.table_height)
        self.blocks: list[int] = []
        self.rng = np.random.default_rng()
        self.shots = 0
        half = max(config.table_size) / 2 + 3.0
        self.bounds_min = (-half, -half, -config.table_height - 0.5)
        self.bounds_max = (half, half, 5.0)
        #: where a block may be dropped: a metre inside the world's bounds, above the floor (a block dropped
        #: further out would be a faulty world at once and get the instance reset, for a typo)
        self.drop_min = (-half + 1.0, -half + 1.0, -config.table_height)
        self.drop_max = (half - 1.0, half - 1.0, 3.0)

    # ------------------------------------------------------------------ commands (their docs: the spec)
    @command(ResetArgs)
    def reset(self, args: ResetArgs) -> dict[str, Any]:
        world.remove_bodies(self.client, self.blocks)
        self.blocks = []
        self.rng = np.random.default_rng(args.seed)
        for _ in range(args.random_blocks):
            self._drop_random()
        return self._state()

    @command(DropArgs)
    def drop(self, args: DropArgs) -> dict[str, Any]:
        if len(self.blocks) >= self.cfg.max_blocks:
            raise InvalidInput(f"expected at most {self.cfg.max_blocks} blocks (max_blocks), got one more")
        pos = args.pose.position
        if not all(lo <= v <= hi for lo, v, hi in zip(self.drop_min, pos, self.drop_max, strict=True)):
            raise InvalidInput(f"expected a position within {list(self.drop_min)}..{list(self.drop_max)} m, "
                               f"got {pos}")
        started = time.perf_counter()
        body = world.create_block(self.client, self.block_spec, args.pose.position, args.pose.quaternion)
        clash = world.penetrations(self.client, body, [self.table, self.floor, *self.blocks])
        if clash:
            p.removeBody(body, physicsClientId=self.client)
            what = "the table" if self.table in clash else "the floor" if self.floor in clash else (
                f"block #{self.blocks.index(clash[0])}")
            raise InvalidInput(f"expected a pose where the new block overlaps nothing, got one inside {what}")
        self.blocks.append(body)
        rest = world.step_until_rest(self.client, self.blocks,
                                     max_steps=max(1, math.ceil(args.max_time_s / world.TIME_STEP)))
        pose = world.body_poses(self.client, [body])[0]
        heights = height_field(self.client, self.field)
        return {
            "block": len(self.blocks) - 1,
            "rested": rest.rested,
            "steps": rest.steps,
            "sim_time_s": rest.sim_time_s,
            "pose": {"position": pose[:3], "quaternion": pose[3:]},
            "max_height": float(heights.max()),
            "wall_ms": (time.perf_counter() - started) * 1e3,
        }

    @command(NoArgs)
    def state(self, args: NoArgs) -> dict[str, Any]:
        return self._state()

    @command(ScreenshotArgs)
    def screenshot(self, args: ScreenshotArgs) -> dict[str, Any]:
        self.shots += 1
        stem = args.name or f"shot_{self.shots:05d}"
        rgb = render_rgb(self.client, Camera(), args.width, args.height)
        path = save_png(rgb, self.session_dir / f"{stem}.png")
        return {"file": path.name, "path": str(path), "width": args.width, "height": args.height}

    # ------------------------------------------------------------------ helpers
    def _state(self) -> dict[str, Any]:
        poses = world.body_poses(self.client, self.blocks)
        heights = height_field(self.client, self.field)
        return {
            "blocks": [{"index": i, "position": row[:3], "quaternion": row[3:]} for i, row in enumerate(poses)],
            "height_field": heights,
            "max_height": float(heights.max()) if heights.size else 0.0,
            "field": {"center_xy": self.field.center_xy, "size_xy": self.field.size_xy, "cells": self.field.cells},
        }

    def _drop_random(self) -> None:
        hx, hy = self.field.size_xy[0] / 2 - 0.06, self.field.size_xy[1] / 2 - 0.06
        for _ in range(20):
            x, y = self.rng.uniform(-hx, hx), self.rng.uniform(-hy, hy)
            yaw = self.rng.uniform(-math.pi, math.pi)
            local = PlayField(center_xy=(x, y), size_xy=(0.3, 0.3), cells=(5, 5))
            z = float(height_field(self.client, local).max())
            quat = p.getQuaternionFromEuler((0.0, 0.0, yaw))
            try:
                self.drop(DropArgs(pose=Pose(position=[x, y, z + self.block_spec.size[2] / 2 + 0.02],
                                             quaternion=list(quat)), max_time_s=5.0))
                return
            except InvalidInput:
                continue

    def check_health(self) -> str | None:
        return world.fault_reason(world.body_poses(self.client, self.blocks), self.bounds_min, self.bounds_max)

    def close(self) -> None:
        world.disconnect(self.client)
