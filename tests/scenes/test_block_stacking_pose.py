"""The block_stacking scene's ``pose`` action mode: a TCP pose over the play field solved by the closed-form IK.
Real pybullet, real OMPL; the reward of an unreachable pose is the agent's collision penalty."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from agent.envs.scene_api import parse_step
from agent.rewards import PAPER, shaped_reward
from simulation.sim.ur10 import dh_fk
from simulation.worker.scenes.block_stacking import (
    ActArgs,
    BlockStackingConfig,
    BlockStackingScene,
    PoseArgs,
    ResetArgs,
)


@pytest.fixture()
def scene(tmp_path):
    s = BlockStackingScene(BlockStackingConfig(action_mode="pose"), tmp_path)
    s.reset(ResetArgs(seed=3))
    yield s
    s.close()


def test_drops_above_the_tip_build_a_stack(scene: BlockStackingScene) -> None:
    """Each drop 4 cm above the last block's top grows the stack by one, where the pose asked for it."""
    x, y = -0.62, 0.1
    for k in range(5):
        info = scene.act(ActArgs(action=scene.poses.action_at(x, y, 0.08 * k + 0.1)))
        assert info["ik"] and info["collision"] == "none" and info["reachable"], info["collision_hits"]
        assert info["grew"] and info["stack_blocks"] == k + 1
        assert np.allclose(info["block_pose"]["position"][:2], (x, y), atol=0.01)
        # the joints really put the TCP where the action asked
        tcp = dh_fk(info["joints"], tcp_offset=scene.cell.tcp_offset)[:3, 3]
        assert np.allclose(tcp, info["tcp_pose"]["position"], atol=1e-6)
    assert info["tower_height"] == pytest.approx(0.40, abs=0.01)


def test_the_ik_branch_that_p1_finds_free_is_taken(scene: BlockStackingScene) -> None:
    """Above a 2-block stack, the branch nearest home swings the elbow into the blocks at some heights; another
    branch within the limits is free and is taken, so that every height above the stack is reachable."""
    for k in range(2):
        scene.act(ActArgs(action=scene.poses.action_at(-0.7, 0.0, 0.08 * k + 0.1)))
    for z in (0.38, 0.47):
        res = scene.collision_check(PoseArgs(action=scene.poses.action_at(-0.7, 0.0, z)))
        assert res["ik"] and res["collision"] == "none"


def test_a_pose_without_ik_solution_is_unreachable_and_penalised(tmp_path) -> None:
    scene = BlockStackingScene(BlockStackingConfig(action_mode="pose", pose_z_range=(0.1, 3.0)), tmp_path)
    try:
        scene.reset(ResetArgs(seed=0))
        info = scene.act(ActArgs(action=[0.0, 0.0, 1.0, 0.0, 0.0, 0.0]))  # the TCP 3 m above the field
        assert not info["ik"] and info["joints"] is None and not info["reachable"] and not info["dropped"]
        assert info["block_count"] == 0 and info["stack_blocks"] == 0
        step = parse_step(info)
        assert step.collided and shaped_reward(step, PAPER).total == PAPER.collision
        assert scene.plan(PoseArgs(action=[0.0, 0.0, 1.0, 0.0, 0.0, 0.0]))["solved"] is False
    finally:
        scene.close()


def test_random_pose_actions_mostly_drop_and_corners_are_safe(scene: BlockStackingScene) -> None:
    """Uniform random poses and the corners of the action box: every act answers, none raises; most random
    poses over the field are reachable drops (joints mode: most collide)."""
    rng = np.random.default_rng(0)
    dropped = 0
    for _ in range(20):
        dropped += scene.act(ActArgs(action=rng.uniform(-1, 1, 6).tolist()))["dropped"]
    assert dropped >= 12
    scene.reset(ResetArgs(seed=4))
    for corner in ([1.0] * 6, [-1.0] * 6, [1, -1, 1, -1, 1, -1], [-1, 1, -1, 1, -1, 1]):
        info = scene.act(ActArgs(action=[float(v) for v in corner]))
        assert isinstance(info["reachable"], bool)


def test_structure_height_drops_just_above_what_is_there(tmp_path) -> None:
    """pose_height=structure: one constant action stacks, each drop the clearance above the last block's top (the
    TCP rises by one block per drop); off the stack, the same height value drops onto the table."""
    cfg = BlockStackingConfig(action_mode="pose", pose_height="structure", pose_clearance_range=(0.01, 0.21))
    scene = BlockStackingScene(cfg, tmp_path)
    try:
        scene.reset(ResetArgs(seed=1))
        half = cfg.block_size[2] / 2
        zs = []
        for k in range(4):
            info = scene.act(ActArgs(action=[0.2, -0.3, -1.0, 0.0, 0.0, 0.0]))  # clearance 0.01 m
            assert info["reachable"] and info["grew"] and info["stack_blocks"] == k + 1, info["collision_hits"]
            zs.append(info["tcp_pose"]["position"][2])
        assert zs[0] == pytest.approx(half + 0.01, abs=1e-4)
        assert np.diff(zs) == pytest.approx([cfg.block_size[2]] * 3, abs=0.004)
        # the middle of the range (0.11 m) over the table beside the stack: a new stack of one
        info = scene.act(ActArgs(action=[-0.6, 0.6, 0.0, 0.0, 0.0, 0.0]))
        assert info["tcp_pose"]["position"][2] == pytest.approx(half + 0.11, abs=1e-4)
        assert info["dropped"] and info["stack_blocks"] == 4
        # a lean: the lowest corner, not the centre, keeps the clearance over the stack's top
        info = scene.act(ActArgs(action=[0.2, -0.3, -1.0, 0.6, 0.0, 0.0]))
        top = zs[-1] - 0.01 + half  # the fourth block's top: it fell its clearance
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        rot = scene.poses.tcp(np.array([0.2, -0.3, -1.0, 0.6, 0.0, 0.0]))[:3, :3]
        corners = rot @ (signs * np.array(cfg.block_size) / 2).T
        lowest = info["tcp_pose"]["position"][2] + corners[2].min()
        assert lowest == pytest.approx(top + 0.01, abs=0.004)
    finally:
        scene.close()


def test_structure_height_corners_and_edges_are_safe(tmp_path) -> None:
    """The corners of the action box in structure mode, over an empty field and beside blocks: every act answers."""
    scene = BlockStackingScene(BlockStackingConfig(action_mode="pose", pose_height="structure"), tmp_path)
    try:
        scene.reset(ResetArgs(seed=2))
        for corner in ([1.0] * 6, [-1.0] * 6, [1, -1, 1, -1, 1, -1], [-1, 1, -1, 1, -1, 1], [1, 1, -1, 0, 0, 0]):
            info = scene.act(ActArgs(action=[float(v) for v in corner]))
            assert isinstance(info["reachable"], bool) and info["block_count"] <= scene.actions
    finally:
        scene.close()


def test_pose_range_is_validated() -> None:
    with pytest.raises(ValidationError, match="pose_z_range"):
        BlockStackingConfig(action_mode="pose", pose_z_range=(0.5, 0.2))
    with pytest.raises(ValidationError):
        BlockStackingConfig(action_mode="cartesian")  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="pose_clearance_range"):
        BlockStackingConfig(action_mode="pose", pose_height="structure", pose_clearance_range=(0.2, 0.1))
    with pytest.raises(ValidationError):
        BlockStackingConfig(pose_height="above")  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="expected action_mode pose with pose_height structure"):
        BlockStackingConfig(pose_height="structure")  # the joint action has no height value to read
