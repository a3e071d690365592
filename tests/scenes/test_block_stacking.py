"""The block_stacking scene in-process: act's info, clipping, bad input, drops that rest, a 10-block tower,
seeded reproducibility, health and screenshots. Real pybullet, real OMPL."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest
from pydantic import ValidationError

from services.sim import world
from services.sim.ur10 import solve_ik
from services.worker.scenes import BUILTIN_SCENES, load_scene_class
from services.worker.scenes.base import NoArgs
from services.worker.scenes.block_stacking import (
    ACTION_SPAN,
    ActArgs,
    BlockStackingConfig,
    BlockStackingScene,
    PoseArgs,
    ResetArgs,
    ScreenshotArgs,
)

DOWN = np.diag([1.0, -1.0, -1.0])  # TCP z pointing down
STARTS = ([0, -1.0, 1.5, -2.0, -1.57, 0], [0, -0.5, 1.0, -2.0, -1.57, 0], [0.5, -1.3, 1.9, -2.2, -1.57, 0])


def joints_at(x: float, y: float, z: float, rotation: np.ndarray = DOWN) -> np.ndarray:
    """Joints putting the TCP at (x, y, z) with ``rotation``, within the action ranges (seeded restarts)."""
    rng = np.random.default_rng(0)
    starts = [*STARTS, *(rng.uniform(-1, 1, 6) * ACTION_SPAN for _ in range(30))]
    for q0 in starts:
        q, residual = solve_ik((x, y, z), rotation, q0, lower=-ACTION_SPAN, upper=ACTION_SPAN)
        if residual < 1e-5:
            return q
    raise AssertionError(f"no IK solution for {(x, y, z)}")


def action_at(x: float, y: float, z: float) -> list[float]:
    """The action (normalised joints) putting the TCP, pointing down, at (x, y, z)."""
    return (joints_at(x, y, z) / ACTION_SPAN).tolist()


@pytest.fixture()
def scene(tmp_path):
    s = BlockStackingScene(BlockStackingConfig.model_validate({}), tmp_path)
    s.reset(ResetArgs(seed=1))
    yield s
    s.close()


def test_registered_under_its_name() -> None:
    assert load_scene_class(BUILTIN_SCENES["block_stacking"]) is BlockStackingScene
    described = BlockStackingScene.describe()
    assert {"act", "reset", "state", "collision_check", "plan", "screenshot"} <= set(described["commands"])


def test_act_info_fields(scene: BlockStackingScene) -> None:
    info = scene.act(ActArgs(action=action_at(-0.7, 0.0, 0.06)))
    for key in ("height_field", "tower_height_before", "tower_height_after", "tower_tip", "tcp_pose",
                "tcp_tip_distance", "tcp_block_distance", "tcp_block_angle", "stuck", "collapsed", "grew",
                "block_count", "collision", "reachable", "clipped", "time_s"):
        assert key in info, key
    assert info["collision"] == "none" and info["reachable"] and info["dropped"]
    assert np.asarray(info["height_field"]).shape == (12, 12)
    assert np.asarray(info["height_field"]).max() == pytest.approx(0.08, abs=3e-3)
    assert info["block_count"] == 1 and not info["stuck"] and not info["grew"] and not info["clipped"]
    assert info["tower_height_after"] == pytest.approx(0.08, abs=3e-3)
    assert info["tcp_block_distance"] == pytest.approx(0.02, abs=5e-3)  # dropped from 2 cm: lands 2 cm lower
    assert info["tcp_block_angle"] < 0.05
    assert set(info["time_s"]) == {"check", "planning", "physics", "measure", "total"}
    assert info["physics"]["rested"]


def test_block_dropped_flat_from_2cm_rests_on_another(scene: BlockStackingScene) -> None:
    first = scene.act(ActArgs(action=action_at(-0.7, 0.1, 0.04 + 0.02)))
    second = scene.act(ActArgs(action=action_at(-0.7, 0.1, 0.12 + 0.02)))
    assert first["block_count"] == second["block_count"] == 2 - 0 or second["block_count"] == 2
    assert second["grew"] and not second["collapsed"] and not second["stuck"]
    assert second["tower_height_after"] == pytest.approx(0.16, abs=3e-3)
    poses = scene.state(NoArgs())["blocks"]
    assert np.allclose(poses[1, :2], poses[0, :2], atol=5e-3)  # right on top
    assert second["tcp_tip_distance"] == pytest.approx(0.02 + 0.04, abs=5e-3)  # TCP to the first block's top


def test_ten_block_tower_stands(scene: BlockStackingScene) -> None:
    c, size = scene.client, scene.block_spec.size
    for k in range(10):
        scene.blocks.append(world.create_block(c, scene.block_spec, (-0.7, 0.0, size[2] * (k + 0.5) + 1e-4)))
    rest = world.step_until_rest(c, scene.blocks, max_steps=240 * 2)
    for _ in range(240 * 3):  # and three more seconds
        p.stepSimulation(physicsClientId=c)
    poses = world.body_poses(c, scene.blocks)
    assert rest.rested
    assert np.abs(poses[:, 0] + 0.7).max() < 0.005 and np.abs(poses[:, 1]).max() < 0.005
    assert scene.state(NoArgs())["tower_height"] == pytest.approx(0.8, abs=5e-3)


def test_collision_classes_through_act(scene: BlockStackingScene) -> None:
    table = scene.act(ActArgs(action=[0.0, 1.0, 0.0, 0.0, 0.0, 0.0]))
    assert table["collision"] == "static" and "table" in table["collision_hits"] and not table["dropped"]
    folded = scene.act(ActArgs(action=[0.0, -0.6, 1.0, 0.0, 0.0, 0.0]))
    assert folded["collision"] == "self"
    scene.act(ActArgs(action=action_at(-0.7, 0.0, 0.06)))
    into_block = scene.act(ActArgs(action=action_at(-0.7, 0.0, 0.10)))  # held block 4 cm into the placed one
    assert into_block["collision"] == "dynamic" and into_block["block_count"] == 1
    assert scene.collision_check(PoseArgs(action=action_at(-0.7, 0.0, 0.10)))["collision"] == "dynamic"


def test_plan_command_returns_a_path(scene: BlockStackingScene) -> None:
    out = scene.plan(PoseArgs(action=action_at(-0.8, 0.2, 0.3)))
    assert out["solved"] and out["collision"] == "none"
    path = np.asarray(out["path"])
    assert np.allclose(path[0], scene.cell_spec.home)
    assert np.allclose(path[-1], np.asarray(action_at(-0.8, 0.2, 0.3)) * ACTION_SPAN)


def test_clipping_is_reported(scene: BlockStackingScene) -> None:
    a = action_at(-0.7, 0.0, 0.3)
    a[5] = 1.7  # wrist 3 beyond +180 deg: clipped to +180 (the same block pose up to a turn about z)
    info = scene.act(ActArgs(action=a))
    assert info["clipped"] and info["action"][5] == 1.0
    assert info["joints"][5] == pytest.approx(math.pi)
    ok = scene.act(ActArgs(action=[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
    assert not ok["clipped"]


@pytest.mark.parametrize("bad", [[0.0] * 5, [0.0] * 7, [0.0] * 5 + [math.nan], [0.0] * 5 + [math.inf], []])
def test_bad_actions_are_validation_errors(bad: list[float]) -> None:
    with pytest.raises(ValidationError) as err:
        ActArgs(action=bad)
    assert isinstance(err.value, ValueError)
    assert ActArgs.model_validate({"action": [0.1] * 6}).action == [0.1] * 6


def test_config_refuses_unknown_keys_and_planners() -> None:
    with pytest.raises(ValidationError):
        BlockStackingConfig.model_validate({"planner": "PRM"})
    with pytest.raises(ValidationError):
        BlockStackingConfig.model_validate({"speed": "fast"})


def _run(tmp_path, planner: str, seed: int, actions: np.ndarray, episodes: int = 1) -> list[list[dict]]:
    cfg = {"planner": planner, "plan_direct_first": False, "plan_max_iterations": 2000, "plan_timeout_s": 30.0}
    s = BlockStackingScene(BlockStackingConfig.model_validate(cfg), tmp_path)
    try:
        runs = []
        for _ in range(episodes):
            s.reset(ResetArgs(seed=seed))
            runs.append([s.act(ActArgs(action=a.tolist())) for a in actions])
        return runs
    finally:
        s.close()


def _same(a: list[dict], b: list[dict]) -> None:
    for x, y in zip(a, b, strict=True):
        assert x["collision"] == y["collision"] and x["reachable"] == y["reachable"]
        assert x["plan"]["iterations"] == y["plan"]["iterations"]
        assert np.array_equal(x["height_field"], y["height_field"])
        assert x["tower_height_after"] == y["tower_height_after"]
        assert x["tcp_block_distance"] == y["tcp_block_distance"]
        assert x["block_pose"] == y["block_pose"]


def test_seeded_replay_is_reproducible(tmp_path) -> None:
    rng = np.random.default_rng(0)
    actions = np.concatenate([rng.uniform(-1, 1, (6, 6)),
                              np.array([action_at(-0.7, 0.0, 0.3), action_at(-0.75, 0.1, 0.4),
                                        action_at(-0.65, -0.1, 0.25), action_at(-0.7, 0.02, 0.2)])])
    first, again = _run(tmp_path / "a", "BiTRRT", 5, actions, episodes=2)
    (other,) = _run(tmp_path / "b", "BiTRRT", 5, actions)
    assert sum(i["dropped"] for i in first) >= 2
    assert sum(not i["plan"]["direct"] and i["plan"]["iterations"] > 0 for i in first) >= 1  # BiTRRT searched
    _same(first, other)  # a second scene, same seed
    _same(first, again)  # the same scene after an episode, reset with the same seed


def test_stuck_block_when_the_gripper_points_up(scene: BlockStackingScene) -> None:
    q = joints_at(-0.8, 0.0, 0.6, np.eye(3))  # TCP z up: the released block lies in the open gripper
    info = scene.act(ActArgs(action=(q / ACTION_SPAN).tolist()))
    assert info["collision"] == "none" and info["dropped"]
    assert info["stuck"] and info["block_count"] == 0 and not info["grew"]


def test_health_reports_nan_and_bodies_flying_off(scene: BlockStackingScene) -> None:
    scene.act(ActArgs(action=action_at(-0.7, 0.0, 0.06)))
    assert scene.check_health() is None
    body = scene.blocks[0]
    p.resetBasePositionAndOrientation(body, (0, 0, 50.0), (0, 0, 0, 1), physicsClientId=scene.client)
    assert "left the world" in (scene.check_health() or "")
    p.resetBasePositionAndOrientation(body, (math.nan, 0, 0), (0, 0, 0, 1), physicsClientId=scene.client)
    assert "non-finite" in (scene.check_health() or "")
    scene.reset(ResetArgs(seed=2))
    assert scene.check_health() is None and scene.state(NoArgs())["block_count"] == 0


def test_screenshots_when_configured(tmp_path) -> None:
    s = BlockStackingScene(BlockStackingConfig.model_validate({"screenshots": True, "screenshot_size": (64, 48)}),
                           tmp_path)
    try:
        s.reset(ResetArgs(seed=0))
        info = s.act(ActArgs(action=[0.0, 1.0, 0.0, 0.0, 0.0, 0.0]))
        assert (tmp_path / info["screenshot"]).stat().st_size > 100
        shot = s.screenshot(ScreenshotArgs(width=32, height=32))
        assert (tmp_path / shot["file"]).exists()
    finally:
        s.close()


def test_ten_drops_build_a_standing_tower(scene: BlockStackingScene) -> None:
    grew = 0
    for k in range(10):
        info = scene.act(ActArgs(action=action_at(-0.75, -0.05, 0.08 * k + 0.04 + 0.02)))
        assert info["dropped"] and not info["stuck"] and not info["collapsed"], (k, info["collision_hits"])
        grew += info["grew"]
    assert grew == 9  # the first block lands on the table
    assert info["tower_height_after"] == pytest.approx(0.8, abs=5e-3) and info["block_count"] == 10
    assert np.asarray(info["height_field"]).max() == pytest.approx(0.8, abs=5e-3)


def test_closed_form_fall_lands_the_same_block(tmp_path) -> None:
    results = {}
    for analytic in (True, False):
        s = BlockStackingScene(BlockStackingConfig.model_validate({"analytic_fall": analytic}), tmp_path)
        try:
            s.reset(ResetArgs(seed=0))
            results[analytic] = s.act(ActArgs(action=action_at(-0.8, 0.1, 0.5)))
        finally:
            s.close()
    on, off = results[True], results[False]
    assert on["physics"]["fall_skipped_m"] > 0.3 and off["physics"]["fall_skipped_m"] == 0.0
    assert on["physics"]["steps"] < off["physics"]["steps"]
    for info in (on, off):
        assert info["block_pose"]["position"][2] == pytest.approx(0.04, abs=2e-3)  # flat on the table
        assert info["tcp_block_angle"] < 0.05
    assert np.allclose(on["block_pose"]["position"], off["block_pose"]["position"], atol=3e-3)
